"""PartNet part-label vocabularies (chairs, tables, beds) and name -> label resolution.

The files under ``data/`` are PartNet's merged label hierarchies (MIT licence, see
``data/LICENSE-PartNet``). Ids are the files' own 1-based ids; id 0 is reserved for
"background" in label renders.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from importlib import resources

CATEGORIES = ("chair", "table", "bed")


@dataclass(frozen=True)
class Vocabulary:
    """One category's label hierarchy.

    ``paths[i]`` is the label path of id ``i + 1`` (e.g. ``chair/chair_base/regular_leg_base/leg``).
    """

    category: str
    paths: tuple[str, ...]
    kinds: tuple[str, ...]
    _index: dict[str, int] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._index.update({p: i + 1 for i, p in enumerate(self.paths)})

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def leaves(self) -> tuple[str, ...]:
        return tuple(p for p, k in zip(self.paths, self.kinds) if k == "leaf")

    def id_of(self, path: str) -> int:
        """The 1-based id of a full label path; KeyError if unknown."""
        return self._index[path]

    def path_of(self, label_id: int) -> str:
        return self.paths[label_id - 1]

    def __contains__(self, path: object) -> bool:
        return path in self._index

    def resolve(self, name: str) -> str | None:
        """Map a node name or label string to a full label path, or None if nothing matches.

        Accepted, in order: a full path (``chair/chair_seat/seat_surface``); a path without
        the category root; a path or leaf name followed by an instance suffix (``leg_2``,
        ``leg.001``, ``leg#3``); a unique trailing path fragment (``seat_support``). When a
        leaf name is shared by several paths (``leg`` in tables), the first in file order wins,
        which is the most common base type in PartNet.
        """
        text = name.strip().strip("/").lower().replace("\\", "/")
        candidates = [text, _strip_instance_suffix(text)]
        for cand in candidates:
            if not cand:
                continue
            if cand in self._index:
                return cand
            rooted = f"{self.category}/{cand}"
            if rooted in self._index:
                return rooted
        for cand in candidates:
            if not cand:
                continue
            matches = [p for p in self.paths if p.endswith("/" + cand)]
            if matches:
                return min(matches, key=lambda p: p.count("/"))
        return None


_SUFFIX = re.compile(r"([._#-]\d+|_\d+)+$")


def _strip_instance_suffix(text: str) -> str:
    return _SUFFIX.sub("", text)


@cache
def vocabulary(category: str) -> Vocabulary:
    """The label vocabulary of ``category`` (``chair``, ``table`` or ``bed``)."""
    if category not in CATEGORIES:
        raise ValueError(f"unknown category {category!r}; expected one of {', '.join(CATEGORIES)}")
    text = resources.files(__package__).joinpath("data", f"{category.capitalize()}.txt").read_text()
    paths, kinds = [], []
    for line in text.splitlines():
        if not line.strip():
            continue
        _id, path, kind = line.split()
        paths.append(path)
        kinds.append(kind)
    return Vocabulary(category, tuple(paths), tuple(kinds))


def infer_category(labels: list[str]) -> str | None:
    """The category whose root prefixes the most of ``labels`` (None if none does)."""
    counts = {c: sum(1 for lab in labels if lab.split("/")[0] == c) for c in CATEGORIES}
    best = max(counts, key=counts.__getitem__)
    return best if counts[best] else None
