"""Boxes of the airport terminal (``tools/terminal_layout.py``): floors, walls, mezzanine,
security lanes, check-in islands, piers with their gates, shops, toilets and signs.

Floors lie only where people walk: shops, toilets and back-of-house blocks are solid boxes
with no floor inside (as in the mall), so the navigation grid leaves no island in them.
Everything else stands on the floor (counters, desks, seats, x-ray machines, columns) and is
found by the navigation grid's downward rays and cross-sections.
"""

from __future__ import annotations

from collections.abc import Iterable

from scenegen import DOOR_RGBA, FRONT_RGBA, FURNITURE_RGBA, SIGN_RGBA, Opening, SceneBuilder
from terminal_layout import (
    AIRSIDE_Y_M,
    DEPTH_M,
    FACADE_Y_M,
    FIRST_GATE_LINE_M,
    GATE_PITCH_M,
    GATES_PER_SIDE,
    HALL_Y_M,
    LANE_W_M,
    LINTEL_BOTTOM_M,
    MEZZANINE_EDGE_Y_M,
    MEZZANINE_UNDERSIDE_M,
    MEZZANINE_Y_M,
    PIER_HALF_W_M,
    PIER_Y_M,
    SECURITY_Y_M,
    WALL_H_M,
    WALL_T_M,
    Block,
    Pier,
    Rect,
    TerminalLayout,
)

COLUMN_HALF_M = 0.3  # columns are 0.6 m square: none leaves free floor inside it
COLUMN_RGBA = (175, 175, 170, 255)
PARTITION_RGBA = (190, 200, 210, 255)
MEZZANINE_RGBA = (215, 215, 210, 255)


def rect_minus(outer: Rect, holes: Iterable[Rect]) -> list[Rect]:
    """``outer`` less the axis-aligned ``holes`` (clipped to it), as a few rectangles: cut
    in x at every hole edge, then in y within each strip; neighbouring strips with the same
    y spans are merged."""
    x0, y0, x1, y1 = outer
    clipped = [
        (max(h[0], x0), max(h[1], y0), min(h[2], x1), min(h[3], y1))
        for h in holes
        if h[2] > x0 and h[0] < x1 and h[3] > y0 and h[1] < y1
    ]
    xs = sorted({x0, x1, *(h[0] for h in clipped), *(h[2] for h in clipped)})
    strips: list[tuple[float, float, list[tuple[float, float]]]] = []
    for a, b in zip(xs, xs[1:], strict=False):
        if b - a < 1e-9:
            continue
        cover = sorted((h[1], h[3]) for h in clipped if h[0] < b - 1e-9 and h[2] > a + 1e-9)
        spans, cursor = [], y0
        for c0, c1 in cover:
            if c0 > cursor + 1e-9:
                spans.append((cursor, c0))
            cursor = max(cursor, c1)
        if y1 > cursor + 1e-9:
            spans.append((cursor, y1))
        if strips and strips[-1][2] == spans and abs(strips[-1][1] - a) < 1e-9:
            strips[-1] = (strips[-1][0], b, spans)
        else:
            strips.append((a, b, spans))
    return [(a, s0, b, s1) for a, b, spans in strips for s0, s1 in spans]


def build_geometry(layout: TerminalLayout) -> SceneBuilder:
    """Every part of the terminal, z up, one named node per kind of part."""
    sb = SceneBuilder()
    _floors(sb, layout)
    _outer_walls(sb, layout)
    _mezzanine(sb, layout)
    _security(sb, layout)
    _checkin(sb, layout)
    for pier in layout.piers:
        _pier(sb, pier)
    for block in layout.shops + layout.toilets:
        _block(sb, block)
    for x, y in layout.hall_columns_xy():
        _column(sb, "Column_Hall", x, y, WALL_H_M)
    x0, y0, x1, y1 = layout.info_desk_rect
    sb.add_box("Info_Desk", (x0, y0, 0.0), (x1, y1, 1.1), rgba=FURNITURE_RGBA)
    for sign in layout.signs():
        sb.panel(
            sign.node,
            center_m=sign.center_m,
            width_m=sign.width_m,
            height_m=sign.height_m,
            normal=sign.normal,
            rgba=SIGN_RGBA,
        )
    return sb


def _floors(sb: SceneBuilder, layout: TerminalLayout) -> None:
    w = layout.width_m
    landside = [b.rect for b in layout.shops + layout.toilets if b.rect[1] < HALL_Y_M[1]]
    airside = [b.rect for b in layout.shops + layout.toilets if b.rect[1] >= AIRSIDE_Y_M[0]]
    for name, outer, holes in (
        ("Floor_Landside", (0.0, HALL_Y_M[0], w, HALL_Y_M[1]), landside),
        ("Floor_Security", _xy(layout.checkpoint_x_m, SECURITY_Y_M), []),
        ("Floor_Airside", (0.0, AIRSIDE_Y_M[0], w, AIRSIDE_Y_M[1]), airside),
    ):
        for x0, y0, x1, y1 in rect_minus(outer, holes):
            sb.floor(name, x_m=(x0, x1), y_m=(y0, y1))
    for pier in layout.piers:
        xc = pier.center_x_m
        sb.floor(
            f"Floor_Pier_{pier.letter}",
            x_m=(xc - PIER_HALF_W_M, xc + PIER_HALF_W_M),
            y_m=PIER_Y_M,
        )


def _xy(x: tuple[float, float], y: tuple[float, float]) -> Rect:
    return (x[0], y[0], x[1], y[1])


def _outer_walls(sb: SceneBuilder, layout: TerminalLayout) -> None:
    w, h, t = layout.width_m, WALL_H_M, WALL_T_M
    sb.wall("Wall_S", along="x", at_m=t / 2.0, span_m=(0.0, w), height_m=h)
    for name, x in (("Wall_W", t / 2.0), ("Wall_E", w - t / 2.0)):
        sb.wall(name, along="y", at_m=x, span_m=(t, FACADE_Y_M + t / 2.0), height_m=h)
    span = (t, w - t)
    mouths = []
    for pier in layout.piers:
        a, b = pier.inner_x_m
        mouths.append(Opening(start_m=a - span[0], end_m=b - span[0], top_m=LINTEL_BOTTOM_M))
    sb.wall("Wall_Facade_N", along="x", at_m=FACADE_Y_M, span_m=span, height_m=h, openings=mouths)


def _mezzanine(sb: SceneBuilder, layout: TerminalLayout) -> None:
    """A slab over the north of the check-in hall; its edge beam comes down to the lintels'
    height, so signs under it are hidden from the back of the hall."""
    w, t = layout.width_m, WALL_T_M
    y0, y1 = MEZZANINE_Y_M
    under = MEZZANINE_UNDERSIDE_M
    sb.add_box("Mezzanine", (t, y0, under), (w - t, y1, under + 0.3), rgba=MEZZANINE_RGBA)
    e0, e1 = MEZZANINE_EDGE_Y_M
    sb.add_box("Mezzanine_edge", (t, e0, LINTEL_BOTTOM_M), (w - t, e1, under), rgba=MEZZANINE_RGBA)
    for x in layout.mezzanine_columns_x():
        _column(sb, "Column_Mezzanine", x, e0 + COLUMN_HALF_M, LINTEL_BOTTOM_M)


def _security(sb: SceneBuilder, layout: TerminalLayout) -> None:
    """Back-of-house blocks either side of the checkpoint, lintels over its entrance and exit,
    lanes between 2.2 m partitions, each with an x-ray belt and a walk-through portal."""
    w, t = layout.width_m, WALL_T_M
    c0, c1 = layout.checkpoint_x_m
    s0, s1 = SECURITY_Y_M
    for x0, x1 in ((t, c0), (c1, w - t)):
        sb.add_box("Security_BoH", (x0, s0, 0.0), (x1, s1, WALL_H_M), open_bottom=True)
    sb.add_box("Lintel_Security_S", (c0, s0, LINTEL_BOTTOM_M), (c1, s0 + 0.3, WALL_H_M))
    sb.add_box("Lintel_Security_N", (c0, s1 - 0.3, LINTEL_BOTTOM_M), (c1, s1, WALL_H_M))
    for j in range(layout.lanes):
        lx = c0 + LANE_W_M * j
        if j > 0:
            sb.add_box(
                "Partition_Security",
                (lx - 0.05, s0 + 1.0, 0.0),
                (lx + 0.05, s1 - 1.0, 2.2),
                rgba=PARTITION_RGBA,
            )
        sb.add_box(
            "Security_Xray",
            (lx + 0.1, s0 + 4.0, 0.0),
            (lx + 0.9, s0 + 12.0, 1.0),
            rgba=FURNITURE_RGBA,
        )
        for p0, p1 in ((lx + 0.9, lx + 1.05), (lx + 3.35, lx + 3.5)):
            sb.add_box("Security_Portal", (p0, s0 + 13.7, 0.0), (p1, s0 + 14.3, 2.2))
        sb.add_box("Security_Portal", (lx + 0.9, s0 + 13.7, 2.2), (lx + 3.5, s0 + 14.3, 2.4))


def _checkin(sb: SceneBuilder, layout: TerminalLayout) -> None:
    for isl in layout.islands:
        cx, (y0, y1) = isl.center_x_m, isl.y_m
        n = isl.number
        sb.add_box(
            f"Checkin_{n}_belt",
            (cx - 1.0, y0 + 0.5, 0.0),
            (cx + 1.0, y1 - 0.5, 0.9),
            rgba=FURNITURE_RGBA,
        )
        sb.add_box(
            f"Partition_Checkin_{n}",
            (cx - 0.06, y0 + 0.5, 0.0),
            (cx + 0.06, y1 - 0.5, 2.4),
            rgba=PARTITION_RGBA,
        )
        for j in range(round((y1 - y0) / 2.0)):
            c0 = y0 + 2.0 * j + 0.2
            for x0, x1 in ((cx - 3.2, cx - 2.4), (cx + 2.4, cx + 3.2)):
                sb.add_box(
                    f"Checkin_{n}_counters",
                    (x0, c0, 0.0),
                    (x1, c0 + 1.6, 1.05),
                    rgba=FURNITURE_RGBA,
                )


def _pier(sb: SceneBuilder, pier: Pier) -> None:
    """Walls, columns, the partitions between gate lounges, each gate's desk, seats and door."""
    xc, t, h = pier.center_x_m, WALL_T_M, WALL_H_M
    letter = pier.letter
    ys = (FACADE_Y_M + t / 2.0, DEPTH_M - t)
    for side, x in (("W", xc - PIER_HALF_W_M), ("E", xc + PIER_HALF_W_M)):
        sb.wall(f"Wall_Pier_{letter}_{side}", along="y", at_m=x, span_m=ys, height_m=h)
    sb.wall(
        f"Wall_Pier_{letter}_N",
        along="x",
        at_m=DEPTH_M - t / 2.0,
        span_m=(xc - PIER_HALF_W_M - t / 2.0, xc + PIER_HALF_W_M + t / 2.0),
        height_m=h,
    )
    wall_in = PIER_HALF_W_M - t / 2.0
    for g in range(GATES_PER_SIDE):
        line = FIRST_GATE_LINE_M + GATE_PITCH_M * g
        for out in (1.0, -1.0):
            _column(sb, f"Column_Pier_{letter}", xc - out * 5.0, line, h)
            wall = xc - out * wall_in
            x0, x1 = sorted((wall, wall + out * 3.5))
            sb.add_box(
                f"Partition_Pier_{letter}",
                (x0, line - 0.05, 0.0),
                (x1, line + 0.05, 2.3),
                rgba=PARTITION_RGBA,
            )
    for gate in pier.gates:
        wall, out, cy = gate.wall_x_m, gate.out, gate.center_y_m
        x0, x1 = sorted((wall + out * 1.2, wall + out * 1.9))
        sb.add_box(
            f"Gate_{gate.code}_desk",
            (x0, cy - 1.0, 0.0),
            (x1, cy + 1.0, 1.0),
            rgba=FURNITURE_RGBA,
        )
        x0, x1 = sorted((wall + out * 2.6, wall + out * 3.2))
        sb.add_box(
            f"Gate_{gate.code}_seats",
            (x0, cy + 1.5, 0.0),
            (x1, cy + 4.5, 0.45),
            rgba=FURNITURE_RGBA,
        )
        sb.panel(
            f"Door_Gate_{gate.code}",
            center_m=(wall + out * 0.03, cy + 3.0, 1.1),
            width_m=1.4,
            height_m=2.2,
            normal="x",
            rgba=DOOR_RGBA,
        )


def _block(sb: SceneBuilder, block: Block) -> None:
    x0, y0, x1, y1 = block.rect
    toilets = block.slug.startswith("toilets_")
    node = f"Toilets_{block.slug[len('toilets_') :]}" if toilets else f"Shop_{block.slug}"
    sb.add_box(node, (x0, y0, 0.0), (x1, y1, block.height_m), rgba=FRONT_RGBA, open_bottom=True)


def _column(sb: SceneBuilder, name: str, x: float, y: float, height_m: float) -> None:
    c = COLUMN_HALF_M
    sb.add_box(name, (x - c, y - c, 0.0), (x + c, y + c, height_m), rgba=COLUMN_RGBA)
