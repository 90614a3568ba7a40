"""The material library's swatches: a small lit sphere of each material, for the web page's parts table.

No API key: the library is the same for every tenant and holds nothing of theirs, and an ``<img src>``
(which sends no Authorization header) can then load a swatch and the browser can cache it. Swatches are
shaded on the CPU with numpy (:mod:`tmt.materials.swatch`, no OpenGL in the API), from the maps the
worker also uses; each is made once per API process and kept. ``?tint=r,g,b`` gives the swatch of a
material in the colour a result gave it (the report's ``tint``: linear-RGB gains on its base colour).
"""

from __future__ import annotations

import threading
from functools import lru_cache
from typing import Annotated

from fastapi import APIRouter, Header, Path, Query
from fastapi.responses import Response

from api.errors import ApiError, not_found
from api.schemas import ErrorBody

router = APIRouter(prefix="/materials", tags=["materials"])
SWATCH_SIZE = 96  # px: shown at 48 CSS px, sharp on a 2x display
_lock = threading.Lock()


@lru_cache(maxsize=1)
def _library():
    from tmt.materials import load_library  # here, not at import: the API starts without numpy work

    return load_library()


@lru_cache(maxsize=2048)  # more than the library's 600 materials: every plain swatch stays once made
def _swatch(material_id: int, tint: tuple[float, float, float] | None = None) -> bytes:
    from dataclasses import replace

    from tmt.materials.swatch import swatch_png
    from tmt.materials.tint import tinted_base_color

    library = _library()
    spec = library.specs[material_id]
    try:
        maps = library.maps(material_id)  # from the shared disk cache; synthesised (~0.2 s) on a miss
    except OSError:  # a read-only cache: synthesise without keeping the maps
        from tmt.materials import synthesize

        maps = synthesize(spec, library.map_size)
    if tint is not None:
        maps = replace(maps, base_color=tinted_base_color(maps.base_color, tint))
    return swatch_png(spec, maps, SWATCH_SIZE)


def _tint(text: str | None) -> tuple[float, float, float] | None:
    """``"r,g,b"`` -> three gains, each within what the colour match gives; a 422 naming the query otherwise."""
    if text is None:
        return None
    from tmt.materials.tint import MAX_GAIN

    try:
        gains = tuple(round(float(v), 3) for v in text.split(","))
    except ValueError:
        gains = ()
    if len(gains) != 3 or not all(1 / MAX_GAIN - 1e-6 <= g <= MAX_GAIN for g in gains):
        raise ApiError(
            422, "invalid_tint", f"tint must be three comma-separated gains in [{1 / MAX_GAIN}, {MAX_GAIN}]", "tint"
        )
    return gains  # type: ignore[return-value]


@router.get(
    "/{material_id}/swatch.png",
    response_class=Response,
    responses={
        404: {"model": ErrorBody, "description": "no such material"},
        422: {"model": ErrorBody},
        200: {"content": {"image/png": {}}, "description": f"a {SWATCH_SIZE} px RGBA PNG"},
        304: {"description": "not modified (If-None-Match)"},
    },
)
def material_swatch(
    material_id: Annotated[int, Path(description="the library's material id (the report's material_id)")],
    tint: Annotated[str | None, Query(description="r,g,b: the material in a result's tint (the report's tint)")] = None,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """A small lit sphere of one library material (no API key needed)."""
    library = _library()
    if not 0 <= material_id < len(library.specs):
        raise not_found("material")
    gains = _tint(tint)
    tag = "" if gains is None else "-" + "-".join(f"{g:g}" for g in gains)
    etag = f'"{library.spec_sha[:16]}-{material_id}-{SWATCH_SIZE}{tag}"'
    headers = {"ETag": etag, "Cache-Control": "public, max-age=86400"}
    if if_none_match == etag:
        return Response(status_code=304, headers=headers)
    with _lock:  # one synthesis at a time: a page asks for a dozen at once, and they share the cores
        data = _swatch(material_id, gains)
    return Response(data, media_type="image/png", headers=headers)
