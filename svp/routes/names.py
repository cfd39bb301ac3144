"""What the robot calls a landmark: its title, or a humane name, never an identifier, so a
visitor never hears a name made for a file.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from svp.scenario import LandmarkSpec

_WORD = re.compile(r"[A-Za-z0-9']+")


def humane_name(name: str) -> str | None:
    """The name's words when they read as a visitor would say them, else None.

    A word holding a digit (``doorsign_15``, ``portrait_e02_5``) or a lone letter (``l2``,
    ``shop_b``) is an identifier: it marks a name made for a file, not for a visitor.
    """
    words = _WORD.findall(name.replace("_", " ").replace("-", " "))
    if not words:
        return None
    for w in words:
        if any(c.isdigit() for c in w) or len(w) == 1:
            return None
    return " ".join(w.lower() for w in words)


def spoken_name(spec: LandmarkSpec) -> str | None:
    """What the robot calls one landmark (None: it is never named aloud).

    A landmark's ``title`` (scenario.toml) is what people call it and is said as written, with
    the wording's article. A landmark without one is said by its name's words only when none of
    them is an identifier (:func:`humane_name`); else it is left out of the words
    (:func:`spoken_names` gives it no entry).
    """
    return spec.title if spec.title else humane_name(spec.name)


def spoken_names(specs: Iterable[LandmarkSpec]) -> dict[str, str]:
    """Landmark name -> what the robot calls it, for every landmark it may name aloud."""
    out: dict[str, str] = {}
    for spec in specs:
        said = spoken_name(spec)
        if said is not None:
            out[spec.name] = said
    return out
