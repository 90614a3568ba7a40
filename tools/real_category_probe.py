"""What the material network's category head says of each real photo's whole cut-out, with and without the
part context (issue 13's domain-gap probe).

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/real_category_probe.py [--context-label LABEL]

Each photo of ``tests/data/real/photos`` is separated (learned object mask) and framed as the pipeline does;
the whole object is one region, described with the given part's context (default: a chair's seat) and with an
all-zero context. Prints the five category probabilities of both, one line per photo.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from services.material_rule import softmax
from services.models import load_model
from services.object_mask import objectness
from services.photo import load_photo, prepare_photo, separate_object
from services.predict import head_context, region_descriptors

SEAT = "chair/chair_seat/seat_surface/seat_single_surface"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--context-label", default=SEAT, help="a PartNet chair label path")
    args = parser.parse_args()
    backbone, head = load_model("material_backbone"), load_model("material")
    mask_of = objectness(backbone, load_model("object_mask"))
    categories = head.sidecar["categories"]
    print(f"{'photo':34s} {'with the context':42s} | without")
    for path in sorted((REPO / "tests" / "data" / "real" / "photos").glob("*.jpg")):
        photo = load_photo(path)
        prepared = prepare_photo(photo, separate_object(photo, mask_of), 256)
        row = []
        for labels in ([args.context_label], [None]):
            x = region_descriptors(backbone, prepared.rgb, [prepared.mask], head_context(head, "chair", labels, 1))
            probs = softmax(head.run(region=x)["category_logits"])[0]
            row.append(" ".join(f"{c[:4]} {p:.2f}" for c, p in zip(categories, probs)))
        print(f"{path.stem[:34]:34s} {row[0]:42s} | {row[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
