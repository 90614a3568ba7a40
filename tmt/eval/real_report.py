"""The real-photo results: pooled figures, ``results.json["real"]``, the "Real photos" section of
``results.md`` and its gallery (``results/real_gallery.png``)."""

from __future__ import annotations

import json
from itertools import groupby
from pathlib import Path

import numpy as np

from tmt.eval.groups import GROUPS
from tmt.eval.real import Transfer
from tmt.labels import CATEGORIES
from tmt.materials import CATEGORIES as MATERIALS

HEADING = "## Real photos"
GALLERY = "real_gallery.png"
GALLERY_LIKE = "real_gallery_like.png"
LIKE_HEADING = "### Onto shapes like the photographed object"
GALLERY_ROWS = 48


def _row(groups: list[dict]) -> dict:
    right = sum(bool(g["right"]) for g in groups)
    errors = [g["ciede2000"] for g in groups if g["ciede2000"] is not None]
    library = [g["ciede2000_library"] for g in groups if g.get("ciede2000_library") is not None]
    return {
        "groups": len(groups),
        "right": right,
        "right_pct": round(100 * right / len(groups), 1) if groups else None,
        "ciede2000_mean": round(float(np.mean(errors)), 2) if errors else None,
        "colour_groups": len(errors),
        # the same materials in the library's own colours (no colour match)
        "ciede2000_library_mean": round(float(np.mean(library)), 2) if library else None,
    }


def summarise_real(records: list[dict], meta: dict) -> dict:
    """Pool the transfers' group outcomes: overall, per category, group and label material; confusion."""
    scored = [(r["category"], g) for r in records for g in r["groups"]]

    def by(key, names) -> dict:
        return {
            n: _row([g for c, g in scored if key(c, g) == n])
            for n in names
            if any(key(c, g) == n for c, g in scored)
        }

    predicted = [*MATERIALS, *(["none"] if any(g["predicted"] is None for _, g in scored) else [])]
    confusion = {
        label: {
            p: sum((g["predicted"] or "none") == p for _, g in scored if g["label"] == label)
            for p in predicted
        }
        for label in MATERIALS
        if any(g["label"] == label for _, g in scored)
    }
    return {
        "meta": meta,
        "overall": _row([g for _, g in scored]),
        "transferred": _row(
            [g for r in records if "error" not in r for g in r["groups"]]
        ),  # refusals left out
        "by_category": by(lambda c, g: c, CATEGORIES),
        "by_group": by(lambda c, g: g["group"], [g for c in CATEGORIES for g in GROUPS[c]]),
        "by_material": by(lambda c, g: g["label"], MATERIALS),
        "confusion": confusion,
        "refused": {r["image"]: r["error"] for r in records if "error" in r},
        "transfers": records,
    }


def _cells(row: dict) -> str:
    pct = "-" if row["right_pct"] is None else f"{row['right_pct']:.1f}%"
    colour = "-" if row["ciede2000_mean"] is None else f"{row['ciede2000_mean']:.1f}"
    library = "-" if row.get("ciede2000_library_mean") is None else f"{row['ciede2000_library_mean']:.1f}"
    return f"{row['groups']} | {pct} | {colour} | {library} | {row['colour_groups']}"


def models_differing(real_models: dict, tables_models: dict) -> dict[str, tuple[str, str]]:
    """name -> (the real set's sha, the tables' sha) for the models the two measurements share but not
    in the same version: the tables above were measured with the older ones."""
    return {n: (sha, tables_models[n]) for n, sha in sorted(real_models.items()) if n in tables_models and tables_models[n] != sha}


def section(real: dict, tables_models: dict | None = None) -> list[str]:
    """The "Real photos" section of ``results.md`` (markdown lines, ending with a blank line).

    tables_models : the models the synthetic tables were measured with (``results.json['meta']``);
        where a version differs from the real set's, the section says so.
    """
    m = real["meta"]
    differing = models_differing(m.get("models", {}), tables_models or {})
    lines = [
        HEADING,
        "",
        (
            f"Written by `{m['command']}` on {m['date']} in {m['wall_s'] / 60:.1f} min, commit `{m['commit'][:12]}`"
            f"{' (with uncommitted changes)' if m['dirty'] else ''}: {m['images']} images of {m['entries']} entries "
            f"in `{m['manifest']}`"
            + (f" (entries without an image yet: {len(m['skipped'])})" if m["skipped"] else "")
            + f", each transferred by the pipeline onto {m['shapes_per_photo']} generated shapes of its category "
            f"(held-out seeds {m['seed_pool'][0]}-{m['seed_pool'][1]}: the ones with most of the photo's labelled "
            "part groups). A part group labelled on the photo and present in the shape is right when the library "
            "category of the materials chosen for its parts (weighted by their pixels in the semantic projection) "
            "is the label's. Colour error: CIEDE2000 between the mean CIE Lab of the photo and of the result "
            "rendered from the estimated camera, over the group's pixels in the projection inside the photo's "
            "object mask; the result's materials are tinted to the photo's colour where the photo segmentation "
            "(else P̂_s) puts their labels (`services.colour_match`), and the library colours' column is the same materials untinted."
        ),
        "",
        *(
            [
                "Measured with other versions of these models than the tables above (sha256, first 12; the tables' in "
                "brackets): "
                + ", ".join(f"`{n}` `{new[:12]}` (`{old[:12]}`)" for n, (new, old) in differing.items())
                + ".",
                "",
            ]
            if differing
            else []
        ),
        *(
            [
                f"Refused by the pipeline ({len(real['refused'])} images; their groups count as wrong): "
                + ", ".join(f"`{image}` ({code})" for image, code in real["refused"].items())
                + ".",
                "",
            ]
            if real["refused"]
            else []
        ),
        *_table(real, refused_row=True),
        (
            "Per row: the photo (framed, as the networks see it) | the result on each shape from the photo's view | "
            "each group's label and the predicted category per shape (with CIEDE2000). Every photo, and the first "
            "render of each asset."
        ),
        "",
        f"![Real photos](results/{GALLERY})",
        "",
    ]
    if "like" in real:
        lines += like_section(real["like"])
    return lines


def _table(real: dict, refused_row: bool = False) -> list[str]:
    """Pooled rows and the confusion matrix of one protocol's figures."""
    columns = list(next(iter(real["confusion"].values()), {}))
    return [
        "| | part groups | right | mean CIEDE2000 | library colours: CIEDE2000 | groups with colour |",
        "|---|---|---|---|---|---|",
        f"| **all** | {_cells(real['overall'])} |",
        *([f"| all but the refused photos | {_cells(real['transferred'])} |"] if refused_row else []),
        *[f"| {name} | {_cells(row)} |" for name, row in real["by_category"].items()],
        *[f"| {name} | {_cells(row)} |" for name, row in real["by_group"].items()],
        *[f"| labelled {name} | {_cells(row)} |" for name, row in real["by_material"].items()],
        "",
        "Confusion (rows: the label's material; columns: predicted):",
        "",
        "| label | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
        *[
            f"| {label} | " + " | ".join(str(row[c]) for c in columns) + " |"
            for label, row in real["confusion"].items()
        ],
        "",
    ]


def like_section(like: dict) -> list[str]:
    """The second protocol: each image on held-out shapes of the families its entry names as look-alikes."""
    images = len({(r["entry"], r["image"]) for r in like["transfers"]})
    return [
        LIKE_HEADING,
        "",
        (
            f"The same {images} images, each on {like['meta']['shapes_per_photo']} held-out generated shapes of the "
            "families its manifest entry names under `like` (a sofa photo on generated sofas and armchairs, a "
            "wooden kitchen chair on spindle-back chairs): the shapes a user with that photo would dress. Scored "
            "as above:"
        ),
        "",
        *_table(like),
        f"![Real photos on look-alike shapes](results/{GALLERY_LIKE})",
        "",
    ]


def replace_section(text: str, lines: list[str]) -> str:
    """``text`` with its "Real photos" section (to the next ``## `` heading) replaced, else appended."""
    old = text.splitlines()
    if HEADING in old:
        start = old.index(HEADING)
        end = next((i for i in range(start + 1, len(old)) if old[i].startswith("## ")), len(old))
        new = old[:start] + lines + old[end:]
    else:
        new = old + ([""] if old and old[-1] else []) + lines
    return "\n".join(new).rstrip("\n") + "\n"


def gallery_rows(transfers: list[Transfer]) -> list[list[Transfer]]:
    """The gallery's rows, one per image: every photo, but only the first render of each asset, since an
    asset's five renders would push the assets after it out of the gallery's GALLERY_ROWS."""
    # One row per image: its transfers are consecutive.
    rows = [list(row) for _, row in groupby(transfers, key=lambda t: (t.record["image"], t.record["entry"]))]
    shown_assets: set[int] = set()
    kept = []
    for row in rows:
        record = row[0].record
        if record["kind"] == "asset":
            if record["entry"] in shown_assets:
                continue
            shown_assets.add(record["entry"])
        kept.append(row)
    return kept[:GALLERY_ROWS]


def gallery(transfers: list[Transfer], path: Path, shapes_per_photo: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = gallery_rows(transfers) or [[]]
    cols = 1 + shapes_per_photo + 1  # photo | results | text
    fig, axes = plt.subplots(
        len(rows),
        cols,
        figsize=(1.8 * (cols + 1.6), 1.9 * len(rows)),
        squeeze=False,
        gridspec_kw={"width_ratios": [1] * (cols - 1) + [2.6]},
    )
    for i, row in enumerate(rows):
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
        axes[i, -1].axis("off")
        if not row:
            continue
        axes[i, 0].imshow(row[0].photo)
        axes[i, 0].set_ylabel(f"{row[0].record['object'][:30]}\n{row[0].record['category']}", fontsize=6)
        for j, t in enumerate(row):
            if t.result is not None:
                axes[i, 1 + j].imshow(t.result)
            refused = f"\nrefused: {t.record['error']}" if "error" in t.record else ""
            axes[i, 1 + j].set_xlabel(
                f"{t.record['shape_family']} {t.record['shape_seed']}{refused}", fontsize=6
            )
        text = axes[i, -1]
        text.text(
            0, 0.5, _group_text(row), fontsize=6.5, va="center", family="monospace", transform=text.transAxes
        )
    axes[0, 0].set_title("photo", fontsize=8)
    for j in range(shapes_per_photo):
        axes[0, 1 + j].set_title(f"result {j + 1}", fontsize=8)
    axes[0, -1].set_title("group: label -> predicted per result (CIEDE2000)", fontsize=8, loc="left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _group_text(row: list[Transfer]) -> str:
    lines = []
    for group in dict.fromkeys(g["group"] for t in row for g in t.record["groups"]):
        outcomes = [next((g for g in t.record["groups"] if g["group"] == group), None) for t in row]
        label = next(g for g in outcomes if g)["label"]
        preds = " ".join(
            "-"
            if g is None
            else f"{g['predicted'] or 'none'} {'✓' if g['right'] else '✗'}"
            + ("" if g["ciede2000"] is None else f"({g['ciede2000']:.0f})")
            for g in outcomes
        )
        lines.append(f"{group:14s} {label:7s} -> {preds}")
    return "\n".join(lines) or "(no labelled group in the shapes)"


def save_real(docs_dir: Path, real: dict) -> None:
    """Replace ``real`` in ``results.json`` (keeping the rest) and the section in ``results.md``."""
    docs_dir.mkdir(parents=True, exist_ok=True)
    json_path, md_path = docs_dir / "results.json", docs_dir / "results.md"
    figures = json.loads(json_path.read_text()) if json_path.exists() else {}
    figures["real"] = real
    json_path.write_text(json.dumps(figures, indent=2) + "\n")
    text = md_path.read_text() if md_path.exists() else "# Results\n"
    md_path.write_text(replace_section(text, section(real, figures.get("meta", {}).get("models"))))


def saved_real(docs_dir: Path) -> dict | None:
    """The real-photo figures an earlier ``tmt eval --real`` saved in ``results.json``, if any."""
    path = docs_dir / "results.json"
    try:
        return json.loads(path.read_text()).get("real")
    except (OSError, ValueError, AttributeError):
        return None
