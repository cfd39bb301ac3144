"""Landmarks chosen as people choose them: seen on the way, salient, each named once, so the
directions tell a turn by something the visitor will see as they get there.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Set

import numpy as np

from svp.routes.decisions import Walk

#: A landmark anchors a decision point when its centre is at most this far from it (m).
ANCHOR_RADIUS_M = 4.5
#: It must be seen from somewhere on this much of the walk before the point (m).
APPROACH_M = 8.0
#: ... with at least this visibility score (1 = a 10 x 10 degree patch).
ANCHOR_MIN_SCORE = 0.5
#: Two landmarks said the same way this close together are ambiguous: neither is used (m).
SAME_NAME_RADIUS_M = 15.0
#: A titled landmark's score counts this much more (a name on it is what people read) ...
TITLED_WEIGHT = 1.5
#: ... and one that marks another destination (a door's plate) this much: it is that place's,
#: and a visitor may take it for where to go.
MARK_WEIGHT = 0.5

#: (landmark name, points [n, 2]) -> visibility scores [n] from the visitor's eye height.
SeenFrom = Callable[[str, np.ndarray], np.ndarray]


def ambiguous(names: Mapping[str, str], centres: Mapping[str, np.ndarray]) -> set[str]:
    """Landmarks said like another one within ``SAME_NAME_RADIUS_M`` ("the door" twice)."""
    by_words: dict[str, list[str]] = {}
    for n, w in names.items():
        by_words.setdefault(w.lower(), []).append(n)
    out: set[str] = set()
    for group in by_words.values():
        for a in group:
            ca = np.asarray(centres[a][:2], dtype=float)
            for b in group:
                if a != b and float(np.hypot(*(ca - np.asarray(centres[b][:2])))) <= (
                    SAME_NAME_RADIUS_M
                ):
                    out.add(a)
    return out


def choose_anchor(
    *,
    walk: Walk,
    s: float,
    centres: Mapping[str, np.ndarray],
    names: Mapping[str, str],
    titled: Set[str],
    seen_from: SeenFrom | None,
    exclude: Iterable[str],
    unusable: Set[str],
    marks: Set[str] = frozenset(),
) -> str | None:
    """The landmark to name at the walk's decision point at arc length ``s``, or None.

    At a decision point a description names a landmark the visitor will see as they get there
    (Denis: landmarks at reorientation points; Richter and Klippel: salience in context). A
    candidate must be near the decision point, seen well from eye height somewhere on the
    stretch of walk before it (the visibility grid, measured by ray casting from the mesh), said
    by a name people use (:mod:`svp.routes.names`), and the only one of that name around; among
    those, the best seen wins, a titled one first.
    """
    if seen_from is None:
        return None
    at = walk.point_at(s)
    approach = walk.points[(walk.s >= s - APPROACH_M) & (walk.s <= s)]
    if not len(approach):
        approach = at[None]
    skip = set(exclude) | unusable
    best: tuple[float, str] | None = None
    for name, c in centres.items():
        if name in skip or name not in names:
            continue
        d = math.dist((float(c[0]), float(c[1])), (float(at[0]), float(at[1])))
        if d > ANCHOR_RADIUS_M:
            continue
        score = float(np.max(seen_from(name, approach)))
        if score < ANCHOR_MIN_SCORE:
            continue
        weight = (TITLED_WEIGHT if name in titled else 1.0) * (
            MARK_WEIGHT if name in marks else 1.0
        )
        value = score * weight / (1.0 + d / ANCHOR_RADIUS_M)
        if best is None or value > best[0]:
            best = (value, name)
    return None if best is None else best[1]
