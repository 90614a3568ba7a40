"""The material library's swatches: a small lit sphere of each material, for the web page's parts table.

No API key: the library is the same for every tenant and holds nothing of theirs, and an ``<img src>``
(which sends no Authorization header) can then load a swatch and the browser can cache it. Swatches are
shaded on the CPU with numpy (:mod:`tmt.materials.swatch`, no OpenGL in the API), from the maps the
worker also uses; each is made once per API process and kept.
"""

from __future__ import annotations

import threading
from functools import lru_cache
from typing import Annotated

from fastapi import APIRouter, Header, Path
from fastapi.responses import Response

from api.errors import not_found
from api.schemas import ErrorBody

router = APIRouter(prefix="/materials", tags=["materials"])
SWATCH_SIZE = 96  # px: shown at 48 CSS px, sharp on a 2x display
_lock = threading.Lock()


@lru_cache(maxsize=1)
def _library():
    from tmt.materials import load_library  # here, not at import: the API starts without numpy work

    return load_library()


@lru_cache(maxsize=1024)  # more than the library's 600 materials: every swatch stays once made
def _swatch(material_id: int) -> bytes:
    from tmt.materials.swatch import swatch_png

    library = _library()
    spec = library.specs[material_id]
    try:
        maps = library.maps(material_id)  # from the shared disk cache; synthesised (~0.2 s) on a miss
    except OSError:  # a read-only cache: synthesise without keeping the maps
        from tmt.materials import synthesize

        maps = synthesize(spec, library.map_size)
    return swatch_png(spec, maps, SWATCH_SIZE)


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
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """A small lit sphere of one library material (no API key needed)."""
    library = _library()
    if not 0 <= material_id < len(library.specs):
        raise not_found("material")
    etag = f'"{library.spec_sha[:16]}-{material_id}-{SWATCH_SIZE}"'
    headers = {"ETag": etag, "Cache-Control": "public, max-age=86400"}
    if if_none_match == etag:
        return Response(status_code=304, headers=headers)
    with _lock:  # one synthesis at a time: a page asks for a dozen at once, and they share the cores
        data = _swatch(material_id)
    return Response(data, media_type="image/png", headers=headers)
