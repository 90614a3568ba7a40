"""The web page in headless Chromium, from upload to the rendered result (tests/web/drive_page.mjs)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
from PIL import Image

from tests.conftest import REPO, default_materials, validate_gltf

CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")


def test_page_from_upload_to_rendered_result(stack, tmp_path):
    assert os.path.exists(CHROMIUM), "chromium is not installed (scripts/setup-system.sh installs it)"
    assert (REPO / "node_modules" / "playwright-core").is_dir(), "run npm ci (make setup)"
    proc = subprocess.run(
        ["node", str(REPO / "tests" / "web" / "drive_page.mjs"), stack.url, "key-w", str(tmp_path)],
        check=False,
        capture_output=True,
        text=True,
        timeout=150,
        env={**os.environ, "CHROMIUM": CHROMIUM},
    )
    assert proc.stdout.strip(), proc.stderr
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    if os.environ.get("TMT_KEEP_STACK"):
        shutil.copytree(tmp_path, stack.root / "web", dirs_exist_ok=True)
    assert "exception" not in found, found
    assert found["modelViewerDefined"] and not found["external"], found  # model-viewer from the app, no CDN
    assert "API key" in found["noKeyError"]
    assert "photo_unsupported_type" in found["badUploadError"] and "text/plain" in found["badUploadError"]
    assert found["finalState"] == "done" and not found["error"], found
    assert any("running" in t for t in found["statusTexts"]), found["statusTexts"]
    assert found["viewer"]["loaded"] and found["viewer"]["src"] == "blob:", found["viewer"]
    assert found["partRows"] == 8 and "leg" in found["firstPart"]
    # Each part says how far its colour is from the photo's, or that it is not in view.
    assert len(found["colourErrors"]) == 8
    assert all(t == "not in view" or float(t) >= 0 for t in found["colourErrors"])
    assert any(t != "not in view" for t in found["colourErrors"])
    assert len(found["previews"]) >= 4 and all(p["w"] > 0 for p in found["previews"]), found["previews"]
    # The page asked for preview_size 512: API -> worker -> PNGs at 512 px (the default, 256, is checked in
    # tests/integration/test_transfer.py).
    sizes = {p["alt"]: (p["w"], p["h"]) for p in found["previews"]}
    assert sizes["result"] == (512, 512) and sizes["comparison"] == (1024, 512), sizes
    assert found["downloadHref"].startswith("blob:")
    assert found["upSource"] == "caller"  # the page's "Up axis: +Y" reached the worker
    # The viewer drew the model: many colours, not just its flat background.
    shot = np.asarray(Image.open(tmp_path / "viewer.png").convert("RGB"))
    colours = len(np.unique(shot.reshape(-1, 3), axis=0))
    background = (shot == np.array([238, 238, 238])).all(axis=2).mean()
    assert colours > 200 and background < 0.97, (colours, background)
    _check_material_switch(found, tmp_path)
    # The only failed request is the refused upload above (415); no script errors.
    unexpected = [e for e in found["consoleErrors"] if "status of 415" not in e]
    assert not unexpected, found["consoleErrors"]


def _differs(a: np.ndarray, b: np.ndarray) -> float:
    """Share of pixels whose colour changed by more than a little."""
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 12).mean())


def _check_material_switch(found: dict, tmp_path) -> None:
    """Swatches for every chosen and alternative material; one part flipped to an alternative in the page
    changes that part's material in the viewer (and only it), a second keeps the first, "best" resets all."""
    choices = {c["part"]: c for c in found["choices"]}
    assert len(choices) == 8 and all(len(c["names"]) >= 2 for c in choices.values()), choices
    assert all(c["pressed"][0] == "true" and "true" not in c["pressed"][1:] for c in choices.values())
    n_swatches = sum(len(c["names"]) for c in choices.values())
    assert len(found["swatches"]) == n_swatches and all(s["w"] == 96 for s in found["swatches"]), found[
        "swatches"
    ]
    assert all(s["src"].startswith("/materials/") for s in found["swatches"])
    assert any("?tint=" in s["src"] for s in found["swatches"])  # in the colours the result gave them
    chosen = {part: c["names"][0] for part, c in choices.items()}
    for part, c in choices.items():
        assert f"{part}: {c['names'][1]}" in found["variants"]
    m = found["materials"]
    assert m["before"] == chosen, m["before"]
    seat, back = choices["seat_surface"]["names"][1], choices["back_surface"]["names"][1]
    assert m["seat"] == {**chosen, "seat_surface": seat}, m["seat"]
    assert m["back"] == {**chosen, "seat_surface": seat, "back_surface": back}, m["back"]
    assert m["best"] == chosen, m["best"]
    # The GLB the user downloaded after the two picks opens with them in any tool, and still validates.
    glb = (tmp_path / "chosen.glb").read_bytes()
    assert found["downloadName"] == "result.glb"
    assert default_materials(glb) == m["back"], default_materials(glb)
    report = validate_gltf(tmp_path / "chosen.glb")
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]
    assert sorted(found["pressedAfterBest"]) == sorted(f"{p}:{n}" for p, n in chosen.items())
    # And the picture changed where the seat is, then came back.
    before, seat_shot, best_shot = (
        np.asarray(Image.open(tmp_path / f"viewer-{name}.png").convert("RGB"))
        for name in ("before", "seat", "best")
    )
    changed, restored = _differs(before, seat_shot), _differs(before, best_shot)
    assert changed > 0.01 and restored < changed / 5, (changed, restored)
