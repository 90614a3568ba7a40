"""What the CPU-sized simplifications cost, measured: short matched-budget runs of the material network.

Each variant trains Setting 2 (one stage, so every run sees the same schedule) for the same number of
steps on the same data and seed, and is scored on the same held-out shapes; only the named
simplification differs from the reference (the cpu preset: a ResNet-18-like net at 128 px). The
reference repeated at 3x the steps (the committed Setting 2 run, 1,500 steps) gives the cost of the
training budget. Absolute figures at this budget are low; the differences are the point.

    python -m training.ablations --data data/chair data/table data/bed --out runs/ablations --steps 500

writes ``runs/ablations/<variant>/`` and ``docs/ablations.json``, ``docs/ablations.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from training.material.model import MaterialNetConfig
from training.material.train import TrainConfig, train

REPO = Path(__file__).resolve().parents[1]
VARIANTS = {
    "reference (128 px, ResNet-18-like)": {},
    "96 px input (fewer pixels per part)": {"input_size": 96},
    "ResNet-10-like (half the blocks)": {"blocks": (1, 1, 1, 1)},
}
METRICS = ("mat_acc", "cat_acc", "mat_dis")


def _row(summary: dict) -> dict:
    m = summary["test_metrics"]
    return {k: m.get(k) for k in METRICS} | {"train_s": summary.get("train_s")}


def run(data: list[str], out: Path, steps: int, reference_run: Path | None) -> dict:
    results = {"steps": steps, "setting": 2, "variants": {}}
    for name, overrides in VARIANTS.items():
        slug = name.split(" (")[0].replace(" ", "_")
        config = TrainConfig.preset("cpu", model=MaterialNetConfig.preset("cpu", **overrides))
        summary = train(config, data, out / slug, setting=2, steps=steps)
        results["variants"][name] = _row(summary)
        print(name, results["variants"][name], file=sys.stderr, flush=True)
    if reference_run and (reference_run / "metrics.json").exists():
        summary = json.loads((reference_run / "metrics.json").read_text())
        results["reference_3x_steps"] = {
            "run": str(reference_run),
            "steps": summary.get("steps"),
            **_row(summary),
        }
    return results


def write_docs(results: dict, docs: Path) -> None:
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "ablations.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [
        "# What the simplifications cost (material network)",
        "",
        (
            f"Setting 2, {results['steps']} steps of batch 48 each, same data, seed and held-out shapes "
            "(`python -m training.ablations --data data/chair data/table data/bed --out runs/ablations`). "
            "Mat-acc and Cat-acc in % (material head / category head argmax), Mat-dis the mean D to the true material."
        ),
        "",
        "| variant | Mat-acc | Cat-acc | Mat-dis | train s |",
        "|---|---|---|---|---|",
    ]
    rows = dict(results["variants"])
    if "reference_3x_steps" in results:
        ref = results["reference_3x_steps"]
        rows[f"reference at {ref['steps']} steps"] = ref
    for name, r in rows.items():
        pct = lambda v: (
            f"{100 * v:.1f}" if v is not None and v <= 1 else (f"{v:.1f}" if v is not None else "-")
        )
        lines.append(
            f"| {name} | {pct(r['mat_acc'])} | {pct(r['cat_acc'])} | {r['mat_dis']:.2f} | {r['train_s'] or '-'} |"
        )
    (docs / "ablations.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", nargs="+", required=True)
    parser.add_argument("--out", default=str(REPO / "runs" / "ablations"))
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--reference-run", default=str(REPO / "runs" / "material-setting2"))
    parser.add_argument("--docs", default=str(REPO / "docs"))
    args = parser.parse_args(argv)
    results = run(args.data, Path(args.out), args.steps, Path(args.reference_run))
    write_docs(results, Path(args.docs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
