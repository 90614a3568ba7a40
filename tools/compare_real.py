"""Which real-photo part groups one ``tmt eval --real`` result gets right that another does not.

    .venv/bin/python tools/compare_real.py BEFORE/results.json AFTER/results.json

For the pool and the look-alike shapes, counts the groups each result alone gets right, by (group, shape
family, label, prediction before -> after), most common first. Two results of heads trained alike differ by
several points on the real set, so a change is worth what its gained and lost rows show, not only its total.
"""

from __future__ import annotations

import json
import sys
from collections import Counter


def _groups(path: str, like: bool) -> dict[tuple, tuple[str, str, str]]:
    with open(path) as f:
        real = json.load(f)["real"]
    real = real["like"] if like else real
    return {
        (t["image"], t["shape_seed"], g["group"]): (g["label"], g["predicted"], t["shape_family"])
        for t in real["transfers"]
        for g in t["groups"]
    }


def main(before: str, after: str) -> int:
    for like in (False, True):
        a, b = _groups(before, like), _groups(after, like)
        gained, lost = Counter(), Counter()
        for key in a.keys() & b.keys():
            (label, was, family), now = a[key], b[key][1]
            if (was == label) != (now == label):
                (gained if now == label else lost)[(key[2], family, label, f"{was} -> {now}")] += 1
        print(f"{'look-alike' if like else 'pool'}: gained {sum(gained.values())}, lost {sum(lost.values())}")
        for sign, rows in (("+", gained), ("-", lost)):
            for row, n in rows.most_common():
                print(f"  {sign}{n:3d}  {' | '.join(row)}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1], sys.argv[2]))
