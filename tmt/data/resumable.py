"""What every build directory shares: atomic writes, a manifest that a resumed build must
match, a loop that skips finished items, and the split file."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from tmt.errors import InputError

Progress = Callable[[int, int, dict, bool], None]


def write_png(path: Path, image: np.ndarray) -> None:
    """Write atomically, so an interrupted build never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp.png")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGBA2BGRA if image.shape[2] == 4 else cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(tmp), image):
        raise OSError(f"could not write {path}")
    os.replace(tmp, path)


def write_json(path: Path, data: object) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, path)


def open_build(out: Path, manifest: dict, what: str = "a build") -> None:
    """Create ``out`` with its manifest, or check that the one there has the same settings."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "manifest.json"
    if path.exists():
        existing = json.loads(path.read_text())
        if existing != manifest:
            raise InputError(
                str(path), "data_build_mismatch",
                f"the directory holds {what} with other settings ({existing.get('config')}); use another --out",
            )
    else:
        write_json(path, manifest)


def run_items(
    count: int,
    done_record: Callable[[int], Path],
    is_complete: Callable[[Path], bool],
    build: Callable[[int], dict],
    progress: Progress | None,
) -> tuple[list[dict], int, float]:
    """Build items 0..count-1, keeping those already complete; returns (records, built, seconds)."""
    records, built, started = [], 0, time.perf_counter()
    for index in range(count):
        done_path = done_record(index)
        skipped = is_complete(done_path)
        if skipped:
            record = json.loads(done_path.read_text())
        else:
            record = build(index)
            built += 1
        records.append(record)
        if progress:
            progress(index + 1, count, record, skipped)
    return records, built, time.perf_counter() - started


def write_split(out: Path, records: list[dict], key: str) -> dict:
    split = {name: [r[key] for r in records if r["split"] == name] for name in ("train", "test")}
    write_json(out / "split.json", split)
    return split
