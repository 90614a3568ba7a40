"""The web page at ``/``, its ``<model-viewer>`` (from node_modules, no CDN) and the bundled sample."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

from api.deps import SettingsDep
from api.errors import not_found

STATIC = Path(__file__).resolve().parents[1] / "static"
SAMPLES = Path(__file__).resolve().parents[2] / "samples"
SAMPLE_FILES = {"exemplar.jpg": "image/jpeg", "chair.glb": "model/gltf-binary"}
router = APIRouter(include_in_schema=False)


@router.get("/")
def index() -> FileResponse:
    """The web page."""
    return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})


@router.get("/vendor/model-viewer.min.js")
def model_viewer(settings: SettingsDep) -> FileResponse:
    """``@google/model-viewer``'s bundle (three.js included), from ``npm ci``."""
    path = settings.node_modules_dir / "@google" / "model-viewer" / "dist" / "model-viewer.min.js"
    if not path.is_file():
        raise not_found("file (run `npm ci` for @google/model-viewer)")
    return FileResponse(path, media_type="text/javascript")


@router.get("/samples/{name}")
def sample(name: str) -> FileResponse:
    """The bundled sample photo and shape."""
    if name not in SAMPLE_FILES:
        raise not_found("sample")
    return FileResponse(SAMPLES / name, media_type=SAMPLE_FILES[name])
