"""Chair families. Seat top at ``H`` (about 0.45 m), width ``W`` along x, depth ``D`` along z, front +Z."""

from __future__ import annotations

import numpy as np

from tmt.shapes import primitives as P
from tmt.shapes.families import Builder, leg, ring_between

LEG = "chair_base/regular_leg_base/leg"
STRETCHER = "chair_base/regular_leg_base/bar_stretcher"
SEAT = "chair_seat/seat_surface/seat_single_surface"
SEAT_BAR = "chair_seat/seat_frame/seat_frame_bar"
BACK = "chair_back/back_surface/back_single_surface"
BACK_POST = "chair_back/back_frame/back_frame_vertical_bar"
BACK_RAIL = "chair_back/back_frame/back_frame_horizontal_bar"
BACK_VBAR = "chair_back/back_surface/back_surface_vertical_bar"
BACK_HBAR = "chair_back/back_surface/back_surface_horizontal_bar"
BACK_CONNECTOR = "chair_back/back_connector"
ARM_H = "chair_arm/arm_horizontal_bar"
ARM_V = "chair_arm/arm_near_vertical_bar"
STAR = "chair_base/star_leg_base"


# ---------------------------------------------------------------------------------------------- pieces


def _dims(b: Builder, h=(0.42, 0.50), w=(0.40, 0.52), d=(0.40, 0.50)) -> tuple[float, float, float, float]:
    return b.u(*h), b.u(*w), b.u(*d), b.u(0.025, 0.06)


def _seat(b: Builder, H: float, W: float, D: float, ts: float, style: str | None = None) -> None:
    style = style or b.pick(("slab", "cushion"))
    center = (0.0, H - ts / 2, 0.0)
    if style == "slab":
        mesh = P.rounded_box((W, ts, D), b.u(0.003, 0.4 * ts), 3, center=center)
    else:
        mesh = P.cushion((W, ts, D), b.u(0.3, 0.48) * ts, b.u(0.004, 0.015), center=center)
    # A name with "cushion" marks a padded part: the world covers it in fabric or leather (tmt.data.assign).
    b.add("seat_cushion" if style == "cushion" else "seat_surface", SEAT, mesh)


def _round_seat(b: Builder, H: float, R: float, ts: float) -> None:
    mesh = P.disc(R, ts, b.u(0.2, 0.45) * ts, 32)
    b.add("seat_surface", SEAT, mesh.apply_translation((0, H - ts, 0)))


def _legs(
    b: Builder, H_top: float, xs: float, zs: float, thick: float, style: str, splay: float, taper: float
) -> tuple[np.ndarray, np.ndarray]:
    """Four legs under the corners (front-left, front-right, back-right, back-left); returns tops, feet (4, 3)."""
    sx = np.array([-1, 1, 1, -1.0])
    sz = np.array([1, 1, -1, -1.0])
    tops = np.column_stack([sx * xs, np.full(4, H_top), sz * zs])
    feet = np.column_stack([sx * (xs + splay), np.zeros(4), sz * (zs + splay)])
    b.add_all("leg", LEG, [leg(b, t, f, thick, style, taper) for t, f in zip(tops, feet)])
    return tops, feet


def _stretchers(
    b: Builder, tops: np.ndarray, feet: np.ndarray, thick: float, pattern: str | None = None
) -> None:
    """Bar stretchers between the four legs: a box, an H, or two levels at the sides."""
    pattern = pattern or b.pick(("box", "h", "sides2"))
    f = b.u(0.15, 0.35) / max(tops[0, 1], 1e-6)
    pts = feet + (tops - feet) * f
    r = thick * b.u(0.2, 0.35)
    if pattern == "box":
        rods = ring_between(pts, r)
    elif pattern == "h":
        rods = [
            P.rod(pts[0], pts[3], r, r, 10),
            P.rod(pts[1], pts[2], r, r, 10),
            P.rod((pts[0] + pts[3]) / 2, (pts[1] + pts[2]) / 2, r, r, 10),
        ]
    else:
        hi = feet + (tops - feet) * min(f * 1.8, 0.8)
        rods = [
            P.rod(pts[0], pts[3], r, r, 10),
            P.rod(pts[1], pts[2], r, r, 10),
            P.rod(hi[0], hi[3], r, r, 10),
            P.rod(hi[1], hi[2], r, r, 10),
            P.rod(pts[0], pts[1], r, r, 10),
        ]
    b.add_all("stretcher", STRETCHER, rods)


class _BackPlane:
    """Points on the tilted back plane: ``at(x, s)`` is ``s`` metres up the back from (x, H, -zs)."""

    def __init__(self, H: float, zs: float, tilt: float) -> None:
        self.H, self.zs, self.tilt = H, zs, tilt

    def at(self, x: float, s: float) -> np.ndarray:
        return np.array([x, self.H + s * np.cos(self.tilt), -self.zs - s * np.sin(self.tilt)])

    def place(self, mesh, x: float, s: float):
        """Tilt a mesh built upright around the origin and move its centre to ``at(x, s)``."""
        return P.moved(mesh, self.at(x, s), rot_x=-self.tilt)


def _back_panel(b: Builder, bp: _BackPlane, width: float, s0: float, s1: float, soft: bool) -> None:
    h = s1 - s0
    t = b.u(0.05, 0.09) if soft else b.u(0.012, 0.03)
    if soft:
        mesh = P.cushion((width, t, h), 0.4 * t, b.u(0.005, 0.02), divisions=6)
        mesh = P.moved(mesh, rot_x=np.pi / 2)  # cushion puffs along y; stand it up so it puffs along z
    else:
        mesh = P.rounded_box((width, h, t), b.u(0.002, 0.45 * t), 3, divisions=(8, 1, 1))
    P.bend(mesh, b.u(0.0, 0.05))
    b.add("back_cushion" if soft else "back_surface", BACK, bp.place(mesh, 0.0, (s0 + s1) / 2))


def _posts(b: Builder, bp: _BackPlane, xs: float, s_top: float, thick: float, style: str) -> None:
    b.add_all(
        "back_post",
        BACK_POST,
        [leg(b, bp.at(sx * xs, s_top), bp.at(sx * xs, -0.02), thick, style, 0.95) for sx in (-1, 1)],
    )


def _arms(b: Builder, H: float, xs: float, D: float, thick: float) -> None:
    """Open arms: a near-vertical support and a horizontal rest on each side."""
    ah = b.u(0.18, 0.26)
    za, zb = b.u(0.0, 0.15) * D, -0.45 * D
    verts, rests = [], []
    for sx in (-1, 1):
        verts.append(
            leg(b, (sx * xs, H + ah, za), (sx * xs, H - 0.02, za + b.u(-0.02, 0.04)), thick, "round", 0.9)
        )
        rest = P.rounded_box((thick * 1.6, thick * 0.9, za - zb + 0.08), thick * 0.35, 3)
        rests.append(rest.apply_translation((sx * xs, H + ah + thick * 0.4, (za + zb) / 2 + 0.02)))
    b.add_all("arm_support", ARM_V, verts)
    b.add_all("arm_rest", ARM_H, rests)


def _tube_frame(b: Builder, corners, radius: float, fillet: float, pieces, up=(1.0, 0.0, 0.0)) -> None:
    """One bent tube through ``corners`` (k, 3), cut at the middle of each bend into labelled ``pieces``.

    ``pieces`` is a list of (name, label), one per straight run (len(corners) - 1 of them).
    """
    seg = 6
    path = P.fillet(corners, fillet, seg)
    cuts = [0] + [1 + k * (seg + 1) + seg // 2 for k in range(len(corners) - 2)] + [len(path) - 1]
    for (name, label), s, e in zip(pieces, cuts[:-1], cuts[1:]):
        b.add(name, label, P.tube(path[s : e + 1], radius, 12, up=up))


def _casters(b: Builder, ends: np.ndarray, angles: np.ndarray) -> None:
    wr = b.u(0.022, 0.032)
    ww = b.u(0.015, 0.025)
    stems, wheels = [], []
    for end, a in zip(ends, angles):
        foot = np.array([end[0], 2 * wr + 0.005, end[2]])
        stems.append(P.rod(foot, end + (0, 0.005, 0), 0.007, 0.009, 10))
        c = foot + np.array([np.cos(a), 0, np.sin(a)]) * wr * 0.6 - (0, wr + 0.005, 0)
        side = np.array([-np.sin(a), 0, np.cos(a)]) * ww / 2
        wheels.append(P.rod(c - side, c + side, wr, wr, 16, bevel=ww * 0.3))
    b.add_all("caster_stem", f"{STAR}/star_leg_set/caster/caster_stem", stems)
    b.add_all("wheel", f"{STAR}/star_leg_set/caster/wheel", wheels)


# ---------------------------------------------------------------------------------------------- families


def four_leg(b: Builder) -> None:
    H, W, D, ts = _dims(b)
    thick = b.u(0.025, 0.05)
    style = b.pick(("round", "square", "turned"))
    inset = b.u(0.0, 0.03) + thick / 2
    tops, feet = _legs(b, H - ts, W / 2 - inset, D / 2 - inset, thick, style, b.u(0, 0.03), b.u(0.6, 1.0))
    _seat(b, H, W, D, ts)
    if b.chance(0.5):
        _stretchers(b, tops, feet, thick)
    bp = _BackPlane(H, D / 2 - inset, b.u(0.04, 0.2))
    hb = b.u(0.35, 0.55)
    _posts(b, bp, W / 2 - inset, hb, thick * 0.9, "square" if style == "square" else "round")
    _back_panel(b, bp, W - 2 * inset - thick * 0.5, hb * b.u(0.3, 0.6), hb, soft=b.chance(0.4))
    if b.chance(0.3):
        _arms(b, H, W / 2 + 0.02, D, thick * 0.8)


def spindle_back(b: Builder) -> None:
    H, W, D, ts = _dims(b)
    thick = b.u(0.03, 0.045)
    inset = thick / 2 + b.u(0.0, 0.02)
    tops, feet = _legs(
        b,
        H - ts,
        W / 2 - inset,
        D / 2 - inset,
        thick,
        b.pick(("round", "turned")),
        b.u(0.01, 0.04),
        b.u(0.6, 0.9),
    )
    _seat(b, H, W, D, ts, "slab")
    _stretchers(b, tops, feet, thick, b.pick(("box", "h")))
    bp = _BackPlane(H, D / 2 - inset, b.u(0.08, 0.22))
    hb = b.u(0.4, 0.6)
    xs = W / 2 - inset
    _posts(b, bp, xs, hb, thick, b.pick(("round", "turned")))
    rail_h = b.u(0.04, 0.1)
    rail = P.bend(
        P.rounded_box((2 * xs, rail_h, b.u(0.02, 0.035)), 0.008, 3, divisions=(8, 1, 1)), b.u(0, 0.04)
    )
    b.add("back_top_rail", BACK_RAIL, bp.place(rail, 0.0, hb - rail_h / 2))
    n = int(b.rng.integers(3, 8))
    flat = b.chance(0.4)
    bars = []
    for x in np.linspace(-xs, xs, n + 2)[1:-1]:
        s1 = hb - rail_h
        if flat:
            slat = P.rounded_box((b.u(0.02, 0.05), s1, 0.012), 0.004, 2)
            bars.append(bp.place(slat, x, s1 / 2))
        else:
            bars.append(P.rod(bp.at(x, 0.0), bp.at(x, s1 + 0.005), thick * 0.28, thick * 0.22, 10))
    b.add_all("spindle", BACK_VBAR, bars)


def ladder_back(b: Builder) -> None:
    H, W, D, ts = _dims(b, h=(0.42, 0.48))
    thick = b.u(0.03, 0.045)
    inset = thick / 2
    tops, feet = _legs(
        b, H - ts, W / 2 - inset, D / 2 - inset, thick, b.pick(("turned", "round")), 0.0, b.u(0.8, 1.0)
    )
    _seat(b, H, W, D, ts, b.pick(("slab", "cushion")))
    _stretchers(b, tops, feet, thick, "sides2")
    bp = _BackPlane(H, D / 2 - inset, b.u(0.05, 0.15))
    hb = b.u(0.5, 0.75)
    xs = W / 2 - inset
    _posts(b, bp, xs, hb + b.u(0.02, 0.06), thick, b.pick(("turned", "round")))
    n = int(b.rng.integers(2, 6))
    rung_h = b.u(0.035, 0.08)
    rungs = []
    for s in np.linspace(hb * b.u(0.3, 0.5), hb - rung_h / 2, n):
        rung = P.rounded_box((2 * xs, rung_h, 0.014), 0.005, 2, divisions=(8, 1, 1))
        rungs.append(bp.place(P.bend(rung, b.u(0.01, 0.04)), 0.0, s))
    b.add_all("rung", BACK_HBAR, rungs)


def round_back(b: Builder) -> None:
    H = b.u(0.43, 0.48)
    R = b.u(0.2, 0.26)
    ts = b.u(0.03, 0.06)
    thick = b.u(0.025, 0.04)
    n = b.pick((3, 4, 4))
    a = np.pi / 4 + np.arange(n) * 2 * np.pi / n
    rr = R * b.u(0.6, 0.8)
    splay = b.u(0.02, 0.08)
    tops = np.column_stack([rr * np.cos(a), np.full(n, H - ts), rr * np.sin(a)])
    feet = np.column_stack([(rr + splay) * np.cos(a), np.zeros(n), (rr + splay) * np.sin(a)])
    style = b.pick(("round", "square"))
    b.add_all("leg", LEG, [leg(b, t, f, thick, style, b.u(0.6, 0.9)) for t, f in zip(tops, feet)])
    _round_seat(b, H, R, ts)
    span = b.u(0.6, 1.4)
    band_h = b.u(0.08, 0.2)
    y_band = H + b.u(0.15, 0.3)
    ang = -np.pi / 2 + np.linspace(-span, span, 24)
    rb = R * b.u(0.9, 1.05)
    path = np.column_stack([rb * np.cos(ang), np.full(24, y_band), rb * np.sin(ang)])
    b.add("back_surface", BACK, P.sweep(path, P.rect_profile(b.u(0.015, 0.035), band_h, 0.006), up=(0, 1, 0)))
    conn = []
    for c in (-0.6 * span, 0.6 * span):
        ca = -np.pi / 2 + c
        p0 = np.array([R * 0.85 * np.cos(ca), H - 0.005, R * 0.85 * np.sin(ca)])
        p1 = np.array([rb * np.cos(ca), y_band - band_h / 2 + 0.01, rb * np.sin(ca)])
        conn.append(P.rod(p0, p1, 0.011, 0.009, 10))
    b.add_all("back_connector", BACK_CONNECTOR, conn)


def swivel(b: Builder) -> None:
    H = b.u(0.44, 0.52)
    W, D = b.u(0.44, 0.54), b.u(0.42, 0.52)
    ts = b.u(0.06, 0.1)
    R = b.u(0.26, 0.33)
    y_hub = b.u(0.09, 0.13)
    a = np.pi / 2 + np.arange(5) * 2 * np.pi / 5
    drop = b.u(0.0, 0.04)
    ends = np.column_stack([R * np.cos(a), np.full(5, y_hub - drop), R * np.sin(a)])
    thick = b.u(0.035, 0.05)
    b.add_all(
        "leg",
        f"{STAR}/star_leg_set/leg",
        [
            leg(b, (0.06 * np.cos(t), y_hub, 0.06 * np.sin(t)), e, thick, "square", b.u(0.55, 0.8), 0.008)
            for t, e in zip(a, ends)
        ],
    )
    _casters(b, ends, a)
    y_ctrl = H - ts - b.u(0.04, 0.06)
    col_r = b.u(0.02, 0.03)
    hub = P.lathe([(0, 0), (0.07, 0), (0.07, 0.02), (col_r * 1.4, 0.06), (0, 0.06)], 20)
    hub.apply_translation((0, y_hub - 0.03, 0))
    column = P.rod((0, y_hub + 0.02, 0), (0, y_ctrl, 0), col_r * 1.3, col_r, 20)
    b.add("central_support", f"{STAR}/central_support", hub, column)
    b.add(
        "seat_support",
        "chair_seat/seat_support",
        P.rounded_box((0.22, 0.05, 0.24), 0.01, 2, center=(0, y_ctrl + 0.025, 0)),
    )
    lever_end = np.array([b.u(0.14, 0.22), y_ctrl + 0.01, b.u(0.0, 0.08)])
    b.add(
        "lever",
        f"{STAR}/mechanical_control/lever",
        P.rod((0.1, y_ctrl + 0.02, 0.03), lever_end, 0.006, 0.005, 8),
    )
    knob = P.lathe(
        np.column_stack(
            [0.015 * np.sin(np.linspace(0, np.pi, 9)), -0.015 * np.cos(np.linspace(0, np.pi, 9))]
        ),
        12,
    )
    b.add("knob", f"{STAR}/mechanical_control/knob", knob.apply_translation(lever_end))
    _seat(b, H, W, D, ts, "cushion")
    tilt = b.u(0.05, 0.25)
    bp = _BackPlane(H + b.u(0.04, 0.1), D / 2 - 0.02, tilt)
    hb = b.u(0.4, 0.65)
    _back_panel(b, bp, W * b.u(0.85, 1.0), 0.0, hb, soft=True)
    top = bp.at(0, 0.1)
    path = [(0, y_ctrl + 0.02, -0.08), (0, y_ctrl + 0.02, -D / 2 - 0.06), top + (0, 0, -0.05)]
    b.add(
        "back_connector",
        BACK_CONNECTOR,
        P.sweep(P.fillet(path, 0.06, 6), P.rect_profile(0.012, b.u(0.04, 0.07), 0.004), up=(1, 0, 0)),
    )
    if b.chance(0.6):
        _arms(b, H, W / 2 + 0.03, D, 0.03)
    if b.chance(0.35):
        hh = b.u(0.12, 0.18)
        head = P.moved(P.cushion((W * 0.6, 0.06, hh), 0.025, 0.01), rot_x=np.pi / 2)
        b.add("headrest_cushion", "chair_head/headrest", bp.place(head, 0, hb + 0.05 + hh / 2))
        b.add(
            "head_connector",
            "chair_head/head_connector",
            P.rod(bp.at(0, hb - 0.1) + (0, 0, -0.04), bp.at(0, hb + 0.1) + (0, 0, -0.04), 0.012, 0.012),
        )


def cantilever(b: Builder) -> None:
    H, W, D, ts = _dims(b, h=(0.43, 0.48), w=(0.42, 0.5), d=(0.42, 0.5))
    r = b.u(0.009, 0.014)
    tilt = b.u(0.08, 0.22)
    hb = b.u(0.35, 0.5)
    rear = -D / 2 - b.u(0.0, 0.08)
    xs = W / 2 - 0.01
    y_seat = H - ts - r
    for side, sx in (("left", -1), ("right", 1)):
        corners = [
            (sx * xs, r, rear),
            (sx * xs, r, D / 2 + b.u(0.02, 0.06)),
            (sx * xs, y_seat, D / 2 - 0.02),
            (sx * xs, y_seat, -D / 2 + 0.03),
            (sx * xs, y_seat + hb * np.cos(tilt), -D / 2 + 0.03 - hb * np.sin(tilt)),
        ]
        _tube_frame(
            b,
            corners,
            r,
            b.u(0.04, 0.08),
            [
                (f"runner_{side}", "chair_base/regular_leg_base/runner"),
                (f"leg_{side}", LEG),
                (f"seat_bar_{side}", SEAT_BAR),
                (f"back_post_{side}", BACK_POST),
            ],
        )
    b.add("stretcher", STRETCHER, P.rod((-xs, r, rear + 0.03), (xs, r, rear + 0.03), r * 0.9, r * 0.9, 10))
    _seat(b, H, W - 0.01, D, ts, b.pick(("slab", "cushion")))
    bp = _BackPlane(y_seat, D / 2 - 0.03 + 0.01, tilt)
    _back_panel(b, bp, W - 0.01, hb * b.u(0.35, 0.6), hb, soft=b.chance(0.5))


def sled(b: Builder) -> None:
    H, W, D, ts = _dims(b, h=(0.44, 0.48))
    r = b.u(0.009, 0.013)
    sp = b.u(0.0, 0.05)
    xs = W / 2 - 0.005
    y = H - ts - r
    for side, sx in (("left", -1), ("right", 1)):
        x = sx * xs
        corners = [
            (x, y, 0.0),
            (x, y, -D / 2 + 0.03),
            (x, r, -D / 2 - sp),
            (x, r, D / 2 + sp),
            (x, y, D / 2 - 0.03),
            (x, y, -0.001),
        ]
        _tube_frame(
            b,
            corners,
            r,
            b.u(0.03, 0.07),
            [
                (f"seat_bar_{side}_0", SEAT_BAR),
                (f"rear_leg_{side}", LEG),
                (f"runner_{side}", "chair_base/regular_leg_base/runner"),
                (f"front_leg_{side}", LEG),
                (f"seat_bar_{side}_1", SEAT_BAR),
            ],
        )
    _seat(b, H, W - 0.01, D, ts)
    bp = _BackPlane(y, D / 2 - 0.04, b.u(0.08, 0.2))
    hb = b.u(0.35, 0.5)
    b.add_all(
        "back_post",
        BACK_POST,
        [
            P.tube(
                np.array([bp.at(sx * (xs - 0.02), -0.01), bp.at(sx * (xs - 0.02), hb)]), r, 12, up=(1, 0, 0)
            )
            for sx in (-1, 1)
        ],
    )
    _back_panel(b, bp, W - 0.02, hb * b.u(0.3, 0.55), hb, soft=b.chance(0.4))


def pedestal(b: Builder) -> None:
    H = b.u(0.44, 0.48)
    Rb = b.u(0.2, 0.28)
    hb1, hb2 = b.u(0.01, 0.025), b.u(0.01, 0.06)
    col_r = b.u(0.02, 0.045)
    base = P.lathe([(0, 0), (Rb, 0), (Rb, hb1), (col_r * 1.6, hb1 + hb2), (0, hb1 + hb2)], 32)
    b.add("pedestal", "chair_base/pedestal_base/pedestal", base)
    ts = b.u(0.03, 0.07)
    b.add(
        "central_support",
        "chair_base/pedestal_base/central_support",
        P.rod((0, hb1 + hb2 - 0.005, 0), (0, H - ts + 0.005, 0), col_r, col_r * b.u(0.6, 1.2), 20),
    )
    if b.chance(0.5):
        R = b.u(0.21, 0.26)
        _round_seat(b, H, R, ts)
        span, rb = b.u(0.8, 1.6), R * 0.95
        ang = -np.pi / 2 + np.linspace(-span, span, 24)
        y0 = H + b.u(0.12, 0.25)
        band = b.u(0.1, 0.25)
        path = np.column_stack([rb * np.cos(ang), np.full(24, y0), rb * np.sin(ang)])
        b.add("back_surface", BACK, P.sweep(path, P.rect_profile(0.02, band, 0.008), up=(0, 1, 0)))
        b.add(
            "back_connector",
            BACK_CONNECTOR,
            P.rod((0, H - 0.01, -R * 0.8), (0, y0 - band / 2 + 0.01, -rb), 0.012, 0.01),
        )
    else:
        W, D = b.u(0.42, 0.5), b.u(0.42, 0.5)
        _seat(b, H, W, D, ts)
        bp = _BackPlane(H, D / 2 - 0.02, b.u(0.05, 0.2))
        hb = b.u(0.35, 0.5)
        _back_panel(b, bp, W * b.u(0.8, 1.0), hb * b.u(0.2, 0.4), hb, soft=b.chance(0.5))
        b.add(
            "back_connector",
            BACK_CONNECTOR,
            P.sweep(
                P.fillet(
                    [
                        (0, H - ts - 0.01, -0.05),
                        (0, H - ts - 0.01, -D / 2),
                        bp.at(0, hb * 0.35) + (0, 0, -0.03),
                    ],
                    0.05,
                ),
                P.rect_profile(0.012, 0.05, 0.004),
                up=(1, 0, 0),
            ),
        )


def bar_stool(b: Builder) -> None:
    H = b.u(0.62, 0.80)
    ts = b.u(0.03, 0.06)
    thick = b.u(0.025, 0.04)
    n = b.pick((3, 4, 4))
    round_seat = b.chance(0.6)
    R = b.u(0.16, 0.21)
    a = np.pi / 4 + np.arange(n) * 2 * np.pi / n
    rr = R * b.u(0.7, 0.85)
    splay = b.u(0.03, 0.1)
    tops = np.column_stack([rr * np.cos(a), np.full(n, H - ts), rr * np.sin(a)])
    feet = np.column_stack([(rr + splay) * np.cos(a), np.zeros(n), (rr + splay) * np.sin(a)])
    b.add_all(
        "leg",
        LEG,
        [leg(b, t, f, thick, b.pick(("round", "square")), b.u(0.7, 1.0)) for t, f in zip(tops, feet)],
    )
    if round_seat:
        _round_seat(b, H, R, ts)
    else:
        _seat(b, H, 2 * R, 2 * R, ts)
    y_ring = b.u(0.22, 0.35)
    f = y_ring / (H - ts)
    rad = np.linalg.norm((feet + (tops - feet) * f)[:, [0, 2]], axis=1).mean()
    if b.chance(0.6):
        b.add("footrest", STRETCHER, P.ring(rad, b.u(0.008, 0.013)).apply_translation((0, y_ring, 0)))
    else:
        b.add_all("footrest", STRETCHER, ring_between(feet + (tops - feet) * f, b.u(0.008, 0.013)))
    if b.chance(0.4):
        bp = _BackPlane(H, R * 0.8, b.u(0.05, 0.15))
        hb = b.u(0.2, 0.35)
        _posts(b, bp, R * 0.7, hb, thick * 0.8, "round")
        _back_panel(b, bp, R * 1.6, hb * 0.5, hb, soft=False)


def rocking(b: Builder) -> None:
    H, W, D, ts = _dims(b, h=(0.4, 0.46), w=(0.45, 0.56), d=(0.42, 0.5))
    thick = b.u(0.03, 0.04)
    inset = thick / 2
    xs, zs = W / 2 - inset, D / 2 - inset
    Rr = b.u(0.9, 1.6)
    rock_h, rock_w = b.u(0.03, 0.06), b.u(0.02, 0.03)
    half = zs + b.u(0.12, 0.25)
    z = np.linspace(-half, half, 24)
    y = Rr - np.sqrt(Rr**2 - z**2) + rock_h / 2
    rockers = [
        P.sweep(
            np.column_stack([np.full(24, sx * xs), y, z]), P.rect_profile(rock_h, rock_w, 0.006), up=(1, 0, 0)
        )
        for sx in (-1, 1)
    ]
    b.add_all("rocker", "chair_base/regular_leg_base/rocker", rockers)
    lift = b.u(0.06, 0.12)  # the rocker curve lifts the seat
    foot_y = Rr - np.sqrt(Rr**2 - zs**2) + rock_h
    sx = np.array([-1, 1, 1, -1.0])
    sz = np.array([1, 1, -1, -1.0])
    tops = np.column_stack([sx * xs, np.full(4, H + lift - ts), sz * zs])
    feet = np.column_stack([sx * xs, np.full(4, foot_y - 0.005), sz * zs])
    style = b.pick(("round", "turned"))
    b.add_all("leg", LEG, [leg(b, t, f, thick, style, 0.9) for t, f in zip(tops, feet)])
    _seat(b, H + lift, W, D, ts, "slab")
    bp = _BackPlane(H + lift, zs, b.u(0.15, 0.3))
    hb = b.u(0.5, 0.7)
    _posts(b, bp, xs, hb, thick, style)
    rail_h = b.u(0.05, 0.09)
    rail = P.bend(P.rounded_box((2 * xs, rail_h, 0.025), 0.008, 3, divisions=(8, 1, 1)), 0.03)
    b.add("back_top_rail", BACK_RAIL, bp.place(rail, 0, hb - rail_h / 2))
    n = int(b.rng.integers(4, 9))
    b.add_all(
        "spindle",
        BACK_VBAR,
        [
            P.rod(bp.at(x, 0), bp.at(x, hb - rail_h + 0.005), 0.008, 0.007, 8)
            for x in np.linspace(-xs, xs, n + 2)[1:-1]
        ],
    )
    if b.chance(0.7):
        _arms(b, H + lift, xs + thick, D, thick * 0.9)


def armchair(b: Builder) -> None:
    """Upholstered seating: a club armchair, a two- or three-seat sofa, or an armless slipper chair.

    The seat base, the back frame, the arms and the cushions are one upholstery group
    (``tmt.data.assign``), as on real sofas, where the fabric or leather covers the whole body.
    """
    style = b.pick(("armchair", "armchair", "sofa", "sofa", "slipper"))
    H = b.u(0.38, 0.46)
    if style == "sofa":
        W, D = b.u(1.3, 2.3), b.u(0.75, 1.0)
    elif style == "slipper":
        W, D = b.u(0.55, 0.75), b.u(0.55, 0.7)
    else:
        W, D = b.u(0.65, 0.9), b.u(0.6, 0.8)
    tall_legs = style == "slipper" or b.chance(0.35)
    leg_h = b.u(0.1, 0.25) if tall_legs else b.u(0.0, 0.1)
    has_arms = style == "armchair" or (style == "sofa" and b.chance(0.75))
    aw = b.u(0.08, 0.2) if has_arms else 0.0
    ah = H + b.u(0.12, 0.25)
    tc = b.u(0.1, 0.16)
    inner = W - 2 * aw
    r_soft = b.u(0.02, 0.06)
    if has_arms:
        arms = [
            P.rounded_box(
                (aw, ah - leg_h, D), r_soft, 3, center=(sx * (W / 2 - aw / 2), leg_h + (ah - leg_h) / 2, 0)
            )
            for sx in (-1, 1)
        ]
        b.add_all("arm_cushion", "chair_arm/arm_sofa_style", arms)
    base_top = H - tc
    b.add(
        "seat_base_cushion",
        "chair_seat/seat_frame/seat_holistic_frame",
        P.rounded_box(
            (inner + (0.01 if has_arms else 0.0), base_top - leg_h, D),
            0.01 if has_arms else r_soft * 0.5,
            2,
            center=(0, (leg_h + base_top) / 2, 0),
        ),
    )
    n_cush = max(1, min(3, round(inner / b.u(0.5, 0.75)))) if style == "sofa" else (
        2 if inner > 0.62 and b.chance(0.6) else 1
    )
    cw = inner / n_cush
    bd = b.u(0.12, 0.2)
    cush = [
        P.cushion(
            (cw - 0.005, tc, D - bd - 0.01),
            tc * 0.4,
            b.u(0.01, 0.025),
            center=(-inner / 2 + cw * (k + 0.5), base_top + tc / 2, bd / 2),
        )
        for k in range(n_cush)
    ]
    b.add_all("seat_cushion", SEAT, cush)
    hb = b.u(0.45, 0.65) if style == "slipper" else b.u(0.3, 0.55)
    b.add(
        "back_frame_cushion",
        "chair_back/back_frame/back_holistic_frame",
        P.rounded_box(
            (W, H + hb - leg_h, bd * 0.5),
            r_soft * 0.8,
            3,
            center=(0, leg_h + (H + hb - leg_h) / 2, -D / 2 + bd * 0.25),
        ),
    )
    bp = _BackPlane(base_top, D / 2 - bd * 0.75, b.u(0.1, 0.25))
    n_back = n_cush if style == "sofa" and b.chance(0.7) else 1
    bw = (inner - 0.01) / n_back
    backs = [
        bp.place(
            P.moved(P.cushion((bw - 0.01, bd * 0.5, hb), bd * 0.2, b.u(0.01, 0.03)), rot_x=np.pi / 2),
            -inner / 2 + 0.005 + bw * (k + 0.5),
            hb / 2 + 0.02,
        )
        for k in range(n_back)
    ]
    b.add_all("back_cushion", BACK, backs)
    if leg_h > 0.03:
        # Tall legs are often thin and splayed (mid-century sofas, slipper chairs); low ones are blocks.
        thick = b.u(0.018, 0.04) if tall_legs else b.u(0.03, 0.05)
        inset = b.u(0.02, 0.08)
        _legs(
            b,
            leg_h + 0.005,
            W / 2 - thick - inset,
            D / 2 - thick - inset,
            thick,
            b.pick(("round", "square")),
            b.u(0.0, 0.04) if tall_legs else b.u(0.0, 0.02),
            b.u(0.5, 0.9),
        )
    else:
        feet = [
            P.cylinder(0.025, 0.025, 0.02, 12).apply_translation(
                (sx * (W / 2 - 0.06), 0, sz * (D / 2 - 0.06))
            )
            for sx in (-1, 1)
            for sz in (-1, 1)
        ]
        for m in feet:
            m.apply_translation((0, leg_h - 0.02 + 0.001, 0))
        b.add_all("foot", "chair_base/foot_base/foot", feet)


FAMILIES = {
    "four_leg": four_leg,
    "spindle_back": spindle_back,
    "ladder_back": ladder_back,
    "round_back": round_back,
    "swivel": swivel,
    "cantilever": cantilever,
    "sled": sled,
    "pedestal": pedestal,
    "bar_stool": bar_stool,
    "rocking": rocking,
    "armchair": armchair,
}
