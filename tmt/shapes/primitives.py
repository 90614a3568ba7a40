"""Closed, outward-facing primitive meshes with metric UVs, and the deformers the families use.

Every builder returns a ``trimesh.Trimesh`` whose ``visual`` is a ``TextureVisuals`` with UVs in metres.
Smooth surfaces are single grids; a sharp edge (a box face, a cylinder cap) starts a new grid, so its
vertices are duplicated and shading stays crisp there. Vertices are also duplicated along UV seams;
``shading_normals`` averages across those seams so they do not show.

Local frames: ``rounded_box`` and ``cushion`` are centred at the origin; ``lathe``/``cylinder`` revolve
around +Y starting at y=0; ``sweep`` follows the given path.
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np
import trimesh
from trimesh.visual import TextureVisuals

from tmt.shapes.uv import axis_uv

_EPS_AREA = 1e-12


# ---------------------------------------------------------------------------------------------- assembly


def _grid_faces(nu: int, nv: int) -> np.ndarray:
    """Triangles of an (nu, nv) vertex grid, row-major; quad (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1).

    Returns
    -------
    faces : (2 * (nu - 1) * (nv - 1), 3) int64
    """
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    b, c, d = a + nv, a + nv + 1, a + 1
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def _finish(patches: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> trimesh.Trimesh:
    """Join ``(vertices (n,3), faces (m,3), uv (n,2))`` patches, drop zero-area faces, orient outward."""
    verts, faces, uvs, base = [], [], [], 0
    for v, f, uv in patches:
        verts.append(v)
        faces.append(f + base)
        uvs.append(uv)
        base += len(v)
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    uv = np.concatenate(uvs)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    f = f[np.einsum("ij,ij->i", cross, cross) > _EPS_AREA**2]  # pole triangles of lathes collapse
    mesh = trimesh.Trimesh(v, f, visual=TextureVisuals(uv=uv), process=False)
    if mesh.volume < 0:  # builders share one winding convention; this only fixes its global sign
        mesh.faces = f[:, ::-1]
    return mesh


def merge(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Concatenate meshes, keeping their UVs (trimesh's concatenate would try to pack materials)."""
    v = np.concatenate([m.vertices for m in meshes])
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    f = np.concatenate([m.faces + o for m, o in zip(meshes, offs)])
    uv = np.concatenate([m.visual.uv for m in meshes])
    return trimesh.Trimesh(v, f, visual=TextureVisuals(uv=uv), process=False)


# Normals of the meshes a job is rendering: it draws the same parts several times (the semantic projection,
# the colour check, the previews). Keyed weakly by the mesh, whose hash follows its vertices and faces.
_SHADING_NORMALS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def cached_shading_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """``shading_normals(mesh)``, computed once while the mesh lives unchanged (a copy each call)."""
    normals = _SHADING_NORMALS.get(mesh)
    if normals is None:
        normals = _SHADING_NORMALS[mesh] = shading_normals(mesh)
    return normals.copy()


def shading_normals(mesh: trimesh.Trimesh, crease_deg: float = 40.0) -> np.ndarray:
    """Smooth vertex normals that ignore UV seams but keep creases.

    A vertex's normal averages the (area-weighted) normals of all faces touching its position, from any
    duplicate of that vertex, whose normal is within ``crease_deg`` of the vertex's own faces.

    Returns
    -------
    normals : (n, 3) float64, unit length
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    n = len(v)
    if len(f) == 0:
        out = np.zeros((n, 3))
        out[:, 1] = 1.0
        return out
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # (m, 3), |.| = 2 * area
    corner_v = f.ravel()
    corner_n = np.repeat(cross, 3, axis=0)
    own = _unit(_bincount3(corner_v, corner_n, n))
    # Weld positions (1e-7 m grid) to find a vertex's duplicates.
    _, weld = np.unique(np.round(v * 1e7).astype(np.int64), axis=0, return_inverse=True)
    weld = weld.ravel()
    corner_w = weld[corner_v]
    order = np.argsort(corner_w, kind="stable")
    counts = np.bincount(corner_w, minlength=weld.max() + 1)
    starts = np.cumsum(counts) - counts
    per_vertex = counts[weld]  # corners at each vertex's position
    pair_v = np.repeat(np.arange(n), per_vertex)
    offs = np.arange(len(pair_v)) - np.repeat(np.cumsum(per_vertex) - per_vertex, per_vertex)
    pair_c = order[starts[weld[pair_v]] + offs]
    ok = np.einsum("ij,ij->i", _unit(corner_n[pair_c]), own[pair_v]) > np.cos(np.radians(crease_deg))
    out = _unit(_bincount3(pair_v[ok], corner_n[pair_c[ok]], n))
    bad = np.einsum("ij,ij->i", out, out) < 0.5
    out[bad] = own[bad]
    bad = np.einsum("ij,ij->i", out, out) < 0.5
    out[bad] = (0.0, 1.0, 0.0)
    return out


def _bincount3(idx: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    return np.column_stack([np.bincount(idx, weights=vals[:, k], minlength=n) for k in range(3)])


def _unit(x: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.divide(x, norm, out=np.zeros_like(x), where=norm > 1e-30)


# ---------------------------------------------------------------------------------------------- boxes


def _bevel_coords(h: float, r: float, segments: int, divisions: int) -> np.ndarray:
    """Grid coordinates on [-h, h]; the outer ``r`` gets ``segments`` samples at equal bevel angles."""
    inner = h - r
    mid = np.linspace(-inner, inner, divisions + 1)
    if r <= 0 or segments <= 0:
        return mid
    edge = inner + r * np.tan(np.linspace(0.0, np.pi / 4, segments + 1)[1:])
    return np.concatenate([-edge[::-1], mid, edge])


def rounded_box(
    extents, radius: float = 0.0, segments: int = 3, divisions=1, center=(0.0, 0.0, 0.0)
) -> trimesh.Trimesh:
    """A box with rounded edges and corners (radius 0 gives a plain box).

    Parameters
    ----------
    extents : (3,) float, full sizes in metres
    radius : bevel radius, clipped to just under half the smallest extent
    segments : samples per 45 degrees of bevel
    divisions : int or (3,) int, flat-face subdivisions per axis (needed before ``bend``/``puff``)
    center : (3,) float
    """
    h = np.asarray(extents, dtype=np.float64) / 2
    r = float(min(max(radius, 0.0), 0.96 * h.min()))
    div = np.broadcast_to(np.asarray(divisions, dtype=np.int64), (3,))
    coords = [_bevel_coords(h[k], r, segments, int(div[k])) for k in range(3)]
    lim = h - r
    patches = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3  # e_b x e_c = e_a, so grid quads face +e_a
        gb, gc = coords[b], coords[c]
        for s in (1, -1):
            p = np.zeros((len(gb), len(gc), 3))
            p[..., a] = s * h[a]
            p[..., b] = gb[:, None]
            p[..., c] = gc[None, :]
            p = p.reshape(-1, 3)
            if r > 0:
                inner = np.clip(p, -lim, lim)
                p = inner + r * _unit(p - inner)
            faces = _grid_faces(len(gb), len(gc))
            if s < 0:
                faces = faces[:, ::-1]
            patches.append((p + center, faces, axis_uv(p, a, s)))
    return _finish(patches)


def cushion(
    extents, radius: float, puff: float, divisions: int = 6, center=(0.0, 0.0, 0.0)
) -> trimesh.Trimesh:
    """A soft cushion: a rounded box whose top and bottom bulge by up to ``puff`` metres in the middle."""
    ext = np.asarray(extents, dtype=np.float64)
    mesh = rounded_box(ext, radius, segments=3, divisions=(divisions, 2, divisions))
    v = mesh.vertices.copy()
    h = ext / 2
    # Bulge falls to zero at the rim; scaled by |y|/h_y so the side walls stay put.
    w = np.clip(1 - (v[:, 0] / h[0]) ** 2, 0, 1) * np.clip(1 - (v[:, 2] / h[2]) ** 2, 0, 1)
    v[:, 1] += puff * w * v[:, 1] / h[1]
    mesh.vertices = v + center
    return mesh


# ---------------------------------------------------------------------------------------------- revolution


def _split_runs(profile: np.ndarray, crease_deg: float) -> list[np.ndarray]:
    """Split a polyline at corners sharper than ``crease_deg``; runs share the corner point."""
    d = _unit(np.diff(profile, axis=0))
    turn = np.einsum("ij,ij->i", d[:-1], d[1:]) < np.cos(np.radians(crease_deg))
    cuts = np.flatnonzero(turn) + 1
    bounds = np.concatenate([[0], cuts, [len(profile) - 1]])
    return [profile[s : e + 1] for s, e in itertools.pairwise(bounds) if e > s]


def lathe(profile, sections: int = 24, crease_deg: float = 35.0, phase: float = 0.0) -> trimesh.Trimesh:
    """Revolve a (radius, height) profile around +Y.

    Parameters
    ----------
    profile : (k, 2) float, (r >= 0, y) from the bottom axis point to the top axis point for a closed solid
    sections : segments around the axis
    crease_deg : profile corners sharper than this get a hard edge
    phase : start angle in radians (4 sections with phase pi/4 give a square)

    UVs: u = angle * radius (metres around), v = arc length along the profile.
    """
    prof = np.asarray(profile, dtype=np.float64)
    theta = phase + np.linspace(0.0, 2 * np.pi, sections + 1)  # seam column duplicated for the UVs
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(prof, axis=0), axis=1))])
    patches, start = [], 0
    for run in _split_runs(prof, crease_deg):
        k = len(run)
        r, y = run[:, 0:1], run[:, 1:2]
        p = np.stack([r * np.cos(theta), np.broadcast_to(y, (k, len(theta))), r * np.sin(theta)], axis=-1)
        uv = np.stack(
            [r * (theta - phase), np.broadcast_to(arc[start : start + k, None], (k, len(theta)))], -1
        )
        patches.append((p.reshape(-1, 3), _grid_faces(k, len(theta))[:, ::-1], uv.reshape(-1, 2)))
        start += k - 1
    return _finish(patches)


def cylinder(
    radius_bottom: float,
    radius_top: float | None,
    height: float,
    sections: int = 20,
    bevel: float = 0.0,
) -> trimesh.Trimesh:
    """A (tapered) cylinder on y in [0, height], optionally with rounded rims."""
    r0 = radius_bottom
    r1 = radius_bottom if radius_top is None else radius_top
    b = min(bevel, 0.45 * min(r0, r1), 0.45 * height)
    if b <= 0:
        prof = [(0, 0), (r0, 0), (r1, height), (0, height)]
    else:
        a = np.linspace(0, np.pi / 2, 4)
        lo = np.column_stack([r0 - b + b * np.sin(a), b - b * np.cos(a)])
        hi = np.column_stack([r1 - b + b * np.cos(a), height - b + b * np.sin(a)])
        prof = np.concatenate([[(0, 0)], lo, hi, [(0, height)]])
    return lathe(prof, sections)


def disc(radius: float, thickness: float, bevel: float = 0.0, sections: int = 32) -> trimesh.Trimesh:
    """A flat round slab on y in [0, thickness]."""
    return cylinder(radius, radius, thickness, sections, bevel)


# ---------------------------------------------------------------------------------------------- sweeps


def circle_profile(radius: float, n: int = 12) -> np.ndarray:
    """(n, 2) counter-clockwise circle."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def rect_profile(width: float, height: float, radius: float = 0.0, seg: int = 2) -> np.ndarray:
    """(k, 2) counter-clockwise (rounded) rectangle centred at the origin; width along N, height along B."""
    hw, hh = width / 2, height / 2
    r = min(radius, 0.95 * hw, 0.95 * hh)
    if r <= 1e-6:
        return np.array([(hw, -hh), (hw, hh), (-hw, hh), (-hw, -hh)])
    pts = []
    for cx, cy, a0 in (
        (hw - r, -hh + r, -np.pi / 2),
        (hw - r, hh - r, 0),
        (-hw + r, hh - r, np.pi / 2),
        (-hw + r, -hh + r, np.pi),
    ):
        a = a0 + np.linspace(0, np.pi / 2, seg + 1)
        pts.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    return np.concatenate(pts)


def fillet(points, radius: float, seg: int = 6) -> np.ndarray:
    """Round the interior corners of a polyline with arcs of ``radius`` (clipped to fit).

    Parameters
    ----------
    points : (n, 3) float

    Returns
    -------
    (n', 3) float
    """
    p = np.asarray(points, dtype=np.float64)
    out = [p[0]]
    for k in range(1, len(p) - 1):  # a loop over a handful of corners, not over mesh elements
        a, b = p[k] - p[k - 1], p[k + 1] - p[k]
        la, lb = np.linalg.norm(a), np.linalg.norm(b)
        a, b = a / la, b / lb
        phi = np.arccos(np.clip(a @ b, -1, 1))
        if phi < 1e-3:
            out.append(p[k])
            continue
        d = min(radius * np.tan(phi / 2), 0.49 * la, 0.49 * lb)
        r = d / np.tan(phi / 2)
        s, e = p[k] - a * d, p[k] + b * d
        c = p[k] + _unit(b - a) * r / np.cos(phi / 2)
        u0, u1 = s - c, e - c
        t = np.linspace(0, 1, seg + 1)[:, None]
        # slerp between the two radius vectors
        om = np.arccos(np.clip(u0 @ u1 / (r * r), -1, 1))
        arc = (np.sin((1 - t) * om) * u0 + np.sin(t * om) * u1) / np.sin(om)
        out.extend(c + arc)
    out.append(p[-1])
    return np.array(out)


def sweep(path, profile, up=(0.0, 1.0, 0.0), closed: bool = False, caps: bool = True) -> trimesh.Trimesh:
    """Sweep a closed 2D ``profile`` along a 3D ``path``.

    Parameters
    ----------
    path : (n, 3) float, no repeated points; for ``closed`` do not repeat the first point
    profile : (k, 2) float, counter-clockwise, in the (N, B) plane where B is ``up`` made perpendicular
        to the path tangent; ``up`` must never be parallel to the path
    closed : the path is a loop (a ring); no caps

    UVs: u = arc length around the profile, v = arc length along the path.
    """
    p = np.asarray(path, dtype=np.float64)
    prof = np.asarray(profile, dtype=np.float64)
    if closed:
        t = _unit(np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0))
        p, t = np.concatenate([p, p[:1]]), np.concatenate([t, t[:1]])
    else:
        t = _unit(np.gradient(p, axis=0))
    upv = np.asarray(up, dtype=np.float64)
    bvec = _unit(upv - (t @ upv)[:, None] * t)
    nvec = np.cross(bvec, t)
    ring = np.concatenate([prof, prof[:1]])  # seam duplicated for the UVs
    pts = p[:, None, :] + ring[None, :, 0:1] * nvec[:, None, :] + ring[None, :, 1:2] * bvec[:, None, :]
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    around = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
    uv = np.stack(np.broadcast_arrays(around[None, :], along[:, None]), axis=-1)
    patches = [(pts.reshape(-1, 3), _grid_faces(len(p), len(ring)), uv.reshape(-1, 2))]
    if caps and not closed:
        k = len(prof)
        fan = np.column_stack([np.zeros(k, np.int64), 1 + np.arange(k), 1 + (np.arange(k) + 1) % k])
        center = prof.mean(axis=0)
        cap2d = np.concatenate([center[None], prof])
        for idx, flip in ((0, False), (-1, True)):
            v = p[idx] + cap2d[:, 0:1] * nvec[idx] + cap2d[:, 1:2] * bvec[idx]
            patches.append((v, fan[:, ::-1] if flip else fan, cap2d.copy()))
    return _finish(patches)


def tube(
    path, radius: float, sections: int = 12, up=(0.0, 1.0, 0.0), closed: bool = False
) -> trimesh.Trimesh:
    """A round tube of ``radius`` along ``path`` (see ``sweep``)."""
    return sweep(path, circle_profile(radius, sections), up=up, closed=closed)


def ring(major: float, minor: float, sections: int = 40, minor_sections: int = 10) -> trimesh.Trimesh:
    """A torus in the XZ plane around the origin (a footrest ring, a caster tyre when rotated)."""
    a = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    path = major * np.column_stack([np.cos(a), np.zeros_like(a), np.sin(a)])
    return sweep(path, circle_profile(minor, minor_sections), up=(0, 1, 0), closed=True)


# ---------------------------------------------------------------------------------------------- placement


def along(mesh: trimesh.Trimesh, p0, p1) -> trimesh.Trimesh:
    """Move a +Y-axis primitive built on y in [0, 1] scaled so it spans from ``p0`` to ``p1``.

    The mesh is assumed to have been built with its length already equal to ``|p1 - p0|``; only a
    rotation and translation are applied.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    m = np.eye(4)
    m[:3, :3] = trimesh.geometry.align_vectors([0, 1, 0], p1 - p0)[:3, :3]
    m[:3, 3] = p0
    mesh.apply_transform(m)
    return mesh


def rod(
    p0, p1, r0: float, r1: float | None = None, sections: int = 16, bevel: float = 0.0
) -> trimesh.Trimesh:
    """A (tapered) round rod from ``p0`` (radius ``r0``) to ``p1`` (radius ``r1``)."""
    length = float(np.linalg.norm(np.asarray(p1, float) - np.asarray(p0, float)))
    return along(cylinder(r0, r1, length, sections, bevel), p0, p1)


def moved(
    mesh: trimesh.Trimesh,
    offset=(0.0, 0.0, 0.0),
    rot_x: float = 0.0,
    rot_y: float = 0.0,
    rot_z: float = 0.0,
    pivot=(0.0, 0.0, 0.0),
) -> trimesh.Trimesh:
    """Rotate (radians, X then Y then Z, about ``pivot``) and then translate ``mesh`` in place."""
    m = trimesh.transformations.euler_matrix(rot_x, rot_y, rot_z, "sxyz")
    pv = np.asarray(pivot, float)
    m[:3, 3] = pv - m[:3, :3] @ pv + np.asarray(offset, float)
    mesh.apply_transform(m)
    return mesh


def taper(mesh: trimesh.Trimesh, top_scale: float, axis: int = 1) -> trimesh.Trimesh:
    """Scale the cross-section linearly along ``axis``: 1 at the minimum, ``top_scale`` at the maximum.

    The cross-section is scaled about the mesh's centre line, so place the mesh after tapering.
    """
    v = mesh.vertices.copy()
    lo, hi = v[:, axis].min(), v[:, axis].max()
    s = 1 + (top_scale - 1) * (v[:, axis] - lo) / max(hi - lo, 1e-9)
    c = (mesh.bounds[0] + mesh.bounds[1]) / 2
    for k in range(3):
        if k != axis:
            v[:, k] = c[k] + (v[:, k] - c[k]) * s
    mesh.vertices = v
    return mesh


def bend(mesh: trimesh.Trimesh, sag: float) -> trimesh.Trimesh:
    """Curve a panel around the vertical axis: z moves by ``sag * (x / half_width) ** 2`` (sag < 0 curves
    the ends towards -Z, like a chair back wrapping the sitter)."""
    v = mesh.vertices.copy()
    half = max(np.abs(v[:, 0]).max(), 1e-9)
    v[:, 2] += sag * (v[:, 0] / half) ** 2
    mesh.vertices = v
    return mesh
