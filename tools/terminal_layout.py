"""The airport terminal's floor plan as data: where every hall, block, sign and gate is.

``tools/terminal_geometry.py`` turns it into boxes and ``tools/terminal_routes.py`` into
landmarks and destinations; both read the same :class:`TerminalLayout`, so a sign's node,
its landmark and the routes that name it cannot drift apart.

Scenario frame: metres, z up, origin at the south-west corner, x east, y north. The terminal
is ``segments`` slices of 75 m side by side (x), 180 m deep (y): the check-in hall (south,
y 0-50, a mezzanine over its north 10 m), the security checkpoint (y 50-70, in the middle),
the airside hall (y 70-110) and, per segment, a 22 m pier (y 110-180) with 12 gates.
Everything is deterministic: no randomness, no dependence on anything but ``segments``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Axis = Literal["x", "y"]
Rect = tuple[float, float, float, float]  # (x0, y0, x1, y1)

SEGMENT_W_M = 75.0
DEPTH_M = 180.0
WALL_T_M = 0.2
WALL_H_M = 4.5
#: Every sign hangs between these heights (its bottom and top edges).
SIGN_BOTTOM_M, SIGN_TOP_M = 2.5, 3.0
SIGN_Z_M = (SIGN_BOTTOM_M + SIGN_TOP_M) / 2.0
SIGN_H_M = SIGN_TOP_M - SIGN_BOTTOM_M
#: Underside of the lintels over the checkpoint and the pier mouths, and of the mezzanine edge.
LINTEL_BOTTOM_M = 2.4

HALL_Y_M = (0.0, 50.0)
MEZZANINE_Y_M = (40.0, 49.9)
MEZZANINE_UNDERSIDE_M = 3.6
MEZZANINE_EDGE_Y_M = (40.0, 40.3)
SECURITY_Y_M = (50.0, 70.0)
AIRSIDE_Y_M = (70.0, 110.0)
FACADE_Y_M = 110.0  # centre line of the airside hall's north wall
PIER_Y_M = (110.0, DEPTH_M)
PIER_HALF_W_M = 11.0  # pier wall centre lines at the pier's centre +- this
PIER_CENTRE_LOCAL_M = 37.5  # pier centre, from its segment's west edge
GATES_PER_SIDE = 6
GATE_PITCH_M = 11.0
FIRST_GATE_LINE_M = 114.0  # y of the first partition line of a pier's gate lounges
LANE_W_M = 3.6
BASE_Y_M = 11.0
HALL_SIGN_OFFSET_M = 6.0  # the hall's wayfinding signs hang this far west/east of the base
HALL_SIGN_NORTH_Y_M = 18.0
HALL_SIGN_PITCH_M = 3.0

PIER_LETTERS = "ABCDEFGH"
MAX_SEGMENTS = len(PIER_LETTERS)
ORDINAL = ["first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth"]

#: Airside shops, two per segment (west and east of its pier): slug, title, aliases.
AIRSIDE_SHOPS: list[tuple[str, str, list[str]]] = [
    ("newsagent", "Newsagent", ["newspapers", "magazines"]),
    ("pharmacy", "Pharmacy", ["chemist", "medicine"]),
    ("coffee_bar", "Coffee bar", ["coffee", "espresso"]),
    ("bookshop", "Bookshop", ["books", "bookstore"]),
    ("electronics", "Electronics", ["chargers", "headphones"]),
    ("fashion", "Fashion", ["clothes"]),
    ("restaurant", "Restaurant", ["food", "dinner"]),
    ("chocolate", "Chocolate shop", ["sweets", "chocolates"]),
    ("sports_bar", "Sports bar", ["bar", "beer"]),
    ("toys", "Toy shop", ["toys"]),
    ("perfume", "Perfumery", ["perfume", "cosmetics"]),
    ("sushi", "Sushi bar", ["sushi", "japanese food"]),
    ("jeweller", "Jeweller", ["watches", "jewellery"]),
    ("bakery", "Bakery", ["bread", "pastries"]),
    ("travel_goods", "Travel goods", ["suitcases", "luggage"]),
    ("wine", "Wine shop", ["wine"]),
]


@dataclass(frozen=True, kw_only=True)
class Sign:
    """A thin board hung between SIGN_BOTTOM_M and SIGN_TOP_M: one mesh node, one landmark."""

    node: str
    landmark: str
    center_m: tuple[float, float, float]
    width_m: float
    normal: Axis
    height_m: float = SIGN_H_M


@dataclass(frozen=True, kw_only=True)
class Gate:
    pier: str  # letter
    number: int  # 1..12: odd on the pier's west side, even on its east side
    side: Literal["west", "east"]
    nth: int  # 0-based position along its side, from the pier mouth
    center_y_m: float
    wall_x_m: float  # inner face of the pier wall it opens in
    out: float  # +1 when the lounge lies east of that wall, -1 west
    sign: Sign  # blade sign over the lounge, facing along the pier
    door_sign: Sign  # number board above the gate door, on the wall
    destination_xy: tuple[float, float]

    @property
    def code(self) -> str:
        return f"{self.pier}{self.number}"


@dataclass(frozen=True, kw_only=True)
class Pier:
    letter: str
    segment: int
    center_x_m: float
    sign: Sign  # on the mouth lintel's hall face
    gates: list[Gate]

    @property
    def inner_x_m(self) -> tuple[float, float]:
        h = PIER_HALF_W_M - WALL_T_M / 2.0
        return (self.center_x_m - h, self.center_x_m + h)


@dataclass(frozen=True, kw_only=True)
class Block:
    """A solid unit with no floor inside (shop, toilets): a box and the sign of its front."""

    slug: str
    title: str
    aliases: list[str]
    rect: Rect
    height_m: float
    sign: Sign
    destination_xy: tuple[float, float]
    segment: int | None = None  # airside units: the segment (pier) they stand by
    side: Literal["west", "east"] | None = None  # which side of that pier


@dataclass(frozen=True, kw_only=True)
class Island:
    """A check-in island: a belt, a back partition and counters on both long sides."""

    number: int
    center_x_m: float
    y_m: tuple[float, float]
    sign: Sign
    destination_xy: tuple[float, float]


@dataclass(kw_only=True)
class TerminalLayout:
    """The plan of a terminal of ``segments`` 75 m slices (1..8)."""

    segments: int
    piers: list[Pier] = field(init=False)
    islands: list[Island] = field(init=False)
    shops: list[Block] = field(init=False)  # airside units by pier, then duty free, cafe
    toilets: list[Block] = field(init=False)  # landside first, then one by each pier
    hall_signs: dict[str, Sign] = field(init=False)  # wayfinding around the information desk

    def __post_init__(self) -> None:
        if not 1 <= self.segments <= MAX_SEGMENTS:
            raise ValueError(f"segments must be 1..{MAX_SEGMENTS}, not {self.segments}")
        self.piers = [self._pier(k) for k in range(self.segments)]
        self.islands = [self._island(k, j) for k in range(self.segments) for j in range(2)]
        self.shops = [
            self._airside_shop(k, side) for k in range(self.segments) for side in ("west", "east")
        ]
        self.shops += [self._duty_free(), self._landside_cafe()]
        self.toilets = [self._landside_toilets()]
        self.toilets += [self._airside_toilets(k) for k in range(self.segments)]
        self.hall_signs = self._hall_signs()

    # --- overall figures ---------------------------------------------------------------------

    @property
    def width_m(self) -> float:
        return SEGMENT_W_M * self.segments

    @property
    def center_x_m(self) -> float:
        return self.width_m / 2.0

    @property
    def lanes(self) -> int:
        """Security lanes: two, plus one per segment."""
        return 2 + self.segments

    @property
    def checkpoint_x_m(self) -> tuple[float, float]:
        half = self.lanes * LANE_W_M / 2.0
        return (self.center_x_m - half, self.center_x_m + half)

    @property
    def base_xy(self) -> tuple[float, float]:
        return (self.center_x_m, BASE_Y_M)

    @property
    def duty_free(self) -> Block:
        return next(b for b in self.shops if b.slug == "duty_free")

    @property
    def info_desk_rect(self) -> Rect:
        cx = self.center_x_m
        return (cx - 2.0, 14.0, cx + 2.0, 15.0)

    @property
    def information_sign(self) -> Sign:
        return Sign(
            node="Sign_Information",
            landmark="information_sign",
            center_m=(self.center_x_m, 14.5, SIGN_Z_M),
            width_m=1.6,
            normal="y",
        )

    @property
    def security_sign(self) -> Sign:
        return Sign(
            node="Sign_Security",
            landmark="security_sign",
            center_m=(self.center_x_m, SECURITY_Y_M[0] - 0.03, SIGN_Z_M),
            width_m=4.0,
            normal="y",
        )

    @property
    def security_destination_xy(self) -> tuple[float, float]:
        return (self.center_x_m, SECURITY_Y_M[0] - 3.0)

    def hall_columns_xy(self) -> list[tuple[float, float]]:
        """Roof columns of the check-in hall (y 8) and the airside hall (y 92): every 15 m,
        none within 6 m of the information desk, none inside the duty free."""
        out = []
        dx0, dy0, dx1, dy1 = self.duty_free.rect
        for k in range(self.segments):
            for j in range(5):
                x = SEGMENT_W_M * k + 7.5 + 15.0 * j
                if abs(x - self.center_x_m) >= 6.0:
                    out.append((x, 8.0))
                if not (dx0 - 1.0 <= x <= dx1 + 1.0 and dy0 - 1.0 <= 92.0 <= dy1 + 1.0):
                    out.append((x, 92.0))
        return out

    def mezzanine_columns_x(self) -> list[float]:
        """Columns under the mezzanine's edge every 15 m, none in front of the checkpoint."""
        c0, c1 = self.checkpoint_x_m
        xs = [SEGMENT_W_M * k + 7.5 + 15.0 * j for k in range(self.segments) for j in range(5)]
        return [x for x in xs if not c0 - 1.0 <= x <= c1 + 1.0]

    # --- piers and gates ---------------------------------------------------------------------

    def _pier(self, k: int) -> Pier:
        letter = PIER_LETTERS[k]
        xc = SEGMENT_W_M * k + PIER_CENTRE_LOCAL_M
        gates = []
        for nth in range(GATES_PER_SIDE):
            for side in ("west", "east"):
                gates.append(self._gate(letter, xc, nth, side))
        sign = Sign(
            node=f"Sign_Pier_{letter}",
            landmark=f"pier_{letter.lower()}_sign",
            center_m=(xc, FACADE_Y_M - WALL_T_M / 2.0 - 0.03, SIGN_Z_M),
            width_m=4.0,
            normal="y",
        )
        return Pier(letter=letter, segment=k, center_x_m=xc, sign=sign, gates=gates)

    @staticmethod
    def _gate(letter: str, xc: float, nth: int, side: Literal["west", "east"]) -> Gate:
        number = 2 * nth + (1 if side == "west" else 2)
        out = 1.0 if side == "west" else -1.0
        wall = xc - out * (PIER_HALF_W_M - WALL_T_M / 2.0)
        line = FIRST_GATE_LINE_M + GATE_PITCH_M * nth
        cy = line + GATE_PITCH_M / 2.0
        code = f"{letter}{number}"
        sign = Sign(
            node=f"Sign_Gate_{code}",
            landmark=f"gate_{code.lower()}_sign",
            center_m=(wall + out * 1.0, line + 1.2, SIGN_Z_M),
            width_m=1.2,
            normal="y",
        )
        door_sign = Sign(
            node=f"Sign_Gate_{code}_door",
            landmark=f"gate_{code.lower()}_door_sign",
            center_m=(wall + out * 0.03, cy + 3.0, 2.7),
            width_m=0.8,
            height_m=0.4,
            normal="x",
        )
        return Gate(
            pier=letter,
            number=number,
            side=side,
            nth=nth,
            center_y_m=cy,
            wall_x_m=wall,
            out=out,
            sign=sign,
            door_sign=door_sign,
            destination_xy=(round(wall + out * 3.2, 3), round(cy - 1.0, 3)),
        )

    # --- check-in --------------------------------------------------------------------------

    def _island(self, k: int, j: int) -> Island:
        number = 2 * k + j + 1
        cx = SEGMENT_W_M * k + (20.0 if j == 0 else 55.0)
        sign = Sign(
            node=f"Sign_Checkin_{number}",
            landmark=f"checkin_{number}_sign",
            center_m=(cx, 21.5, SIGN_Z_M),
            width_m=2.4,
            normal="y",
        )
        return Island(
            number=number,
            center_x_m=cx,
            y_m=(22.0, 38.0),
            sign=sign,
            destination_xy=(cx - 4.4, 30.0),
        )

    # --- shops and toilets -------------------------------------------------------------------

    def _airside_shop(self, k: int, side: Literal["west", "east"]) -> Block:
        slug, title, aliases = AIRSIDE_SHOPS[2 * k + (0 if side == "west" else 1)]
        xo = SEGMENT_W_M * k
        pier_face = PIER_HALF_W_M + WALL_T_M / 2.0
        xc = xo + PIER_CENTRE_LOCAL_M
        x0, x1 = (xo + 12.5, xc - pier_face) if side == "west" else (xc + pier_face, xo + 62.5)
        y0 = 100.0
        sign = Sign(
            node=f"Sign_Shop_{slug}",
            landmark=f"shop_{slug}_sign",
            center_m=((x0 + x1) / 2.0, y0 - 0.03, SIGN_Z_M),
            width_m=3.0,
            normal="y",
        )
        return Block(
            slug=slug,
            title=title,
            aliases=aliases,
            rect=(x0, y0, x1, FACADE_Y_M - WALL_T_M / 2.0),
            height_m=WALL_H_M,
            sign=sign,
            destination_xy=(round((x0 + x1) / 2.0, 3), y0 - 1.5),
            segment=k,
            side=side,
        )

    def _duty_free(self) -> Block:
        cx = self.center_x_m
        y0 = 78.0
        return Block(
            slug="duty_free",
            title="Duty free",
            aliases=["duty-free", "tax free", "perfume and spirits"],
            rect=(cx - 9.0, y0, cx + 9.0, 88.0),
            height_m=WALL_H_M,
            sign=Sign(
                node="Sign_Shop_duty_free",
                landmark="shop_duty_free_sign",
                center_m=(cx, y0 - 0.03, SIGN_Z_M),
                width_m=5.0,
                normal="y",
            ),
            destination_xy=(cx, y0 - 2.0),
        )

    def _landside_cafe(self) -> Block:
        x0 = self.checkpoint_x_m[1] + 3.0
        y0 = 44.0
        return Block(
            slug="cafe",
            title="Cafe",
            aliases=["coffee shop", "snacks", "landside cafe"],
            rect=(x0, y0, x0 + 10.0, SECURITY_Y_M[0]),
            height_m=MEZZANINE_UNDERSIDE_M,
            sign=Sign(
                node="Sign_Shop_cafe",
                landmark="shop_cafe_sign",
                center_m=(x0 + 5.0, y0 - 0.03, SIGN_Z_M),
                width_m=3.0,
                normal="y",
            ),
            destination_xy=(x0 + 5.0, y0 - 2.0),
        )

    def _landside_toilets(self) -> Block:
        x1 = self.checkpoint_x_m[0] - 3.0
        x0 = x1 - 10.0
        y0 = 44.0
        return Block(
            slug="toilets_landside",
            title="Toilets (check-in hall)",
            aliases=["toilets", "restroom", "wc", "bathroom"],
            rect=(x0, y0, x1, SECURITY_Y_M[0]),
            height_m=MEZZANINE_UNDERSIDE_M,
            sign=Sign(
                node="Sign_Toilets_landside",
                landmark="toilets_landside_sign",
                center_m=(x0 + 5.0, y0 - 0.7, SIGN_Z_M),
                width_m=1.2,
                normal="x",
            ),
            destination_xy=(x0 + 2.5, y0 - 2.0),
        )

    def _airside_toilets(self, k: int) -> Block:
        letter = PIER_LETTERS[k]
        xo = SEGMENT_W_M * k
        x0, x1, y0 = xo + 62.6, xo + 73.5, 102.0
        return Block(
            slug=f"toilets_{letter.lower()}",
            title=f"Toilets by pier {letter}",
            aliases=[f"toilets {letter.lower()}", f"restroom {letter.lower()}"],
            rect=(x0, y0, x1, FACADE_Y_M - WALL_T_M / 2.0),
            height_m=WALL_H_M,
            sign=Sign(
                node=f"Sign_Toilets_{letter}",
                landmark=f"toilets_{letter.lower()}_sign",
                center_m=((x0 + x1) / 2.0, y0 - 0.7, SIGN_Z_M),
                width_m=1.2,
                normal="x",
            ),
            destination_xy=(round(x0 + 3.0, 3), y0 - 1.5),
            segment=k,
        )

    # --- the wayfinding signs around the information desk -------------------------------------

    def _hall_signs(self) -> dict[str, Sign]:
        """Key -> sign: ``gates_<letter>`` per pier, ``security``, ``shops``, ``toilets``,
        ``checkin_west``, ``checkin_east``. Piers west of the desk get a sign on its west
        side, those east of it on its east side, a pier straight ahead one in the north row."""
        cx = self.center_x_m
        west = [f"gates_{p.letter.lower()}" for p in self.piers if p.center_x_m < cx - 1.0]
        east = [f"gates_{p.letter.lower()}" for p in self.piers if p.center_x_m > cx + 1.0]
        ahead = [f"gates_{p.letter.lower()}" for p in self.piers if abs(p.center_x_m - cx) <= 1.0]
        west.append("checkin_west")
        east.append("checkin_east")
        north = ["toilets", "security", "shops"] + ahead
        signs: dict[str, Sign] = {}
        for keys, x in ((west, cx - HALL_SIGN_OFFSET_M), (east, cx + HALL_SIGN_OFFSET_M)):
            for i, key in enumerate(keys):
                y = BASE_Y_M + HALL_SIGN_PITCH_M * (i - (len(keys) - 1) / 2.0)
                signs[key] = self._hall_sign(key, (x, y), "x")
        for i, key in enumerate(north):
            x = cx + 3.2 * (i - (len(north) - 1) / 2.0)
            signs[key] = self._hall_sign(key, (x, HALL_SIGN_NORTH_Y_M), "y")
        return signs

    @staticmethod
    def _hall_sign(key: str, xy: tuple[float, float], normal: Axis) -> Sign:
        camel = "_".join(part.capitalize() for part in key.split("_"))
        return Sign(
            node=f"Sign_Hall_{camel}",
            landmark=f"hall_{key}_sign",
            center_m=(round(xy[0], 3), round(xy[1], 3), SIGN_Z_M),
            width_m=2.4,
            normal=normal,
        )

    # --- every sign, for the geometry and the landmarks ----------------------------------------

    def signs(self) -> list[Sign]:
        out: list[Sign] = []
        for p in self.piers:
            out.append(p.sign)
            for g in p.gates:
                out += [g.sign, g.door_sign]
        out += [i.sign for i in self.islands]
        out += [b.sign for b in self.shops + self.toilets]
        out += list(self.hall_signs.values())
        out += [self.information_sign, self.security_sign]
        return out
