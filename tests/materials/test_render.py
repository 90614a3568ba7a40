"""pyrender materials render offscreen; the library caches maps on disk."""

import numpy as np

import tmt.render.gl  # noqa: F401
from tmt.materials.library import load_library
from tmt.materials.perceptual import StandardScene
from tmt.materials.render import to_pyrender_material
from tmt.materials.spec import load_spec
from tmt.materials.synth import synthesize
from tmt.render.gl import pyrender
from tmt.render.renderer import offscreen


def test_pyrender_material_renders_textured_box():
    import trimesh

    spec = next(s for s in load_spec() if s.family == "flatsawn")
    maps = synthesize(spec, 64)
    mat = to_pyrender_material(spec, maps)
    assert isinstance(mat, pyrender.MetallicRoughnessMaterial)
    assert mat.metallicRoughnessTexture.source.shape == (64, 64, 2)  # glTF G, B -> pyrender's two channels
    box = trimesh.creation.box((0.5, 0.5, 0.5))
    uv = box.vertices[:, :2] / spec.tile_size_m  # UVs in metres over the tile size
    prim = pyrender.Primitive(
        positions=box.vertices.astype(np.float32),
        normals=box.vertex_normals.astype(np.float32),
        texcoord_0=uv.astype(np.float32),
        indices=box.faces.astype(np.int32),
        material=mat,
    )
    scene = pyrender.Scene(bg_color=[0, 0, 0, 1], ambient_light=[0.2, 0.2, 0.2])
    scene.add(pyrender.Mesh([prim]))
    pose = np.eye(4)
    pose[:3, 3] = [0, 0, 1.5]
    scene.add(pyrender.PerspectiveCamera(yfov=0.8), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
    color, depth = offscreen(64).render(scene)  # the process's shared context (see tmt.render.renderer)
    assert color.shape == (64, 64, 3)
    obj = depth > 0
    assert 0.1 < obj.mean() < 0.9
    assert color[obj].std() > 1.0  # textured, not flat
    assert color[obj].mean() > 20


def test_standard_scene_mask_and_render():
    spec = load_spec()[0]
    scene = StandardScene(48)
    try:
        img = scene.render(spec, synthesize(spec, 64))
    finally:
        scene.close()
    assert img.shape == (48, 48, 3) and img.dtype == np.uint8
    assert 0.4 < scene.mask.mean() < 0.9
    assert abs(float(np.median(img[~scene.mask])) - 127.5) <= 1  # grey background, edges anti-aliased
    assert img[scene.mask].std() > 1.0


def test_library_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("TMT_CACHE_DIR", str(tmp_path))
    lib = load_library(map_size=32)
    assert lib.cache_dir == tmp_path
    assert [s.id for s in lib.by_category("metal")] == list(range(433, 536))
    first = lib.maps(440)
    files = sorted(p.name for p in lib.maps_dir.iterdir())
    assert files == ["440_base.png", "440_mr.png", "440_normal.png"]
    assert lib.maps(440) is first  # decoded once, then kept in memory
    again = load_library(map_size=32).maps(440)  # a fresh library reads it from disk
    for name in ("base_color", "metallic_roughness", "normal"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert lib.maps_dir.name == f"{lib.spec_sha[:12]}_32"


def test_cli_registers_materials_commands():
    import argparse

    from tmt.materials.cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    for argv in (
        ["materials", "spec"],
        ["materials", "build", "--size", "64"],
        ["materials", "distances"],
        ["materials", "info", "--json"],
        ["materials", "preview", "--out", "x", "--ids", "1", "2"],
    ):
        args = parser.parse_args(argv)
        assert callable(args.func)
