"""The ablation networks that are not committed (60 MB budget): exported from their training runs.

Table 1 compares the material head trained with Settings 1, 2 and 3; only Setting 3 ships (``models/material.onnx``,
and at the 256 px frame ``models/material_256.onnx``). Settings 1 and 2 come from ``runs/material-hr/`` (``make
models-material``), exported here into ``out/eval/variants/``; without their checkpoints (or torch) their rows
read "not available". Table 2's predictors fine-tuned on translated pairs come from ``tmt train material-pairs``
(``runs/material-pairs/``) the same way, but for the projection predictor fine-tuned with L_c, which the pipeline
reads (``models/material_projection.onnx``).
"""

from __future__ import annotations

from pathlib import Path

# stem -> (its checkpoint, the `tmt train material` run whose descriptors and colours it reads), under runs/
VARIANT_RUNS = {
    "material_setting1": ("material-hr/setting1/model.pt", "material-hr"),
    "material_setting2": ("material-hr/setting2/model.pt", "material-hr"),
    "material_exemplar_nolc": ("material-pairs/exemplar_nolc/model.pt", "material"),
    "material_exemplar": ("material-pairs/exemplar/model.pt", "material"),
    "material_projection_nolc": ("material-pairs/projection_nolc/model.pt", "material"),
}  # committed, so measured as shipped: material_projection (with L_c), the pipeline's projection predictor, and
# material_256 (Setting 3 at the 256 px frame, runs/material's head), which the pipeline reads beside material;
# a retrained copy exported under the same name would stand in for the shipped file in every row that reads it


def export_variants(runs_dir: Path, out_dir: Path, log=print) -> tuple[dict[str, Path], dict[str, str]]:
    """Returns (stem -> ONNX path for the available variants, stem -> why for the missing ones)."""
    found, missing = {}, {}
    for stem, (rel, run) in VARIANT_RUNS.items():
        checkpoint, onnx_path = runs_dir / rel, out_dir / f"{stem}.onnx"
        if not checkpoint.exists():
            missing[stem] = f"no checkpoint {checkpoint}"
            continue
        if onnx_path.exists() and onnx_path.stat().st_mtime >= checkpoint.stat().st_mtime:
            found[stem] = onnx_path
            continue
        try:
            from training.material.head_export import export_head
        except ImportError as err:  # torch is in the train extra only
            missing[stem] = f"cannot export {checkpoint}: {err}"
            continue
        log(f"exporting {checkpoint} -> {onnx_path}")
        # The variants share the committed backbone (services.predict.backbone_for finds it in models/).
        export_head(checkpoint, onnx_path, run_dir=runs_dir / run, copy_backbone=False)
        found[stem] = onnx_path
    return found, missing
