"""A route model of the building: the topological graph of its walkable space, on which the
directions find their decision points (:mod:`svp.routes.decisions`): the junctions a walk goes
through and the ways it does not take there.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.ndimage import distance_transform_edt
from skimage.morphology import skeletonize

from svp.navgrid import NavGrid

log = logging.getLogger(__name__)

#: Branches of the skeleton shorter than this are spurs of a room's corner, not a way to go.
MIN_BRANCH_M = 1.2


@dataclass(frozen=True, kw_only=True)
class Place:
    """A node of the route graph: a junction (3+ ways), a dead end (1) or a bend anchor."""

    id: int
    xy: tuple[float, float]
    degree: int


@dataclass(kw_only=True)
class RouteGraph:
    """Places and the passages between them, over one navigation grid."""

    graph: nx.Graph  # nodes: place ids; edges: length_m, polyline [k, 2]
    places: dict[int, Place]
    skeleton: np.ndarray  # bool [ny, nx]
    nearest_skeleton: np.ndarray  # int [ny, nx]: flat index of the nearest skeleton cell
    #: float [ny, nx]: how far each free cell is from the nearest blocked one (m; 0 blocked):
    #: half the width of the way there, less the walker's radius the grid already took off
    clearance_m: np.ndarray
    build_s: float = 0.0
    _branches: dict[int, list[np.ndarray]] = field(default_factory=dict, repr=False)
    _ways: dict[int, list[tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict, repr=False)

    @property
    def junctions(self) -> list[Place]:
        return [p for p in self.places.values() if p.degree >= 3]

    def branches(self, place: int) -> list[np.ndarray]:
        """The passages leaving a place, each as its polyline [k, 2] starting at the place
        (worked out once per place)."""
        cached = self._branches.get(place)
        if cached is not None:
            return cached
        out = []
        here = np.asarray(self.places[place].xy)
        for nb in self.graph.neighbors(place):
            line = np.asarray(self.graph.edges[place, nb]["polyline"], dtype=float)
            if np.hypot(*(line[-1] - here)) < np.hypot(*(line[0] - here)):
                line = line[::-1]
            out.append(line)
        self._branches[place] = out
        return out

    def ways(
        self, place: int, probe: Callable[[np.ndarray], np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The passages leaving a place with the point ``probe`` reads on each (the direction
        a walker sees it go), worked out once per place."""
        cached = self._ways.get(place)
        if cached is None:
            cached = self._ways[place] = [(line, probe(line)) for line in self.branches(place)]
        return cached


def build_route_graph(navgrid: NavGrid) -> RouteGraph:
    """The route graph of a navigation grid.

    The grid's free space is thinned to its skeleton (scikit-image), whose pixels of degree
    other than two are the places where a walker decides (junctions, dead ends) and whose chains
    between them are the corridors and passages (networkx).
    """
    t0 = time.perf_counter()
    free = np.asarray(navgrid.free, dtype=bool)
    ny, nx_ = free.shape
    res = float(navgrid.resolution_m)
    skel = skeletonize(free) if free.any() else np.zeros_like(free)
    skel = _prune_spurs(skel, max_len=max(1, int(round(MIN_BRANCH_M / res))))
    # the skeleton as a pixel graph, 8-connected
    g = nx.Graph()
    iy, ix = np.nonzero(skel)
    ids = iy * nx_ + ix
    present = set(ids.tolist())
    for cid in ids.tolist():
        y, x = divmod(cid, nx_)
        for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
            yy, xx = y + dy, x + dx
            if 0 <= yy < ny and 0 <= xx < nx_ and (yy * nx_ + xx) in present:
                g.add_edge(cid, yy * nx_ + xx, w=res * math.hypot(dy, dx))
        g.add_node(cid)

    def xy_of(cid: int) -> tuple[float, float]:
        y, x = divmod(cid, nx_)
        return (navgrid.origin_xy[0] + x * res, navgrid.origin_xy[1] + y * res)

    keep = {c for c in g.nodes if g.degree(c) != 2}
    for comp in nx.connected_components(g):  # a loop with no junction: anchor it somewhere
        if not keep & comp:
            keep.add(min(comp))
    topo = nx.Graph()
    node_of = {c: i for i, c in enumerate(sorted(keep))}
    topo.add_nodes_from(node_of.values())
    visited: set[tuple[int, int]] = set()
    for start in keep:
        for nb in g.neighbors(start):
            if (start, nb) in visited:
                continue
            chain = [start, nb]
            visited.add((start, nb))
            while chain[-1] not in keep:
                cur, prev = chain[-1], chain[-2]
                nxt = [n for n in g.neighbors(cur) if n != prev]
                if not nxt:
                    break
                chain.append(nxt[0])
                visited.add((cur, nxt[0]))
            end = chain[-1]
            visited.add((end, chain[-2]))
            if end not in keep:
                continue
            length = sum(g.edges[a, b]["w"] for a, b in zip(chain, chain[1:], strict=False))
            a, b = node_of[start], node_of[end]
            if a == b:
                continue
            if not topo.has_edge(a, b) or topo.edges[a, b]["length_m"] > length:
                topo.add_edge(a, b, length_m=length, polyline=np.array([xy_of(c) for c in chain]))
    places = {i: Place(id=i, xy=xy_of(c), degree=int(topo.degree(i))) for c, i in node_of.items()}
    if skel.any():
        _, (iy_n, ix_n) = distance_transform_edt(~skel, return_indices=True)
        nearest = (iy_n * nx_ + ix_n).astype(np.int64)
    else:
        nearest = np.full(free.shape, -1, dtype=np.int64)
    clearance = distance_transform_edt(free) * res if free.any() else np.zeros(free.shape)
    out = RouteGraph(
        graph=topo,
        places=places,
        skeleton=skel,
        nearest_skeleton=nearest,
        clearance_m=clearance,
        build_s=time.perf_counter() - t0,
    )
    log.info(
        "route graph: %d places (%d junctions), %d passages from a %d-cell skeleton in %.3f s",
        len(places),
        len(out.junctions),
        topo.number_of_edges(),
        int(skel.sum()),
        out.build_s,
    )
    return out


def _prune_spurs(skel: np.ndarray, *, max_len: int) -> np.ndarray:
    """Remove end branches shorter than ``max_len`` cells (a room's corners grow short spurs
    that are not ways anyone takes), once: endpoints walked back to the first junction."""
    skel = skel.copy()
    ny, nx_ = skel.shape

    def nbrs(y: int, x: int) -> list[tuple[int, int]]:
        out = []
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if (dy or dx) and 0 <= y + dy < ny and 0 <= x + dx < nx_ and skel[y + dy, x + dx]:
                    out.append((y + dy, x + dx))
        return out

    ends = [
        (int(y), int(x)) for y, x in zip(*np.nonzero(skel), strict=True) if len(nbrs(y, x)) == 1
    ]
    for y, x in ends:
        branch = [(y, x)]
        prev = None
        cur = (y, x)
        while len(branch) <= max_len:
            nb = [n for n in nbrs(*cur) if n != prev and n not in branch]
            if len(nb) != 1:
                break
            prev, cur = cur, nb[0]
            if len(nbrs(*cur)) > 2:  # reached a junction: this was a spur
                for by, bx in branch:
                    skel[by, bx] = False
                break
            branch.append(cur)
    return skel
