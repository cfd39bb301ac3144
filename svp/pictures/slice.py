"""``slice_<landmark>_<height>.png`` (paper Fig. 3): where one landmark is visible from at one
eye height, its visibility grid over the floor plan, transparent where it is not visible."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colors as mcolors
from matplotlib.patches import Circle

from svp.errors import RequestError
from svp.models import VISIBILITY_UNIT_SR
from svp.navgrid import NavGrid
from svp.pictures.labels import finish_with_labels
from svp.pictures.maps import (
    add_scale_bar,
    draw_floor_plan,
    draw_landmarks,
    map_figure,
    setup_map_axes,
)
from svp.scenario import Scenario


def slice_scores(visgrid: Any, landmark: str, eye_height_m: float) -> tuple[np.ndarray, str]:
    """Visibility score float[ny, nx] of one landmark at one eye height, and how it was got.

    Between two layers of the grid the score is interpolated linearly; outside them it is an
    error (the grid does not know).
    """
    names = list(visgrid.landmark_names)
    if landmark not in names:
        raise RequestError(f"unknown landmark {landmark!r} (known: {', '.join(sorted(names))})")
    li = names.index(landmark)
    heights = np.asarray(visgrid.eye_heights_m, dtype=float)
    sr = np.asarray(visgrid.layers_sr(li), dtype=float)
    close = np.flatnonzero(np.isclose(heights, eye_height_m, atol=1e-6))
    if len(close):
        return sr[int(close[0])] / VISIBILITY_UNIT_SR, f"{eye_height_m:g} m"
    if not heights[0] < eye_height_m < heights[-1]:
        raise RequestError(
            f"eye height {eye_height_m:g} m is outside the grid's layers "
            f"({', '.join(f'{h:g}' for h in heights)} m)"
        )
    hi = int(np.searchsorted(heights, eye_height_m))
    lo = hi - 1
    t = (eye_height_m - heights[lo]) / (heights[hi] - heights[lo])
    scores = ((1.0 - t) * sr[lo] + t * sr[hi]) / VISIBILITY_UNIT_SR
    return scores, f"{eye_height_m:g} m (between the {heights[lo]:g} and {heights[hi]:g} m layers)"


def write_slice_picture(
    path: Path,
    *,
    scenario: Scenario,
    navgrid: NavGrid,
    visgrid: Any,
    landmark: str,
    eye_height_m: float,
) -> Path:
    """Fig. 3: where a landmark is visible from, at one eye height, over the floor plan."""
    scores, how = slice_scores(visgrid, landmark, eye_height_m)
    fig, ax = map_figure(scenario)
    span = setup_map_axes(ax, scenario, navgrid)
    draw_floor_plan(ax, scenario, navgrid)
    visible = scores > 0.0
    res = float(visgrid.resolution_m)
    ox, oy = visgrid.origin_xy
    ny, nx = scores.shape
    extent = (ox - res / 2, ox + (nx - 0.5) * res, oy - res / 2, oy + (ny - 0.5) * res)
    if visible.any():
        vmax = float(scores[visible].max())
        vmin = float(min(max(scores[visible].min(), 1e-3), vmax / 1.0001))
        norm: mcolors.Normalize = mcolors.LogNorm(vmin=vmin, vmax=vmax)
        image = ax.imshow(
            np.ma.masked_where(~visible, scores),
            origin="lower",
            extent=extent,
            cmap="viridis",
            norm=norm,
            interpolation="nearest",
            alpha=0.9,
            zorder=1,
        )
        bar = fig.colorbar(image, ax=ax, shrink=0.8, pad=0.02)
        bar.set_label(
            f"visibility score (log scale; 1 = a 10°×10° patch, {VISIBILITY_UNIT_SR:.4f} sr)"
        )
    labels = draw_landmarks(ax, scenario, pointed=landmark)
    lm = scenario.landmark(landmark)
    c = lm.center
    # the paper's white ring and arrow, the arrow coming from the middle of the map
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    towards = np.array([(xmin + xmax) / 2.0 - c[0], (ymin + ymax) / 2.0 - c[1]])
    towards = towards / max(float(np.linalg.norm(towards)), 1e-9)
    ring_m = 0.55 * float(np.ptp(lm.mesh.vertices[:, :2], axis=0).max()) + 0.02 * span
    tail_m = ring_m + 0.1 * span
    tail = (c[0] + tail_m * towards[0], c[1] + tail_m * towards[1])
    ax.add_patch(Circle((c[0], c[1]), ring_m, fill=False, edgecolor="white", lw=2.5, zorder=10))
    ax.add_patch(Circle((c[0], c[1]), ring_m, fill=False, edgecolor="black", lw=0.8, zorder=10))
    for colour, width in (("white", 4.0), ("black", 1.6)):  # readable on any background
        ax.annotate(
            "",
            xy=(c[0] + ring_m * towards[0], c[1] + ring_m * towards[1]),
            xytext=tail,
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": width},
            zorder=10,
        )
    add_scale_bar(ax, span)
    backend = getattr(visgrid, "backend", "?")
    seen = int(visible.sum())
    ax.set_title(
        f"Visibility of {landmark} (centre {c[2]:.1f} m high) from eye height {how}\n"
        f"{seen} cells see it; transparent: not visible; {backend} backend",
        fontsize=11,
    )
    finish_with_labels(fig, [(ax, labels)])
    fig.savefig(path, bbox_inches="tight")
    return path


def slice_file_name(landmark: str, eye_height_m: float) -> str:
    """The slice's file name: the landmark made safe for any file system, the height in m."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", landmark)
    return f"slice_{safe}_{eye_height_m:.2f}m.png"
