"""The pose network on the renders of the real test furniture, whose cameras are known.

    PYOPENGL_PLATFORM=egl .venv/bin/python tools/eval_real_pose.py [--out out/eval-real-pose.json]

``tests/data/real/renders/<asset>_<k>.jpg`` was made by ``tools/render_real_assets.py`` from view ``VIEWS[k]``
(tables from ``EXTRA_ELEVATION_DEG`` higher). Each is transferred onto its own asset, as published, and the
estimated camera compared with the true one: the azimuth error (wrapped to +-180 degrees), whether the
estimate is nearer the left-right mirror of the truth (a mirror mistake, the paper's most common failure),
and the elevation error. Prints a line per render and the totals, and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

from render_real_assets import EXTRA_ELEVATION_DEG, VIEWS

from services.pipeline import TransferOptions, TransferPipeline

RENDERS = REPO / "tests" / "data" / "real" / "renders"
SHAPES = REPO / "tests" / "data" / "shapes"
NEAR_DEG = 15.0


def _wrapped(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "out" / "eval-real-pose.json")
    args = parser.parse_args(argv)
    pipeline = TransferPipeline()
    rows = []
    try:
        for picture in sorted(RENDERS.glob("*.jpg")):
            asset, view = picture.stem.rsplit("_", 1)
            report = pipeline.run(picture, SHAPES / f"{asset}.glb", TransferOptions(previews=False)).report
            azimuth, elevation = VIEWS[int(view)]
            elevation += EXTRA_ELEVATION_DEG.get(report["category"], 0.0)
            got = report["camera"]
            error = _wrapped(got["azimuth_deg"] - azimuth)
            mirror_error = _wrapped(-got["azimuth_deg"] - azimuth)
            rows.append({
                "render": picture.name,
                "azimuth_true": azimuth,
                "azimuth": round(got["azimuth_deg"], 1),
                "azimuth_error": round(error, 1),
                "mirrored": abs(error) > NEAR_DEG and abs(mirror_error) < abs(error),
                "elevation_error": round(got["elevation_deg"] - elevation, 1),
            })
            print(" ".join(f"{k}={v}" for k, v in rows[-1].items()), flush=True)
    finally:
        pipeline.close()
    errors = np.abs([r["azimuth_error"] for r in rows])
    totals = {
        "renders": len(rows),
        "azimuth_within_15": int((errors <= NEAR_DEG).sum()),
        "mirrored": int(sum(r["mirrored"] for r in rows)),
        "azimuth_error_median": float(np.median(errors)),
        "elevation_error_median": float(np.median([r["elevation_error"] for r in rows])),
    }
    print(json.dumps(totals))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"totals": totals, "renders": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
