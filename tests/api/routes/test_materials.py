"""GET /materials/{id}/swatch.png: a lit sphere per library material, public and cacheable."""

from __future__ import annotations

import io

from PIL import Image


def test_swatch_png_needs_no_key_and_is_cacheable(client):
    r = client.get("/materials/3/swatch.png", headers={"Authorization": ""})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    img = Image.open(io.BytesIO(r.content))
    assert img.size == (96, 96) and img.mode == "RGBA"
    assert img.getpixel((0, 0))[3] == 0 and img.getpixel((48, 48))[3] == 255
    assert "public" in r.headers["cache-control"]
    again = client.get("/materials/3/swatch.png", headers={"If-None-Match": r.headers["etag"]})
    assert again.status_code == 304 and not again.content
    other = client.get("/materials/4/swatch.png")
    assert (
        other.status_code == 200 and other.content != r.content and other.headers["etag"] != r.headers["etag"]
    )


def test_unknown_material_is_a_404(client):
    for material_id in ("600", "-1", "99999999999"):
        r = client.get(f"/materials/{material_id}/swatch.png")
        assert r.status_code == 404 and r.json()["error"]["code"] == "not_found", material_id
        assert "material" in r.json()["error"]["message"]
    r = client.get("/materials/oak/swatch.png")
    assert r.status_code == 422 and r.json()["error"]["code"] == "invalid_request"
    assert "/materials/{material_id}/swatch.png" in client.get("/openapi.json").json()["paths"]


def test_a_tinted_swatch_shows_the_result_colour(client):
    """The parts table shows a tinted material as the result has it: ?tint= the report's gains."""
    plain = Image.open(io.BytesIO(client.get("/materials/3/swatch.png").content)).convert("RGBA")
    r = client.get("/materials/3/swatch.png?tint=2,1,0.5")
    assert r.status_code == 200 and r.headers["etag"] != client.get("/materials/3/swatch.png").headers["etag"]
    tinted = Image.open(io.BytesIO(r.content)).convert("RGBA")
    a, b = plain.getpixel((48, 48)), tinted.getpixel((48, 48))
    assert b[0] >= a[0] and b[2] < a[2]  # redder, less blue
    for bad in ("2,1", "2,1,x", "9,1,1", "0.1,1,1"):
        r = client.get(f"/materials/3/swatch.png?tint={bad}")
        assert r.status_code == 422 and r.json()["error"]["code"] == "invalid_tint", bad
        assert r.json()["error"]["field"] == "tint"
