"""How an object mask does on real photos, against boxes drawn by hand.

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/object_mask_real.py [MODELS_DIR]

Prints, for the models directory's ``object_mask`` (default ``models/``) on the seven photos of
``tests/data/real/on_object_boxes.json``: the share of each photo's boxes drawn inside things that stand or lie
on the object (laptops, a cat, a person, a statue) that the mask keeps (lower is better), and the share of its
boxes inside the uncovered object that it keeps (higher is better).
The box IoU on the nine velvet-sofa rooms is printed by ``pytest -s tests/services/test_object_mask.py -k sofas``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from services.models import load_model
from services.object_mask import objectness
from services.photo import load_photo, separate_object

REAL = Path(__file__).resolve().parents[1] / "tests" / "data" / "real"


def kept_share(mask: np.ndarray, boxes) -> float:
    """The share of the boxes' pixels the mask keeps."""
    kept = sum(float(mask[y0:y1, x0:x1].sum()) for x0, y0, x1, y1 in boxes)
    return kept / sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in boxes)


def main(models_dir: str = "models") -> int:
    probability = objectness(load_model("material_backbone", models_dir), load_model("object_mask", models_dir))
    boxes = json.loads((REAL / "on_object_boxes.json").read_text())
    masks = {name: separate_object(load_photo(REAL / name), probability) for name in boxes["not_object"]}  # once a photo
    things = {Path(n).stem: kept_share(masks[n], b) for n, b in boxes["not_object"].items()}
    uncovered = {Path(n).stem: kept_share(masks[n], b) for n, b in boxes["object"].items()}
    for title, scores in (("things on the object, kept", things), ("the uncovered object, kept", uncovered)):
        print(f"{title}: mean {np.mean(list(scores.values())):.3f} ({', '.join(f'{k} {v:.2f}' for k, v in scores.items())})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:]))
