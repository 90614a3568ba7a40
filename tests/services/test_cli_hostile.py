"""``tmt transfer`` on the hostile-input corpus: exit 2 and the file's own code for every bad input."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tests.data.make_bad import external_uri_glb
from tmt.cli import main

REPO = Path(__file__).resolve().parents[2]
BAD = REPO / "tests" / "data" / "bad"
MANIFEST = json.loads((BAD / "manifest.json").read_text())["files"]
GOOD = {"photo": REPO / "samples" / "exemplar.jpg", "shape": REPO / "samples" / "chair.glb"}


def _argv(path: Path, role: str, out: Path) -> list[str]:
    files = {**GOOD, role: path}
    return ["transfer", "--photo", str(files["photo"]), "--shape", str(files["shape"]), "--out", str(out)]


def test_every_corpus_file_exits_2_with_its_code(tmp_path, capsys):
    assert len(MANIFEST) >= 40
    wrong = []
    for name, case in sorted(MANIFEST.items()):
        path = BAD / name
        status = main(_argv(path, case["role"], tmp_path / "out.glb"))
        err = capsys.readouterr().err.strip().splitlines()[-1]
        expected = f"[{case['cli']['code']}]"
        if status != case["cli"]["exit"] or not err.endswith(expected) or str(path) not in err:
            wrong.append((name, status, err[-160:]))
    assert not wrong, wrong
    assert not (tmp_path / "out.glb").exists()


def test_external_uris_are_never_fetched(tmp_path, capsys):
    with socket.socket() as lure:
        lure.bind(("127.0.0.1", 0))
        lure.listen(8)
        lure.setblocking(False)
        port = lure.getsockname()[1]
        for k, data in enumerate(
            [
                external_uri_glb(f"http://127.0.0.1:{port}/buffer.bin"),
                external_uri_glb(None, image_uri=f"http://127.0.0.1:{port}/image.png"),
            ]
        ):
            shape = tmp_path / f"lure{k}.glb"
            shape.write_bytes(data)
            assert main(_argv(shape, "shape", tmp_path / "out.glb")) == 2
            assert capsys.readouterr().err.strip().endswith("[shape_external_uri]")
        with pytest.raises(BlockingIOError):
            lure.accept()


@pytest.mark.parametrize(
    "name",
    ["photos/bomb.png", "photos/truncated.jpg", "shapes/json_nesting_bomb.glb", "shapes/deep_graph.glb"],
)
def test_the_command_exits_2(name, tmp_path):
    case = MANIFEST[name]
    proc = subprocess.run(
        [sys.executable, "-m", "tmt.cli", *_argv(BAD / name, case["role"], tmp_path / "o.glb")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].endswith(f"[{case['cli']['code']}]")
    assert "Traceback" not in proc.stderr
