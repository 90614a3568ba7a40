"""The ``tmt`` command: subcommands listed, bad arguments exit 2 with a message."""

from __future__ import annotations

import subprocess
import sys


def _tmt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tmt.cli", *args], capture_output=True, text=True, timeout=120, check=False)


def test_help_lists_the_subcommands():
    proc = _tmt("--help")
    assert proc.returncode == 0
    for command in ("shapes", "materials", "data", "bench", "demo"):
        assert command in proc.stdout


def test_bad_arguments_exit_2():
    proc = _tmt("shapes", "generate", "--category", "sofa", "--count", "1", "--seed", "0", "--out", "/tmp/x")
    assert proc.returncode == 2 and "sofa" in proc.stderr
    proc = _tmt("data", "build", "--category", "chair", "--shapes", "0", "--out", "/tmp/x")
    assert proc.returncode == 2 and "at least 1" in proc.stderr


def test_shapes_info_reads_a_shape_and_refuses_a_truncated_one(tmp_path):
    from tmt.shapes import generate_shape, write_glb

    good = tmp_path / "chair.glb"
    data = write_glb(generate_shape("chair", seed=5), good)
    proc = _tmt("shapes", "info", str(good), "--json")
    assert proc.returncode == 0
    assert "chair/chair_seat" in proc.stdout
    bad = tmp_path / "broken.glb"
    bad.write_bytes(data[: len(data) // 3])
    proc = _tmt("shapes", "info", str(bad))
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "truncated" in proc.stderr and "Traceback" not in proc.stderr
