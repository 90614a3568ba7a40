"""The real-photo development set's manifest (``tests/data/real/manifest.json``), read and checked.

The file is a JSON list of entries (or an object with the list under ``entries``), one per object::

    {"file": "photos/x.jpg" | null, "kind": "photo" | "asset", "category": "chair" | "table" | "bed",
     "object": "...", "source": "...", "licence": "...", "author": "...",
     "asset_dir": "runs/real-assets/<name>",           (assets only)
     "renders": ["renders/<name>_0.png", ...],         (assets, once rendered into photos)
     "groups": {"chair_seat": {"material": "leather", "colour": "dark brown"}, ...},
     "like": ["armchair", ...]}                        (optional)

``like`` names the generated families (``tmt shapes families``) that look like the object, the
shapes a user with that photo would dress: ``tmt eval --real`` scores the photo on them as well.

The images evaluated are an entry's ``file`` (a photo) and every path under its ``renders``; an
entry with neither is skipped (an asset not rendered yet). A relative path is taken from the
manifest's folder, else from the repository root. A malformed entry or a listed image that does not
exist refuses the whole manifest (``InputError`` naming the file: ``tmt`` exits 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from tmt.errors import InputError
from tmt.eval.groups import GROUPS
from tmt.labels import CATEGORIES
from tmt.materials import CATEGORIES as MATERIALS

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MANIFEST = REPO / "tests" / "data" / "real" / "manifest.json"
KINDS = ("photo", "asset")


@dataclass(frozen=True)
class RealImage:
    """One image to transfer, with its entry's labels: group -> {"material": ..., "colour": ...}."""

    path: Path
    name: str  # the path as the manifest gives it
    entry: int  # index in the manifest
    kind: str
    category: str
    object: str
    groups: dict[str, dict[str, str]]
    like: tuple[str, ...] = ()  # generated families that look like the object


@dataclass(frozen=True)
class Manifest:
    path: Path
    images: list[RealImage]
    entries: int
    skipped: list[str]  # entries without an image yet (their objects)


def _malformed(path: Path, message: str) -> InputError:
    return InputError(str(path), "manifest_malformed", message)


def _check_groups(path: Path, where: str, category: str, groups) -> dict[str, dict[str, str]]:
    if not isinstance(groups, dict):
        raise _malformed(path, f"{where}: 'groups' must be an object of part group -> label")
    out = {}
    for group, label in groups.items():
        if group not in GROUPS[category]:
            raise _malformed(
                path, f"{where}: {group!r} is not a {category} part group ({', '.join(GROUPS[category])})"
            )
        if not isinstance(label, dict) or label.get("material") not in MATERIALS:
            raise _malformed(
                path, f"{where}: {group}'s 'material' must be one of {', '.join(MATERIALS)}, got {label!r}"
            )
        colour = label.get("colour", "")
        if not isinstance(colour, str):
            raise _malformed(path, f"{where}: {group}'s 'colour' must be a string")
        out[group] = {"material": label["material"], "colour": colour}
    return out


def _check_like(path: Path, where: str, category: str, like) -> tuple[str, ...]:
    from tmt.shapes import FAMILIES

    if not isinstance(like, list) or not all(isinstance(f, str) for f in like):
        raise _malformed(path, f"{where}: 'like' must be a list of {category} family names")
    unknown = [f for f in like if f not in FAMILIES[category]]
    if unknown:
        raise _malformed(
            path, f"{where}: 'like' names {unknown[0]!r}, not a {category} family ({', '.join(FAMILIES[category])})"
        )
    return tuple(like)


def _resolve(path: Path, name: str) -> Path:
    """From the manifest's folder, else from the repository root (an asset's renders under runs/)."""
    here, root = path.parent / name, REPO / name
    return root if not here.exists() and root.exists() else here


def load_manifest(path: str | Path) -> Manifest:
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "manifest_missing", "no such manifest file")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise _malformed(path, f"not a JSON file ({err})") from None
    entries = data.get("entries") if isinstance(data, dict) else data
    if not isinstance(entries, list):
        raise _malformed(path, "expected a list of entries (or an object with 'entries')")
    images, skipped = [], []
    for i, entry in enumerate(entries):
        where = f"entry {i}"
        if not isinstance(entry, dict):
            raise _malformed(path, f"{where} is not an object")
        category, kind = entry.get("category"), entry.get("kind", "photo")
        if category not in CATEGORIES:
            raise _malformed(
                path, f"{where}: 'category' must be one of {', '.join(CATEGORIES)}, got {category!r}"
            )
        if kind not in KINDS:
            raise _malformed(path, f"{where}: 'kind' must be one of {', '.join(KINDS)}, got {kind!r}")
        groups = _check_groups(path, where, category, entry.get("groups"))
        like = _check_like(path, where, category, entry.get("like", []))
        names = entry.get("renders", [])
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise _malformed(path, f"{where}: 'renders' must be a list of image paths")
        file = entry.get("file")
        if file is not None and not isinstance(file, str):
            raise _malformed(path, f"{where}: 'file' must be an image path or null")
        names = ([file] if file and kind == "photo" else []) + names
        obj = str(entry.get("object") or (file or f"entry {i}"))
        if not names:
            skipped.append(obj)
        for name in names:
            image = _resolve(path, name)
            if not image.is_file():
                raise InputError(
                    str(image), "manifest_image_missing", f"listed in {path} ({where}) but not found"
                )
            images.append(RealImage(image, name, i, kind, category, obj, groups, like))
    return Manifest(path, images, len(entries), skipped)
