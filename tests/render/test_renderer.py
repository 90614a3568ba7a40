"""Renders: pixel-exact label maps with exactly the visible parts, mask/depth agreement, mirroring."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tmt.render.camera import Camera
from tmt.render.lights import RIGS, sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer


def _box(extents, centre) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation(centre)
    return mesh


@pytest.fixture(scope="module")
def renderer():
    with ShapeRenderer(128) as r:
        yield r


def test_label_render_holds_exactly_the_visible_labels(renderer):
    parts = [
        RenderPart("front", 5, _box((0.6, 0.6, 0.1), (0, 0.3, 0.3))),
        RenderPart("hidden", 9, _box((0.2, 0.2, 0.05), (0, 0.3, 0.0))),  # behind the front panel
        RenderPart("side", 12, _box((0.1, 0.8, 0.1), (0.6, 0.4, 0.3))),
    ]
    renderer.set_shape(parts)
    labels = renderer.render_labels(Camera(0.0, 0.0, 3.0, 40.0, (0.2, 0.3, 0.0)))
    assert set(np.unique(labels).tolist()) == {0, 5, 12}
    # From above and behind, the hidden part shows.
    labels_back = renderer.render_labels(Camera(180.0, 30.0, 3.0, 40.0, (0.2, 0.3, 0.0)))
    assert 9 in np.unique(labels_back)


def test_label_render_is_pixel_exact_and_matches_depth(renderer):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    sphere.apply_translation((0, 0.3, 0))
    renderer.set_shape([RenderPart("ball", 3, sphere), RenderPart("base", 4, _box((0.8, 0.05, 0.8), (0, 0.0, 0)))])
    camera = Camera(25.0, 20.0, 2.2, 45.0, (0, 0.2, 0))
    view = renderer.render_view(camera, sample_rig(np.random.default_rng(1), "studio"))
    assert set(np.unique(view.labels).tolist()) == {0, 3, 4}  # no blended in-between values
    covered = view.depth > 0
    assert (covered == view.mask).all()  # depth and labels come from one pass
    assert view.color.shape == (128, 128, 4) and view.color.dtype == np.uint8
    assert (view.color[..., 3][view.mask] > 0).all()
    assert view.color[..., 3][~covered].max() < 255  # background stays transparent (edges may blend)
    near, far = view.depth[covered].min(), view.depth[covered].max()
    assert 1.2 < near < far < 3.5  # metres, around the camera distance


def test_where_two_parts_coincide_the_first_listed_shows_every_time(renderer):
    """Two panels in one plane (a cushion flush with its frame): the depth test keeps whichever is drawn first,
    so the draw order must be the parts' order, not the object ids', or a label map (and the materials read
    on it) changes from one call to the next."""
    camera = Camera(0.0, 0.0, 3.0, 40.0, (0.0, 0.3, 0.0))
    for first, second in ((5, 9), (9, 5), (5, 9), (9, 5), (5, 9), (9, 5)):
        renderer.set_shape([  # fresh meshes each time: new ids, a fresh scene
            RenderPart("a", first, _box((0.6, 0.6, 0.1), (0, 0.3, 0.0))),
            RenderPart("b", second, _box((0.6, 0.6, 0.1), (0, 0.3, 0.0))),
        ])
        labels = renderer.render_labels(camera)
        assert set(np.unique(labels).tolist()) == {0, first}


def test_mirrored_pose_mirrors_a_symmetric_scene(renderer):
    parts = [
        RenderPart("left", 7, _box((0.2, 0.6, 0.2), (-0.3, 0.3, 0))),
        RenderPart("right", 8, _box((0.2, 0.6, 0.2), (0.3, 0.3, 0))),
    ]
    renderer.set_shape(parts)
    camera = Camera(35.0, 15.0, 2.5, 40.0, (0, 0.3, 0))
    a = renderer.render_labels(camera)
    b = renderer.render_labels(camera.mirrored())
    swapped = np.select([b == 7, b == 8], [8, 7], 0)[:, ::-1]
    assert (a == swapped).mean() > 0.995


@pytest.mark.parametrize("rig", RIGS)
def test_every_light_rig_lights_the_object(renderer, rig):
    renderer.set_shape([RenderPart("box", 1, _box((0.5, 0.5, 0.5), (0, 0.25, 0)))])
    color, _ = renderer.render_color(Camera(30.0, 20.0, 2.0, 45.0, (0, 0.25, 0)), sample_rig(np.random.default_rng(3), rig))
    lit = color[..., :3][color[..., 3] == 255].mean()
    assert 30 < lit < 250


def test_the_same_parts_reuse_the_scene_and_other_materials_rebuild_it(library):
    """The pipeline sets the dressed shape for its colour check and again for the previews: the
    second call keeps the scene (no second upload), and a change of material draws the new one."""
    from tmt.shapes import generate_shape

    part = generate_shape("table", seed=1).parts[0]  # a generated part: it carries UVs for the textures
    mesh = part.mesh
    centre = tuple(float(v) for v in mesh.bounds.mean(axis=0))
    cam = Camera(azimuth_deg=20.0, elevation_deg=15.0, distance=3.0, fov_deg=40.0, target=centre)
    wood, metal = library.by_category("wood")[0].id, library.by_category("metal")[0].id
    with ShapeRenderer(64, library) as r:
        r.set_shape([RenderPart("box", 1, mesh, wood)])
        scene = r._scene
        first, _ = r.render_color(cam, sample_rig(np.random.default_rng(0), "studio"))
        r.set_shape([RenderPart("box", 1, mesh, wood)])
        assert r._scene is scene
        r.set_shape([RenderPart("box", 1, mesh, metal)])
        assert r._scene is not scene
        other, _ = r.render_color(cam, sample_rig(np.random.default_rng(0), "studio"))
        assert np.abs(first.astype(int) - other.astype(int)).mean() > 1.0


def test_parts_share_their_materials_maps_and_a_tint_draws_as_the_tinted_map(library):
    """Two parts in one material upload its three maps once (pyrender deep-copied them per part), and a tint
    that clips no texel is the shader's base colour factor on the shared map: it draws what the GLB's
    tinted map draws, within rounding, without a map of its own."""
    from tmt.materials.noise import srgb_to_linear
    from tmt.materials.render import tinted_material, to_pyrender_material
    from tmt.shapes import generate_shape

    parts = generate_shape("table", seed=1).parts[:2]
    centre = tuple(float(v) for v in parts[0].mesh.bounds.mean(axis=0))
    cam = Camera(azimuth_deg=20.0, elevation_deg=15.0, distance=3.0, fov_deg=40.0, target=centre)
    rig = sample_rig(np.random.default_rng(0), "studio")
    wood = library.by_category("wood")[0].id
    spec, maps = library.specs[wood], library.maps(wood)
    tint = (0.8, 0.6, 0.5)
    with ShapeRenderer(96, library) as r:
        r.set_shape([RenderPart(f"p{i}", 1, p.mesh, wood, tint) for i, p in enumerate(parts)])
        textures = {t for node, _ in r._part_nodes for prim in node.mesh.primitives for t in prim.material.textures}
        assert len(textures) == 3
        shared, _ = r.render_color(cam, rig)
        as_map = to_pyrender_material(spec, maps, tint)  # the map scaled as the GLB carries it
        for node, _ in r._part_nodes:
            for prim in node.mesh.primitives:
                prim.material = as_map
        mapped, _ = r.render_color(cam, rig)
    assert (shared[..., 3] > 0).mean() > 0.05
    assert np.abs(shared.astype(int) - mapped.astype(int)).max() <= 3
    plain = to_pyrender_material(spec, maps)
    assert tinted_material(plain, maps, tint).baseColorTexture is plain.baseColorTexture
    brightest = float(srgb_to_linear(maps.base_color.max() / 255.0))
    bright = tinted_material(plain, maps, (1.2 / brightest,) * 3)  # clips: the scaled map of its own
    assert bright.baseColorTexture is not plain.baseColorTexture and bright.baseColorFactor[0] == 1.0
