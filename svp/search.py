"""The two searches over states X = (p_g, p_v) (§V-A, §V-D) by which the planner chooses where
the guide and the visitor stand; grid-agnostic, so they can be tested on hand-made grids.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

from svp.constraints import (
    STAGE_BODIES,
    STAGE_ELEVATION,
    STAGE_GUIDE_VISIBILITY,
    STAGE_NAMES,
    STAGE_OK,
    STAGE_SIDE_BY_SIDE,
    STAGE_TIME,
    STAGE_VISITOR_VISIBILITY,
    Ring,
    elevation_rad,
    ring_for,
    visitor_threshold,
)
from svp.cost import CostTerms, CostWeights, angles_from_sides, eq1_base, eq1_cost
from svp.models import GuideModel, PlannerParams, VisitorModel

log = logging.getLogger(__name__)

SearchName = Literal["exhaustive", "propagation", "propagation_restart"]

_EIGHT = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True, kw_only=True)
class Problem:
    """One request on one grid. Arrays are [ny, nx] indexed [iy, ix]; scores in visibility units.

    Plain arrays (free cells, path lengths, visibility scores, landmark centres), so the
    searches are testable on hand-made grids.

    Entries are the request's landmarks (one per route): entry e points at landmark
    ``entry_landmark[e]`` (a row of the score arrays) and ends at destination
    ``entry_destination[e]`` (a row of ``d_destination_m``).
    """

    origin_xy: tuple[float, float]
    resolution_m: float
    floor_z: float
    free: np.ndarray
    d_guide_m: np.ndarray  # from the guide's start: T_Guide
    d_base_m: np.ndarray  # from the guide's base: the range D_max and T_Return
    d_visitor_m: np.ndarray
    d_destination_m: np.ndarray  # [D, ny, nx]
    guide_score: np.ndarray  # [L, ny, nx] at the guide's eye height
    visitor_score: np.ndarray  # [L, ny, nx] at the visitor's eye height, before acuity
    landmark_center: np.ndarray  # [L, 3]
    landmark_names: tuple[str, ...]
    entry_landmark: np.ndarray  # int[E]
    entry_destination: np.ndarray  # int[E]
    entry_duration_s: np.ndarray  # float[E], or [E, ny * nx]: T_Indic from each visitor cell
    entry_complexity: np.ndarray  # float[E], or [E, ny * nx]: C_Indic likewise
    guide_start: tuple[int, int]
    visitor_start: tuple[int, int]
    guide_model: GuideModel
    visitor_model: VisitorModel
    params: PlannerParams

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    def route_at(self, entry: np.ndarray, vcell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_Indic, C_Indic) of entries with the visitor on cells (flat indices)."""
        d, c = self.entry_duration_s, self.entry_complexity
        if d.ndim == 2:
            return d[entry, vcell], c[entry, vcell]
        return d[entry], c[entry]

    @cached_property
    def _centres_xy(self) -> np.ndarray:
        """[ny * nx, 2] centres of every cell, by flat index (computed once per problem)."""
        ny, nx = self.shape
        iy, ix = np.divmod(np.arange(ny * nx), nx)
        return np.stack(
            [
                self.origin_xy[0] + ix * self.resolution_m,
                self.origin_xy[1] + iy * self.resolution_m,
            ],
            axis=-1,
        )

    def cell_xy(self, flat: np.ndarray) -> np.ndarray:
        """Centres (x, y) of flat cell indices, [n, 2]."""
        return np.asarray(self._centres_xy[np.asarray(flat, dtype=np.int64)])

    def eyes(self, flat: np.ndarray, eye_height_m: float) -> np.ndarray:
        """Eye positions [n, 3] of agents standing on flat cells."""
        out = np.empty((len(flat), 3))
        out[:, :2] = self._centres_xy[np.asarray(flat, dtype=np.int64)]
        out[:, 2] = self.floor_z + eye_height_m
        return out


@dataclass(frozen=True, kw_only=True)
class Evaluation:
    """Every candidate state, its best landmark and cost (inf: some constraint fails)."""

    problem: Problem
    ring: Ring
    guide_cell: np.ndarray  # int[S], flat
    visitor_cell: np.ndarray  # int[S], flat: the cell the visitor stands in, -1 off the map
    visitor_xy: np.ndarray  # float[S, 2]: where the visitor stands (not a cell centre)
    offset: np.ndarray  # int[S]: the ring direction
    expandable: np.ndarray  # bool[S]: free, reachable and within time with the quickest route
    cost: np.ndarray  # float[S]: on the grid's scores, before the ray re-measurement
    entry: np.ndarray  # int[S], -1 where no landmark is valid
    stage: np.ndarray  # int[S]: furthest constraint stage any landmark reached
    visitor_valid: np.ndarray  # bool[S]
    pair_state: np.ndarray  # int[P]: every (state, entry) pair valid on the grid ...
    pair_entry: np.ndarray  # int[P]
    pair_cost: np.ndarray  # float[P]: ... and its eq. (1) cost
    free_cells: int
    out_of_range_cells: int

    @property
    def states_evaluated(self) -> int:
        return int(np.count_nonzero(self.visitor_valid))

    def terms(self, state: int, entry: int, *, visitor_score: float | None = None) -> CostTerms:
        """Eq. (1) for one (state, entry): the terms reported in the result (``visitor_score``:
        the re-measured one, before acuity, instead of the grid's)."""
        return _cost_of(
            self.problem,
            self.guide_cell[[state]],
            self.visitor_cell[[state]],
            np.array([entry]),
            visitor_xy=self.visitor_xy[[state]],
            visitor_score=None if visitor_score is None else np.array([visitor_score]),
        )

    def _best_scores(self) -> tuple[float, int, float, int]:
        """Best guide score over the guide cells, and best visitor score (x acuity) where the
        guide sees the same landmark: what came closest to the visibility constraints."""
        p = self.problem
        L = len(p.landmark_names)
        g_score, g_lm, v_score, v_lm = -np.inf, -1, -np.inf, -1
        if not len(self.guide_cell):
            return g_score, g_lm, v_score, v_lm
        gs = p.guide_score.reshape(L, -1)
        vs = p.visitor_score.reshape(L, -1) * p.visitor_model.acuity
        vcell = np.where(self.visitor_valid, self.visitor_cell, 0)
        for lm in np.unique(p.entry_landmark):
            best_g = float(gs[lm, self.guide_cell].max())
            if best_g > g_score:
                g_score, g_lm = best_g, int(lm)
            seen = self.visitor_valid & (gs[lm, self.guide_cell] >= p.params.v_min_guide)
            if seen.any():
                best_v = float(vs[lm, vcell[seen]].max())
                if best_v > v_score:
                    v_score, v_lm = best_v, int(lm)
        return g_score, g_lm, v_score, v_lm

    def reason(self, *, remeasured: int = 0) -> str:
        """Which constraint ruled out what, for a no_solution answer: the headline names the
        furthest constraint any state reached (the one that bound), then the counts.
        ``remeasured``: how many grid-valid candidates the ray re-measurement rejected."""
        p = self.problem
        counts = np.bincount(self.stage[self.visitor_valid], minlength=STAGE_OK + 1)
        parts = [f"{counts[i]} by {STAGE_NAMES[i]}" for i in range(STAGE_OK) if counts[i]]
        g_score, g_lm, v_score, v_lm = self._best_scores()
        hints = []
        if counts[STAGE_GUIDE_VISIBILITY] and g_lm >= 0:
            hints.append(
                f"best guide score {g_score:.2f} (need {p.params.v_min_guide:.2f}) for "
                f"{p.landmark_names[g_lm]}"
            )
        if counts[STAGE_VISITOR_VISIBILITY] and v_lm >= 0:
            hints.append(
                f"best visitor score {v_score:.2f} (need {p.params.v_min_visitor:.2f}) for "
                f"{p.landmark_names[v_lm]}"
            )
        walls = int(np.count_nonzero(~self.visitor_valid))
        ruled = "; ".join(parts) if parts else "none"
        hint = f" ({'; '.join(hints)})" if hints else ""
        reached = int(self.stage[self.visitor_valid].max()) if self.states_evaluated else -1
        return (
            f"{self._headline(reached, remeasured)}: of {self.states_evaluated} states within "
            f"range {p.guide_model.max_range_m:g} m, ruled out {ruled}{hint}; the visitor cell "
            f"was blocked or unreachable in {walls} more; {self.out_of_range_cells} of "
            f"{self.free_cells} free guide cells are out of range"
        )

    def _headline(self, reached: int, remeasured: int) -> str:
        p = self.problem
        pr = p.params
        if reached < 0:
            return "no state within range: every visitor cell is blocked or unreachable"
        if reached == STAGE_GUIDE_VISIBILITY:
            return "no placement within range where the robot sees a landmark well enough"
        if reached == STAGE_VISITOR_VISIBILITY:
            return "no placement where both the robot and the visitor see a landmark"
        if reached == STAGE_ELEVATION:
            return "the landmarks both see are too high for the robot to point at"
        if reached == STAGE_TIME:
            return f"every placement where both see a landmark takes longer than {pr.t_max_s:g} s"
        if reached == STAGE_SIDE_BY_SIDE:
            return (
                "no placement where both see a landmark lets them stand side by side (angle at "
                f"the visitor {np.degrees(pr.side_by_side_angle_rad):.0f} +- "
                f"{np.degrees(pr.side_by_side_tolerance_rad):.0f} deg)"
            )
        return (
            f"the {remeasured} best placements re-measured with rays each had the landmark "
            "hidden by the other's body or seen too little at the true eye heights"
        )


@dataclass(frozen=True)
class SearchOutcome:
    """The best state a search found on the grid (None: no valid state among those it
    explored), and which states it explored (None: all of them)."""

    search: SearchName
    state: int | None
    entry: int | None
    cost: float
    states_explored: int
    explored: np.ndarray | None = None  # bool[S]


#: (pair states int[n], pair entries int[n]) -> bool[n]: does each pass the re-measurement?
#: Also returns the re-measured visitor scores float[n] (before acuity) for the cost.
Verifier = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Choice:
    """The placement chosen after the re-measurement (state None: no candidate passed)."""

    state: int | None
    entry: int | None
    visitor_score: float | None  # re-measured, before acuity
    rejected: int  # candidates ranked better that failed the re-measurement
    remeasured: int  # candidates re-measured in all


#: Sizes of the successive batches of candidates re-measured together.
_BATCHES = (4, 16, 64, 256, 1024, 4096)


def choose(
    ev: Evaluation, outcome: SearchOutcome, verify: Verifier, *, max_candidates: int
) -> Choice:
    """Walk down the ranking of the (state, entry) pairs the search explored, best first, and
    keep the first batch holding a pair that passes ``verify``; within it, the cheapest pair
    by eq. (1) with its re-measured visitor score. At most ``max_candidates`` are re-measured.
    """
    pairs = np.arange(len(ev.pair_state))
    if outcome.explored is not None:
        pairs = pairs[outcome.explored[ev.pair_state]]
    cost = ev.pair_cost[pairs]
    limit = min(len(pairs), max_candidates)
    done, batch_no = 0, 0
    while done < limit:
        size = _BATCHES[min(batch_no, len(_BATCHES) - 1)]
        batch_no += 1
        end = min(limit, done + size)
        if end < len(cost):
            top = np.argpartition(cost, end - 1)[:end]
        else:
            top = np.arange(len(cost))
        top = top[np.lexsort((top, cost[top]))]  # best first, ties by index: deterministic
        batch = pairs[top[done:end]]
        ok, v_score = verify(ev.pair_state[batch], ev.pair_entry[batch])
        if ok.any():
            good = np.flatnonzero(ok)
            states = ev.pair_state[batch[good]]
            recost = _cost_of(  # eq. (1) with the re-measured visitor scores, all at once
                ev.problem,
                ev.guide_cell[states],
                ev.visitor_cell[states],
                ev.pair_entry[batch[good]],
                visitor_xy=ev.visitor_xy[states],
                visitor_score=np.asarray(v_score, dtype=float)[good],
            ).cost
            i = int(good[int(np.argmin(recost))])
            return Choice(
                state=int(ev.pair_state[batch[i]]),
                entry=int(ev.pair_entry[batch[i]]),
                visitor_score=float(v_score[i]),
                rejected=done + i - int(np.count_nonzero(ok[:i])),
                remeasured=end,
            )
        done = end
    return Choice(state=None, entry=None, visitor_score=None, rejected=done, remeasured=done)


def _cost_of(
    problem: Problem,
    gcell: np.ndarray,
    vcell: np.ndarray,
    entry: np.ndarray,
    *,
    visitor_xy: np.ndarray,
    visitor_score: np.ndarray | None = None,
) -> CostTerms:
    p = problem
    w = CostWeights.from_models(params=p.params, guide=p.guide_model, visitor=p.visitor_model)
    lm = p.entry_landmark[entry]
    if visitor_score is None:
        visitor_score = p.visitor_score.reshape(len(p.visitor_score), -1)[lm, vcell]
    return eq1_cost(
        w=w,
        d_guide_m=p.d_guide_m.ravel()[gcell],
        d_visitor_m=p.d_visitor_m.ravel()[vcell],
        d_destination_m=p.d_destination_m.reshape(len(p.d_destination_m), -1)[
            p.entry_destination[entry], vcell
        ],
        d_return_m=p.d_base_m.ravel()[gcell],
        route_duration_s=p.route_at(entry, vcell)[0],
        route_complexity=p.route_at(entry, vcell)[1],
        visitor_score=np.asarray(visitor_score) * p.visitor_model.acuity,
        guide_eye=p.eyes(gcell, p.guide_model.eye_height_m),
        visitor_eye=np.column_stack(
            [visitor_xy, np.full(len(visitor_xy), p.floor_z + p.visitor_model.eye_height_m)]
        ),
        landmark_center=p.landmark_center[lm],
    )


def in_range(problem: Problem) -> np.ndarray:
    """Guide cells allowed by the range constraint: a path shorter than D_max from the base
    (the base cell always is), reachable from where the guide stands now."""
    d = problem.d_base_m
    return np.asarray(
        problem.free
        & np.isfinite(d)
        & np.isfinite(problem.d_guide_m)
        & ((d < problem.guide_model.max_range_m) | (d == 0))
    )


def evaluate(problem: Problem) -> Evaluation:
    """Check every constraint and compute c(X) = min_l c(l, X) for every state, vectorised.

    Every (state, landmark) tuple is done at once, so the exhaustive search is then an argmin
    and the propagation a traversal over state indices.
    """
    p = problem
    ny, nx = p.shape
    ring = ring_for(p.params, p.guide_model, p.visitor_model)
    K = ring.size
    free = p.free.ravel()
    d_g_all = p.d_guide_m.ravel()
    d_b_all = p.d_base_m.ravel()
    d_v_all = p.d_visitor_m.ravel()
    guide_cells = np.flatnonzero(in_range(p))
    G = len(guide_cells)

    # the visitor stands at D_I in one of K directions; what the grid knows of that spot
    # (free, path lengths, scores) is read from the cell it falls in
    gcell = np.repeat(guide_cells, K)
    off = np.tile(np.arange(K), G)
    vxy = p.cell_xy(gcell) + (ring.offsets_m[off] if K else np.zeros((0, 2)))
    vix = np.floor((vxy[:, 0] - p.origin_xy[0]) / p.resolution_m + 0.5).astype(np.int64)
    viy = np.floor((vxy[:, 1] - p.origin_xy[1]) / p.resolution_m + 0.5).astype(np.int64)
    on_map = (viy >= 0) & (viy < ny) & (vix >= 0) & (vix < nx)
    vcell = np.where(on_map, viy * nx + vix, -1)
    vsafe = np.where(on_map, vcell, 0)
    visitor_valid = on_map & free[vsafe] & np.isfinite(d_v_all[vsafe])

    s_g, s_v = p.guide_model.speed_mps, p.visitor_model.speed_mps
    d_g = d_g_all[gcell]
    t_state = (
        np.maximum(d_g / s_g, np.where(visitor_valid, d_v_all[vsafe], np.inf) / s_v)
        + d_b_all[gcell] / s_g
    )
    t_max = p.params.t_max_s
    finite = p.entry_duration_s[np.isfinite(p.entry_duration_s)]
    min_dur = float(np.min(finite)) if finite.size else 0.0
    expandable = visitor_valid & (t_state + min_dur < t_max)

    L = len(p.landmark_names)
    E = len(p.entry_landmark)
    lm_of = p.entry_landmark
    gvis = p.guide_score.reshape(L, -1) >= p.params.v_min_guide
    vvis = p.visitor_score.reshape(L, -1) >= visitor_threshold(p.params, p.visitor_model)
    guide_eyes = p.eyes(guide_cells, p.guide_model.eye_height_m)
    elev = elevation_rad(guide_eyes[None, :, :], p.landmark_center[:, None, :])  # [L, G]
    elev_ok = elev <= p.guide_model.max_pointing_elevation_rad
    d_dest = p.d_destination_m.reshape(len(p.d_destination_m), -1)
    dest_ok = np.isfinite(d_dest)

    # [E, S] stage of each (entry, state): the first failing constraint, in STAGE order
    # (assignments in reverse order, so the earliest failure is the one that stays)
    st = np.full((E, len(gcell)), STAGE_SIDE_BY_SIDE, dtype=np.int8)
    dur_es = (
        p.entry_duration_s[:, vsafe]
        if p.entry_duration_s.ndim == 2
        else p.entry_duration_s[:, None]
    )
    st[t_state[None, :] >= t_max - dur_es] = STAGE_TIME
    del dur_es
    st[~dest_ok[p.entry_destination][:, vsafe]] = STAGE_TIME
    st[~np.repeat(elev_ok[lm_of], K, axis=1)] = STAGE_ELEVATION
    st[~(vvis[lm_of][:, vsafe] & visitor_valid[None, :])] = STAGE_VISITOR_VISIBILITY
    st[~np.repeat(gvis[lm_of][:, guide_cells], K, axis=1)] = STAGE_GUIDE_VISIBILITY
    stage = st.max(axis=0).astype(np.int64) if E else np.full(len(gcell), -1, dtype=np.int64)
    e_idx, s_idx = np.nonzero(st == STAGE_SIDE_BY_SIDE)
    del st

    cost_s = np.full(len(gcell), np.inf)
    entry_s = np.full(len(gcell), -1, dtype=np.int64)
    costs = np.zeros(0)
    if len(s_idx):
        side_ok, costs = _fast_costs(
            p,
            ring=ring,
            guide_cells=guide_cells,
            vcell=vcell,
            visitor_xy=vxy,
            off=off,
            s_idx=s_idx,
            e_idx=e_idx,
        )
        s_idx, e_idx = s_idx[side_ok], e_idx[side_ok]  # costs: of those alone
        stage[s_idx] = STAGE_BODIES  # valid on the grid: the ray re-measurement decides
        np.minimum.at(cost_s, s_idx, costs)
        best = costs == cost_s[s_idx]  # ties: any of the cheapest entries will do
        entry_s[s_idx[best]] = e_idx[best]

    n_free = int(np.count_nonzero(free))
    return Evaluation(
        problem=p,
        ring=ring,
        guide_cell=gcell,
        visitor_cell=vcell,
        visitor_xy=vxy,
        offset=off,
        expandable=expandable,
        cost=cost_s,
        entry=entry_s,
        stage=stage,
        visitor_valid=visitor_valid,
        pair_state=s_idx.astype(np.int64),
        pair_entry=e_idx.astype(np.int64),
        pair_cost=costs,
        free_cells=n_free,
        out_of_range_cells=n_free - G,
    )


def _fast_costs(
    p: Problem,
    *,
    ring: Ring,
    guide_cells: np.ndarray,
    vcell: np.ndarray,
    visitor_xy: np.ndarray,
    off: np.ndarray,
    s_idx: np.ndarray,
    e_idx: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Side-by-side window for many (state, entry) tuples at once, and eq. (1) for those
    inside it (the mask over the tuples, the costs of the tuples it keeps).

    Guide-landmark distances are computed once per (landmark, guide cell) and gathered; the
    triangle's angles come from its sides. Bodies are not tested here:
    the ray re-measurement of the best candidates (:func:`choose`) measures what each body
    really hides, a test on one sight line cannot.
    """
    K = ring.size
    gm, vm, pr = p.guide_model, p.visitor_model, p.params
    g_z, v_z = p.floor_z + gm.eye_height_m, p.floor_z + vm.eye_height_m
    lc = p.landmark_center
    L, G = len(lc), len(guide_cells)
    N = p.shape[0] * p.shape[1]
    gxy = p.cell_xy(guide_cells)
    gl_h = np.hypot(lc[:, None, 0] - gxy[None, :, 0], lc[:, None, 1] - gxy[None, :, 1]).ravel()
    gl_d = np.hypot(gl_h, np.repeat(lc[:, 2] - g_z, G))
    gv_d = np.hypot(ring.distances_m, v_z - g_z)

    lm = p.entry_landmark[e_idx]
    gp = s_idx // K
    vflat = vcell[s_idx]
    # gathered one coordinate at a time from contiguous columns (faster than rows of [n, 3])
    vx, vy = np.ascontiguousarray(visitor_xy[:, 0]), np.ascontiguousarray(visitor_xy[:, 1])
    cx, cy, cz = (np.ascontiguousarray(lc[:, i]) for i in range(3))
    vl_d = np.sqrt((cx[lm] - vx[s_idx]) ** 2 + (cy[lm] - vy[s_idx]) ** 2 + (cz[lm] - v_z) ** 2)
    gv, gl = gv_d[off[s_idx]], gl_d[lm * G + gp]
    if pr.side_by_side:
        # the window first, on a2 alone: eq. (1) is then computed only where it holds
        # (the same arithmetic as angles_from_sides, so the same costs)
        cos2 = (gv * gv + vl_d * vl_d - gl * gl) / (2.0 * gv * vl_d)
        a2_all = np.arccos(np.clip(cos2, -1.0, 1.0))
        side_ok = np.abs(a2_all - pr.side_by_side_angle_rad) <= pr.side_by_side_tolerance_rad
        keep = np.flatnonzero(side_ok)
        lm, gp, vflat, vl_d, gv, gl = (
            lm[keep],
            gp[keep],
            vflat[keep],
            vl_d[keep],
            gv[keep],
            gl[keep],
        )
        e_idx = e_idx[keep]
    else:
        side_ok = np.ones(len(s_idx), dtype=bool)
    a1, a2, a3 = angles_from_sides(gv, vl_d, gl)

    w = CostWeights.from_models(params=pr, guide=gm, visitor=vm)
    gflat = guide_cells[gp]
    route_s, route_c = p.route_at(e_idx, vflat)
    base = eq1_base(
        w=w,
        d_guide_m=p.d_guide_m.ravel()[gflat],
        d_visitor_m=p.d_visitor_m.ravel()[vflat],
        d_destination_m=p.d_destination_m.reshape(len(p.d_destination_m), -1)[
            p.entry_destination[e_idx], vflat
        ],
        d_return_m=p.d_base_m.ravel()[gflat],
        route_duration_s=route_s,
        route_complexity=route_c,
        visitor_score=p.visitor_score.reshape(L, -1).ravel()[lm * N + vflat] * vm.acuity,
    )
    return np.asarray(side_ok), base * (a1 * w.k_a1 + a2 * w.k_a2 + a3 * w.k_a3)


def exhaustive(ev: Evaluation) -> SearchOutcome:
    """The global optimum over every evaluated state (on the grid's scores)."""
    n = ev.states_evaluated
    if not len(ev.cost) or not np.isfinite(ev.cost).any():
        return SearchOutcome("exhaustive", None, None, float("inf"), n)
    s = int(np.argmin(ev.cost))
    return SearchOutcome("exhaustive", s, int(ev.entry[s]), float(ev.cost[s]), n)


def _neighbour_rules(ring: Ring) -> np.ndarray:
    """For each ring direction k, the moves (dy, dx, k') to a neighbouring state.

    Moves: both agents step together to an 8-neighbour cell, keeping their arrangement; or the
    visitor steps round the guide to the next direction either way.
    """
    K = ring.size
    rules: list[list[tuple[int, int, int]]] = []
    for k in range(K):
        step = {(dy, dx, k) for dy, dx in _EIGHT}
        if K > 1:
            step.add((0, 0, (k + 1) % K))
            step.add((0, 0, (k - 1) % K))
        rules.append(sorted(step))
    width = max((len(r) for r in rules), default=0)
    table = np.zeros((K, width, 3), dtype=np.int64)
    table[:, :, 2] = -1
    for k, moves in enumerate(rules):
        for j, move in enumerate(moves):
            table[k, j] = move
    return table


def propagation(ev: Evaluation, *, restart_on_improvement: bool = False) -> SearchOutcome:
    """The paper's search (§V-D): propagate from the state nearest X0 in waves.

    A closed state opens its neighbours unless it is blocked (a wall, an unreachable cell) or
    breaks a constraint that only grows outward (range, time with the quickest route). Costs
    were computed once by :func:`evaluate`, so this is a traversal over state indices, one
    vectorised wave of neighbours at a time; states_explored counts the states closed that
    are states at all (walls, cells out of range and blocked visitor cells are not).

    With ``restart_on_improvement`` (the authors' variant) the open set restarts from each new
    best state, at wave granularity: when a wave holds a new best, the rest of that wave goes
    back to the unopened states and the next wave grows from the best alone.
    """
    name: SearchName = "propagation_restart" if restart_on_improvement else "propagation"
    p = ev.problem
    ny, nx = p.shape
    K = ev.ring.size
    if K == 0 or not len(ev.guide_cell):
        return SearchOutcome(
            name, None, None, float("inf"), 0, np.zeros(len(ev.guide_cell), dtype=bool)
        )
    # States are ids (cell * K + direction) on the grid with a border of one cell added all
    # round: a move from any cell lands inside it, so a wave needs no bounds checks (border
    # states are never states: no cost, never expanded), and a neighbour's id is the state's
    # id plus a fixed step per (direction, move).
    nxp = nx + 2
    total = (ny + 2) * nxp * K
    gy, gx = np.divmod(ev.guide_cell, nx)
    dense = ((gy + 1) * nxp + gx + 1) * K + ev.offset
    s_of = np.full(total, -1, dtype=np.int64)
    s_of[dense] = np.arange(len(dense))
    expandable = np.zeros(total, dtype=bool)
    expandable[dense] = ev.expandable
    cost = np.full(total, np.inf)
    cost[dense] = ev.cost

    seed = int(dense[_seed(ev)])
    rules = _neighbour_rules(ev.ring)
    r_dy, r_dx, r_k = rules[:, :, 0], rules[:, :, 1], rules[:, :, 2]
    step = (r_dy * nxp + r_dx) * K + (r_k - np.arange(K)[:, None])  # [K, moves]
    no_move = r_k < 0  # padding of a direction with fewer moves (none when K > 1)
    closed = np.zeros(total, dtype=bool)
    seen = np.zeros(total, dtype=bool)
    stamp = np.zeros(total, dtype=np.int64)
    closed[seed] = seen[seed] = True
    frontier = np.array([seed], dtype=np.int64)
    best_id, best_cost = seed, float(cost[seed])
    while frontier.size:
        grow = frontier[expandable[frontier]]
        if not grow.size:
            break
        k = grow % K
        nid = (grow[:, None] + step[k]).ravel()
        if no_move.any():
            nid = nid[~no_move[k].ravel()]
        nid = nid[~closed[nid]]
        if not nid.size:
            break
        stamp[nid] = np.arange(len(nid))  # keep one copy of each id, without sorting
        nid = nid[stamp[nid] == np.arange(len(nid))]
        closed[nid] = True
        seen[nid] = True
        frontier = nid
        wave_best = int(nid[np.argmin(cost[nid])])
        if cost[wave_best] < best_cost:
            best_id, best_cost = wave_best, float(cost[wave_best])
            if restart_on_improvement:
                # the open set restarts from the new best: the rest of the wave is dropped
                others = nid[nid != wave_best]
                closed[others] = False
                frontier = np.array([wave_best], dtype=np.int64)
    explored_mask = seen[dense] & ev.visitor_valid
    explored = int(np.count_nonzero(explored_mask))
    if not np.isfinite(best_cost):
        return SearchOutcome(name, None, None, float("inf"), explored, explored_mask)
    s = int(s_of[best_id])
    return SearchOutcome(name, s, int(ev.entry[s]), best_cost, explored, explored_mask)


def _seed(ev: Evaluation) -> int:
    """The expandable state nearest X0 (guide start cell, visitor's start)."""
    p = ev.problem
    nx = p.shape[1]
    g0 = p.guide_start[0] * nx + p.guide_start[1]
    v0 = np.array(p.cell_xy(np.array([p.visitor_start[0] * nx + p.visitor_start[1]]))[0])
    g0_xy = p.cell_xy(np.array([g0]))[0]
    cand = np.flatnonzero(ev.expandable)
    if not len(cand):
        at_start = np.flatnonzero(ev.guide_cell == g0)
        cand = at_start if len(at_start) else np.arange(len(ev.guide_cell))
    gxy = p.cell_xy(ev.guide_cell[cand])
    g, v = gxy - g0_xy, ev.visitor_xy[cand] - v0  # norms as sums of two squares: the same
    dist = np.sqrt(g[:, 0] ** 2 + g[:, 1] ** 2) + np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)
    return int(cand[int(np.argmin(dist))])


def run_search(ev: Evaluation, search: SearchName) -> SearchOutcome:
    if search == "exhaustive":
        return exhaustive(ev)
    return propagation(ev, restart_on_improvement=search == "propagation_restart")
