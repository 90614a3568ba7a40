"""The real test furniture dressed from pictures of the same products, as published and with its names removed.

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/eval_real_shapes.py [--out out/eval-real-shapes.json]

For each shape of ``tests/data/shapes/part_groups.json`` this takes the pictures of its product in
``tests/data/real/``: real photos (SheenChair: the Wayfair slipper chair photos; GlamVelvetSofa: the
velvet sofa photos) and the renders of the published asset (``renders/<asset>_<k>.jpg``). It runs the
transfer without a category on the file as published and with every name removed, and scores each part
against the picture's hand-labelled group it belongs to (``picture_groups`` in part_groups.json: the
seat's material category for the upholstery, the base's for the legs, ...). It prints one line per transfer and the totals by kind of
picture, and writes them as JSON.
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
from tmt.errors import InputError
from tmt.shapes import read_glb

SHAPES = REPO / "tests" / "data" / "shapes"
REAL = REPO / "tests" / "data" / "real"
PHOTOS_OF = {"SheenChair.glb": "wayfair_slipper_chair_", "GlamVelvetSofa.glb": "velvet_sofa_"}


def pictures(manifest: list[dict]) -> list[tuple[str, str, Path, dict]]:
    """(shape file, kind, picture, its hand labels) for every picture of a test shape's product."""
    out = []
    for entry in manifest:
        if entry.get("file"):
            for shape_name, prefix in PHOTOS_OF.items():
                if Path(entry["file"]).name.startswith(prefix):
                    out.append((shape_name, "photo", REAL / entry["file"], entry["groups"]))
        elif entry.get("kind") == "asset":
            shape_name = Path(entry["asset_dir"]).name + ".glb"
            if (SHAPES / shape_name).is_file():
                out += [(shape_name, "render", REAL / r, entry["groups"]) for r in entry.get("renders", [])]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "eval-real-shapes.json")
    args = parser.parse_args()
    truth = json.loads((SHAPES / "part_groups.json").read_text())
    manifest = json.loads((REAL / "manifest.json").read_text())
    pipeline = TransferPipeline()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape_name, kind, picture, groups in pictures(manifest):
            picture_groups = truth[shape_name]["picture_groups"]
            category = truth[shape_name]["category"]
            anonymous = Path(tmp) / shape_name
            if not anonymous.exists():
                without_names(SHAPES / shape_name, anonymous)
            file_order = [p.name for p in read_glb(SHAPES / shape_name, category=category).parts]
            for variant, path in (("published", SHAPES / shape_name), ("no names", anonymous)):
                try:
                    report = pipeline.run(picture, path, TransferOptions(previews=False)).report
                except InputError as err:  # a picture the service refuses (no object found): say so, go on
                    print(f"{shape_name:28s} {variant:10s} {picture.name:36s} refused: {err.code}", flush=True)
                    rows.append({"shape": shape_name, "kind": kind, "picture": picture.name, "variant": variant,
                                 "refused": err.code, "parts": []})
                    continue
                scored = []
                for name, part in zip(file_order, report["parts"]):
                    wanted = picture_groups.get(name)
                    if wanted is None or wanted not in groups:
                        continue
                    want = groups[wanted]["material"]
                    scored.append({"part": name, "want": want, "got": part["category"],
                                   "material": part["material_name"], "label": part["label"].split("/")[-1],
                                   "label_source": part["label_source"], "colour_error": part["colour_error"]})
                rows.append({"shape": shape_name, "kind": kind, "picture": picture.name, "variant": variant,
                             "category": report["category"], "category_right": report["category"] == category,
                             "category_source": report["category_source"], "parts": scored})
                right = sum(s["want"] == s["got"] for s in scored)
                print(f"{shape_name:28s} {variant:10s} {picture.name:36s} {report['category']}/{report['category_source']:9s} "
                      f"{right}/{len(scored)}: " + ", ".join(f"{s['part']}={s['got']}({s['want']})" for s in scored),
                      flush=True)
    totals = {}
    for kind in ("photo", "render"):
        for variant in ("published", "no names"):
            these = [r for r in rows if r["variant"] == variant and r["kind"] == kind]
            scored = [s for r in these for s in r["parts"]]
            upholstery = [s for s in scored if s["want"] in ("fabric", "leather")]
            errors = [s["colour_error"] for s in scored if s["colour_error"] is not None]
            totals[f"{kind}s, {variant}"] = {
                "transfers": len(these),
                "refused": sum("refused" in r for r in these),
                "category_right": sum(r.get("category_right", False) for r in these),
                "parts_right": sum(s["want"] == s["got"] for s in scored),
                "parts_scored": len(scored),
                "upholstery_right": sum(s["want"] == s["got"] for s in upholstery),
                "upholstery_scored": len(upholstery),
                "colour_error_mean": round(sum(errors) / len(errors), 2) if errors else None,
            }
    print(json.dumps(totals, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"totals": totals, "transfers": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
