"""Words from steps: the wording of each language is data (``wording/<language>.toml``), the
sentences are built here, so another language is another file.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from svp.routes.models import Route, RouteStep

WORDING_DIR = Path(__file__).resolve().parent / "wording"

#: The first leg goes "towards" the pointed landmark when their bearings differ by less (deg).
TOWARDS_DEG = 15.0
#: A turn under this is "slight", over SHARP_TURN_DEG "sharp" (deg).
SLIGHT_TURN_DEG = 60.0
SHARP_TURN_DEG = 135.0


def capitalised(text: str) -> str:
    return text[:1].upper() + text[1:]


def _how(turn_deg: float | None) -> str:
    """How sharp a turn is said to be (a key of the wording's ``[turn]``)."""
    deg = float(turn_deg or 90.0)
    return "slight" if deg < SLIGHT_TURN_DEG else "sharp" if deg > SHARP_TURN_DEG else "normal"


@dataclass(frozen=True)
class Wording:
    """One language's templates (see ``wording/en.toml``)."""

    table: dict[str, Any]
    _bare: tuple[re.Pattern[str], ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        pats = tuple(re.compile(p) for p in self.table.get("articles", {}).get("bare", []))
        object.__setattr__(self, "_bare", pats)

    @classmethod
    def load(cls, language: str = "en") -> Wording:
        path = WORDING_DIR / f"{language}.toml"
        if not path.is_file():
            known = sorted(p.stem for p in WORDING_DIR.glob("*.toml"))
            raise ValueError(f"no wording for language {language!r} (known: {', '.join(known)})")
        return cls(tomllib.loads(path.read_text()))

    @property
    def speaking_rate_wps(self) -> float:
        return float(self.table.get("speaking_rate_wps", 2.5))

    def speaking_time_s(self, text: str) -> float:
        """How long the robot takes to say ``text`` at the language's speaking rate."""
        return round(len(text.split()) / self.speaking_rate_wps, 2)

    def _w(self, key: str) -> str:
        return str(self.table["words"][key])

    def _article(self, key: str) -> str:
        return str(self.table["articles"][key])

    def be(self, title: str) -> str:
        """ "is", or "are" for a plural title ("the lockers are ...")."""
        grammar = self.table.get("grammar", {})
        last = title.split()[-1] if title.split() else ""
        plural = grammar.get("plural")
        if plural and re.search(str(plural), last):
            return str(grammar.get("are", "are"))
        return str(grammar.get("is", "is"))

    def is_bare(self, title: str) -> bool:
        """Whether a title is said with no article ("Office 1", "Shop B's front")."""
        return any(p.search(title) for p in self._bare)

    def named(self, title: str, *, article: str = "the") -> str:
        """A title as said in a sentence: with the article (``the``, ``this``, ``that``)
        unless it takes none."""
        if self.is_bare(title):
            return title
        return self._article(article) + title

    def look(self, title: str | None) -> str:
        """What the robot says while pointing at a landmark it calls ``title``."""
        if not title:
            return self._w("look_unnamed")
        return self._w("look").format(landmark=self.named(title))

    def check_seen(self, title: str | None) -> str:
        """What the robot asks once it has pointed ("Do you see the Bookshop sign?")."""
        if not title:
            return self._w("check_seen_unnamed")
        return self._w("check_seen").format(landmark=self.named(title))

    def distance(self, metres: float | None) -> str:
        m = float(metres or 0.0)
        n = max(1, round(m)) if m < 10 else int(5 * round(m / 5))
        return self._w("one_metre") if n == 1 else self._w("metres").format(n=n)

    def ordinal(self, n: int | None) -> str:
        if not n:
            return ""
        return str(self.table["ordinal"].get(str(n), ""))

    @staticmethod
    def says_distance(step: RouteStep, following: RouteStep | None) -> bool:
        """Whether a leg's length is said: nothing at its end tells the visitor to stop.

        A leg's length is said only when nothing else tells the visitor where it ends (Richter's
        context-specific directions): the next turn has no landmark, is not at the end of the
        way and counts no ways, or the walk ends where nothing marks the place.
        """
        if following is None:
            return False
        if following.action in ("left", "right"):
            return following.landmark is None and not following.at_end and not following.ordinal
        if following.action in ("arrive", "ask"):
            return following.landmark is None
        return False

    def step(
        self,
        step: RouteStep,
        *,
        destination: str,
        pointed: str | None,
        centres: Mapping[str, np.ndarray],
        names: Mapping[str, str],
        following: RouteStep | None = None,
        second: str | None = None,
    ) -> str:
        """One step's sentence. ``destination`` is the place's title, ``names`` what the robot
        calls each landmark it may name, ``following`` the next step (not a pass) that ends
        this one's leg."""
        t = self.table["step"]
        dist = self.distance(step.distance_m)
        said = self.says_distance(step, following)
        for_distance = self._w("for_distance").format(distance=dist) if said else ""
        and_walk = self._w("and_walk").format(distance=dist) if said else ""
        place = capitalised(self.named(destination))
        if step.action == "straight":
            title = names.get(step.landmark or "")
            c = centres.get(step.landmark or "")
            if title and c is not None and step.heading_rad is not None:
                art = "this" if step.landmark == pointed else "the"
                to = float(np.arctan2(c[1] - step.at[1], c[0] - step.at[0]))
                off = (to - step.heading_rad + np.pi) % (2 * np.pi) - np.pi
                if abs(np.degrees(off)) <= TOWARDS_DEG:
                    return str(t["straight_towards"]).format(
                        landmark=self.named(title, article=art), for_distance=for_distance
                    )
                return str(t["straight_beside"]).format(
                    landmark=self.named(title, article=art),
                    side=self._w("left") if off > 0 else self._w("right"),
                    for_distance=for_distance,
                )
            return str(t["straight"]).format(for_distance=for_distance)
        if step.action in ("left", "right"):
            direction = self._w(step.action)
            title = names.get(step.landmark or "")
            how = self.table["turn"][_how(step.turn_deg)]
            if title:
                art = "that" if step.landmark == second else "the"
                return str(t["turn_at"]).format(
                    how=how,
                    direction=direction,
                    landmark=self.named(title, article=art),
                    and_walk=and_walk,
                )
            way = self.table["way"][step.way or "corridor"]
            if step.at_end:
                return str(t["turn_end"]).format(way=way, direction=direction, and_walk=and_walk)
            if step.ordinal:
                return str(t["turn_count"]).format(
                    ordinal=self.ordinal(step.ordinal),
                    way=way,
                    direction=direction,
                    and_walk=and_walk,
                )
            return str(t["turn"]).format(how=how, direction=direction, and_walk=and_walk)
        if step.action == "pass":
            return str(t["pass"]).format(
                landmark=self.named(names.get(step.landmark or "", "")),
                side=self._w(step.side or "right"),
            )
        if step.action == "ask":
            title = names.get(step.landmark or "")
            if title:
                return str(t["ask_at"]).format(
                    landmark=self.named(title), destination=self.named(destination)
                )
            return str(t["ask"]).format(destination=self.named(destination))
        be = self.be(destination)
        if step.side is None:
            return str(t["arrive_ahead"]).format(destination=place, **{"is": be})
        ordinal = self.ordinal(step.ordinal) if step.ordinal and step.ordinal > 1 else ""
        return str(t["arrive"]).format(
            destination=place,
            **{"is": be},
            ordinal=self._article("the") + ordinal if ordinal else "",
            side=self._w(step.side or "right"),
        )

    def second_point(self, title: str, direction: str) -> str:
        """What the robot says while pointing at the second landmark."""
        return str(self._w("second_point")).format(
            landmark=self.named(title, article="that"), direction=self._w(direction)
        )

    def sentences(
        self,
        route: Route,
        *,
        destination: str,
        pointed: str | None,
        centres: Mapping[str, np.ndarray],
        names: Mapping[str, str],
        second: str | None = None,
    ) -> list[str]:
        """One sentence per step, in order."""
        steps = route.steps
        out = []
        for i, s in enumerate(steps):
            following = next((n for n in steps[i + 1 :] if n.action != "pass"), None)
            out.append(
                self.step(
                    s,
                    destination=destination,
                    pointed=pointed,
                    centres=centres,
                    names=names,
                    following=following,
                    second=second,
                )
            )
        return out

    def say(
        self,
        route: Route,
        *,
        destination: str,
        pointed: str | None,
        centres: Mapping[str, np.ndarray],
        names: Mapping[str, str],
        second: str | None = None,
    ) -> str:
        """The whole directions as one text."""
        return " ".join(
            self.sentences(
                route,
                destination=destination,
                pointed=pointed,
                centres=centres,
                names=names,
                second=second,
            )
        )


@lru_cache(maxsize=8)
def default_wording(language: str = "en") -> Wording:
    return Wording.load(language)
