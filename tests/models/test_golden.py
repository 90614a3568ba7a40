"""The committed ONNX models load in onnxruntime and reproduce their golden outputs.

Each model's sidecar names a small committed input and the outputs torch gave for it at
export; onnxruntime must match them (parity) and give the same labels.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.models import MODELS_DIR, load_model
from tmt.vision.pose_angles import decode

TRANSLATIONS = ["translation_chair", "translation_table", "translation_bed"]
SEGMENTATIONS = ["segmentation_chair", "segmentation_table", "segmentation_bed"]
PHOTO_SEGMENTATIONS = ["photo_segmentation_chair", "photo_segmentation_table", "photo_segmentation_bed"]


def _golden(name: str):
    sidecar = json.loads((MODELS_DIR / f"{name}.json").read_text())
    golden = sidecar["golden"]
    inputs = MODELS_DIR / golden["input"]
    data_in = np.load(inputs)
    data_out = dict(np.load(MODELS_DIR / golden["output"]))
    return load_model(name, MODELS_DIR, threads=1), sidecar, data_in, data_out


def test_pose_golden():
    model, sidecar, x, expected = _golden("pose")
    out = model.run(image=x)
    for name, value in expected.items():
        np.testing.assert_allclose(out[name], value, atol=1e-4, rtol=1e-4)
    assert out["azimuth_logits"].argmax(axis=1).tolist() == sidecar["golden"]["expected_azimuth_bin"]
    decoded = decode(out, bins=sidecar["azimuth"]["bins"], mode=sidecar["azimuth"].get("decode_mode", "hybrid"))
    np.testing.assert_allclose(decoded["azimuth_deg"], sidecar["golden"]["expected_azimuth_deg"], atol=0.05)


@pytest.mark.parametrize("name", ["material", "material_256", "material_projection"])
def test_material_golden(name):
    model, sidecar, x, expected = _golden(name)
    out = model.run(region=x)
    for output, value in expected.items():
        np.testing.assert_allclose(out[output], value, atol=1e-4, rtol=1e-4)
    assert out["category_logits"].argmax(axis=1).tolist() == sidecar["golden"]["expected_category"]
    assert out["material_logits"].argmax(axis=1).tolist() == sidecar["golden"]["expected_material"]
    assert len(sidecar["materials"]["ids"]) == 600 and sidecar["materials"]["ids"] == list(range(600))
    assert len(sidecar["materials"]["lab"]) == 600 and sidecar["colour_rule"]["beta"] > 0
    assert sidecar["backbone"] == "material_backbone"


def test_the_exemplar_predictor_reads_the_photo_at_512_px_its_companion_and_the_projection_predictor_at_256():
    frames = {name: (_golden(name)[1].get("frame", 256), _golden(name)[1]["input_size"]) for name in
              ("material", "material_256", "material_projection")}
    assert frames == {"material": (512, 448), "material_256": (256, 224), "material_projection": (256, 224)}


def test_projection_predictor_is_the_head_fine_tuned_on_translated_pairs_with_l_c():
    base, _, x, _ = _golden("material_256")
    tuned, sidecar, _, _ = _golden("material_projection")
    assert sidecar["training"]["config"]["pair_finetune"]["consistency"] > 0
    held_out = sidecar["metrics"]["validation"]["projection"]  # the training pairs' held-out tenth
    assert held_out["finetuned_lc"]["cat_acc"] > held_out["before"]["cat_acc"]
    assert not np.allclose(base.run(region=x)["material_logits"], tuned.run(region=x)["material_logits"], atol=1e-3)


def test_material_backbone_golden():
    """The pretrained backbone's deep feature maps, as torch gave them at export."""
    model, sidecar, x, expected = _golden("material_backbone")
    out = model.run(image=x)
    assert set(expected) <= set(out)
    for output, value in expected.items():
        np.testing.assert_allclose(out[output], value, atol=sidecar["golden"]["atol"], rtol=sidecar["golden"]["rtol"])
    assert [out[n].shape[1] for n in sorted(out)] == [112, 320, 24, 40]  # features_s16, s32, s4, s8


@pytest.mark.parametrize("name", TRANSLATIONS)
def test_translation_golden(name):
    model, sidecar, inputs, expected = _golden(name)
    n_classes = sidecar["labels"]["count"]
    onehot = np.moveaxis(np.eye(n_classes, dtype=np.float32)[inputs["projection_labels"]], -1, 1)
    out = model.run(projection_onehot=onehot, exemplar=inputs["exemplar"])
    tol = sidecar["golden"]
    np.testing.assert_allclose(out["translated_color"], expected["translated_color"], atol=tol["atol"], rtol=tol["rtol"])
    np.testing.assert_allclose(out["warped_color"], expected["warped_color"], atol=tol["atol"], rtol=tol["rtol"])
    labels = out["translated_segmentation"].argmax(axis=1)
    assert (labels == expected["translated_labels"]).mean() > 0.995  # ties may flip a stray pixel


@pytest.mark.parametrize("name", SEGMENTATIONS)
def test_segmentation_golden(name):
    model, sidecar, x, expected = _golden(name)
    logits = model.run(image=x)["label_logits"]
    tol, stride = sidecar["golden"], sidecar["golden"]["logits_stride"]
    np.testing.assert_allclose(
        logits[:, :, ::stride, ::stride], expected["logits_sampled"], atol=tol["atol"], rtol=tol["rtol"]
    )
    assert (logits.argmax(axis=1) == expected["labels"]).mean() > 0.995  # ties may flip a stray pixel
    assert logits.shape[1] == sidecar["labels"]["count"]


@pytest.mark.parametrize("name", PHOTO_SEGMENTATIONS)
def test_photo_segmentation_golden(name):
    """The pipeline's segmenter on one held-out view's backbone maps (float16 as computed, run as float32)."""
    model, sidecar, x, expected = _golden(name)
    logits = model.run(**{n: x[n].astype(np.float32) for n in model.input_names})["label_logits"]
    tol, stride = sidecar["golden"], sidecar["golden"]["logits_stride"]
    np.testing.assert_allclose(logits[:, :, ::stride, ::stride], expected["logits_sampled"], atol=tol["atol"], rtol=1e-3)
    assert (logits.argmax(axis=1) + 1 == expected["labels"]).mean() > 0.995  # ties may flip a stray pixel
    assert logits.shape[1] == sidecar["labels"]["count"] and logits.shape[-1] == 128
    assert sidecar["backbone"] == "material_backbone"


@pytest.mark.parametrize(
    "name", ["pose", "material", "material_256", "material_projection", "material_backbone", *TRANSLATIONS, *SEGMENTATIONS, *PHOTO_SEGMENTATIONS]
)
def test_sidecar_says_what_inference_needs(name):
    sidecar = json.loads((MODELS_DIR / f"{name}.json").read_text())
    assert sidecar["input_size"] > 0
    assert sidecar["metrics"], "held-out metrics belong in the sidecar"
    model = load_model(name, MODELS_DIR, threads=1)
    assert all(isinstance(i.shape[0], str) for i in model.session.get_inputs())  # a dynamic batch axis


def test_part_labeller_golden():
    """The part labeller's logits for one held-out generated shape, as torch gave them at export."""
    model, sidecar, x, expected = _golden("part_labeller")
    out = model.run(parts=x)
    for output, value in expected.items():
        np.testing.assert_allclose(out[output], value, atol=1e-4, rtol=1e-4)
    assert int(out["category"][0].argmax()) == sidecar["golden"]["expected_category"]
    assert set(sidecar["classes"]) == {"chair", "table", "bed"}
    assert x.shape[1] == sidecar["input_size"]


def test_object_mask_golden():
    """The object-mask head's logits for one held-out composite's backbone maps, as torch gave them at export."""
    model, sidecar, x, expected = _golden("object_mask")
    out = model.run(**{name: x[name] for name in x.files})
    np.testing.assert_allclose(out["logits"], expected["logits"], atol=1e-4, rtol=1e-4)
    assert round(float((out["logits"] > 0).mean()), 4) == sidecar["golden"]["object_share"]
    assert out["logits"].shape[-2:] == (56, 56)
