"""The material library: committed specs, a disk cache of synthesised maps, the committed distances."""

from __future__ import annotations

import os
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from tmt.materials.spec import CATEGORIES, SPEC_PATH, MaterialMaps, MaterialSpec, load_spec, spec_sha256
from tmt.materials.synth import synthesize

__all__ = ["DISTANCES_PATH", "Library", "StaleDistancesError", "default_cache_dir", "load_library"]

DISTANCES_PATH = Path(__file__).parent / "data" / "distances.npz"
_MAP_KEYS = (("base", "base_color"), ("mr", "metallic_roughness"), ("normal", "normal"))
# Decoded maps of the materials used last, kept in memory: decoding a material's three PNGs costs several
# milliseconds, and a job renders its materials more than once, the next job mostly the same ones.
# 64 materials at 256 px are 38 MB.
RECENT_MAPS = 64

Progress = Callable[[str, float], None]


class StaleDistancesError(RuntimeError):
    """The committed distance matrix was computed from another spec than the committed one."""


def default_cache_dir() -> Path:
    """``$TMT_CACHE_DIR`` if set, else ``~/.cache/tmt``."""
    env = os.environ.get("TMT_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "tmt"


def _write_png_atomic(path: Path, image: np.ndarray) -> None:
    # Temp file in the same folder, then rename: concurrent builders never see half a PNG.
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            Image.fromarray(image).save(f, format="PNG", compress_level=3)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Library:
    """600 procedural PBR materials.

    Attributes
    ----------
    specs : list of MaterialSpec
        Index equals ``id``.
    spec_sha : str
        sha256 of the committed spec file.
    map_size : int
    cache_dir : Path
        Maps live under ``cache_dir / "materials" / f"{spec_sha[:12]}_{map_size}"``.
    """

    def __init__(self, specs: list[MaterialSpec], spec_sha: str, cache_dir: Path, map_size: int = 256):
        self.specs = specs
        self.spec_sha = spec_sha
        self.map_size = int(map_size)
        self.cache_dir = Path(cache_dir)
        self.maps_dir = self.cache_dir / "materials" / f"{spec_sha[:12]}_{self.map_size}"
        self._recent: OrderedDict[int, MaterialMaps] = OrderedDict()
        self._recent_lock = threading.Lock()

    def __len__(self) -> int:
        return len(self.specs)

    def by_category(self, category: str) -> list[MaterialSpec]:
        """Specs of one category, in id order."""
        if category not in CATEGORIES:
            raise KeyError(f"unknown category {category!r}; expected one of {CATEGORIES}")
        return [s for s in self.specs if s.category == category]

    def map_paths(self, material_id: int) -> list[Path]:
        """Cache files of a material: base colour, metallic-roughness, normal PNGs (may not exist yet)."""
        return [self.maps_dir / f"{material_id}_{k}.png" for k, _ in _MAP_KEYS]

    def _load(self, material_id: int) -> MaterialMaps | None:
        paths = self.map_paths(material_id)
        if not all(p.exists() for p in paths):
            return None
        try:
            arrays = [np.asarray(Image.open(p).convert("RGB")) for p in paths]
        except (OSError, ValueError):  # a damaged cache file (a crash mid-write elsewhere): synthesise again
            return None
        if any(a.shape != (self.map_size, self.map_size, 3) for a in arrays):
            return None
        return MaterialMaps(*arrays)

    def maps(self, material_id: int) -> MaterialMaps:
        """Maps of one material: from memory (the ``RECENT_MAPS`` used last), else the disk cache, else
        synthesised and written to the cache.

        Returns
        -------
        MaterialMaps
            ``(map_size, map_size, 3) uint8`` arrays, read-only (shared between callers).
        """
        with self._recent_lock:
            if material_id in self._recent:
                self._recent.move_to_end(material_id)
                return self._recent[material_id]
        maps = self._load(material_id)
        if maps is None:
            maps = synthesize(self.specs[material_id], self.map_size)
            self.maps_dir.mkdir(parents=True, exist_ok=True)
            for path, (_, attr) in zip(self.map_paths(material_id), _MAP_KEYS):
                _write_png_atomic(path, getattr(maps, attr))
        for array in (maps.base_color, maps.metallic_roughness, maps.normal):
            array.setflags(write=False)  # shared by every caller now
        with self._recent_lock:
            self._recent[material_id] = maps
            if len(self._recent) > RECENT_MAPS:
                self._recent.popitem(last=False)
        return maps

    def build(self, progress: Progress | None = None) -> dict:
        """Synthesise every material missing from the cache.

        Returns
        -------
        dict
            ``materials``, ``synthesised``, ``cached``, ``seconds``, ``ms_per_synthesised``, ``cache_dir``.
        """
        t0 = time.perf_counter()
        made = 0
        for k, spec in enumerate(self.specs):
            if not all(p.exists() for p in self.map_paths(spec.id)):
                self.maps(spec.id)
                made += 1
            if progress:
                progress("materials.build", (k + 1) / len(self.specs))
        dt = time.perf_counter() - t0
        return {
            "materials": len(self.specs),
            "synthesised": made,
            "cached": len(self.specs) - made,
            "seconds": round(dt, 2),
            "ms_per_synthesised": round(1000 * dt / made, 1) if made else None,
            "map_size": self.map_size,
            "cache_dir": str(self.maps_dir),
        }

    def distances(self, path: str | Path = DISTANCES_PATH) -> np.ndarray:
        """The committed perceptual distance matrix.

        Returns
        -------
        (600, 600) float32
            ``D[i, j]``: mean per-pixel CIELAB distance of the two materials in the standard scene.

        Raises
        ------
        StaleDistancesError
            If the matrix was computed from a different spec than the committed one.
        """
        with np.load(path) as data:
            sha = str(data["spec_sha256"])
            if sha != self.spec_sha:
                raise StaleDistancesError(
                    f"{path} was computed from spec {sha[:12]}, but the spec is {self.spec_sha[:12]}; "
                    "run `tmt materials distances` to recompute it"
                )
            return data["D"].astype(np.float32)


def load_library(cache_dir: str | Path | None = None, map_size: int = 256) -> Library:
    """Open the library described by the committed ``data/spec.json``.

    Parameters
    ----------
    cache_dir : path, optional
        Root of the map cache; default ``$TMT_CACHE_DIR`` or ``~/.cache/tmt``.
    map_size : int
        Side of the synthesised maps in pixels.
    """
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return Library(load_spec(SPEC_PATH), spec_sha256(SPEC_PATH), root, map_size)
