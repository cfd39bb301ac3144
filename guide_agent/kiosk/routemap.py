"""The route a visitor was told, where they would rather look than listen: a floor-plan picture
(SVG) with the walls, where they stood, the path, the numbered steps and the destination, and
a small page for their phone with the same map and the steps as text.
"""

from __future__ import annotations

import html
import re
import threading
from collections import OrderedDict
from dataclasses import dataclass

from guide_agent.kiosk.models import FloorPlan
from guide_msgs.messages import Utterance

#: Routes kept for the phone pages (oldest forgotten first).
KEEP_ROUTES = 64
#: The picture's width in pixels; its height follows the map's shape.
MAP_WIDTH_PX = 640
MARGIN_M = 1.0

_SENTENCE = re.compile(r"(?<=[.!?])\s+")


@dataclass(frozen=True, kw_only=True)
class RouteSheet:
    """One route as told: its words, split into the steps' sentences where they match."""

    request_id: str
    title: str  # the destination as said in a sentence ("the waiting room", "Office 1")
    text: str
    sentences: tuple[str, ...]  # one per step when the words are the steps', else the text
    path: tuple[tuple[float, float], ...]
    steps_at: tuple[tuple[float, float], ...]  # where each numbered step happens


class RouteSheets:
    """The routes heard, by request id (thread-safe, bounded).

    The kiosk keeps the last ``KEEP_ROUTES`` routes it heard (``route`` utterances that carry a
    path), each under its request id; the pages are drawn from those when asked.
    """

    def __init__(self, keep: int = KEEP_ROUTES) -> None:
        self.keep = keep
        self._sheets: OrderedDict[str, RouteSheet] = OrderedDict()
        self._lock = threading.Lock()

    def heard(self, u: Utterance, *, title: str) -> RouteSheet | None:
        """Keep a ``route`` utterance's route (None: it carries no path)."""
        if u.act != "route" or u.route is None or len(u.route.path) < 2:
            return None
        text = " ".join(u.text.split())
        sentences = tuple(s for s in _SENTENCE.split(text) if s)
        steps = u.route.steps
        if steps and len(sentences) == len(steps):
            at = tuple((float(s.at[0]), float(s.at[1])) for s in steps)
        else:  # words not the steps' (a hand-written text): the path alone, the text whole
            sentences, at = (text,), ()
        sheet = RouteSheet(
            request_id=u.request_id,
            title=title,
            text=text,
            sentences=sentences,
            path=tuple((float(x), float(y)) for x, y in u.route.path),
            steps_at=at,
        )
        with self._lock:
            self._sheets[u.request_id] = sheet
            self._sheets.move_to_end(u.request_id)
            while len(self._sheets) > self.keep:
                self._sheets.popitem(last=False)
        return sheet

    def get(self, request_id: str) -> RouteSheet | None:
        with self._lock:
            return self._sheets.get(request_id)


def _fmt(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


def map_svg(sheet: RouteSheet, plan: FloorPlan | None) -> str:
    """The route on the floor plan as an SVG document (role img, named "Route map")."""
    xs = [p[0] for p in sheet.path]
    ys = [p[1] for p in sheet.path]
    if plan is not None:
        x0, y0, x1, y1 = plan.bounds
    else:
        x0, y0, x1, y1 = min(xs), min(ys), max(xs), max(ys)
    x0, y0, x1, y1 = x0 - MARGIN_M, y0 - MARGIN_M, x1 + MARGIN_M, y1 + MARGIN_M
    w_m, h_m = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    scale = MAP_WIDTH_PX / w_m
    height_px = h_m * scale
    stroke = max(0.08, 1.5 / scale)

    def pt(x: float, y: float) -> str:  # metres to the picture (y up in the building)
        return f"{_fmt(x - x0)},{_fmt(y1 - y)}"

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" role="img" aria-label="Route map" '
        f'viewBox="0 0 {_fmt(w_m)} {_fmt(h_m)}" width="{MAP_WIDTH_PX}" '
        f'height="{round(height_px)}" class="route-map">',
        "<title>Route map</title>",
        f"<desc>The way to {html.escape(sheet.title)}: {html.escape(sheet.text)}</desc>",
        f'<rect x="0" y="0" width="{_fmt(w_m)}" height="{_fmt(h_m)}" fill="#fafaf7"/>',
    ]
    if plan is not None and plan.walls:
        d = " ".join(f"M{pt(a, b)}L{pt(c, e)}" for a, b, c, e in plan.walls)
        parts.append(
            f'<path d="{d}" stroke="#444" stroke-width="{_fmt(stroke * 1.6)}" fill="none" '
            'stroke-linecap="round" class="walls"/>'
        )
    line = " ".join(pt(x, y) for x, y in sheet.path)
    parts.append(
        f'<polyline points="{line}" fill="none" stroke="#1565c0" '
        f'stroke-width="{_fmt(stroke * 4)}" stroke-linejoin="round" stroke-linecap="round" '
        'class="path"/>'
    )
    sx, sy = sheet.path[0]
    ex, ey = sheet.path[-1]
    r = max(0.35, 9.0 / scale)
    parts.append(
        f'<rect x="{_fmt(ex - x0 - r)}" y="{_fmt(y1 - ey - r)}" width="{_fmt(2 * r)}" '
        f'height="{_fmt(2 * r)}" fill="#c62828" class="destination">'
        f"<title>{html.escape(sheet.title)}</title></rect>"
    )
    font = max(0.45, 11.0 / scale)
    for i, (x, y) in enumerate(sheet.steps_at, start=1):
        cx, cy = pt(x, y).split(",")
        parts.append(
            f'<g class="step"><circle cx="{cx}" cy="{cy}" r="{_fmt(r)}" fill="#fff" '
            f'stroke="#1565c0" stroke-width="{_fmt(stroke * 1.5)}"/>'
            f'<text x="{cx}" y="{cy}" font-size="{_fmt(font)}" text-anchor="middle" '
            f'dominant-baseline="central" font-family="sans-serif">{i}</text></g>'
        )
    parts.append(
        f'<text x="{_fmt(ex - x0)}" y="{_fmt(y1 - ey - 1.6 * r)}" font-size="{_fmt(font)}" '
        f'text-anchor="middle" font-family="sans-serif" font-weight="bold">'
        f"{html.escape(sheet.title)}</text>"
    )
    # where the visitor stands: a green ring round step 1, drawn last so nothing hides it
    parts.append(
        f'<circle cx="{pt(sx, sy).split(",")[0]}" cy="{pt(sx, sy).split(",")[1]}" '
        f'r="{_fmt(r * 1.6)}" fill="none" stroke="#2e7d32" stroke-width="{_fmt(stroke * 3)}" '
        'class="you"><title>You are here</title></circle>'
    )
    parts.append("</svg>")
    return "\n".join(parts)


def phone_page(sheet: RouteSheet, *, map_url: str) -> str:
    """The phone's page: the map and the steps as text, readable on a small screen."""
    items = "\n".join(f"<li>{html.escape(s)}</li>" for s in sheet.sentences)
    title = html.escape(sheet.title)
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>The way to {title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 0 auto; padding: 1rem; max-width: 40rem;
  font-size: 1.15rem; line-height: 1.5; color: #111; background: #fff; }}
img {{ width: 100%; height: auto; border: 1px solid #ccc; }}
ol {{ padding-left: 1.6rem; }} li {{ margin: 0.4rem 0; }}
</style>
</head>
<body>
<h1>The way to {title}</h1>
<img src="{html.escape(map_url)}" alt="Route map">
<h2>Steps</h2>
<ol id="steps">
{items}
</ol>
</body>
</html>
"""
