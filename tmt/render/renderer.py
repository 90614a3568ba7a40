"""Offscreen renders of a part-segmented shape: PBR colour, pixel-exact part labels, depth, mask.

All ``ShapeRenderer`` objects of a process share one offscreen OpenGL context, made on first
use (in a Celery worker that is after the fork): context creation and the first shader compile
cost hundreds of milliseconds, a render tens. Sharing is also a necessity: pyrender's EGL
``delete`` terminates the process-wide EGL display, which would break every other renderer.
"""

from __future__ import annotations

import atexit
import itertools
import threading
from dataclasses import dataclass
from typing import Self

import numpy as np
import trimesh

from tmt.render.camera import Camera
from tmt.render.gl import pyrender
from tmt.render.lights import LightRig, light_pose

# Label renders encode the label id in the red channel; 0 is background.
MAX_LABEL_ID = 255


@dataclass
class RenderPart:
    """One part to draw: its mesh (metres, UVs in metres), label id and material."""

    name: str
    label_id: int
    mesh: trimesh.Trimesh
    material_id: int | None = None
    tint: tuple[float, float, float] | None = None  # linear-RGB gain on its base colour (tmt.materials.tint)


@dataclass
class ViewRender:
    color: np.ndarray  # (h, w, 4) uint8 sRGB + alpha (premultiplied over black)
    depth: np.ndarray  # (h, w) float32 metres, 0 where empty (from the label pass: aligned with labels)
    labels: np.ndarray  # (h, w) uint8 label ids, 0 = background

    @property
    def mask(self) -> np.ndarray:
        """(h, w) bool: pixels covered by the object."""
        return self.labels > 0


_DEFAULT_MATERIAL = {"baseColorFactor": (0.7, 0.7, 0.7, 1.0), "metallicFactor": 0.0, "roughnessFactor": 0.6}


def _metric_uv_mesh(mesh: trimesh.Trimesh, tile_size_m: float) -> trimesh.Trimesh:
    """A copy of ``mesh`` whose UVs are divided by the tile size, since pyrender has no texture transform."""
    from tmt.shapes.primitives import cached_shading_normals

    uv = getattr(mesh.visual, "uv", None)
    # Smooth across UV-seam duplicates but keep creases: trimesh's own normals show the seams.
    normals = cached_shading_normals(mesh)
    copy = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, vertex_normals=normals, process=False)
    if uv is not None:
        copy.visual = trimesh.visual.TextureVisuals(uv=np.asarray(uv, dtype=np.float64) / tile_size_m)
    return copy


class DrawOrderScene(pyrender.Scene):
    """A scene that hands its mesh nodes to the renderer in the order they were added.

    pyrender draws the nodes of a set, sorted by their origins' distance to the camera; our parts all sit at
    the origin, so the order was the set's, which follows object ids. Where two parts' surfaces coincide (a
    cushion flush with the frame under it) the depth test keeps the first drawn, so the same shape from the same
    camera gave another label map call to call, and the materials read on it changed with it.
    """

    def __init__(self, *args, **kwargs) -> None:
        self._added: dict[pyrender.Node, int] = {}  # mesh nodes only: cameras and lights come and go every render
        self._count = itertools.count()
        super().__init__(*args, **kwargs)

    @property
    def mesh_nodes(self) -> list[pyrender.Node]:
        return sorted(self._mesh_nodes, key=self._added.__getitem__)

    def add_node(self, node: pyrender.Node, parent_node: pyrender.Node | None = None) -> None:
        if node.mesh is not None:
            self._added.setdefault(node, next(self._count))
        super().add_node(node, parent_node)


_GL: pyrender.OffscreenRenderer | None = None
GL_LOCK = threading.RLock()


def offscreen(size: int) -> pyrender.OffscreenRenderer:
    """The process's one offscreen renderer, sized for the next render (hold ``GL_LOCK`` while using it)."""
    global _GL
    if _GL is None:
        _GL = pyrender.OffscreenRenderer(size, size)
        atexit.register(shutdown_gl)
    if _GL.viewport_width != size or _GL.viewport_height != size:
        _GL.viewport_width = _GL.viewport_height = size
    return _GL


def shutdown_gl() -> None:
    """Release the process's OpenGL context (at exit, or before a fork in tests)."""
    global _GL
    with GL_LOCK:
        if _GL is not None:
            _GL.delete()
            _GL = None


class ShapeRenderer:
    """Renders one shape at a time from any camera under any light rig.

    Parameters
    ----------
    size : int
        Square output size in pixels.
    library : tmt.materials.Library or None
        Where material maps come from; without it parts are drawn plain grey.
    """

    def __init__(self, size: int = 256, library=None) -> None:
        self.size = size
        self.library = library
        self._scene: pyrender.Scene | None = None
        self._part_nodes: list[tuple[pyrender.Node, RenderPart]] = []
        self._light_nodes: list[pyrender.Node] = []
        self._camera_node: pyrender.Node | None = None
        self._materials: dict[tuple, tuple[object, float]] = {}
        self._shape_key: tuple | None = None

    def close(self) -> None:
        """Drop this renderer's scene; the shared GL context lives on for the process."""
        self._scene = None
        self._shape_key = None
        self._part_nodes = []
        self._materials = {}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _material(self, material_id: int | None, tint=None):
        """(pyrender material, tile size) for a library id in a tint, cached for the current shape."""
        if material_id is None or self.library is None:
            return pyrender.MetallicRoughnessMaterial(**_DEFAULT_MATERIAL), 1.0
        key = (material_id, tint)
        if key not in self._materials:
            from tmt.materials.render import tinted_material, to_pyrender_material

            spec, maps = self.library.specs[material_id], self.library.maps(material_id)
            if tint is None:
                self._materials[key] = (to_pyrender_material(spec, maps), spec.tile_size_m)
            else:  # shares the plain material's other textures
                plain, tile = self._material(material_id)
                self._materials[key] = (tinted_material(plain, maps, tint), tile)
        return self._materials[key]

    def set_shape(self, parts: list[RenderPart]) -> None:
        """Build the scene for ``parts``; later renders draw this shape."""
        if any(not 0 < p.label_id <= MAX_LABEL_ID for p in parts):
            raise ValueError(f"label ids must be in 1..{MAX_LABEL_ID}")
        # The same parts again (the colour check, then the previews): the scene is already built.
        key = tuple((p.name, p.label_id, id(p.mesh), p.material_id, p.tint) for p in parts)
        if self._scene is not None and key == self._shape_key:
            return
        if self._scene is not None and [k[:4] for k in key] == [k[:4] for k in self._shape_key]:
            self._retint(parts)  # only the tints changed: the meshes stay in the GL context
            self._shape_key = key
            return
        self._shape_key = key
        self._shape_meshes = [p.mesh for p in parts]  # held, so the ids in the key stay theirs
        self._scene = DrawOrderScene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(0.3, 0.3, 0.3))
        self._materials = {}
        self._part_nodes = []
        for part in parts:
            material, tile = self._material(part.material_id, part.tint)
            mesh = pyrender.Mesh.from_trimesh(_metric_uv_mesh(part.mesh, tile), material=material, smooth=True)
            for primitive in mesh.primitives:  # from_trimesh deep-copies the material, maps and all: each part's
                primitive.material = material  # copy was uploaded again (33 maps for 4 materials on 11 parts)
            self._part_nodes.append((self._scene.add(mesh, name=part.name), part))
        self._light_nodes = []
        self._camera_node = None

    def _retint(self, parts: list[RenderPart]) -> None:
        """Give the scene's parts their new tints by swapping their materials (the colour match renders the
        result untinted, then tinted; rebuilding the meshes cost 100-200 ms a job)."""
        for (node, old), part in zip(self._part_nodes, parts):
            if old.tint != part.tint:
                material, _ = self._material(part.material_id, part.tint)
                for primitive in node.mesh.primitives:
                    primitive.material = material
        self._part_nodes = [(node, part) for (node, _), part in zip(self._part_nodes, parts)]

    def _place_camera(self, camera: Camera) -> None:
        assert self._scene is not None, "call set_shape first"
        if self._camera_node is not None:
            self._scene.remove_node(self._camera_node)
        cam = pyrender.PerspectiveCamera(yfov=np.radians(camera.fov_deg), aspectRatio=1.0, znear=0.05, zfar=100.0)
        self._camera_node = self._scene.add(cam, pose=camera.pose())

    def _place_lights(self, camera: Camera, rig: LightRig) -> None:
        assert self._scene is not None
        for node in self._light_nodes:
            self._scene.remove_node(node)
        self._scene.ambient_light = np.full(3, rig.ambient)
        target, cam_pose = np.asarray(camera.target), camera.pose()
        self._light_nodes = []
        for light in rig.lights:
            if light.kind == "directional":
                obj = pyrender.DirectionalLight(color=light.color, intensity=light.intensity)
            else:
                obj = pyrender.PointLight(color=light.color, intensity=light.intensity)
            self._light_nodes.append(self._scene.add(obj, pose=light_pose(light, cam_pose, target)))

    def render_color(self, camera: Camera, rig: LightRig) -> tuple[np.ndarray, np.ndarray]:
        """PBR render: ((h, w, 4) uint8 RGBA, (h, w) float32 depth in metres)."""
        self._place_camera(camera)
        self._place_lights(camera, rig)
        with GL_LOCK:
            color, depth = offscreen(self.size).render(self._scene, flags=pyrender.RenderFlags.RGBA)
        return color, depth.astype(np.float32)

    def render_labels_depth(self, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Label ids and depth from one single-sampled pass, so both agree pixel for pixel.

        Returns ((h, w) uint8 label ids, 0 = background; (h, w) float32 depth in metres, 0 = empty).
        """
        self._place_camera(camera)
        seg_map = {node: (part.label_id, 0, 0) for node, part in self._part_nodes}
        with GL_LOCK:
            color, depth = offscreen(self.size).render(self._scene, flags=pyrender.RenderFlags.SEG, seg_node_map=seg_map)
        return np.ascontiguousarray(color[..., 0]), depth.astype(np.float32)

    def render_labels(self, camera: Camera) -> np.ndarray:
        """(h, w) uint8 part-label ids (0 = background), pixel-exact (no blending)."""
        return self.render_labels_depth(camera)[0]

    def render_parts(self, camera: Camera) -> np.ndarray:
        """(h, w) int16 index of the visible part in the ``set_shape`` list, -1 = background."""
        self._place_camera(camera)
        seg_map = {node: ((i + 1) & 255, (i + 1) >> 8, 0) for i, (node, _) in enumerate(self._part_nodes)}
        with GL_LOCK:
            color, _ = offscreen(self.size).render(self._scene, flags=pyrender.RenderFlags.SEG, seg_node_map=seg_map)
        return (color[..., 0].astype(np.int16) | (color[..., 1].astype(np.int16) << 8)) - 1

    def render_view(self, camera: Camera, rig: LightRig) -> ViewRender:
        color, _ = self.render_color(camera, rig)
        labels, depth = self.render_labels_depth(camera)
        return ViewRender(color=color, depth=depth, labels=labels)
