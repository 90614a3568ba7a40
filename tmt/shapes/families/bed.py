"""Bed families. Mattress ``Wm`` wide (x) and ``Lm`` long (z); the head is at -Z, the foot faces +Z."""

from __future__ import annotations

import numpy as np

from tmt.shapes import primitives as P
from tmt.shapes.families import Builder, leg

SLEEP = "bed_unit/bed_sleep_area"
FRAME = "bed_unit/bed_frame"
SIDE = f"{FRAME}/bed_side_surface"
HSURF = f"{FRAME}/bed_frame_horizontal_surface"
LEGBASE = f"{FRAME}/bed_frame_base/regular_leg_base"


def _dims(b: Builder) -> tuple[float, float, float]:
    return b.u(0.9, 1.8), b.u(1.9, 2.05), b.u(0.15, 0.28)


def _sleep_area(b: Builder, y0: float, Wm: float, Lm: float, hm: float, tag: str = "") -> None:
    """Mattress on y = y0, pillows at the head, and usually a blanket draped over the foot end."""
    b.add(
        f"mattress{tag}",
        f"{SLEEP}/mattress",
        P.rounded_box((Wm, hm, Lm), b.u(0.02, 0.07), 3, divisions=(2, 1, 3), center=(0, y0 + hm / 2, 0)),
    )
    top = y0 + hm
    n = 2 if Wm > 1.25 else 1
    pw = min(Wm / n - 0.06, b.u(0.5, 0.75))
    pd, ph = b.u(0.35, 0.5), b.u(0.08, 0.16)
    pillows = []
    for k in range(n):
        x = -Wm / 2 + Wm / n * (k + 0.5)
        cush = P.cushion((pw, ph * 0.6, pd), ph * 0.28, ph * 0.3, divisions=6)
        pillows.append(
            P.moved(
                cush,
                (x + b.u(-0.02, 0.02), top + ph * 0.5, -Lm / 2 + pd / 2 + 0.05),
                rot_x=-b.u(0.0, 0.25),
                rot_y=b.u(-0.08, 0.08),
            )
        )
    b.add_all(f"pillow{tag}", f"{SLEEP}/pillow", pillows)
    if b.chance(0.8):
        bl = Lm * b.u(0.45, 0.75)
        t, e = b.u(0.01, 0.03), b.u(0.012, 0.03)
        drop = b.u(0.08, 0.9 * hm)
        half = Wm / 2 + e
        path = P.fillet(
            [(-half, top - drop, 0), (-half, top + e, 0), (half, top + e, 0), (half, top - drop, 0)],
            b.u(0.03, 0.08),
            6,
        )
        blanket = P.sweep(path, P.rect_profile(t, bl, t * 0.45), up=(0, 0, 1))
        b.add(f"blanket{tag}", f"{SLEEP}/blanket", blanket.apply_translation((0, 0, Lm / 2 - bl / 2 + e)))


def _headboard(b: Builder, y0: float, y1: float, width: float, z: float, style: str | None = None) -> None:
    style = style or b.pick(("panel", "cushion", "arched"))
    h = y1 - y0
    if style == "cushion":
        t = b.u(0.06, 0.12)
        mesh = P.moved(P.cushion((width, t, h), t * 0.4, b.u(0.01, 0.04), divisions=8), rot_x=np.pi / 2)
    else:
        t = b.u(0.025, 0.05)
        mesh = P.rounded_box((width, h, t), b.u(0.003, 0.45 * t), 3, divisions=(10, 4, 1))
        if style == "arched":
            v = mesh.vertices.copy()
            up = np.clip((v[:, 1] + h / 2) / h, 0, 1)
            v[:, 1] += b.u(0.05, 0.2) * (1 - (v[:, 0] / (width / 2)) ** 2) * up
            mesh.vertices = v
    name = "headboard_cushion" if style == "cushion" else "headboard"  # padded: fabric or leather
    b.add(name, f"{FRAME}/headboard", mesh.apply_translation((0, (y0 + y1) / 2, z)))


def _rails(
    b: Builder, y: float, xs: float, zs: float, h: float, t: float, name: str = "side_rail", ends: bool = True
) -> None:
    """Horizontal bars around the frame at height ``y`` (centre): two long sides and optionally the ends."""
    bars = [P.rounded_box((t, h, 2 * zs), 0.004, 2, center=(sx * xs, y, 0)) for sx in (-1, 1)]
    if ends:
        bars += [P.rounded_box((2 * xs, h, t), 0.004, 2, center=(0, y, sz * zs)) for sz in (-1, 1)]
    b.add_all(name, f"{SIDE}/bed_side_surface_horizontal_bar", bars)


def _slats(b: Builder, y: float, xs: float, zs: float) -> None:
    n = int(b.rng.integers(8, 15))
    w = b.u(0.05, 0.09)
    b.add_all(
        "slat",
        f"{HSURF}/frame_horizontal_surface_bar",
        [
            P.rounded_box((2 * xs, 0.018, w), 0.003, 1, center=(0, y, z))
            for z in np.linspace(-zs + w, zs - w, n)
        ],
    )


def _posts(b: Builder, xs: float, zs: float, h_head: float, h_foot: float, thick: float, style: str) -> None:
    posts = [
        leg(b, (sx * xs, h, sz * zs), (sx * xs, 0, sz * zs), thick, style, b.u(0.8, 1.0))
        for sz, h in ((-1, h_head), (1, h_foot))
        for sx in (-1, 1)
    ]
    b.add_all("post", f"{FRAME}/bed_post", posts)


# ---------------------------------------------------------------------------------------------- families


def platform(b: Builder) -> None:
    Wm, Lm, hm = _dims(b)
    ph = b.u(0.08, 0.22)
    over = b.u(0.02, 0.12)
    bt = b.u(0.03, 0.07)
    inset = b.u(0.05, 0.2)
    b.add(
        "plinth",
        f"{FRAME}/bed_frame_base/surface_base",
        P.rounded_box(
            (Wm + 2 * over - 2 * inset, ph, Lm + over - 2 * inset), 0.005, 2, center=(0, ph / 2, over / 2)
        ),
    )
    b.add(
        "platform",
        f"{HSURF}/frame_horizontal_hard_surface",
        P.rounded_box(
            (Wm + 2 * over, bt, Lm + 2 * over), b.u(0.003, 0.45 * bt), 3, center=(0, ph + bt / 2, 0)
        ),
    )
    _sleep_area(b, ph + bt, Wm, Lm, hm)
    z = -Lm / 2 - over - 0.04
    _headboard(b, b.pick((0.0, ph)), ph + bt + hm + b.u(0.35, 0.8), Wm + 2 * over + b.u(0.0, 0.3), z)


def headboard_footboard(b: Builder) -> None:
    Wm, Lm, hm = _dims(b)
    y_rail = b.u(0.2, 0.35)
    rail_h, rail_t = b.u(0.1, 0.2), b.u(0.025, 0.05)
    xs, zs = Wm / 2 + rail_t / 2, Lm / 2 + rail_t / 2
    thick = b.u(0.05, 0.08)
    leg_style = b.pick(("square", "round"))
    legs = [
        leg(b, (sx * xs, y_rail, sz * zs), (sx * xs, 0, sz * zs), thick, leg_style, b.u(0.6, 1.0))
        for sz in (-1, 1)
        for sx in (-1, 1)
    ]
    b.add_all("leg", f"{LEGBASE}/leg", legs)
    _rails(b, y_rail, xs, zs, rail_h, rail_t, ends=False)
    _slats(b, y_rail - rail_h / 2 + 0.03, xs - rail_t / 2, Lm / 2)
    _sleep_area(b, y_rail - rail_h / 2 + 0.04, Wm, Lm, hm)
    _headboard(b, y_rail - rail_h / 2, y_rail + hm + b.u(0.4, 0.8), Wm + 2 * rail_t + 0.02, -zs - 0.03)
    foot_top = y_rail + b.u(0.1, 0.4)
    b.add(
        "footboard",
        f"{SIDE}/bed_side_surface_panel",
        P.rounded_box(
            (Wm + 2 * rail_t + 0.02, foot_top - (y_rail - rail_h / 2), b.u(0.025, 0.045)),
            0.008,
            3,
            center=(0, (foot_top + y_rail - rail_h / 2) / 2, zs + 0.02),
        ),
    )
    if b.chance(0.5):
        b.add(
            "center_beam",
            f"{LEGBASE}/bar_stretcher",
            P.rounded_box((0.05, 0.05, 2 * zs), 0.004, 1, center=(0, y_rail - rail_h / 2 - 0.025, 0)),
        )


def four_poster(b: Builder) -> None:
    Wm, Lm, hm = _dims(b)
    H = b.u(1.8, 2.3)
    thick = b.u(0.06, 0.1)
    xs, zs = Wm / 2 + thick / 2, Lm / 2 + thick / 2
    _posts(b, xs, zs, H, H, thick, b.pick(("turned", "square", "round")))
    ch = b.u(0.05, 0.12)
    _rails(b, H - ch / 2 - 0.02, xs, zs, ch, b.u(0.03, 0.05), name="canopy_rail")
    y_rail = b.u(0.25, 0.4)
    rail_h = b.u(0.12, 0.2)
    _rails(b, y_rail, xs, zs, rail_h, 0.035, ends=True)
    board_y = y_rail - rail_h / 2 + 0.03
    b.add(
        "deck",
        f"{HSURF}/frame_horizontal_hard_surface",
        P.rounded_box((2 * xs - 0.03, 0.02, 2 * zs - 0.03), 0.003, 1, center=(0, board_y, 0)),
    )
    _sleep_area(b, board_y + 0.01, Wm, Lm, hm)
    _headboard(b, y_rail, y_rail + hm + b.u(0.4, 0.8), 2 * xs - thick, -zs, b.pick(("panel", "cushion")))


def bunk(b: Builder) -> None:
    Wm, Lm = b.u(0.85, 1.0), b.u(1.9, 2.0)
    hm = b.u(0.12, 0.2)
    thick = b.u(0.05, 0.08)
    xs, zs = Wm / 2 + thick / 2, Lm / 2 + thick / 2
    y1, y2 = b.u(0.2, 0.35), b.u(1.1, 1.35)
    H = y2 + b.u(0.35, 0.5)
    _posts(b, xs, zs, H, H, thick, b.pick(("square", "round")))
    rail_h = b.u(0.1, 0.15)
    for tag, y in (("_lower", y1), ("_upper", y2)):
        _rails(b, y, xs, zs, rail_h, 0.03, name=f"rail{tag}")
        b.add(
            f"deck{tag}",
            f"{HSURF}/frame_horizontal_hard_surface",
            P.rounded_box(
                (2 * xs - 0.03, 0.02, 2 * zs - 0.03), 0.003, 1, center=(0, y - rail_h / 2 + 0.01, 0)
            ),
        )
        _sleep_area(b, y - rail_h / 2 + 0.02, Wm, Lm, hm, tag)
    guard_y = y2 + hm + b.u(0.08, 0.2)
    b.add_all(
        "guard_rail",
        f"{SIDE}/bed_side_surface_horizontal_bar",
        [
            P.rounded_box((0.03, 0.08, 2 * zs * 0.55), 0.004, 2, center=(xs, guard_y, -zs * 0.45)),
            P.rounded_box((0.03, 0.08, 2 * zs), 0.004, 2, center=(-xs, guard_y, 0)),
        ],
    )
    b.add_all(
        "end_panel",
        f"{SIDE}/bed_side_surface_panel",
        [
            P.rounded_box(
                (2 * xs - thick, guard_y - y2 + 0.04, 0.02), 0.004, 2, center=(0, (guard_y + y2) / 2, sz * zs)
            )
            for sz in (-1, 1)
        ],
    )
    # ladder on the +X side near the foot, leaning a little out of the frame
    lw = b.u(0.3, 0.4)
    z0 = zs - thick / 2 - lw - b.u(0.0, 0.05)
    lean = b.u(0.0, 0.15)
    top_y = guard_y
    rr = b.u(0.014, 0.02)
    rails = [P.rod((xs + 0.03 + lean, 0, z), (xs + 0.03, top_y, z), rr, rr, 12) for z in (z0, z0 + lw)]
    b.add_all("ladder_rail", "ladder/ladder_vertical_bar", rails)
    n = int(b.rng.integers(3, 6))
    rungs = []
    for y in np.linspace(top_y / (n + 1), top_y * n / (n + 1), n):
        x = xs + 0.03 + lean * (1 - y / top_y)
        rungs.append(P.rod((x, y, z0), (x, y, z0 + lw), rr * 0.8, rr * 0.8, 10))
    b.add_all("rung", "ladder/rung", rungs)


def spindle(b: Builder) -> None:
    Wm, Lm, hm = _dims(b)
    thick = b.u(0.04, 0.07)
    xs, zs = Wm / 2 + thick / 2, Lm / 2 + thick / 2
    y_rail = b.u(0.25, 0.38)
    h_head, h_foot = y_rail + b.u(0.6, 1.0), y_rail + b.u(0.15, 0.45)
    style = b.pick(("round", "turned"))
    _posts(b, xs, zs, h_head, h_foot, thick, style)
    rail_h = b.u(0.08, 0.16)
    _rails(b, y_rail, xs, zs, rail_h, 0.03, ends=True)
    _slats(b, y_rail - rail_h / 2 + 0.03, xs - 0.015, Lm / 2)
    _sleep_area(b, y_rail - rail_h / 2 + 0.04, Wm, Lm, hm)
    bars_h, bars_v = [], []
    n = int(b.rng.integers(4, 12))
    r = b.u(0.008, 0.016)
    for sz, top in ((-1, h_head), (1, h_foot)):
        yt = top - b.u(0.04, 0.1)
        bars_h.append(P.rounded_box((2 * xs, b.u(0.04, 0.08), 0.03), 0.006, 2, center=(0, yt, sz * zs)))
        for x in np.linspace(-xs, xs, n + 2)[1:-1]:
            bars_v.append(P.rod((x, y_rail, sz * zs), (x, yt, sz * zs), r, r, 10))
    b.add_all("top_bar", f"{SIDE}/bed_side_surface_horizontal_bar", bars_h)
    b.add_all("spindle", f"{SIDE}/bed_side_surface_vertical_bar", bars_v)


FAMILIES = {
    "platform": platform,
    "headboard_footboard": headboard_footboard,
    "four_poster": four_poster,
    "bunk_with_ladder": bunk,
    "spindle": spindle,
}
