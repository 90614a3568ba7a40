"""Shapes without PartNet labels: the part labeller (models/part_labeller.onnx) and how read_glb uses it.

The files are built here the way asset stores ship furniture: nodes called ``Object_<k>``, no extras,
one mesh per material, or one mesh whose primitives are the materials.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from export.glb import GlbBuilder
from tmt.data.assign import material_group
from tmt.errors import InputError
from tmt.shapes import generate_shape, read_glb, write_glb
from tmt.shapes.glb_io import add_part_mesh
from tmt.shapes.labelling.labeller import PartLabeller
from training.labeller import merged_parts

ROOT = Path(__file__).resolve().parents[2]
HELD_OUT_SEED = 9_000_000  # far from the training seeds (training.labeller.build_set)


@pytest.fixture(scope="module")
def labeller() -> PartLabeller:
    return PartLabeller.from_path(ROOT / "models" / "part_labeller.onnx")


def anonymous_glb(path: Path, meshes: list[trimesh.Trimesh], names: list[str] | None = None) -> Path:
    """One node per mesh, named ``Object_<k>`` (or ``names``), no extras, no category anywhere."""
    b = GlbBuilder()
    material = b.add_material({"name": "Material.001"})
    nodes = []
    for k, mesh in enumerate(meshes):
        name = names[k] if names else f"Object_{k}"
        nodes.append(b.add_node(name, mesh=add_part_mesh(b, name, mesh, material)))
    b.add_scene(nodes)
    path.write_bytes(b.to_bytes())
    return path


def one_mesh_many_materials(path: Path, meshes: list[trimesh.Trimesh], material_names: list[str]) -> Path:
    """A single node whose mesh has one primitive per material, as DCC exports of a merged object are."""
    b = GlbBuilder()
    for mesh, mat_name in zip(meshes, material_names):
        add_part_mesh(b, mat_name, mesh, b.add_material({"name": mat_name}))
    doc_meshes = b._doc["meshes"]  # fold the one-primitive meshes into one mesh
    doc_meshes[:] = [{"name": "Mesh", "primitives": [m["primitives"][0] for m in doc_meshes]}]
    b.add_scene([b.add_node("Object", mesh=0)])
    path.write_bytes(b.to_bytes())
    return path


@pytest.mark.parametrize("category", ["chair", "table", "bed"])
def test_unlabelled_generated_shapes_get_their_category_and_material_groups(tmp_path, labeller, category):
    rng = np.random.default_rng(0)
    categories_right, groups_right, parts = 0, 0, 0
    for k in range(12):
        shape = generate_shape(category, HELD_OUT_SEED + k)
        pieces = merged_parts(shape, "material_group" if k % 2 else "none", rng)
        path = anonymous_glb(tmp_path / f"{category}_{k}.glb", [m for m, _ in pieces])
        read = read_glb(path, labeller=labeller)
        categories_right += read.category == category
        assert read.category_source == "geometry"
        assert [p.label_source for p in read.parts] == ["geometry"] * len(pieces)
        assert all(0.0 < p.label_confidence <= 1.0 for p in read.parts)
        if read.category == category:
            for part, (_, truth) in zip(read.parts, pieces):
                groups_right += material_group(category, part.label) == material_group(category, truth)
        parts += len(pieces)
    assert categories_right >= 11, f"{categories_right} of 12 {category} shapes"
    assert groups_right / parts >= 0.85, f"{groups_right} of {parts} parts in the right material group"


def test_label_sources_extras_name_geometry(tmp_path, labeller):
    shape = generate_shape("chair", HELD_OUT_SEED + 100, "four_leg")
    meshes = [p.mesh for p in shape.parts]
    names = [f"Object_{k}" for k in range(len(meshes))]
    seat = next(k for k, p in enumerate(shape.parts) if "seat_surface" in p.label)
    names[seat] = "Seat_Cushion.001"
    path = anonymous_glb(tmp_path / "mixed.glb", meshes, names)
    read = read_glb(path, category="chair", labeller=labeller)
    assert read.category_source == "caller"
    sources = {p.name: p.label_source for p in read.parts}
    assert sources.pop("Seat_Cushion.001") == "name"
    assert set(sources.values()) == {"geometry"}
    assert read.parts[seat].label == "chair/chair_seat/seat_surface/seat_single_surface"
    ours = read_glb(write_path(shape, tmp_path / "ours.glb"), labeller=labeller)
    assert {p.label_source for p in ours.parts} == {"extras"}
    assert ours.category_source == "file"


def write_path(shape, path: Path) -> Path:
    write_glb(shape, path)
    return path


def test_one_mesh_with_several_materials_gives_a_part_per_material(tmp_path, labeller):
    shape = generate_shape("table", HELD_OUT_SEED + 200, "four_leg")
    pieces = merged_parts(shape, "material_group", np.random.default_rng(1))
    names = [f"mat_{material_group('table', label)}" for _, label in pieces]
    path = one_mesh_many_materials(tmp_path / "merged.glb", [m for m, _ in pieces], names)
    read = read_glb(path, labeller=labeller)
    assert read.category == "table"
    assert [p.name for p in read.parts] == [f"Object_{n}" for n in names]
    assert sum(len(p.mesh.faces) for p in read.parts) == sum(len(m.faces) for m, _ in pieces)
    for part, (_, truth) in zip(read.parts, pieces):
        assert material_group("table", part.label) == material_group("table", truth), part.name


def test_without_a_labeller_or_a_category_the_error_says_how_to_pass_one(tmp_path):
    shape = generate_shape("bed", HELD_OUT_SEED + 300)
    path = anonymous_glb(tmp_path / "bed.glb", [p.mesh for p in shape.parts])
    with pytest.raises(InputError) as err:
        read_glb(path)
    assert err.value.code == "shape_unknown_category"
    assert "pass the category" in err.value.message
    labelled = read_glb(path, category="bed")
    assert {p.label_source for p in labelled.parts} == {"none"}
    assert {p.label for p in labelled.parts} == {"bed"}


DATA = ROOT / "tests" / "data" / "shapes"
TRUTH = json.loads((DATA / "part_groups.json").read_text())


def without_names(src: Path, dst: Path) -> Path:
    """``src`` with every node, mesh, material and scene name removed (and no variants naming materials)."""
    data = src.read_bytes()
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + json_len])
    for key in ("nodes", "meshes", "materials", "scenes"):
        for item in doc.get(key, []):
            item.pop("name", None)
    doc.pop("extensions", None)
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            prim.pop("extensions", None)
    doc["extensionsUsed"] = [e for e in doc.get("extensionsUsed", []) if e != "KHR_materials_variants"]
    body = json.dumps(doc).encode()
    body += b" " * (-len(body) % 4)
    rest = data[20 + json_len :]
    dst.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(body) + len(rest)) + struct.pack("<II", len(body), 0x4E4F534A) + body + rest)
    return dst


REAL_FILES = [name for name in TRUTH if not name.startswith("_")]
# Measured with the committed labeller: 33 of 41 scored parts of the seven files (0.80; 35 with the labeller
# of session 12, trained before the armchair family held sofas). The misses are parts whose geometry alone is
# ambiguous (a sofa's pillow fringe and two of the stool's aprons read as slats, the lounge chair's leather back
# cushion as frame and its wooden shell as a seat, a coffee table's top ends as braces).
REAL_GROUP_FLOOR = 0.8


def test_real_furniture_with_its_names_removed_gets_its_category_and_groups(tmp_path, labeller):
    right, scored, misses = 0, 0, []
    for name in REAL_FILES:
        truth = TRUTH[name]
        published = read_glb(DATA / name, labeller=labeller)
        anonymous = read_glb(without_names(DATA / name, tmp_path / name), labeller=labeller)
        assert anonymous.category == truth["category"] and anonymous.category_source == "geometry", name
        assert published.category == truth["category"], name
        assert {p.label_source for p in anonymous.parts} == {"geometry"}
        assert len(anonymous.parts) == len(published.parts)
        for pub, part in zip(published.parts, anonymous.parts):
            if pub.name not in truth["parts"]:
                continue
            scored += 1
            if material_group(truth["category"], part.label) in truth["parts"][pub.name]:
                right += 1
            else:
                misses.append(f"{name}:{pub.name}={part.label.split('/')[-1]}")
    assert scored >= 40
    assert right / scored >= REAL_GROUP_FLOOR, f"{right} of {scored} parts in the right group; missed {misses}"


def test_one_blob_is_not_guessed(tmp_path, labeller):
    """A file of one connected piece says nothing of what it is: the category must come from the caller."""
    blob = trimesh.creation.box((0.8, 0.9, 0.7))
    blob.apply_translation((0, 0.45, 0))
    path = anonymous_glb(tmp_path / "blob.glb", [blob])
    with pytest.raises(InputError) as err:
        read_glb(path, labeller=labeller)
    assert err.value.code == "shape_unknown_category"
    assert read_glb(path, category="table", labeller=labeller).parts[0].label_source == "geometry"
