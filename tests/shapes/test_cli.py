"""``tmt shapes generate`` and ``tmt shapes families``."""

from __future__ import annotations

import argparse
import json

from tmt.shapes import FAMILIES, cli, read_glb


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_generate_writes_files_and_summary(tmp_path, capsys):
    out = tmp_path / "a"
    assert (
        _run(["shapes", "generate", "--category", "bed", "--count", "3", "--seed", "7", "--out", str(out)])
        == 0
    )
    files = sorted(p.name for p in out.glob("*.glb"))
    assert files == ["bed_7_0.glb", "bed_7_1.glb", "bed_7_2.glb"]
    summary = json.loads((out / "summary.json").read_text())
    assert [s["file"] for s in summary["shapes"]] == files
    assert sum(summary["totals"]["families"].values()) == 3
    assert summary["totals"]["shapes_per_second"] > 0
    for rec in summary["shapes"]:
        shape = read_glb(out / rec["file"])
        assert shape.family == rec["family"] and len(shape.parts) == rec["parts"]
        assert shape.face_count() == rec["faces"] and sorted(set(shape.labels())) == rec["labels"]
    assert "wrote 3 shapes" in capsys.readouterr().out
    # same seed, same bytes
    again = tmp_path / "b"
    _run(["shapes", "generate", "--category", "bed", "--count", "3", "--seed", "7", "--out", str(again)])
    assert all((out / f).read_bytes() == (again / f).read_bytes() for f in files)


def test_generate_one_family(tmp_path):
    out = tmp_path / "c"
    assert (
        _run(
            [
                "shapes",
                "generate",
                "--category",
                "chair",
                "--count",
                "2",
                "--seed",
                "1",
                "--out",
                str(out),
                "--family",
                "swivel",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["totals"]["families"] == {"swivel": 2}
    assert (
        _run(
            [
                "shapes",
                "generate",
                "--category",
                "chair",
                "--count",
                "1",
                "--out",
                str(out),
                "--family",
                "nope",
            ]
        )
        == 2
    )


def test_families_lists_all(capsys):
    assert _run(["shapes", "families"]) == 0
    text = capsys.readouterr().out
    for cat, fams in FAMILIES.items():
        assert all(f in text for f in fams) and text.count(f"{cat}:") == 1
