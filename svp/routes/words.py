"""Words from steps: the wording of each language is data (``wording/<language>.toml``), the
sentences are built here, so another language is another file."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from svp.routes.models import Route, RouteStep

WORDING_DIR = Path(__file__).resolve().parent / "wording"

#: The first leg goes "towards" the pointed landmark when their bearings differ by less (deg).
TOWARDS_DEG = 35.0
#: A turn under this is "slight", over SHARP_TURN_DEG "sharp" (deg).
SLIGHT_TURN_DEG = 60.0
SHARP_TURN_DEG = 135.0


@dataclass(frozen=True)
class Wording:
    """One language's templates (see ``wording/en.toml``)."""

    table: dict[str, Any]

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

    def landmark(self, name: str | None) -> str:
        if name is None:
            return ""
        return self._w("the") + name.replace("_", " ").replace("-", " ")

    def distance(self, metres: float | None) -> str:
        m = float(metres or 0.0)
        n = max(1, round(m)) if m < 10 else int(5 * round(m / 5))
        return self._w("one_metre") if n == 1 else self._w("metres").format(n=n)

    def step(
        self,
        step: RouteStep,
        *,
        destination: str,
        pointed: str | None,
        landmarks: dict[str, np.ndarray],
        second: str | None = None,
    ) -> str:
        t = self.table["step"]
        if step.action == "straight":
            if step.landmark is not None and step.heading_rad is not None:
                c = landmarks.get(step.landmark)
                if c is not None:
                    to = float(np.arctan2(c[1] - step.at[1], c[0] - step.at[0]))
                    off = (to - step.heading_rad + np.pi) % (2 * np.pi) - np.pi
                    if abs(np.degrees(off)) <= TOWARDS_DEG:
                        return str(t["straight_towards"]).format(
                            landmark=self._this(step.landmark, pointed),
                            distance=self.distance(step.distance_m),
                        )
                    side = self._w("left") if off > 0 else self._w("right")
                    return str(t["straight_beside"]).format(
                        landmark=self._this(step.landmark, pointed),
                        side=side,
                        distance=self.distance(step.distance_m),
                    )
            return str(t["straight"]).format(distance=self.distance(step.distance_m))
        if step.action in ("left", "right"):
            deg = float(step.turn_deg or 90.0)
            kind = (
                "slight" if deg < SLIGHT_TURN_DEG else "sharp" if deg > SHARP_TURN_DEG else "normal"
            )
            how = self.table["turn"][kind]
            if step.landmark and step.landmark == second:
                place = self._w("place").format(landmark=self._that(step.landmark))
            elif step.landmark:
                place = self._w("place").format(landmark=self.landmark(step.landmark))
            else:
                place = ""
            return str(t["turn"]).format(
                how=how,
                direction=self._w(step.action),
                place=place,
                distance=self.distance(step.distance_m),
            )
        if step.action == "pass":
            return str(t["pass"]).format(
                landmark=self.landmark(step.landmark), side=self._w(step.side or "right")
            )
        if step.side is None:
            return str(t["arrive_ahead"]).format(
                destination=destination[:1].upper() + destination[1:]
            )
        ordinal = self.table["ordinal"].get(str(step.ordinal), "") if step.ordinal else ""
        return str(t["arrive"]).format(
            destination=destination[:1].upper() + destination[1:],
            ordinal=ordinal,
            side=self._w(step.side or "right"),
        )

    def _that(self, name: str) -> str:
        """The second pointed landmark is "that ..." (shown after the first)."""
        return self._w("that") + self.landmark(name)[len(self._w("the")) :]

    def _this(self, name: str, pointed: str | None) -> str:
        """The pointed landmark is "this ..." (the robot's arm shows which)."""
        words = self.landmark(name)
        if name == pointed:
            return self._w("this") + words[len(self._w("the")) :]
        return words

    def second_point(self, landmark: str, direction: str) -> str:
        """What the robot says while pointing at the second landmark."""
        return str(self._w("second_point")).format(
            landmark=self._that(landmark), direction=self._w(direction)
        )

    def say(
        self,
        route: Route,
        *,
        destination: str,
        pointed: str | None,
        landmarks: dict[str, np.ndarray],
        second: str | None = None,
    ) -> str:
        return " ".join(
            self.step(
                s, destination=destination, pointed=pointed, landmarks=landmarks, second=second
            )
            for s in route.steps
        )


@lru_cache(maxsize=8)
def default_wording(language: str = "en") -> Wording:
    return Wording.load(language)
