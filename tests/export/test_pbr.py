"""The textured result GLB: validity, layout, materials and variants, transforms, tangents, determinism."""

from __future__ import annotations

import hashlib
import io
import json
import struct

import numpy as np
import pytest
import trimesh
from PIL import Image
from trimesh.visual import TextureVisuals

from export.glb import COMPONENT_DTYPES, TYPE_SIZES, GlbBuilder
from export.tangents import vertex_tangents
from export.textured import PartMaterials, clear_png_cache, encoded_maps, write_textured_glb
from tests.conftest import validate_gltf
from tmt.shapes import generate_shape, read_glb
from tmt.shapes.glb_io import add_part_mesh
from tmt.shapes.model import Shape
from tmt.shapes.primitives import shading_normals

MATERIAL_EXTENSIONS = {
    "KHR_materials_clearcoat",
    "KHR_materials_sheen",
    "KHR_materials_variants",
    "KHR_texture_transform",
}


def _parse(data: bytes) -> tuple[dict, bytes]:
    """(JSON document, BIN chunk) of a GLB."""
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    return doc, data[28 + jlen :]


def _accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = TYPE_SIZES[acc["type"]]
    dtype = COMPONENT_DTYPES[acc["componentType"]]
    start = view["byteOffset"] + acc.get("byteOffset", 0)
    arr = np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=start)
    return arr.reshape(acc["count"], width)


def _pool(library) -> list[int]:
    """One material of every category, plus a clear-coated one (fabric brings sheen)."""
    ids = []
    for cat in ("fabric", "wood", "leather", "metal", "plastic"):
        ids.append(next(s.id for s in library.specs if s.category == cat and not s.clearcoat))
    ids.append(next(s.id for s in library.specs if s.clearcoat))
    return ids


def _assign(shape: Shape, pool: list[int]) -> list[PartMaterials]:
    """Part k gets pool[k] and 2 or 3 of the following pool entries as alternatives."""
    n = len(pool)
    return [
        PartMaterials(pool[k % n], [pool[(k + j) % n] for j in range(1, 3 + k % 2)])
        for k in range(len(shape.parts))
    ]


@pytest.mark.parametrize("category, seed", [("chair", 1), ("table", 2), ("bed", 3)])
def test_textured_glb_validates_and_reads_back(tmp_path, library, category, seed):
    shape = generate_shape(category, seed=seed)
    pool = _pool(library)
    mats = _assign(shape, pool)
    if len(shape.parts) < len(pool):  # every pool material must be someone's choice or alternative
        mats[0] = PartMaterials(pool[0], pool[1:])
    path = tmp_path / f"{category}.glb"
    data = write_textured_glb(shape, mats, library, path)
    assert path.read_bytes() == data
    assert write_textured_glb(shape, mats, library) == data  # deterministic

    report = validate_gltf(path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    assert report["numInfos"] == 0 and report["numHints"] == 0, report["messages"]

    doc, binary = _parse(data)
    assert set(doc["extensionsUsed"]) == MATERIAL_EXTENSIONS
    assert "extensionsRequired" not in doc
    n_ranks = max(len(m.ranked()) for m in mats)
    variants = [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]]
    per_part = [f"{p.name}: {library.specs[i].name}" for p, m in zip(shape.parts, mats) for i in m.ranked()]
    assert variants == ["best"] + [f"alternative {k}" for k in range(1, n_ranks)] + per_part

    # Parts: named, labelled children of a root named after the shape.
    root = doc["nodes"][doc["scenes"][doc["scene"]]["nodes"][0]]
    assert root["name"] == shape.name and root["extras"]["category"] == category
    nodes = [doc["nodes"][i] for i in root["children"]]
    assert [n["name"] for n in nodes] == [p.name for p in shape.parts]
    assert [n["extras"]["part_label"] for n in nodes] == [p.label for p in shape.parts]

    # Materials: one per distinct id, in first-use order, each with its own three images.
    used = list(dict.fromkeys(i for m in mats for i in m.ranked()))
    materials = doc["materials"]
    assert [m["extras"]["material_id"] for m in materials] == used
    by_id = {m["extras"]["material_id"]: k for k, m in enumerate(materials)}
    image_of = []
    for mat in materials:
        spec = library.specs[mat["extras"]["material_id"]]
        assert mat["name"] == spec.name and mat["extras"]["category"] == spec.category
        pbr = mat["pbrMetallicRoughness"]
        assert pbr["metallicFactor"] == pbr["roughnessFactor"] == 1.0
        infos = [pbr["baseColorTexture"], pbr["metallicRoughnessTexture"], mat["normalTexture"]]
        for info in infos:
            scale = info["extensions"]["KHR_texture_transform"]["scale"]
            assert scale == pytest.approx([1 / spec.tile_size_m] * 2)
            image_of.append(doc["textures"][info["index"]]["source"])
        ext = mat.get("extensions", {})
        if spec.sheen:
            assert ext["KHR_materials_sheen"]["sheenRoughnessFactor"] == pytest.approx(
                spec.sheen["roughness"]
            )
            assert ext["KHR_materials_sheen"]["sheenColorFactor"] == pytest.approx(spec.sheen["color"])
        else:
            assert "KHR_materials_sheen" not in ext
        if spec.clearcoat:
            cc = ext["KHR_materials_clearcoat"]
            assert cc["clearcoatFactor"] == pytest.approx(spec.clearcoat["factor"])
            assert cc["clearcoatRoughnessFactor"] == pytest.approx(spec.clearcoat["roughness"])
        else:
            assert "KHR_materials_clearcoat" not in ext
    assert any(library.specs[i].sheen for i in used) and any(library.specs[i].clearcoat for i in used)
    assert sorted(image_of) == list(range(len(doc["images"]))) == list(range(3 * len(materials)))
    digests = {
        hashlib.sha256(binary[v["byteOffset"] : v["byteOffset"] + v["byteLength"]]).hexdigest()
        for v in (doc["bufferViews"][img["bufferView"]] for img in doc["images"])
    }
    assert len(digests) == len(doc["images"])  # no duplicated image data
    sampler = doc["samplers"][0]
    assert sampler["minFilter"] == 9987 and sampler["wrapS"] == sampler["wrapT"] == 10497

    # Primitives: full attribute set, chosen material by default, every rank mapped to its variant, and
    # the part's own variants ("<part>: <material>") to their materials, on this primitive only.
    for node, part, pm in zip(nodes, shape.parts, mats):
        mesh = doc["meshes"][node["mesh"]]
        assert mesh["name"] == part.name
        (prim,) = mesh["primitives"]
        assert set(prim["attributes"]) == {"POSITION", "NORMAL", "TANGENT", "TEXCOORD_0"}
        assert doc["accessors"][prim["attributes"]["TANGENT"]]["type"] == "VEC4"
        assert prim["material"] == by_id[pm.material_id]
        mapped = {
            rank: m["material"]
            for m in prim["extensions"]["KHR_materials_variants"]["mappings"]
            for rank in m["variants"]
        }
        own = {variants.index(f"{part.name}: {library.specs[mid].name}"): by_id[mid] for mid in pm.ranked()}
        assert mapped == {**{rank: by_id[mid] for rank, mid in enumerate(pm.ranked())}, **own}
        uv = _accessor(doc, binary, prim["attributes"]["TEXCOORD_0"])
        assert np.allclose(uv[:, 0], part.mesh.visual.uv[:, 0], atol=1e-6)  # metres, not tiles

    # A general-purpose reader sees textured parts.
    scene = trimesh.load(path, force="scene")
    assert len(scene.geometry) == len(shape.parts)
    for geom in scene.geometry.values():
        assert geom.visual.material.baseColorTexture is not None


def test_variant_names_and_argument_checks(library):
    shape = generate_shape("table", seed=4)
    pool = _pool(library)
    mats = [PartMaterials(pool[0], [pool[1]]) for _ in shape.parts]
    doc, _ = _parse(write_textured_glb(shape, mats, library, variant_names=["ours", "runner-up", "unused"]))
    names = [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]]
    assert (
        names[:2] == ["ours", "runner-up"]
        and names[2] == f"{shape.parts[0].name}: {library.specs[pool[0]].name}"
    )
    doc, _ = _parse(
        write_textured_glb(shape, mats, library, variant_names=["ours", "runner-up"], part_variants=False)
    )
    assert [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]] == [
        "ours",
        "runner-up",
    ]
    prim = doc["meshes"][0]["primitives"][0]
    assert [m["variants"] for m in prim["extensions"]["KHR_materials_variants"]["mappings"]] == [[0], [1]]
    with pytest.raises(ValueError, match="unique"):
        write_textured_glb(
            shape,
            mats,
            library,
            variant_names=["ours", f"{shape.parts[0].name}: {library.specs[pool[0]].name}"],
        )
    # A material ranked twice for a part gets one variant of that part, mapped once.
    twice = [PartMaterials(pool[0], [pool[1], pool[0]])] + mats[1:]
    doc, _ = _parse(write_textured_glb(shape, twice, library))
    names = [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]]
    part0 = [n for n in names if n.startswith(f"{shape.parts[0].name}: ")]
    assert len(part0) == 2 and len(names) == len(set(names))
    prim = doc["meshes"][0]["primitives"][0]
    mapped = [v for m in prim["extensions"]["KHR_materials_variants"]["mappings"] for v in m["variants"]]
    assert sorted(mapped) == sorted({0, 1, 2, *(names.index(n) for n in part0)})
    with pytest.raises(ValueError, match="variant names"):
        write_textured_glb(shape, mats, library, variant_names=["only one"])
    with pytest.raises(ValueError, match="parts"):
        write_textured_glb(shape, mats[:-1], library)
    with pytest.raises(ValueError, match="not in the library"):
        write_textured_glb(shape, [PartMaterials(len(library.specs), [])] * len(mats), library)


def test_png_cache_and_encoding_fallback(library, tmp_path):
    from tmt.materials import load_library

    mid = _pool(library)[1]
    clear_png_cache()
    first = encoded_maps(library, mid)
    assert encoded_maps(library, mid) is first  # served from the LRU
    maps = library.maps(mid)
    for png, want in zip(first, (maps.base_color, maps.metallic_roughness, maps.normal)):
        assert np.array_equal(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")), want)
    # A library whose cache cannot be read back (the files are not PNGs) is encoded afresh, same pixels.
    broken = load_library(cache_dir=tmp_path, map_size=library.map_size)
    broken.maps(mid)
    for path in broken.map_paths(mid):
        path.write_bytes(b"not a png")
    clear_png_cache()
    encoded = encoded_maps(broken, mid)
    clear_png_cache()
    for png, want in zip(encoded, (maps.base_color, maps.metallic_roughness, maps.normal)):
        assert np.array_equal(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")), want)


def _trs(t, axis, angle, s) -> np.ndarray:
    m = trimesh.transformations.rotation_matrix(angle, axis)
    m[:3, :3] = m[:3, :3] * np.asarray(s, dtype=np.float64)[None, :]
    m[:3, 3] = t
    return m


def test_node_transforms_survive_export(tmp_path, library):
    shape = generate_shape("chair", seed=5)
    parent = _trs((0.0, 0.1, 0.0), (0, 1, 0), 0.0, (1, 1, 1))  # a parent translation, composed by the reader
    locals_ = [
        _trs((0.3, 0.0, -0.2), (0, 1, 0), 0.7, (1, 1, 1)),
        _trs((0.0, 0.5, 0.1), (1, 0.5, 0.2), -1.1, (2.0, 0.5, 1.5)),  # non-uniform scale
        _trs((0.1, 0.0, 0.0), (0, 0, 1), 0.3, (-1.0, 1.0, 1.0)),  # a mirror
        np.eye(4),
    ]
    b = GlbBuilder()
    children = []
    for k, part in enumerate(shape.parts):
        world = parent @ locals_[k % len(locals_)]
        inv = np.linalg.inv(world)
        faces = part.mesh.faces[:, ::-1] if np.linalg.det(world[:3, :3]) < 0 else part.mesh.faces
        local = trimesh.Trimesh(
            part.mesh.vertices @ inv[:3, :3].T + inv[:3, 3],
            faces,
            visual=TextureVisuals(uv=part.mesh.visual.uv),
            process=False,
        )
        mesh = add_part_mesh(b, part.name, local, None)
        m = locals_[k % len(locals_)]
        children.append(
            b.add_node(part.name, mesh=mesh, extras={"part_label": part.label}, matrix=m.T.ravel())
        )
    mid = b.add_node("middle", children=children, translation=parent[:3, 3])
    b.add_scene(
        [b.add_node(shape.name, children=[mid], extras={"category": "chair", "family": shape.family})]
    )
    src = tmp_path / "input.glb"
    src.write_bytes(b.to_bytes())

    read = read_glb(src)
    for k, (got, want) in enumerate(zip(read.parts, shape.parts)):
        assert np.allclose(got.transform, parent @ locals_[k % len(locals_)])
        assert np.allclose(got.mesh.vertices, want.mesh.vertices, atol=1e-5)

    pool = _pool(library)
    out = tmp_path / "output.glb"
    data = write_textured_glb(read, _assign(read, pool), library, out)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]

    doc, binary = _parse(data)
    by_name = {n["name"]: n for n in doc["nodes"]}
    for part in read.parts:
        node = by_name[part.name]
        if np.array_equal(part.transform, np.eye(4)):
            assert "matrix" not in node
        else:
            assert np.allclose(np.reshape(node["matrix"], (4, 4)).T, part.transform)
        prim = doc["meshes"][node["mesh"]]["primitives"][0]
        n = _accessor(doc, binary, prim["attributes"]["NORMAL"]).astype(np.float64)
        t = _accessor(doc, binary, prim["attributes"]["TANGENT"]).astype(np.float64)
        assert np.abs(np.einsum("ij,ij->i", n, t[:, :3])).max() < 1e-4
        # The local normal, taken back to world space, is the world shading normal.
        a = part.transform[:3, :3]
        world_n = n @ np.linalg.inv(a)
        world_n /= np.linalg.norm(world_n, axis=1, keepdims=True)
        assert np.einsum("ij,ij->i", world_n, shading_normals(part.mesh)).min() > 0.999

    again = read_glb(out)
    assert [p.name for p in again.parts] == [p.name for p in read.parts]
    for got, want in zip(again.parts, read.parts):
        assert np.allclose(got.transform, want.transform)
        assert np.allclose(got.mesh.vertices, want.mesh.vertices, atol=1e-5)
        assert np.array_equal(got.mesh.faces, want.mesh.faces)  # winding kept through the mirror
        assert np.allclose(got.mesh.visual.uv, want.mesh.visual.uv, atol=1e-6)


def _quad(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    n = np.tile([0.0, 0.0, 1.0], (4, 1))
    return v, f, uv, n


def test_tangents_on_a_planar_quad():
    v, f, _, n = _quad(np.zeros((4, 2)))
    # u along +x, v along +y: tangent +x, right-handed (cross(n, t) = +y is where v grows).
    t = vertex_tangents(v, f, v[:, :2] * 0.5, n)
    assert np.allclose(t, [[1, 0, 0, 1]] * 4)
    # u mirrored: tangent -x, and the bitangent cross(n, t) * w must still point to +v (+y).
    t = vertex_tangents(v, f, v[:, :2] * [-1.0, 1.0], n)
    assert np.allclose(t, [[-1, 0, 0, -1]] * 4)
    # UVs rotated by 30 degrees in the plane: the tangent follows the direction of increasing u.
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    uv = v[:, :2] @ np.array([[c, -s], [s, c]])  # u = c x + s y
    t = vertex_tangents(v, f, uv, n)
    assert np.allclose(t[:, :3], [[c, s, 0]] * 4) and np.all(t[:, 3] == 1)
    # Degenerate UVs (all equal): still a unit tangent perpendicular to the normal, w = +1.
    t = vertex_tangents(v, f, np.ones((4, 2)), n)
    assert (
        np.allclose(np.linalg.norm(t[:, :3], axis=1), 1) and np.allclose(t[:, 2], 0) and np.all(t[:, 3] == 1)
    )


def test_tangents_on_a_shape_are_unit_orthogonal_and_signed():
    shape = generate_shape("bed", seed=6)
    for part in shape.parts:
        normals = shading_normals(part.mesh)
        t = vertex_tangents(part.mesh.vertices, part.mesh.faces, part.mesh.visual.uv, normals)
        assert t.shape == (len(part.mesh.vertices), 4)
        assert np.allclose(np.linalg.norm(t[:, :3], axis=1), 1.0)
        assert np.abs(np.einsum("ij,ij->i", t[:, :3], normals)).max() < 1e-9
        assert set(np.unique(t[:, 3])) <= {-1.0, 1.0}


def test_a_tinted_material_has_its_own_base_colour_and_shares_the_rest(library, tmp_path):
    """A part in the photo's colour: its base colour map is the library's scaled, its other maps are shared."""
    shape = generate_shape("chair", seed=3)
    fabric, wood = _pool(library)[:2]
    tint = (1.8, 0.9, 0.4)
    mats = [PartMaterials(fabric, [wood], [tint, None]) if k == 0 else PartMaterials(fabric, [wood])
            for k in range(len(shape.parts))]
    path = tmp_path / "tinted.glb"
    doc, binary = _parse(write_textured_glb(shape, mats, library, path))
    report = validate_gltf(path)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    tinted = [m for m in doc["materials"] if "tint" in m["extras"]]
    plain = [m for m in doc["materials"] if m["extras"]["material_id"] == fabric and "tint" not in m["extras"]]
    assert len(tinted) == 1 and len(plain) == 1 and tinted[0]["extras"]["tint"] == list(tint)
    assert doc["meshes"][0]["primitives"][0]["material"] == doc["materials"].index(tinted[0])
    assert doc["meshes"][1]["primitives"][0]["material"] == doc["materials"].index(plain[0])

    def texture(material, key):
        return material["pbrMetallicRoughness"][key]["index"]

    assert texture(tinted[0], "metallicRoughnessTexture") == texture(plain[0], "metallicRoughnessTexture")
    assert tinted[0]["normalTexture"]["index"] == plain[0]["normalTexture"]["index"]

    def mean_linear(material) -> np.ndarray:
        image = doc["images"][doc["textures"][texture(material, "baseColorTexture")]["source"]]
        view = doc["bufferViews"][image["bufferView"]]
        png = binary[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]
        srgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")) / 255.0
        return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4).reshape(-1, 3).mean(0)

    ratio = mean_linear(tinted[0]) / mean_linear(plain[0])
    assert np.allclose(ratio, tint, rtol=0.1), ratio  # clipping at white takes a little off the brightest
