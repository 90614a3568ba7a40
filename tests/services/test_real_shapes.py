"""Real furniture files as users have them: the Khronos sample furniture, as published and with every name
removed, compressed or not, dressed from a real product photo without a category."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from services.pipeline import TransferOptions, TransferPipeline
from tests.conftest import REPO, validate_gltf
from tests.shapes.test_part_labeller import without_names
from tmt.data.assign import material_group
from tmt.shapes import read_glb

SHAPES = REPO / "tests" / "data" / "shapes"
PHOTOS = REPO / "tests" / "data" / "real" / "photos"


@pytest.fixture(scope="module")
def pipeline(library):
    p = TransferPipeline(library=library)
    yield p
    p.close()


def _transfer(pipeline, tmp_path, photo: str, shape_path):
    result = pipeline.run(PHOTOS / photo, shape_path, TransferOptions(previews=False))
    out = tmp_path / f"{shape_path.stem}.glb"
    out.write_bytes(result.glb)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    return result.report


def _nameless_upholstery_of_the_photo(pipeline, tmp_path, photo: str, model: str) -> dict:
    """``model`` with every name removed, dressed from ``photo`` without a category: the category and every label
    come from the geometry, and ``<model>_fabric`` is upholstery in fabric of the photo's colour. The report's
    parts by their published names."""
    anonymous = without_names(SHAPES / f"{model}.glb", tmp_path / f"{model}.glb")
    report = _transfer(pipeline, tmp_path, photo, anonymous)
    assert report["category"] == "chair" and report["category_source"] == "geometry"
    names = [p.name for p in read_glb(SHAPES / f"{model}.glb", category="chair").parts]  # in file order
    parts = dict(zip(names, report["parts"]))
    assert all(p["label_source"] == "geometry" for p in report["parts"])
    fabric = parts[f"{model}_fabric"]
    assert material_group("chair", fabric["label"]) == "upholstery"
    assert fabric["category"] == "fabric" and fabric["colour_error"] < 12
    return parts


def test_sheen_chair_without_names_or_category_from_a_real_photo(pipeline, tmp_path):
    """Teal velvet slipper chair with wooden legs: every part labelled from its geometry, the upholstery
    comes back fabric of the photo's colour, the legs wood."""
    parts = _nameless_upholstery_of_the_photo(pipeline, tmp_path, "wayfair_slipper_chair_teal.jpg", "SheenChair")
    assert parts["SheenChair_wood"]["category"] == "wood"


def test_published_and_compressed_sofa_give_the_same_parts_and_materials(pipeline, tmp_path):
    published = SHAPES / "GlamVelvetSofa.glb"
    draco = tmp_path / "GlamVelvetSofa_draco.glb"
    subprocess.run([str(REPO / "node_modules" / ".bin" / "gltf-transform"), "draco", str(published), str(draco)],
                   check=True, capture_output=True, timeout=120)
    # The customer's photo of the pink sofa in a room (the learned object mask cuts it out whole).
    a = _transfer(pipeline, tmp_path, "velvet_sofa_pink_customer.jpg", published)
    b = _transfer(pipeline, tmp_path, "velvet_sofa_pink_customer.jpg", draco)
    assert [p["name"] for p in a["parts"]] == [p["name"] for p in b["parts"]]
    assert [p["label"] for p in a["parts"]] == [p["label"] for p in b["parts"]]
    assert a["category_source"] == "file"  # "GlamVelvetSofa" names a chair
    by_name = {p["name"]: p for p in a["parts"]}
    assert by_name["GlamVelvetSofa_legs"]["label_source"] == "name"
    assert by_name["GlamVelvetSofa_fabric"]["label_source"] == "geometry"
    assert by_name["GlamVelvetSofa_fabric"]["category"] == "fabric"
    assert by_name["GlamVelvetSofa_legs"]["category"] == by_name["GlamVelvetSofa_feet"]["category"] == "metal"
    # The product photo of the same sofa (a studio room, a striped rug): its velvet comes back fabric as well.
    product = _transfer(pipeline, tmp_path, "velvet_sofa_pink_product.jpg", published)
    assert {p["name"]: p for p in product["parts"]}["GlamVelvetSofa_fabric"]["category"] == "fabric"
    # Draco quantises positions: the materials may differ where a score is close, most must not.
    same = np.mean([p["material_id"] == q["material_id"] for p, q in zip(a["parts"], b["parts"])])
    assert same >= 2 / 3


def test_sofa_without_names_or_category_from_a_real_photo(pipeline, tmp_path):
    """The pink velvet sofa on thin dark legs, photographed in a room: the nameless GlamVelvetSofa's parts are
    labelled from their geometry, its velvet comes back fabric of the photo's colour, its legs and feet metal."""
    parts = _nameless_upholstery_of_the_photo(pipeline, tmp_path, "velvet_sofa_pink_customer.jpg", "GlamVelvetSofa")
    assert parts["GlamVelvetSofa_legs"]["category"] == parts["GlamVelvetSofa_feet"]["category"] == "metal"
