"""How to turn the material network's two heads into one choice, measured on the held-out split.

``python -m training.material.compare_rules [--model models/material.onnx] DATA_DIR ...`` prints Mat-acc,
Cat-acc and Mat-dis for: the material head's argmax; material x category head (what the pipeline uses,
``services/predict.py``); material x category head squared; the material minimising the expected distance.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def compare(model_path: str, data_dirs: list[str]) -> dict:
    import onnxruntime as ort

    from tmt.materials import CATEGORIES, load_library
    from training.material.dataset import MaterialDataset

    library = load_library()
    D = library.distances()
    cats = np.array([CATEGORIES.index(s.category) for s in library.specs])
    ds = MaterialDataset(data_dirs, "test", input_size=128)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(model_path, options, providers=["CPUExecutionProvider"])
    mats, catl = [], []
    for start in range(0, len(ds), 64):
        x, _, _ = ds.batch(np.arange(start, min(start + 64, len(ds))))
        c, m, _ = session.run(None, {"image": x.numpy()})
        mats.append(m)
        catl.append(c)
    pm, pc = _softmax(np.concatenate(mats)), _softmax(np.concatenate(catl))
    rules = {
        "material_head": pm,
        "material_x_category": pm * pc[:, cats],
        "material_x_category_squared": pm * pc[:, cats] ** 2,
        "min_expected_distance": -(pm @ D),
    }
    out = {"samples": len(ds), "category_head_cat_acc": round(float(np.mean(pc.argmax(1) == ds.category)), 4)}
    for name, score in rules.items():
        pred = score.argmax(axis=1)
        out[name] = {
            "mat_acc": round(float(np.mean(pred == ds.material)), 4),
            "cat_acc": round(float(np.mean(cats[pred] == ds.category)), 4),
            "mat_dis": round(float(D[pred, ds.material].mean()), 3),
        }
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+")
    parser.add_argument("--model", default="models/material.onnx")
    args = parser.parse_args()
    print(json.dumps(compare(args.model, args.data), indent=2))
