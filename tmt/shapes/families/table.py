"""Table families. Top surface at ``HT`` (about 0.75 m), length ``L`` along x, width ``Wd`` along z."""

from __future__ import annotations

import numpy as np
import trimesh

from tmt.shapes import primitives as P
from tmt.shapes.families import Builder, leg, ring_between

RT = "regular_table"
BOARD = f"{RT}/tabletop/tabletop_surface/board"
GLASS = f"{RT}/tabletop/tabletop_surface/glass"
APRON = f"{RT}/tabletop/tabletop_frame/bar"
RLB = f"{RT}/table_base/regular_leg_base"
DB = f"{RT}/table_base/drawer_base"


def _dims(b: Builder, length=(0.8, 1.8), width=(0.6, 1.0)) -> tuple[float, float, float, float]:
    return b.u(0.70, 0.78), b.u(*length), b.u(*width), b.u(0.02, 0.05)


def _board(b: Builder, HT: float, L: float, Wd: float, tt: float, label: str = BOARD) -> None:
    b.add("tabletop", label, P.rounded_box((L, tt, Wd), b.u(0.002, 0.45 * tt), 3, center=(0, HT - tt / 2, 0)))


def _round_board(b: Builder, HT: float, R: float, tt: float, label: str = BOARD) -> None:
    b.add("tabletop", label, P.disc(R, tt, b.u(0.1, 0.45) * tt, 48).apply_translation((0, HT - tt, 0)))


def _corner_legs(
    b: Builder,
    y_top: float,
    xs: float,
    zs: float,
    thick: float,
    style: str,
    splay: float,
    taper: float,
    label: str = f"{RLB}/leg",
) -> tuple[np.ndarray, np.ndarray]:
    sx = np.array([-1, 1, 1, -1.0])
    sz = np.array([1, 1, -1, -1.0])
    tops = np.column_stack([sx * xs, np.full(4, y_top), sz * zs])
    feet = np.column_stack([sx * (xs + splay), np.zeros(4), sz * (zs + splay)])
    b.add_all("leg", label, [leg(b, t, f, thick, style, taper) for t, f in zip(tops, feet)])
    return tops, feet


def _aprons(b: Builder, y_top: float, xs: float, zs: float, h: float, t: float, label: str = APRON) -> None:
    """Four boards under the top joining the legs."""
    boards = [P.rounded_box((2 * xs, h, t), 0.003, 2, center=(0, y_top - h / 2, sz * zs)) for sz in (1, -1)]
    boards += [P.rounded_box((t, h, 2 * zs), 0.003, 2, center=(sx * xs, y_top - h / 2, 0)) for sx in (-1, 1)]
    b.add_all("apron", label, boards)


# ---------------------------------------------------------------------------------------------- families


def four_leg(b: Builder) -> None:
    HT, L, Wd, tt = _dims(b)
    thick = b.u(0.035, 0.07)
    inset = thick / 2 + b.u(0.0, 0.08)
    _board(b, HT, L, Wd, tt)
    _corner_legs(
        b,
        HT - tt,
        L / 2 - inset,
        Wd / 2 - inset,
        thick,
        b.pick(("round", "square", "turned")),
        b.u(0.0, 0.05),
        b.u(0.5, 1.0),
    )


def apron(b: Builder) -> None:
    HT, L, Wd, tt = _dims(b)
    thick = b.u(0.04, 0.07)
    inset = thick / 2 + b.u(0.0, 0.05)
    _board(b, HT, L, Wd, tt)
    xs, zs = L / 2 - inset, Wd / 2 - inset
    _corner_legs(b, HT - tt, xs, zs, thick, b.pick(("square", "turned")), 0.0, b.u(0.6, 1.0))
    _aprons(b, HT - tt, xs - thick * 0.3, zs - thick * 0.3, b.u(0.06, 0.14), b.u(0.015, 0.025))
    if b.chance(0.5):
        y = b.u(0.1, 0.25)
        r = thick * 0.25
        if b.chance(0.5):
            rods = [P.rod((-xs, y, sz * zs), (xs, y, sz * zs), r, r, 10) for sz in (-1, 1)]
            rods += [P.rod((sx * xs, y, -zs), (sx * xs, y, zs), r, r, 10) for sx in (-1, 1)]
        else:
            rods = [P.rod((sx * xs, y, -zs), (sx * xs, y, zs), r, r, 10) for sx in (-1, 1)]
            rods.append(P.rod((-xs, y, 0), (xs, y, 0), r, r, 10))
        b.add_all("stretcher", f"{RLB}/bar_stretcher", rods)


def pedestal(b: Builder) -> None:
    HT, tt = b.u(0.70, 0.78), b.u(0.02, 0.05)
    if b.chance(0.6):
        _round_board(b, HT, b.u(0.35, 0.6), tt)
    else:
        side = b.u(0.6, 0.9)
        _board(b, HT, side, side * b.u(0.8, 1.0), tt)
    col_r = b.u(0.03, 0.07)
    b.add(
        "tabletop_connector",
        f"{RT}/table_base/pedestal_base/tabletop_connector",
        P.disc(col_r * 3, 0.02, 0.005, 24).apply_translation((0, HT - tt - 0.02, 0)),
    )
    h0 = b.u(0.03, 0.08)
    y_top = HT - tt - 0.019
    k = 10
    t = np.linspace(0, 1, k)
    r = col_r * (1 + b.u(0.0, 0.6) * (1 - t) ** 2 + b.u(0.0, 0.25) * np.sin(np.pi * t * b.u(1, 3)) ** 2)
    prof = np.concatenate(
        [[(0, h0 - 0.01)], np.column_stack([r, h0 - 0.01 + t * (y_top - h0 + 0.01)]), [(0, y_top)]]
    )
    b.add("column", f"{RT}/table_base/pedestal_base/central_support", P.lathe(prof, 20))
    if b.chance(0.5):
        Rb = b.u(0.2, 0.3)
        b.add(
            "pedestal",
            f"{RT}/table_base/pedestal_base/pedestal",
            P.lathe([(0, 0), (Rb, 0), (Rb, 0.015), (col_r * 1.3, h0), (0, h0)], 36),
        )
    else:
        n = b.pick((3, 4))
        Rf = b.u(0.22, 0.35)
        feet = []
        for a in np.arange(n) * 2 * np.pi / n + np.pi / 4:
            foot = P.taper(P.rounded_box((Rf, h0, b.u(0.04, 0.07)), 0.01, 2), 1.0, axis=0)
            feet.append(P.moved(foot.apply_translation((Rf / 2, h0 / 2, 0)), rot_y=-a))
        b.add("pedestal", f"{RT}/table_base/pedestal_base/pedestal", *feet)


def trestle(b: Builder) -> None:
    HT, L, Wd, tt = _dims(b, length=(1.2, 2.2), width=(0.7, 1.0))
    _board(b, HT, L, Wd, tt)
    xs = L / 2 - b.u(0.15, 0.3)
    zr = Wd / 2 - b.u(0.03, 0.1)
    post_w, post_t = b.u(0.06, 0.16), b.u(0.04, 0.07)
    runner_h = b.u(0.05, 0.09)
    legs, runners, tops = [], [], []
    two_posts = b.chance(0.4)
    for sx in (-1, 1):
        runners.append(
            P.rounded_box((post_t * 1.4, runner_h, 2 * zr), 0.01, 2, center=(sx * xs, runner_h / 2, 0))
        )
        tops.append(
            P.rounded_box((post_t * 1.4, 0.05, 2 * zr * 0.9), 0.008, 2, center=(sx * xs, HT - tt - 0.025, 0))
        )
        zs = (-zr * 0.5, zr * 0.5) if two_posts else (0.0,)
        for z in zs:
            post = P.taper(
                P.rounded_box((post_t, HT - tt - runner_h - 0.04, post_w), 0.006, 2), b.u(0.7, 1.0)
            )
            legs.append(post.apply_translation((sx * xs, runner_h + (HT - tt - runner_h - 0.04) / 2, z)))
    b.add_all("leg", f"{RLB}/leg", legs)
    b.add_all("runner", f"{RLB}/runner", runners)
    b.add_all("top_bearer", f"{RLB}/tabletop_connector", tops)
    y = b.u(0.15, 0.45)
    bh = b.u(0.06, 0.12)
    b.add("stretcher", f"{RLB}/bar_stretcher", P.rounded_box((2 * xs, bh, 0.035), 0.006, 2, center=(0, y, 0)))


def round_table(b: Builder) -> None:
    HT, tt = b.u(0.70, 0.76), b.u(0.02, 0.045)
    R = b.u(0.4, 0.65)
    _round_board(b, HT, R, tt)
    n = b.pick((3, 4, 4))
    rr = R * b.u(0.5, 0.75)
    splay = b.u(0.0, 0.12)
    a = np.arange(n) * 2 * np.pi / n + np.pi / 4
    thick = b.u(0.035, 0.06)
    tops = np.column_stack([rr * np.cos(a), np.full(n, HT - tt), rr * np.sin(a)])
    feet = np.column_stack([(rr + splay) * np.cos(a), np.zeros(n), (rr + splay) * np.sin(a)])
    b.add_all(
        "leg",
        f"{RLB}/leg",
        [
            leg(b, t, f, thick, b.pick(("round", "square", "turned")), b.u(0.6, 0.9))
            for t, f in zip(tops, feet)
        ],
    )
    if b.chance(0.6):
        y = b.u(0.15, 0.35)
        f = y / (HT - tt)
        rad = np.linalg.norm((feet + (tops - feet) * f)[:, [0, 2]], axis=1).mean()
        b.add(
            "ring_stretcher",
            f"{RLB}/circular_stretcher",
            P.ring(rad, thick * 0.25).apply_translation((0, y, 0)),
        )
    if b.chance(0.5):
        ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        h = b.u(0.05, 0.1)
        path = np.column_stack(
            [(rr + 0.01) * np.cos(ang), np.full(48, HT - tt - h / 2), (rr + 0.01) * np.sin(ang)]
        )
        b.add("apron", APRON, P.sweep(path, P.rect_profile(0.018, h, 0.004), up=(0, 1, 0), closed=True))


def drawers(b: Builder) -> None:
    HT, L, Wd, tt = _dims(b, length=(1.0, 1.6), width=(0.55, 0.8))
    _board(b, HT, L, Wd, tt)
    pw = b.u(0.35, 0.5)  # drawer pedestal width
    pt = b.u(0.015, 0.025)
    y_top = HT - tt
    x0 = -L / 2 + b.u(0.0, 0.03)
    x1 = x0 + pw
    depth = Wd - b.u(0.02, 0.06)
    zc = -Wd / 2 + depth / 2
    plinth = b.u(0.0, 0.08)
    b.add_all(
        "side_panel",
        f"{DB}/vertical_side_panel",
        [
            P.rounded_box(
                (pt, y_top - plinth, depth), 0.003, 1, center=(x, plinth + (y_top - plinth) / 2, zc)
            )
            for x in (x0 + pt / 2, x1 - pt / 2)
        ],
    )
    b.add(
        "back_panel",
        f"{DB}/back_panel",
        P.rounded_box(
            (pw - 2 * pt, y_top - plinth, pt),
            0.002,
            1,
            center=((x0 + x1) / 2, plinth + (y_top - plinth) / 2, zc - depth / 2 + pt / 2),
        ),
    )
    b.add(
        "bottom_panel",
        f"{DB}/bottom_panel",
        P.rounded_box((pw - 2 * pt, pt, depth), 0.002, 1, center=((x0 + x1) / 2, plinth + pt / 2, zc)),
    )
    n = int(b.rng.integers(2, 5))
    gap = 0.004
    hd = (y_top - plinth - pt - gap * (n + 1)) / n
    fronts, handles = [], []
    for k in range(n):
        yc = plinth + pt + gap + hd / 2 + k * (hd + gap)
        fronts.append(
            P.rounded_box(
                (pw - 2 * pt - 2 * gap, hd, 0.018),
                0.003,
                2,
                center=((x0 + x1) / 2, yc, zc + depth / 2 - 0.009),
            )
        )
        handles.append(_handle(b, ((x0 + x1) / 2, yc + hd * 0.25, zc + depth / 2)))
    b.add_all("drawer_front", f"{DB}/drawer/drawer_box/drawer_front", fronts)
    b.add_all("drawer_handle", f"{DB}/drawer/handle", handles)
    # the other end stands on legs or on one more side panel
    if b.chance(0.5):
        thick = b.u(0.035, 0.06)
        xs = L / 2 - thick / 2 - 0.01
        b.add_all(
            "leg",
            f"{DB}/leg",
            [
                leg(
                    b,
                    (xs, y_top, sz * (Wd / 2 - thick)),
                    (xs, 0, sz * (Wd / 2 - thick)),
                    thick,
                    b.pick(("round", "square")),
                    0.8,
                )
                for sz in (-1, 1)
            ],
        )
    else:
        b.add(
            "end_panel",
            f"{DB}/vertical_side_panel",
            P.rounded_box((pt * 1.5, y_top, depth), 0.003, 1, center=(L / 2 - pt, y_top / 2, zc)),
        )
    if b.chance(0.5):
        b.add(
            "modesty_panel",
            f"{DB}/back_panel",
            P.rounded_box(
                (L / 2 - x1 - 0.05, b.u(0.2, 0.4), pt),
                0.002,
                1,
                center=((x1 + L / 2 - 0.05) / 2 + 0.0, y_top - 0.2, zc - depth / 2 + 0.03),
            ),
        )


def _handle(b: Builder, at) -> trimesh.Trimesh:
    at = np.asarray(at, float)
    if b.chance(0.5):
        w = b.u(0.06, 0.14)
        pts = [at + (-w / 2, 0, 0.0), at + (-w / 2, 0, 0.025), at + (w / 2, 0, 0.025), at + (w / 2, 0, 0.0)]
        return P.tube(P.fillet(pts, 0.008, 4), 0.005, 8, up=(0, 1, 0))
    return (
        P.lathe([(0, 0), (0.006, 0), (0.006, 0.012), (0.013, 0.018), (0.012, 0.026), (0, 0.028)], 12)
        .apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
        .apply_translation(at)
    )


def shelf(b: Builder) -> None:
    HT, L, Wd, tt = _dims(b, length=(0.6, 1.4), width=(0.4, 0.8))
    thick = b.u(0.03, 0.06)
    inset = thick / 2 + b.u(0.0, 0.03)
    _board(b, HT, L, Wd, tt)
    xs, zs = L / 2 - inset, Wd / 2 - inset
    _corner_legs(
        b, HT - tt, xs, zs, thick, b.pick(("square", "round")), 0.0, b.u(0.8, 1.0), label=f"{DB}/leg"
    )
    n = b.pick((1, 1, 2))
    ys = np.linspace(b.u(0.08, 0.2), HT * 0.55, n) if n > 1 else [b.u(0.1, 0.3)]
    b.add_all(
        "shelf",
        f"{DB}/shelf",
        [P.rounded_box((2 * xs, b.u(0.015, 0.03), 2 * zs), 0.003, 2, center=(0, y, 0)) for y in ys],
    )
    if b.chance(0.4):
        hd = b.u(0.08, 0.14)
        b.add(
            "drawer_front",
            f"{DB}/drawer/drawer_box/drawer_front",
            P.rounded_box((2 * xs - thick, hd, 0.018), 0.003, 2, center=(0, HT - tt - hd / 2 - 0.005, zs)),
        )
        b.add("drawer_handle", f"{DB}/drawer/handle", _handle(b, (0, HT - tt - hd / 2 - 0.005, zs + 0.009)))


def glass_top(b: Builder) -> None:
    HT, L, Wd, _ = _dims(b, length=(0.8, 1.8), width=(0.6, 1.0))
    gt = b.u(0.008, 0.015)
    r = b.u(0.01, 0.02)
    b.add("glass_top", GLASS, P.rounded_box((L, gt, Wd), gt * 0.4, 2, center=(0, HT - gt / 2, 0)))
    xs, zs = L / 2 - b.u(0.03, 0.1), Wd / 2 - b.u(0.03, 0.1)
    y = HT - gt - r
    corners = np.array([(-xs, y, zs), (xs, y, zs), (xs, y, -zs), (-xs, y, -zs)])
    b.add_all("frame_bar", APRON, ring_between(corners, r))
    if b.chance(0.5):
        b.add_all("leg", f"{RLB}/leg", [P.rod((c[0], 0, c[2]), c + (0, r, 0), r, r, 12) for c in corners])
    else:  # two sled frames: runners on the floor, uprights at both ends
        legs, runners = [], []
        for sx in (-1, 1):
            x = sx * xs
            path = P.fillet([(x, y, zs), (x, r, zs), (x, r, -zs), (x, y, -zs)], 0.05, 6)
            split = [0, 1 + 3, 1 + 7 + 3, len(path) - 1]
            legs += [
                P.tube(path[split[0] : split[1] + 1], r, 12, up=(1, 0, 0)),
                P.tube(path[split[2] : split[3] + 1], r, 12, up=(1, 0, 0)),
            ]
            runners.append(P.tube(path[split[1] : split[2] + 1], r, 12, up=(1, 0, 0)))
        b.add_all("leg", f"{RLB}/leg", legs)
        b.add_all("runner", f"{RLB}/runner", runners)


def star_base(b: Builder) -> None:
    HT, tt = b.u(0.72, 1.05), b.u(0.02, 0.04)
    _round_board(b, HT, b.u(0.3, 0.45), tt)
    n = b.pick((4, 5))
    R = b.u(0.25, 0.35)
    a = np.arange(n) * 2 * np.pi / n
    h = b.u(0.03, 0.06)
    legs = [
        leg(
            b,
            (0.04 * np.cos(t), h, 0.04 * np.sin(t)),
            (R * np.cos(t), 0.01, R * np.sin(t)),
            b.u(0.04, 0.06),
            "square",
            0.6,
            0.006,
        )
        for t in a
    ]
    b.add_all("leg", f"{RT}/table_base/star_leg_base/star_leg_set/leg", legs)
    col_r = b.u(0.025, 0.05)
    b.add(
        "column",
        f"{RT}/table_base/star_leg_base/central_support",
        P.rod((0, 0.01, 0), (0, HT - tt + 0.002, 0), col_r * 1.2, col_r, 20),
    )


FAMILIES = {
    "four_leg": four_leg,
    "apron": apron,
    "pedestal": pedestal,
    "trestle": trestle,
    "round": round_table,
    "drawers": drawers,
    "shelf": shelf,
    "glass_top": glass_top,
    "star_base": star_base,
}
