"""``tmt transfer`` end to end with the committed ONNX models: valid glTF, a material on every
part, a report that follows the schema, the exemplar's materials on shared parts."""

from __future__ import annotations

import hashlib
import io
import json
import struct
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from services.pipeline import TransferOptions, TransferPipeline
from tests.conftest import REPO, validate_gltf
from tmt.data.assign import assign_materials
from tmt.labels import vocabulary
from tmt.render.backgrounds import composite, sample_background
from tmt.render.camera import Camera, framing_distance
from tmt.render.lights import sample_rig
from tmt.render.renderer import RenderPart, ShapeRenderer
from tmt.shapes import generate_shape, write_glb

SAMPLES = REPO / "samples"
# Measured with the committed models: 33 of 52 shared parts (0.63; 25 of 52 before the exemplar predictor
# was fine-tuned on translated pairs). The floor leaves a margin for rendering differences between machines;
# 5-way chance is 0.2 and always guessing the commonest category gives 0.46.
SHARED_CATEGORY_FLOOR = 0.55
REPORT_PART_KEYS = {
    "name", "label", "label_source", "label_confidence", "material_id", "material_name", "category", "confidence",
    "source", "alternatives", "colour_error",
}


@pytest.fixture(scope="module")
def pipeline(library):
    p = TransferPipeline(library=library)
    yield p
    p.close()


def _glb_json(data: bytes) -> dict:
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + length])


def _exemplar_photo(library, category: str, seed: int, azimuth: float, family: str | None = None):
    """A product-photo-like render of a generated exemplar and its label -> material category truth."""
    shape = generate_shape(category, seed=seed, family=family)
    rng = np.random.default_rng(seed)
    mats = assign_materials(category, [p.label for p in shape.parts], library, rng)
    vocab = vocabulary(category)
    bounds = shape.bounds()
    radius = float(np.linalg.norm(bounds[1] - bounds[0]) / 2.0)
    camera = Camera(azimuth, 18.0, framing_distance(radius, 40.0, 0.9), 40.0, tuple(map(float, bounds.mean(axis=0))))
    with ShapeRenderer(320, library) as renderer:
        renderer.set_shape([RenderPart(p.name, vocab.id_of(p.label), p.mesh, m) for p, m in zip(shape.parts, mats)])
        rgba, _ = renderer.render_color(camera, sample_rig(rng, "studio"))
    _, background = sample_background(rng, 320, "studio_white")
    buf = io.BytesIO()
    Image.fromarray(composite(rgba, background)).save(buf, format="JPEG", quality=92)
    truth = {p.label: library.specs[m].category for p, m in zip(shape.parts, mats)}
    return buf.getvalue(), truth


def test_sample_transfer_is_valid_and_complete(pipeline, tmp_path, library):
    result = pipeline.run(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb", TransferOptions())
    out = tmp_path / "chair.glb"
    out.write_bytes(result.glb)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]

    gltf = _glb_json(result.glb)
    part_nodes = [n for n in gltf["nodes"] if "mesh" in n]
    assert len(part_nodes) == len(result.report["parts"])
    for node in part_nodes:
        material = gltf["materials"][gltf["meshes"][node["mesh"]]["primitives"][0]["material"]]
        pbr = material["pbrMetallicRoughness"]
        assert "baseColorTexture" in pbr and "metallicRoughnessTexture" in pbr and "normalTexture" in material

    r = result.report
    assert r["category"] == "chair" and r["category_source"] == "file"
    assert r["photo_mask_source"] == "colour"  # a product shot: the colour separation's exact mask is kept
    assert {"azimuth_deg", "elevation_deg", "distance", "fov_deg"} <= r["camera"].keys()
    for part in r["parts"]:
        assert REPORT_PART_KEYS <= part.keys()
        assert part["source"] in ("exemplar_pair", "photo_projection", "photo_segmentation", "projection_pair")
        assert part["label_source"] == "extras" and part["label_confidence"] == 1.0  # the generator labels its parts
        assert library.specs[part["material_id"]].name == part["material_name"]
        assert 0.0 <= part["confidence"] <= 1.0
        assert part["alternatives"] and all(a["material_id"] != part["material_id"] for a in part["alternatives"])
    # Each part in view says how far its colour is from the photo's; the mean is theirs.
    errors = [p["colour_error"] for p in r["parts"] if p["colour_error"] is not None]
    assert len(errors) >= len(r["parts"]) // 2 and all(e >= 0 for e in errors)
    assert r["colour_error_mean"] == pytest.approx(float(np.mean(errors)), abs=0.01)
    assert set(r["timings_ms"]) >= {"load", "segment", "pose", "projection", "translation", "predict", "export"}
    models_dir = pipeline.pose.path.parent
    assert set(r["models"]) == {
        "pose", "material_backbone", "material", "material_256", "material_projection", "part_labeller", "object_mask", "translation_chair", "translation_table",
        "translation_bed", "photo_segmentation_chair", "photo_segmentation_table", "photo_segmentation_bed",
    }
    for name, digest in r["models"].items():
        assert hashlib.sha256((models_dir / f"{name}.onnx").read_bytes()).hexdigest() == digest
    for name in ("comparison", "turntable", "semantic_projection", "translated_segmentation", "translated_color", "oversegmentation"):
        assert result.previews[name].dtype == np.uint8 and result.previews[name].ndim == 3


def test_transfer_is_deterministic(pipeline):
    a = pipeline.run(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb", TransferOptions(previews=False))
    b = pipeline.run(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb", TransferOptions(previews=False))
    assert a.glb == b.glb
    assert [p["material_id"] for p in a.report["parts"]] == [p["material_id"] for p in b.report["parts"]]


@pytest.mark.parametrize("category", ["chair", "table", "bed"])
def test_every_category_transfers_across_families(pipeline, library, tmp_path, category):
    photo, _ = _exemplar_photo(library, category, seed=301, azimuth=30.0)
    shape = generate_shape(category, seed=302)
    shape_path = tmp_path / f"{category}.glb"
    write_glb(shape, shape_path)
    result = pipeline.run(photo, shape_path, TransferOptions(previews=False))
    out = tmp_path / f"{category}_out.glb"
    out.write_bytes(result.glb)
    report = validate_gltf(out)
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    assert [p["name"] for p in result.report["parts"]] == [p.name for p in shape.parts]
    assert result.report["category"] == category


def test_a_mirrored_photo_still_gives_every_part_a_material(pipeline, tmp_path):
    flipped = Image.open(SAMPLES / "exemplar.jpg").transpose(Image.Transpose.FLIP_LEFT_RIGHT)
    buf = io.BytesIO()
    flipped.save(buf, format="PNG")
    result = pipeline.run(buf.getvalue(), SAMPLES / "chair.glb", TransferOptions(previews=False))
    assert len(result.report["parts"]) == 8
    assert all(p["material_name"] for p in result.report["parts"])


def _with_nan_vertex(glb: bytes) -> bytes:
    """The GLB with its first vertex's x set to NaN (a valid container with bad geometry)."""
    gltf = _glb_json(glb)
    json_length = struct.unpack_from("<I", glb, 12)[0]
    accessor = gltf["accessors"][gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    view = gltf["bufferViews"][accessor["bufferView"]]
    offset = 20 + json_length + 8 + view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    data = bytearray(glb)
    data[offset : offset + 4] = struct.pack("<f", float("nan"))
    return bytes(data)


def _tmt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tmt.cli", *args], capture_output=True, text=True, timeout=300, check=False)


def test_cli_writes_glb_report_and_previews(tmp_path):
    out, report, previews = tmp_path / "out.glb", tmp_path / "report.json", tmp_path / "previews"
    proc = _tmt("transfer", "--photo", str(SAMPLES / "exemplar.jpg"), "--shape", str(SAMPLES / "chair.glb"),
                "--out", str(out), "--report", str(report), "--previews", str(previews))
    assert proc.returncode == 0, proc.stderr
    assert "translation done" in proc.stderr  # progress per stage
    assert out.stat().st_size > 0 and json.loads(report.read_text())["parts"]
    assert (previews / "comparison.png").exists() and (previews / "turntable.png").exists()


@pytest.mark.parametrize(
    ("photo", "shape", "expected"),
    [
        ("bad/photos/notes_named_like_a.jpg", None, "[photo_unsupported_format]"),
        ("bad/photos/bomb.png", None, "[photo_too_many_pixels]"),
        ("bad/photos/truncated.jpg", None, "[photo_corrupt]"),
        ("bad/photos/empty.jpg", None, "[photo_empty]"),
        ("blank", None, "[photo_no_object]"),
        (None, "truncated", "[shape_corrupt]"),
        (None, "nan", "[shape_non_finite]"),
    ],
)
def test_cli_bad_input_exits_2_and_names_the_file(tmp_path, photo, shape, expected):
    photo_path, shape_path = SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb"
    if photo == "blank":
        photo_path = tmp_path / "blank.png"
        Image.new("RGB", (200, 200), (250, 250, 250)).save(photo_path)
    elif photo:
        photo_path = REPO / "tests" / "data" / photo
    if shape == "truncated":
        shape_path = tmp_path / "cut.glb"
        shape_path.write_bytes((SAMPLES / "chair.glb").read_bytes()[:5000])
    elif shape == "nan":
        shape_path = tmp_path / "nan.glb"
        shape_path.write_bytes(_with_nan_vertex((SAMPLES / "chair.glb").read_bytes()))
    proc = _tmt("transfer", "--photo", str(photo_path), "--shape", str(shape_path), "--out", str(tmp_path / "o.glb"))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    named = photo_path.name if photo else shape_path.name
    assert named in proc.stderr and expected in proc.stderr
    assert not (tmp_path / "o.glb").exists()


def test_missing_models_exit_1_with_a_clear_message(tmp_path):
    proc = _tmt("transfer", "--photo", str(SAMPLES / "exemplar.jpg"), "--shape", str(SAMPLES / "chair.glb"),
                "--out", str(tmp_path / "o.glb"), "--models", str(tmp_path))
    assert proc.returncode == 1
    assert "pose.onnx is missing" in proc.stderr and "Traceback" not in proc.stderr


def test_parts_shared_with_the_exemplar_get_its_material_category(pipeline, library, tmp_path):
    """On generated pairs with known truth: across chairs, tables and beds of other structures, the parts
    whose label the exemplar also has mostly take the exemplar's material category for that label."""
    hits = total = 0
    truths: list[str] = []
    for k, category in enumerate(["chair", "chair", "chair", "table", "table", "bed"]):
        photo, truth = _exemplar_photo(library, category, seed=500 + k, azimuth=(-40.0, 25.0, 50.0)[k % 3])
        shape = generate_shape(category, seed=600 + k)
        shape_path = tmp_path / f"{category}_{k}.glb"
        write_glb(shape, shape_path)
        result = pipeline.run(photo, shape_path, TransferOptions(previews=False))
        for part in result.report["parts"]:
            if part["label"] in truth:
                total += 1
                hits += part["category"] == truth[part["label"]]
                truths.append(truth[part["label"]])
    assert total >= 20
    # Guessing the commonest category for every part is the bar to clear, not 5-way chance.
    prior = max(truths.count(c) for c in set(truths)) / total
    print(f"shared parts with the exemplar's category: {hits}/{total}; commonest-category guess: {prior:.2f}")
    assert hits / total >= SHARED_CATEGORY_FLOOR, f"{hits}/{total} shared parts got the exemplar's category"
    assert hits / total >= prior


def test_a_head_that_names_its_own_backbone_gets_it(tmp_path, library):
    """A material head whose sidecar names another backbone (a top stage fine-tuned with it) is run on that
    backbone: the service loads it, reports its hash, and refuses to start without it."""
    from services.models import ModelError

    for path in (REPO / "models").iterdir():
        (tmp_path / path.name).symlink_to(path)
    for suffix in (".onnx", ".json"):  # a stand-in for a tuned backbone: the same graph under another name
        (tmp_path / f"material_backbone_tuned{suffix}").symlink_to(REPO / "models" / f"material_backbone{suffix}")
    head = json.loads((REPO / "models" / "material.json").read_text())
    (tmp_path / "material.json").unlink()
    (tmp_path / "material.json").write_text(json.dumps({**head, "backbone": "material_backbone_tuned"}))
    pipeline = TransferPipeline(tmp_path, library=library)
    try:
        assert pipeline.model_hashes["material_backbone_tuned"] == pipeline.model_hashes["material_backbone"]
        result = pipeline.run(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb", TransferOptions(previews=False))
        committed = TransferPipeline(library=library)
        try:
            expected = committed.run(SAMPLES / "exemplar.jpg", SAMPLES / "chair.glb", TransferOptions(previews=False))
        finally:
            committed.close()
        assert [p["material_id"] for p in result.report["parts"]] == [p["material_id"] for p in expected.report["parts"]]
    finally:
        pipeline.close()
    (tmp_path / "material_backbone_tuned.onnx").unlink()
    with pytest.raises(ModelError, match="material_backbone_tuned.onnx is missing"):
        TransferPipeline(tmp_path, library=library).load_models()
