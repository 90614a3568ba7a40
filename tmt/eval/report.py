"""Pool the per-pair results into the tables, and write ``docs/results.json``, ``docs/results.md``,
the plots and the gallery."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tmt.eval.benchmark import GROUPS
from tmt.eval.floors import FLOORS
from tmt.eval.metrics import embeddings, frechet_distance, summarise
from tmt.eval.real_report import saved_real, section
from tmt.eval.run import METHODS, TABLE1, TABLE2, PairResult

PAPER = {
    "table1": {
        "setting1": (57.53, 81.89, 7.69),
        "setting2": (61.56, 84.30, 6.38),
        "setting3": (71.62, 86.49, 4.66),
    },
    "table2": {
        "exemplar_pair": {"before": (64.87, 85.26, 8.31), "finetuned_lc": (79.17, 90.41, 5.24)},
        "projection_pair": {
            "before": (10.26, 43.83, 16.88),
            "finetuned": (24.18, 59.71, 12.10),
            "finetuned_lc": (26.95, 62.32, 11.17),
        },
    },
    "user_study": {"photoshape": (19.3, 70.7), "photoshape_plus": (21.3, 62.7)},  # (baseline %, ours %)
    "fid": {"photoshape": 58.66, "photoshape_plus": 58.16, "ours": 57.33},
}
NAMES = {
    "ours": "ours",
    "ours_library_colours": "ours, library colours (no colour match)",
    "photoshape": "PhotoShape-style",
    "photoshape_plus": "PhotoShape+",
    "photoshape_plus_pretrained": "PhotoShape+, our pretrained segmenter",
    "setting1": "Setting 1 (L_cat + L_mat)",
    "setting2": "Setting 2 (+ L_dis)",
    "setting3": "Setting 3 (metric, then 2)",
    "setting3_256": "Setting 3 at the 256 px frame (renders at 256, backbone at 224)",
    "before": "before fine-tuning",
    "finetuned": "fine-tuned, no L_c",
    "finetuned_lc": "fine-tuned with L_c",
    "colour_nn": "floor: nearest colour (Lab mean, std)",
    "most_common": "floor: most common category",
}
TIE_L2 = 0.5  # L2-Lab differences below this count as "not sure" in the preference analogue


def _pool(results: list[PairResult], get, mean_offdiag: float) -> dict:
    return summarise([s for s in (get(r) for r in results) if s is not None], mean_offdiag)


def tables(results: list[PairResult], mean_offdiag: float, feature_model) -> dict:
    out: dict = {"table1": {}, "table2": {}, "table3": {}, "robustness": {}, "by_category": {}}
    for setting in (*TABLE1, *FLOORS):
        out["table1"][setting] = _pool(results, lambda r, s=setting: r.table1.get(s), mean_offdiag)
    for pair, rows in TABLE2.items():
        out["table2"][pair] = {
            row: _pool(results, lambda r, p=pair, w=row: r.table2[p].get(w), mean_offdiag) for row in rows
        }
    methods = [m for m in METHODS if any(m in r.scores for r in results)]
    for group in (*GROUPS, "all"):
        chosen = [r for r in results if group in ("all", r.record["group"])]
        out["table3"][group] = {}
        for m in methods:
            row = _pool(chosen, lambda r, m=m: r.scores.get(m), mean_offdiag)
            row["image_l2_lab"] = round(float(np.mean([r.image_l2[m] for r in chosen if m in r.image_l2])), 2)
            out["table3"][group][m] = row
    truth_features = embeddings(
        feature_model, [r.renders["truth"] for r in results], [r.mask for r in results]
    )
    out["fid"] = {
        m: round(
            frechet_distance(
                embeddings(feature_model, [r.renders[m] for r in results], [r.mask for r in results]),
                truth_features,
            ),
            3,
        )
        for m in methods
    }
    out["preference"] = {}
    for baseline in methods[1:]:
        diff = np.array([r.image_l2[baseline] - r.image_l2["ours"] for r in results])
        out["preference"][baseline] = {
            "ours_closer_pct": round(100 * float((diff > TIE_L2).mean()), 1),
            "baseline_closer_pct": round(100 * float((diff < -TIE_L2).mean()), 1),
            "not_sure_pct": round(100 * float((np.abs(diff) <= TIE_L2).mean()), 1),
        }
    robust = [r for r in results if r.robustness]
    for variant in ("original", "mirrored", "unseen_light"):
        out["robustness"][variant] = _pool(robust, lambda r, v=variant: r.robustness.get(v), mean_offdiag)
    for subgroup, key in (
        ("exemplar_lacks_parts", "exemplar_lacks"),
        ("exemplar_has_extra_parts", "shape_lacks"),
    ):
        out["robustness"][subgroup] = _pool(
            [r for r in results if key in r.record], lambda r: r.scores["ours"], mean_offdiag
        )
    out["robustness"]["pairs"] = len(robust)
    for category in sorted({r.record["category"] for r in results}):
        chosen = [r for r in results if r.record["category"] == category]
        out["by_category"][category] = {
            m: _pool(chosen, lambda r, m=m: r.scores.get(m), mean_offdiag) for m in methods
        }
    return out


def why_it_fails(r: PairResult) -> str:
    """One sentence on the likeliest cause, from the pair's diagnostics."""
    d, rec = r.diagnostics, r.record
    if abs(d["azimuth_error_deg"]) > 45:
        kind = "mirrored" if d["mirrored"] else "wrong"
        return (
            f"the pose is {kind} (azimuth off by {abs(d['azimuth_error_deg']):.0f}°), so the projection's parts "
            "face other parts of the photo and the translation carries colours onto the wrong parts"
        )
    if d["translated_seg_accuracy"] is not None and d["translated_seg_accuracy"] < 0.35:
        return (
            f"the translated segmentation P̂_s labels only {100 * d['translated_seg_accuracy']:.0f}% of the photo's "
            "pixels correctly, so parts take their materials from other parts' regions"
        )
    if rec["group"] != "same_family" and d["matched_parts"] < d["parts"] / 2:
        return (
            f"only {d['matched_parts']} of the shape's {d['parts']} parts have a counterpart in the exemplar "
            f"({rec['exemplar']['family']} -> {rec['target']['family']}), and the correspondence is weakest there"
        )
    return "the regions are right but the material network picks a material of another category for them"


def git_state() -> dict:
    """The commit the figures were measured at, and whether tracked files had changes."""
    import subprocess

    def git(*args) -> str:
        return subprocess.run(
            ["git", *args], check=False, capture_output=True, text=True, cwd=Path(__file__).parents[2]
        ).stdout.strip()

    return {
        "commit": git("rev-parse", "HEAD"),
        "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    }


def _fmt(row: dict | None, paper=None) -> str:
    if not row or row.get("mat_acc") is None:
        return "not available | | | |" + (" |" if paper else "")
    cells = f"{row['mat_acc']:.2f} | {row['cat_acc']:.2f} | {row['mat_dis']:.2f} | {row['mat_dis_norm']:.3f} | {row['parts']}"
    if paper:
        cells += f" | {paper[0]:.2f} / {paper[1]:.2f} / {paper[2]:.2f}"
    elif paper is not None:
        cells += " | -"
    return cells


def write_markdown(path: Path, figures: dict, failures: list[dict]) -> None:
    m = figures["meta"]
    lines = [
        "# Results: the paper's evaluation on our held-out benchmark",
        "",
        (
            f"Written by `{m['command']}` in {m['wall_s'] / 60:.1f} min on this machine (2 CPU cores), "
            f"commit `{m['commit'][:12]}`{' (with uncommitted changes)' if m['dirty'] else ''}, {m['date']}. "
            f"{m['pairs']} pairs ({m['pairs_per_group']} per category and group, seed {m['seed']}, "
            f"exemplar photos {m.get('photo_size', 256)} px); "
            "every shape is from the held-out half of the seed range, in no training set. "
            "Figures: `docs/results.json`. Models measured (sha256, first 12):"
        ),
        "",
        *[f"- `{name}`: `{sha[:12]}`" for name, sha in sorted(m["models"].items())],
        "",
        *(
            [
                "Not available (their rows are blank): "
                + "; ".join(f"`{k}`: {v}" for k, v in m["missing"].items()),
                "",
            ]
            if m["missing"]
            else []
        ),
        (
            "Mat-acc and Cat-acc in %, Mat-dis the mean perceptual distance D between the assigned and the true material; "
            f"'norm.' divides it by the mean off-diagonal D ({figures['mean_offdiag_D']:.2f}), where a random pick scores about 1. "
            "The paper's D has another scale (its 600 materials, its renders): compare the normalised column, "
            "and accuracies directly. Predictions use the pipeline's rule (material head x category head)."
        ),
        "",
        "## Table 1: material prediction on synthetic pairs",
        "",
        "The exemplar photos with their true part regions; the truth is each part's own material.",
        "",
        "| network | Mat-acc | Cat-acc | Mat-dis | norm. | parts | paper (Mat-acc / Cat-acc / Mat-dis) |",
        "|---|---|---|---|---|---|---|",
        *[
            f"| {NAMES[s]} | {_fmt(figures['table1'][s], PAPER['table1'].get(s, ()))} |"
            for s in figures["table1"]
        ],
        "",
        "![Table 1](results/table1.png)",
        "",
        "## Table 2: translated pairs, before and after fine-tuning",
        "",
        (
            "(P_c, P̂_s): superpixels of the photo intersected with the translated segmentation, the truth the "
            "dominant true material of each region. (Ô_c, O_s): the translated colour with the projection's parts, "
            "the truth the exemplar's material for the matching label (else the matching material group's). The "
            "fine-tuned predictors are the Setting 3 head at the 256 px frame (`runs/material`) fine-tuned on "
            "translated training pairs (`tmt train material-pairs`); 'before' is the shipped head, read at the 512 px "
            "frame. The pipeline reads the projection predictor with L_c and, for the photo's regions, the shipped "
            "Setting 3 head (docs/ablations.md)."
        ),
        "",
        "| pair | predictor | Mat-acc | Cat-acc | Mat-dis | norm. | regions | paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for pair, rows in TABLE2.items():
        for row in rows:
            lines.append(
                f"| {pair} | {NAMES[row]} | {_fmt(figures['table2'][pair][row], PAPER['table2'][pair].get(row, ()))} |"
            )
    lines += ["", "![Table 2](results/table2.png)", "", "## Table 3: against the baselines, per group", ""]
    lines += [
        (
            "End to end: photo separation, pose, projection, then each method's matching of photo regions to parts "
            "and our material network. Part metrics over the parts whose label the exemplar has; L2-Lab over the "
            "object's pixels between the result and the ground-truth transfer, both rendered from the exemplar's view."
        ),
        "",
        "| group | method | Mat-acc | Cat-acc | Mat-dis | norm. | parts | L2-Lab |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for group, rows in figures["table3"].items():
        for method, row in rows.items():
            lines.append(f"| {group} | {NAMES[method]} | {_fmt(row)} | {row['image_l2_lab']:.2f} |")
    lines += [
        "",
        "FID-style distance to the ground-truth transfers (Fréchet distance of our material network's 128-D "
        "embeddings of the whole-object renders; lower is closer): "
        + ", ".join(f"{NAMES[k]} {v:.3f}" for k, v in figures["fid"].items())
        + f". The paper (Inception FID to the photos): {PAPER['fid']['photoshape']} / {PAPER['fid']['photoshape_plus']} / {PAPER['fid']['ours']}.",
        "",
        (
            f"In place of the user study, which result is closer to the ground truth in L2-Lab (a difference under {TIE_L2} "
            "counts as not sure):"
        ),
        "",
        "| against | ours closer | baseline closer | not sure | paper's votes (ours / baseline) |",
        "|---|---|---|---|---|",
        *[
            f"| {NAMES[b]} | {p['ours_closer_pct']}% | {p['baseline_closer_pct']}% | {p['not_sure_pct']}% | "
            + (f"{PAPER['user_study'][b][1]}% / {PAPER['user_study'][b][0]}% |" if b in PAPER["user_study"] else "- |")
            for b, p in figures["preference"].items()
        ],
        "",
        "By category (all groups; Mat-acc / Cat-acc / normalised Mat-dis):",
        "",
        "| category | " + " | ".join(NAMES[m] for m in figures["table3"]["all"]) + " |",
        "|---|" + "---|" * len(figures["table3"]["all"]),
        *[
            f"| {category} | "
            + " | ".join(
                f"{row['mat_acc']:.1f} / {row['cat_acc']:.1f} / {row['mat_dis_norm']:.3f}"
                if row["parts"]
                else "-"
                for row in rows.values()
            )
            + " |"
            for category, rows in figures["by_category"].items()
        ],
        "",
        "![Table 3](results/table3.png)",
        "",
        "## Robustness",
        "",
        (
            f"Our method on {figures['robustness']['pairs']} pairs with the photo as rendered, mirrored left-right, "
            "and lit by a rig unlike any in training (one saturated teal light from low behind, almost no ambient); "
            "and on the different-parts group split by which side lacks parts."
        ),
        "",
        "| condition | Mat-acc | Cat-acc | Mat-dis | norm. | parts |",
        "|---|---|---|---|---|---|",
        *[
            f"| {k} | {_fmt(figures['robustness'][k])} |"
            for k in (
                "original",
                "mirrored",
                "unseen_light",
                "exemplar_lacks_parts",
                "exemplar_has_extra_parts",
            )
        ],
        "",
        "![Robustness](results/robustness.png)",
        "",
        "## Gallery",
        "",
        (
            "Per row: exemplar photo (framed) | semantic projection O_s | translated segmentation P̂_s | translated "
            "colour Ô_c | our result | ground-truth transfer (both from the exemplar's view). The first rows are "
            "one pair per category and group; the last rows are the worst results by L2-Lab."
        ),
        "",
        "![Gallery](results/gallery.png)",
        "",
        "Worst cases and why they fail:",
        "",
        *[f"- `{f['pair_id']}` (L2-Lab {f['image_l2_lab']:.1f}): {f['why']}." for f in failures],
        "",
        *(section(figures["real"], m["models"]) if figures.get("real") else []),
    ]
    path.write_text("\n".join(lines))


def plots(figures: dict, out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)

    def bars(ax, labels, series: dict[str, list], ylabel: str, title: str):
        x = np.arange(len(labels))
        width = 0.8 / max(len(series), 1)
        for i, (name, values) in enumerate(series.items()):
            ax.bar(x + i * width, [v if v is not None else 0 for v in values], width, label=name)
        ax.set_xticks(x + width * (len(series) - 1) / 2, labels, fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)

    t1 = figures["table1"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, key, idx, label in ((axes[0], "mat_acc", 0, "Mat-acc %"), (axes[1], "cat_acc", 1, "Cat-acc %")):
        bars(
            ax,
            [f"S{i}" for i in (1, 2, 3)],
            {"ours": [t1[s][key] for s in PAPER["table1"]], "paper": [PAPER["table1"][s][idx] for s in PAPER["table1"]]},
            label,
            f"Table 1: {label}",
        )
    fig.tight_layout()
    fig.savefig(out_dir / "table1.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, pair in zip(axes, TABLE2):
        rows = list(TABLE2[pair])
        bars(
            ax,
            [NAMES[r].replace("fine-tuned", "FT") for r in rows],
            {
                "Cat-acc ours": [figures["table2"][pair][r]["cat_acc"] for r in rows],
                "Cat-acc paper": [PAPER["table2"][pair].get(r, (None, None))[1] for r in rows],
            },
            "%",
            f"Table 2: {pair}",
        )
    fig.tight_layout()
    fig.savefig(out_dir / "table2.png", dpi=110)
    plt.close(fig)

    t3 = figures["table3"]
    groups = [g for g in t3 if g != "all"]
    methods = list(t3["all"])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    bars(
        axes[0],
        groups,
        {NAMES[m]: [t3[g][m]["mat_acc"] for g in groups] for m in methods},
        "Mat-acc %",
        "Mat-acc by group",
    )
    bars(
        axes[1],
        groups,
        {NAMES[m]: [t3[g][m]["cat_acc"] for g in groups] for m in methods},
        "Cat-acc %",
        "Cat-acc by group",
    )
    bars(
        axes[2],
        groups,
        {NAMES[m]: [t3[g][m]["image_l2_lab"] for g in groups] for m in methods},
        "L2-Lab (lower is better)",
        "Image error by group",
    )
    fig.tight_layout()
    fig.savefig(out_dir / "table3.png", dpi=110)
    plt.close(fig)

    rb = figures["robustness"]
    keys = ["original", "mirrored", "unseen_light", "exemplar_lacks_parts", "exemplar_has_extra_parts"]
    fig, ax = plt.subplots(figsize=(8, 3.2))
    bars(
        ax,
        [k.replace("_", "\n") for k in keys],
        {"Cat-acc": [rb[k]["cat_acc"] for k in keys], "Mat-acc": [rb[k]["mat_acc"] for k in keys]},
        "%",
        "Robustness (ours)",
    )
    fig.tight_layout()
    fig.savefig(out_dir / "robustness.png", dpi=110)
    plt.close(fig)


def gallery(rows: list[PairResult], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tmt.render.palette import colorize_labels

    titles = ("exemplar", "O_s", "P̂_s", "Ô_c", "ours", "ground truth")
    fig, axes = plt.subplots(len(rows), 6, figsize=(9, 1.6 * len(rows)), squeeze=False)
    for i, r in enumerate(rows):
        images = (
            r.panels["exemplar"],
            colorize_labels(r.panels["projection"]),
            colorize_labels(r.panels["translated_seg"]),
            r.panels["translated_color"],
            r.renders["ours"],
            r.renders["truth"],
        )
        for j, image in enumerate(images):
            ax = axes[i, j]
            ax.imshow(image)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(titles[j], fontsize=9)
        axes[i, 0].set_ylabel(f"{r.record['pair_id']}\nL2 {r.image_l2['ours']:.1f}", fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_all(
    results: list[PairResult], meta: dict, mean_offdiag: float, feature_model, docs_dir: Path
) -> dict:
    figures = {"meta": {**meta, **git_state()}, "mean_offdiag_D": round(mean_offdiag, 3)}
    figures.update(tables(results, mean_offdiag, feature_model))
    worst = sorted(results, key=lambda r: -r.image_l2["ours"])[:6]
    failures = [
        {
            "pair_id": r.record["pair_id"],
            "image_l2_lab": round(r.image_l2["ours"], 2),
            "why": why_it_fails(r),
            **r.diagnostics,
        }
        for r in worst
    ]
    figures["failures"] = failures
    seen, shown = set(), []
    for r in results:  # one pair per category and group, then the three worst
        key = (r.record["category"], r.record["group"])
        if key not in seen:
            seen.add(key)
            shown.append(r)
    shown = shown[:9] + [r for r in worst if r not in shown][:3]
    real = saved_real(docs_dir)  # ``tmt eval --real``'s figures stay, with their section
    if real:
        figures["real"] = real
    docs_dir.mkdir(parents=True, exist_ok=True)
    assets = docs_dir / "results"
    plots(figures, assets)
    gallery(shown, assets / "gallery.png")
    (docs_dir / "results.json").write_text(json.dumps(figures, indent=2) + "\n")
    write_markdown(docs_dir / "results.md", figures, failures[:3])
    return figures
