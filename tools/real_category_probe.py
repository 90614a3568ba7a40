"""What the material network's category head says of each real photo's whole cut-out, with and without the
part context, and which part of the descriptor decides it (issue 13's domain-gap probe).

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/real_category_probe.py [--context-label LABEL] [PHOTO ...]
    PYOPENGL_PLATFORM=egl .venv/bin/python tools/real_category_probe.py --swap-from REFERENCE PHOTO ...

Each photo (default: every one of ``tests/data/real/photos``) is separated (learned object mask) and framed as
the pipeline frames it for the head (its sidecar's frame and input size); the whole object is one region,
described with the given part's context (default: a chair's seat) and with an all-zero context. Prints the five
category probabilities of both, one line per photo. With ``--swap-from``, prints instead the head's reading with
the context, then with each block of the descriptor (the pooled maps of each depth, the shallow and the deep
pairs, the colour statistics) taken from REFERENCE's descriptor.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from services.material_rule import softmax
from services.models import load_model
from services.object_mask import objectness
from services.photo import load_photo, prepare_photo, separate_object
from services.predict import (
    backbone_maps,
    head_context,
    head_frame,
    head_spread,
    input_size,
    region_descriptors,
)
from tmt.vision.regions import COLOUR_STATS, CONTEXT, POOLED_CHANNELS

SEAT = "chair/chair_seat/seat_surface/seat_single_surface"
# The descriptor's blocks (tmt.vision.regions): the backbone's maps at strides 4, 8, 16, 32, then the colour.
S4, S8, S16, S32 = np.cumsum([0, 24, 40, 112, 320])[:4].tolist()
BLOCKS = {
    "s4": slice(S4, S8),
    "s8": slice(S8, S16),
    "s16": slice(S16, S32),
    "s32": slice(S32, POOLED_CHANNELS),
    "s4+s8": slice(S4, S16),
    "s16+s32": slice(S16, POOLED_CHANNELS),
    "colour": slice(-len(COLOUR_STATS), None),
}


class Probe:
    def __init__(self) -> None:
        self.backbone, self.head = load_model("material_backbone"), load_model("material")
        self.mask_of = objectness(self.backbone, load_model("object_mask"))
        self.categories = self.head.sidecar["categories"]

    def describe(self, path: Path, label: str) -> np.ndarray:
        """The whole object's descriptor with ``label``'s part context, read at the head's own frame and input size."""
        photo = load_photo(path)
        prepared = prepare_photo(photo, separate_object(photo, self.mask_of), 256)
        rgb, mask = prepared.framed(head_frame(self.head) or prepared.rgb.shape[0])
        size = input_size(self.head)
        maps = backbone_maps(self.backbone, rgb, size)
        context = head_context(self.head, "chair", [label], 1)
        return region_descriptors(self.backbone, rgb, [mask], context, mask, maps, size, spread=head_spread(self.head))

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        return softmax(self.head.run(region=x.astype(np.float32))["category_logits"])[0]

    def top(self, x: np.ndarray) -> str:
        probs = self.probabilities(x)
        k = int(probs.argmax())
        return f"{self.categories[k]} {probs[k]:.2f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("photos", nargs="*", type=Path, help="default: every photo of tests/data/real/photos")
    parser.add_argument("--context-label", default=SEAT, help="a PartNet chair label path")
    parser.add_argument("--swap-from", type=Path, help="a reference photo whose descriptor blocks are swapped in")
    args = parser.parse_args()
    photos = args.photos or sorted((REPO / "tests" / "data" / "real" / "photos").glob("*.jpg"))
    probe = Probe()
    if args.swap_from is not None:
        reference = probe.describe(args.swap_from, args.context_label)
        print(f"reference {args.swap_from.stem}: {probe.top(reference)}")
        print(f"{'photo':34s} as is         | " + " | ".join(f"{name} swapped" for name in BLOCKS))
        for path in photos:
            x = probe.describe(path, args.context_label)
            row = [probe.top(x)]
            for block in BLOCKS.values():
                swapped = x.copy()
                swapped[:, block] = reference[:, block]
                row.append(probe.top(swapped))
            print(f"{path.stem[:34]:34s} " + " | ".join(row))
        return 0
    print(f"{'photo':34s} {'with the context':42s} | without")
    for path in photos:
        with_context = probe.describe(path, args.context_label)
        without = with_context.copy()
        without[:, CONTEXT] = 0.0  # an unknown part's context (head_context of None)
        row = []
        for x in (with_context, without):
            row.append(" ".join(f"{c[:4]} {p:.2f}" for c, p in zip(probe.categories, probe.probabilities(x))))
        print(f"{path.stem[:34]:34s} {row[0]:42s} | {row[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
