"""What the CPU-sized simplifications cost, measured: short matched-budget runs of the material and
translation networks.

Each variant trains Setting 2 (one stage, so every run sees the same schedule) for the same number of
steps on the same data and seed, and is scored on the same held-out shapes; only the named
simplification differs from the reference (the cpu preset: a ResNet-18-like net at 128 px). The
reference repeated at 3x the steps (the committed Setting 2 run, 1,500 steps) gives the cost of the
training budget. Absolute figures at this budget are low; the differences are the point.

    python -m training.ablations material --data data/chair data/table data/bed --steps 500
    python -m training.ablations translation --data data/pairs-chair --steps 300

For the translation network (chair pairs) the variants leave out what stands in for the paper's VGG
terms (the feature distances on a frozen random convolution stack) and the supervision by the rendered
ground truth Ô_c that our world has and the paper lacked. Each writes ``runs/ablations/<network>.json``
(and the runs under it); both rewrite ``docs/ablations.json`` and ``docs/ablations.md``.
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
TRANSLATION_VARIANTS = {
    "reference (all terms)": {},
    "no feature terms (the VGG stand-in off)": {"direct_feat": 0.0, "pseudo_feat": 0.0},
    "no rendered ground truth (the paper's terms only)": {"direct_l1": 0.0, "direct_feat": 0.0, "warp": 0.0},
}
TRANSLATION_METRICS = ("seg_pixel_acc", "seg_miou", "color_lab_l2")


def _row(summary: dict) -> dict:
    m = summary["test_metrics"]
    return {k: m.get(k) for k in METRICS} | {"train_s": summary.get("train_s")}


def run_material(data: list[str], out: Path, steps: int, reference_run: Path | None) -> dict:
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


def run_translation(data: str, out: Path, steps: int, reference_run: Path | None) -> dict:
    from dataclasses import replace

    from training.translation.train import TrainConfig as TranslationConfig
    from training.translation.train import train as train_translation

    results = {"steps": steps, "data": data, "variants": {}}
    for name, weights in TRANSLATION_VARIANTS.items():
        slug = "translation_" + name.split(" (")[0].replace(" ", "_")
        config = TranslationConfig.preset("cpu")
        config = replace(config, weights=replace(config.weights, **weights))
        summary = train_translation(config, data, out / slug, steps=steps)
        m = summary["metrics"]
        results["variants"][name] = {k: m.get(k) for k in TRANSLATION_METRICS} | {
            "train_s": summary.get("train_seconds")
        }
        print(name, results["variants"][name], file=sys.stderr, flush=True)
        results.setdefault("identity_baseline", m.get("baselines", {}).get("identity"))
    if reference_run and (reference_run / "metrics.json").exists():
        summary = json.loads((reference_run / "metrics.json").read_text())
        m = summary["metrics"]
        results["reference_3x_steps"] = {
            "run": str(reference_run),
            "steps": summary.get("steps"),
            **{k: m.get(k) for k in TRANSLATION_METRICS},
            "train_s": summary.get("train_seconds"),
        }
    return results


def _translation_lines(results: dict) -> list[str]:
    lines = [
        "## Translation network (chair pairs)",
        "",
        (f"cpu preset, {results['steps']} steps of batch 4 each, same pairs, seed and held-out pairs "
        "(`python -m training.ablations translation --data data/pairs-chair`). P̂_s pixel accuracy and mIoU against "
        "P_s, Ô_c's mean Lab distance to the rendered ground truth."),
        "",
        "| variant | P̂_s pixel acc | P̂_s mIoU | Ô_c Lab L2 | train s |",
        "|---|---|---|---|---|",
    ]
    rows = dict(results["variants"])
    if "reference_3x_steps" in results:
        ref = results["reference_3x_steps"]
        rows[f"reference at {ref['steps']} steps (committed)"] = ref
    if results.get("identity_baseline"):
        rows["identity (no warp, no network)"] = {**results["identity_baseline"], "train_s": None}
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['seg_pixel_acc']:.3f} | {r['seg_miou']:.3f} | {r['color_lab_l2']:.2f} | {r['train_s'] or '-'} |"
        )
    return lines


def write_docs(all_results: dict, docs: Path) -> None:
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "ablations.json").write_text(json.dumps(all_results, indent=2) + "\n")
    lines = ["# What the simplifications cost", ""]
    if "translation" in all_results:
        lines += _translation_lines(all_results["translation"]) + [""]
    if "material" not in all_results:
        (docs / "ablations.md").write_text("\n".join(lines) + "\n")
        return
    results = all_results["material"]
    lines += [
        "## Material network",
        "",
        (
            f"Setting 2, {results['steps']} steps of batch 48 each, same data, seed and held-out shapes "
            "(`python -m training.ablations material --data data/chair data/table data/bed`). "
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
    parser.add_argument("network", choices=("material", "translation"))
    parser.add_argument("--data", nargs="+", required=True)
    parser.add_argument("--out", default=str(REPO / "runs" / "ablations"))
    parser.add_argument("--steps", type=int, default=None, help="default: 500 (material), 300 (translation)")
    parser.add_argument(
        "--reference-run", default=None, help="the committed run (3x the steps) to set beside"
    )
    parser.add_argument("--docs", default=str(REPO / "docs"))
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.network == "material":
        reference = Path(args.reference_run or REPO / "runs" / "material-setting2")
        results = run_material(args.data, out, args.steps or 500, reference)
    else:
        reference = Path(args.reference_run or REPO / "runs" / "translation-chair")
        results = run_translation(args.data[0], out, args.steps or 300, reference)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.network}.json").write_text(json.dumps(results, indent=2) + "\n")
    all_results = {
        n: json.loads((out / f"{n}.json").read_text())
        for n in ("material", "translation")
        if (out / f"{n}.json").exists()
    }
    write_docs(all_results, Path(args.docs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
