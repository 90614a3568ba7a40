"""A short run of the fuzzing benchmark (``tmt bench fuzz``): the readers raise only InputError."""

from __future__ import annotations

import tempfile
from pathlib import Path

from tmt.bench.fuzz import fuzz, glb_seeds, mutate, photo_seeds, read_photo, read_shape


def test_photo_reader_raises_only_input_error():
    tally = fuzz("photo", read_photo, photo_seeds(), examples=300, seconds=30, cap_s=2.0)
    assert tally.examples >= 100 and not tally.crashes and not tally.hangs, tally.figures()
    assert len(tally.codes) >= 3  # the mutations reach several refusals, not just the magic check


def test_glb_reader_raises_only_input_error():
    with tempfile.TemporaryDirectory() as tmp:
        tally = fuzz(
            "glb",
            lambda data: read_shape(data, Path(tmp)),
            glb_seeds()[:1],
            examples=300,
            seconds=30,
            cap_s=2.0,
        )
    assert tally.examples >= 100 and not tally.crashes and not tally.hangs, tally.figures()
    assert tally.accepted > 0 and "shape_corrupt" in tally.codes


def test_mutations_change_header_fields():
    glb = glb_seeds()[0]
    assert mutate(glb, [("header", 0, 1)])[4:8] == (1).to_bytes(4, "little")  # GLB version
    png = photo_seeds()[1]
    assert mutate(png, [("header", 0, 100_000)])[16:20] == (100_000).to_bytes(4, "big")  # IHDR width
    assert mutate(png, [("truncate", 0.5)]) == png[: int(0.5 * (len(png) - 1))]
