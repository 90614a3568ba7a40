"""Fixtures shared by the photo and object-mask tests."""

from __future__ import annotations

import json

import cv2
import pytest


@pytest.fixture(scope="module")
def views(tmp_path_factory, library):
    """(rgb or rgba, true mask, background kind) for 12 rendered views."""
    from tmt.data.build import BuildConfig, build_dataset

    out = tmp_path_factory.mktemp("photos")
    build_dataset(BuildConfig("chair", shapes=4, views=3, seed=5, size=256), out, library=library)
    result = []
    for color in sorted(out.glob("*/*_color.png")):
        stem = color.name[:2]
        image = cv2.imread(str(color), cv2.IMREAD_UNCHANGED)
        mask = cv2.imread(str(color.with_name(f"{stem}_mask.png")), cv2.IMREAD_GRAYSCALE) > 127
        kind = json.loads(color.with_name(f"{stem}_camera.json").read_text())["background"]
        code = cv2.COLOR_BGRA2RGBA if image.shape[2] == 4 else cv2.COLOR_BGR2RGB
        result.append((cv2.cvtColor(image, code), mask, kind))
    return result
