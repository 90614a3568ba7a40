"""Perceptual distance between materials: renders in one standard scene, compared in CIELAB.

In the spirit of Havran et al.: a sphere (every normal towards the camera hemisphere, so
every light sees grazing to normal incidence) under fixed key, fill, rim and top lights
plus small point lights for highlights, fixed camera, background masked out. UVs are
arc lengths in metres divided by the material's tile size, so texture scale is physical.
``D[i, j]`` is the mean over object pixels of the per-pixel Euclidean Lab distance.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

import tmt.render.gl  # noqa: F401  (EGL platform and np.infty, before pyrender)
from tmt.materials.render import to_pyrender_material
from tmt.materials.spec import CATEGORIES, MaterialMaps, MaterialSpec
from tmt.render.gl import pyrender
from tmt.render.renderer import GL_LOCK, offscreen

__all__ = [
    "RENDER_SIZE",
    "StandardScene",
    "cross_lab_distance",
    "distance_table",
    "pairwise_lab_distance",
    "render_library",
    "srgb_to_lab",
]

RENDER_SIZE = 128
SPHERE_RADIUS_M = 0.2  # about a chair seat: fabric weaves shrink to texture, wood shows its figure

Progress = Callable[[str, float], None]


def _look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """4x4 pose whose -Z axis looks from ``eye`` at ``target`` (cameras and lights)."""
    eye = np.asarray(eye, float)
    z = eye - np.asarray(target, float)
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross((1.0, 0.0, 0.0), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def _uv_sphere(radius: float, n_lat: int = 48, n_lon: int = 96):
    """Sphere with UVs in metres (longitude and latitude arc lengths).

    Returns
    -------
    positions, normals : (V, 3) float32
    uv_m : (V, 2) float32
    faces : (F, 3) int32
    """
    theta = np.linspace(0, np.pi, n_lat + 1)  # from the north pole
    phi = np.linspace(0, 2 * np.pi, n_lon + 1)  # seam duplicated so UVs do not jump
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    # phi = 0 at the back (-Z) so the seam faces away from the camera.
    n = np.stack([-np.sin(th) * np.sin(ph), np.cos(th), -np.sin(th) * np.cos(ph)], -1).reshape(-1, 3)
    uv = np.stack([ph * radius, (np.pi - th) * radius], -1).reshape(-1, 2)
    a = (np.arange(n_lat)[:, None] * (n_lon + 1) + np.arange(n_lon)[None, :]).ravel()
    b, c, d = a + 1, a + n_lon + 1, a + n_lon + 2
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return (
        (n * radius).astype(np.float32),
        n.astype(np.float32),
        uv.astype(np.float32),
        faces.astype(np.int32),
    )


class StandardScene:
    """The fixed scene every material is rendered in (one offscreen renderer, reused).

    Attributes
    ----------
    size : int
        Render side in pixels.
    mask : (size, size) bool
        Object pixels (fixed geometry, so the same for every material).
    """

    def __init__(self, size: int = RENDER_SIZE):
        self.size = size
        self._pos, self._nrm, self._uv_m, self._faces = _uv_sphere(SPHERE_RADIUS_M)
        scene = pyrender.Scene(bg_color=[0.5, 0.5, 0.5, 1.0], ambient_light=[0.03, 0.03, 0.03])
        dist = 0.85
        cam = pyrender.PerspectiveCamera(
            yfov=2 * np.arctan(SPHERE_RADIUS_M * 1.12 / dist), znear=0.05, zfar=5
        )
        scene.add(cam, pose=_look_at((0.0, 0.12, dist)))
        d = pyrender.DirectionalLight
        for eye, colour, intensity in (
            ((-1.0, 1.0, 1.0), (1.0, 0.97, 0.92), 3.0),  # key: warm, upper left
            ((1.2, 0.1, 0.6), (0.85, 0.9, 1.0), 1.0),  # fill: cool, right
            ((0.3, 0.9, -1.0), (1.0, 1.0, 1.0), 2.5),  # rim: behind, for grazing angles
            ((0.0, 1.0, 0.0), (1.0, 1.0, 1.0), 0.8),  # top
        ):
            scene.add(d(color=colour, intensity=intensity), pose=_look_at(eye))
        for eye, intensity in (
            ((0.4, 0.5, 0.8), 0.5),
            ((-0.6, -0.2, 0.7), 0.3),
            ((0.0, 0.7, 0.3), 0.3),
            ((0.7, 0.0, 0.1), 0.3),
        ):
            scene.add(pyrender.PointLight(color=(1.0, 1.0, 1.0), intensity=intensity), pose=_look_at(eye))
        self.scene = scene
        self.size = size
        self.mask = self._depth_mask()

    def _mesh(self, spec: MaterialSpec, maps: MaterialMaps) -> pyrender.Mesh:
        prim = pyrender.Primitive(
            positions=self._pos,
            normals=self._nrm,
            texcoord_0=self._uv_m / spec.tile_size_m,  # pyrender has no texture transform
            indices=self._faces,
            material=to_pyrender_material(spec, maps),
        )
        return pyrender.Mesh([prim])

    def _depth_mask(self) -> np.ndarray:
        prim = pyrender.Primitive(positions=self._pos, normals=self._nrm, indices=self._faces)
        node = self.scene.add(pyrender.Mesh([prim]))
        with GL_LOCK:
            depth = offscreen(self.size).render(self.scene, flags=pyrender.RenderFlags.DEPTH_ONLY)
        self.scene.remove_node(node)
        return depth > 0

    def render(self, spec: MaterialSpec, maps: MaterialMaps) -> np.ndarray:
        """Render one material.

        Returns
        -------
        (size, size, 3) uint8
            sRGB image; the background is grey (use :attr:`mask`).
        """
        node = self.scene.add(self._mesh(spec, maps))
        try:
            with GL_LOCK:
                color, _ = offscreen(self.size).render(self.scene)
        finally:
            self.scene.remove_node(node)
        return color[..., :3].copy()

    def close(self) -> None:
        """Nothing to release: the GL context is the process's shared one."""


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB to CIELAB (D65 white), vectorised.

    Parameters
    ----------
    rgb : (..., 3) uint8 or float in [0, 1]

    Returns
    -------
    (..., 3) float32
        L* in [0, 100], a*, b*.
    """
    c = np.asarray(rgb, np.float32)
    if np.issubdtype(np.asarray(rgb).dtype, np.integer):
        c = c / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array(
        [
            [0.4124564, 0.3575761, 0.1804375],
            [0.2126729, 0.7151522, 0.0721750],
            [0.0193339, 0.1191920, 0.9503041],
        ],
        np.float32,
    )
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883], np.float32)
    eps = (6 / 29) ** 3
    f = np.where(xyz > eps, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    lab = np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)
    return lab.astype(np.float32)


def cross_lab_distance(a: np.ndarray, b: np.ndarray, block: int = 24) -> np.ndarray:
    """Mean per-pixel Lab distance between every image of ``a`` and every image of ``b``.

    Parameters
    ----------
    a : (N, P, 3) float32
    b : (M, P, 3) float32
        Lab values of the same P object pixels.
    block : int
        Images per block; memory is about ``block**2 * P * 12`` bytes.

    Returns
    -------
    (N, M) float32
    """
    out = np.empty((len(a), len(b)), np.float32)
    for i in range(0, len(a), block):  # blocks bound memory; each block is one broadcast
        for j in range(0, len(b), block):
            diff = a[i : i + block, None] - b[None, j : j + block]  # (bi, bj, P, 3)
            out[i : i + block, j : j + block] = np.sqrt(np.einsum("ijpc,ijpc->ijp", diff, diff)).mean(-1)
    return out


def pairwise_lab_distance(lab: np.ndarray, block: int = 24) -> np.ndarray:
    """Symmetric matrix of :func:`cross_lab_distance` over one set, upper blocks only.

    Parameters
    ----------
    lab : (N, P, 3) float32

    Returns
    -------
    (N, N) float32, symmetric, zero diagonal.
    """
    n = len(lab)
    out = np.zeros((n, n), np.float32)
    for i in range(0, n, block):
        for j in range(i, n, block):
            diff = lab[i : i + block, None] - lab[None, j : j + block]
            d = np.sqrt(np.einsum("ijpc,ijpc->ijp", diff, diff)).mean(-1)
            out[i : i + block, j : j + block] = d
            out[j : j + block, i : i + block] = d.T
    np.fill_diagonal(out, 0.0)
    return out


def render_library(
    specs: Sequence[MaterialSpec],
    maps_of: Callable[[int], MaterialMaps],
    size: int = RENDER_SIZE,
    progress: Progress | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render materials in the standard scene.

    Returns
    -------
    images : (N, size, size, 3) uint8
    lab : (N, P, 3) float32
        Lab of the P object pixels (the scene's mask), per material.
    """
    scene = StandardScene(size)
    try:
        images = np.empty((len(specs), size, size, 3), np.uint8)
        for k, spec in enumerate(specs):
            images[k] = scene.render(spec, maps_of(spec.id))
            if progress:
                progress("materials.render", (k + 1) / len(specs))
        lab = srgb_to_lab(images[:, scene.mask])
    finally:
        scene.close()
    return images, lab


def distance_table(D: np.ndarray, specs: Sequence[MaterialSpec]) -> dict:
    """Mean distances per category pair (the paper's supplement table).

    Within a category only off-diagonal pairs count. ``mean_within`` / ``mean_across`` /
    ``mean_offdiagonal`` average over all such material pairs (pair-weighted);
    ``mean_within_categories`` is the plain mean of the five within-category values.

    Returns
    -------
    dict
        ``pairs``: {"fabric/leather": x, ...} (names sorted), ``within``: {category: x},
        and the overall means.
    """
    cats = np.array([s.category for s in specs])
    n = len(specs)
    off = ~np.eye(n, dtype=bool)
    same = cats[:, None] == cats[None, :]
    pairs = {}
    for a_i, a in enumerate(CATEGORIES):
        for b in CATEGORIES[a_i:]:
            block = (cats[:, None] == a) & (cats[None, :] == b) & off
            key = "/".join(sorted((a, b)))
            pairs[key] = round(float(D[block].mean()), 2) if block.any() else None
    within = {c: pairs[f"{c}/{c}"] for c in CATEGORIES}
    return {
        "pairs": pairs,
        "within": within,
        "mean_within": round(float(D[same & off].mean()), 2),
        "mean_across": round(float(D[~same].mean()), 2),
        "mean_offdiagonal": round(float(D[off].mean()), 2),
        "mean_within_categories": round(float(np.mean(list(within.values()))), 2),
    }


def compute_distances(
    specs: Sequence[MaterialSpec],
    maps_of: Callable[[int], MaterialMaps],
    progress: Progress | None = None,
) -> tuple[np.ndarray, dict]:
    """Render all materials and compute ``D``.

    Returns
    -------
    D : (N, N) float32
    timing : dict
        ``render_seconds``, ``distance_seconds``.
    """
    t0 = time.perf_counter()
    _, lab = render_library(specs, maps_of, progress=progress)
    t1 = time.perf_counter()
    D = pairwise_lab_distance(lab)
    t2 = time.perf_counter()
    return D, {
        "render_seconds": round(t1 - t0, 2),
        "distance_seconds": round(t2 - t1, 2),
        "pixels": lab.shape[1],
    }
