"""``tmt bench fuzz``: the photo and GLB readers under hypothesis, on mutations of valid files.

Each example takes a valid seed file (small JPEG, PNG and WebP photos; a one-part GLB and a generated
chair) and applies a few mutations that hypothesis draws: bit flips, byte overwrites, truncation,
inserted or deleted runs, and changes to header fields (PNG IHDR and JPEG SOF sizes; GLB header
length/version, chunk lengths, numbers in the JSON). The reader must return or raise ``InputError``;
any other exception is a crash and an example over the time cap is a hang, both recorded with the
seed, the mutations and the mutated bytes' hash (``mutate(seeds[seed], ops)`` reproduces it), and the run
goes on (so the figure is a count, not the first failure). The cap is wall-clock time, so a busy machine
can turn a slow example into a hang: rerun the example alone to tell.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import signal
import struct
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tmt.errors import InputError


class _Hang(Exception):
    """The example ran past the per-example time cap."""


@dataclass
class Tally:
    """What a run found: examples, outcomes per error code, crashes and hangs (with reproducers)."""

    target: str
    examples: int = 0
    accepted: int = 0
    codes: dict[str, int] = field(default_factory=dict)
    crashes: list[dict] = field(default_factory=list)
    hangs: list[dict] = field(default_factory=list)
    slowest_s: float = 0.0
    seconds: float = 0.0

    def figures(self) -> dict:
        return {
            "examples": self.examples,
            "examples_per_s": round(self.examples / self.seconds, 1) if self.seconds else 0.0,
            "seconds": round(self.seconds, 1),
            "accepted": self.accepted,
            "refused_by_code": dict(sorted(self.codes.items())),
            "crashes": len(self.crashes),
            "hangs": len(self.hangs),
            "slowest_example_ms": round(self.slowest_s * 1000, 1),
            "crash_examples": self.crashes[:10],
            "hang_examples": self.hangs[:10],
        }


# ---------------------------------------------------------------------------------------------- seeds


def photo_seeds() -> list[bytes]:
    """Small valid photos: a dark blob on white as JPEG, PNG (with alpha) and WebP."""
    from PIL import Image

    image = np.full((48, 48, 3), 245, np.uint8)
    image[12:36, 16:32] = (90, 60, 40)
    out = []
    for fmt, mode, options in (("JPEG", "RGB", {"quality": 85}), ("PNG", "RGBA", {}), ("WEBP", "RGB", {})):
        buffer = io.BytesIO()
        Image.fromarray(image).convert(mode).save(buffer, fmt, **options)
        out.append(buffer.getvalue())
    return out


def glb_seeds() -> list[bytes]:
    """Valid GLBs: a one-part box (fast to read) and a generated chair (many parts, UVs, transforms)."""
    import trimesh

    from tmt.shapes import generate_shape
    from tmt.shapes.glb_io import shape_to_glb
    from tmt.shapes.model import Part, Shape

    box = trimesh.creation.box((0.4, 0.05, 0.4))
    part = Part("seat", "chair/chair_seat", box, transform=np.eye(4))
    small = Shape(category="chair", family="box", name="box", parts=[part])
    return [shape_to_glb(small), shape_to_glb(generate_shape("chair", seed=3))]


# ---------------------------------------------------------------------------------------------- mutations


def _header_edits(data: bytes) -> list[tuple[int, int]]:
    """(offset, byte width) of header fields worth setting to odd values in this file."""
    fields: list[tuple[int, int]] = []
    if data[:4] == b"glTF" and len(data) >= 16:
        fields += [(4, 4), (8, 4), (12, 4)]  # version, total length, JSON chunk length
        json_len = struct.unpack_from("<I", data, 12)[0]
        if 20 + json_len + 4 <= len(data):
            fields.append((20 + json_len, 4))  # BIN chunk length
    elif data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 26:
        fields += [(16, 4), (20, 4), (24, 1), (25, 1)]  # IHDR width, height, bit depth, colour type
    elif data[:3] == b"\xff\xd8\xff":
        sof = data.find(b"\xff\xc0")
        if 0 < sof < len(data) - 10:
            fields += [(sof + 5, 2), (sof + 7, 2), (sof + 9, 1)]  # height, width, components
    elif data[:4] == b"RIFF" and len(data) >= 20:
        fields += [(4, 4), (16, 4)]  # RIFF size, first chunk size
    return fields


_NUMBER = re.compile(rb"(?<=[:\[,])-?\d+(?=[,\]}])")


def _json_number_edit(data: bytes, which: int, value: int) -> bytes:
    """Replace one integer in a GLB's JSON chunk, keeping the chunk's declared length consistent."""
    if data[:4] != b"glTF" or len(data) < 20:
        return data
    json_len = struct.unpack_from("<I", data, 12)[0]
    chunk = data[20 : 20 + json_len]
    numbers = list(_NUMBER.finditer(chunk))
    if not numbers:
        return data
    m = numbers[which % len(numbers)]
    new = chunk[: m.start()] + str(value).encode() + chunk[m.end() :]
    new += b" " * (-len(new) % 4)
    rest = data[20 + json_len :]
    body = struct.pack("<II", len(new), 0x4E4F534A) + new + rest
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def mutations():
    """A hypothesis strategy of mutation lists: each applies to bytes and returns bytes."""
    from hypothesis import strategies as st

    pos = st.floats(0.0, 1.0, allow_nan=False)
    odd_ints = st.sampled_from(
        [0, 1, 2, 3, 7, 255, 256, 65535, 65536, 2**31 - 1, 2**31, 2**32 - 1]
    ) | st.integers(0, 2**32 - 1)
    flip = st.tuples(st.just("flip"), pos, st.integers(0, 7))
    overwrite = st.tuples(st.just("overwrite"), pos, st.binary(min_size=1, max_size=16))
    truncate = st.tuples(st.just("truncate"), pos)
    insert = st.tuples(st.just("insert"), pos, st.binary(min_size=1, max_size=64))
    delete = st.tuples(st.just("delete"), pos, st.integers(1, 256))
    header = st.tuples(st.just("header"), st.integers(0, 7), odd_ints)
    json_number = st.tuples(
        st.just("json_number"), st.integers(0, 10_000), st.sampled_from([-1, 0, 1, 3, 2**20, 2**31, 2**53])
    )
    return st.lists(
        st.one_of(flip, overwrite, truncate, insert, delete, header, json_number), min_size=1, max_size=4
    )


def mutate(data: bytes, ops) -> bytes:
    out = bytearray(data)
    for op in ops:
        kind = op[0]
        at = (
            int(op[1] * max(len(out) - 1, 0))
            if kind in ("flip", "overwrite", "truncate", "insert", "delete")
            else 0
        )
        if kind == "flip" and out:
            out[at] ^= 1 << op[2]
        elif kind == "overwrite":
            out[at : at + len(op[2])] = op[2]
        elif kind == "truncate":
            del out[at:]
        elif kind == "insert":
            out[at:at] = op[2]
        elif kind == "delete":
            del out[at : at + op[2]]
        elif kind == "header":
            fields = _header_edits(bytes(out))
            if fields:
                offset, width = fields[op[1] % len(fields)]
                value = op[2] % (1 << (8 * width))
                order = "little" if out[:4] in (b"glTF", b"RIFF") else "big"
                out[offset : offset + width] = value.to_bytes(width, order)
        elif kind == "json_number":
            out = bytearray(_json_number_edit(bytes(out), op[1], op[2]))
    return bytes(out)


# ---------------------------------------------------------------------------------------------- targets


def read_photo(data: bytes) -> None:
    from services.photo import load_photo

    load_photo(data, name="fuzz.jpg", max_pixels=4_000_000)


def read_shape(data: bytes, directory: Path) -> None:
    from tmt.shapes.glb_io import check_glb, read_glb

    path = directory / "fuzz.glb"
    path.write_bytes(data)
    try:
        check_glb(data, "fuzz.glb", max_faces=200_000)  # what the API runs on an upload
    except InputError:
        pass
    read_glb(path, max_faces=200_000)


def fuzz(
    target: str,
    reader: Callable[[bytes], None],
    seeds: list[bytes],
    *,
    examples: int,
    seconds: float,
    cap_s: float,
    seed: int = 0,
) -> Tally:
    """Run ``reader`` on up to ``examples`` mutations (at most ``seconds`` in all); never raises."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import strategies as st

    tally = Tally(target)
    started = time.perf_counter()

    def on_alarm(signum, frame):
        raise _Hang()

    previous = signal.signal(signal.SIGALRM, on_alarm)

    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        phases=[Phase.generate],
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.sampled_from(range(len(seeds))), mutations())
    def run(which: int, ops) -> None:
        if time.perf_counter() - started > seconds:
            return
        data = mutate(seeds[which], ops)
        tally.examples += 1
        t0 = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, cap_s)
        try:
            reader(data)
            tally.accepted += 1
        except InputError as err:
            tally.codes[err.code] = tally.codes.get(err.code, 0) + 1
        except _Hang:
            tally.hangs.append(
                {"sha256": hashlib.sha256(data).hexdigest(), "seed": which, "ops": repr(ops)[:300]}
            )
        except Exception as err:  # noqa: BLE001 - what the benchmark looks for: anything but InputError
            tally.crashes.append(
                {
                    "sha256": hashlib.sha256(data).hexdigest(),
                    "seed": which,
                    "ops": repr(ops)[:300],
                    "error": f"{type(err).__name__}: {err}"[:300],
                    "where": traceback.format_exc(limit=-3)[-600:],
                }
            )
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            elapsed = time.perf_counter() - t0
            tally.slowest_s = max(tally.slowest_s, elapsed)
            if elapsed > cap_s and not any(
                h["sha256"] == hashlib.sha256(data).hexdigest() for h in tally.hangs
            ):
                tally.hangs.append(
                    {"sha256": hashlib.sha256(data).hexdigest(), "seed": which, "ops": repr(ops)[:300]}
                )

    try:
        run()
    finally:
        signal.signal(signal.SIGALRM, previous)
    tally.seconds = time.perf_counter() - started
    return tally


def run_fuzz(examples: int, seconds: float, cap_s: float) -> dict:
    """Both readers, ``examples`` each (at most ``seconds`` each); the figures as a dict."""
    import hypothesis

    figures: dict = {"hypothesis": hypothesis.__version__, "per_example_cap_s": cap_s}
    tallies = [fuzz("photo", read_photo, photo_seeds(), examples=examples, seconds=seconds, cap_s=cap_s)]
    with tempfile.TemporaryDirectory() as tmp:
        tallies.append(
            fuzz(
                "glb",
                lambda data: read_shape(data, Path(tmp)),
                glb_seeds(),
                examples=examples,
                seconds=seconds,
                cap_s=cap_s,
            )
        )
    for t in tallies:
        figures[t.target] = t.figures()
    return figures


def print_figures(figures: dict) -> None:
    for target in ("photo", "glb"):
        f = figures[target]
        print(
            f"{target:5s} {f['examples']} examples in {f['seconds']} s ({f['examples_per_s']}/s): "
            f"{f['crashes']} crashes, {f['hangs']} hangs, {f['accepted']} accepted, "
            f"slowest {f['slowest_example_ms']} ms; refused by code {json.dumps(f['refused_by_code'])}"
        )
        for crash in f["crash_examples"]:
            print(f"  crash {crash['sha256'][:12]}: {crash['error']}")
