"""The real test furniture dressed from real photos of the same products, as published and with its names removed.

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/eval_real_shapes.py [--out out/eval-real-shapes.json]

For each shape of ``tests/data/shapes/part_groups.json`` that has photos of its product in
``tests/data/real/`` (SheenChair: the Wayfair slipper chair photos; GlamVelvetSofa: the velvet sofa
photos), this runs the transfer without a category on the file as published and with every name
removed, and scores each part whose material group the truth gives against the photo's hand labels
(manifest.json): upholstery against the seat's material category, frame parts against the base's.
It prints one line per transfer and the totals, and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from services.pipeline import TransferOptions, TransferPipeline
from tests.shapes.test_part_labeller import without_names
from tmt.shapes import read_glb

SHAPES = REPO / "tests" / "data" / "shapes"
REAL = REPO / "tests" / "data" / "real"
PHOTOS_OF = {"SheenChair.glb": "wayfair_slipper_chair_", "GlamVelvetSofa.glb": "velvet_sofa_"}
PHOTO_GROUP = {"upholstery": "chair_seat", "frame": "chair_base", "slats": "chair_base"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "eval-real-shapes.json")
    args = parser.parse_args()
    truth = json.loads((SHAPES / "part_groups.json").read_text())
    manifest = {Path(e["file"]).name: e for e in json.loads((REAL / "manifest.json").read_text()) if e.get("file")}
    pipeline = TransferPipeline()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape_name, prefix in PHOTOS_OF.items():
            parts_truth = truth[shape_name]["parts"]
            anonymous = without_names(SHAPES / shape_name, Path(tmp) / shape_name)
            file_order = [p.name for p in read_glb(SHAPES / shape_name, category="chair").parts]  # names, in file order
            for photo_name, entry in sorted(manifest.items()):
                if not photo_name.startswith(prefix):
                    continue
                for variant, path in (("published", SHAPES / shape_name), ("no names", anonymous)):
                    report = pipeline.run(REAL / entry["file"], path, TransferOptions(previews=False)).report
                    names = file_order if variant == "no names" else None
                    scored = []
                    for k, part in enumerate(report["parts"]):
                        published_name = part["name"] if names is None else (names[k] if k < len(names) else None)
                        groups = parts_truth.get(published_name)
                        photo_group = PHOTO_GROUP.get(groups[0]) if groups else None
                        if photo_group is None or photo_group not in entry["groups"]:
                            continue
                        want = entry["groups"][photo_group]["material"]
                        scored.append({"part": published_name, "want": want, "got": part["category"],
                                       "material": part["material_name"], "label": part["label"].split("/")[-1],
                                       "label_source": part["label_source"], "colour_error": part["colour_error"]})
                    rows.append({"shape": shape_name, "photo": photo_name, "variant": variant,
                                 "category": report["category"], "category_source": report["category_source"],
                                 "parts": scored})
                    right = sum(s["want"] == s["got"] for s in scored)
                    print(f"{shape_name:20s} {variant:10s} {photo_name:36s} {report['category']}/{report['category_source']:14s} "
                          f"{right}/{len(scored)} right: " + ", ".join(f"{s['part']}={s['got']}({s['want']})" for s in scored),
                          flush=True)
    totals = {}
    for variant in ("published", "no names"):
        scored = [s for r in rows if r["variant"] == variant for s in r["parts"]]
        upholstery = [s for s in scored if s["want"] in ("fabric", "leather")]
        errors = [s["colour_error"] for s in upholstery if s["colour_error"] is not None]
        totals[variant] = {
            "transfers": sum(r["variant"] == variant for r in rows),
            "category_right": sum(r["category"] == "chair" for r in rows if r["variant"] == variant),
            "parts_right": sum(s["want"] == s["got"] for s in scored),
            "parts_scored": len(scored),
            "upholstery_right": sum(s["want"] == s["got"] for s in upholstery),
            "upholstery_scored": len(upholstery),
            "upholstery_colour_error_mean": round(sum(errors) / len(errors), 2) if errors else None,
        }
    print(json.dumps(totals, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"totals": totals, "transfers": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
