"""The route graph as arrays and back, exactly: a process that starts reads the building's route
model from the cache (``svp.cache``) instead of building it again."""

from __future__ import annotations

import heapq
from collections.abc import Mapping

import networkx as nx
import numpy as np

from svp.routes.graph import Place, RouteGraph

_PREFIX = "rg_"


def _edge_order(g: nx.Graph) -> list[tuple[int, int]]:
    """The edges in an order that, added one by one after the nodes, gives every node its
    neighbours in the order it has them now (a linear extension of each node's order of its
    edges; the order they were first added is one, so there always is one). Directions read
    the ways out of a place in that order."""
    edges = [(int(u), int(v)) for u, v in g.edges()]
    index = {}
    for i, (u, v) in enumerate(edges):
        index[(u, v)] = index[(v, u)] = i
    after: list[list[int]] = [[] for _ in edges]
    waiting = [0] * len(edges)
    for n in g.nodes:
        around = [index[(int(n), int(m))] for m in g.adj[n]]
        for a, b in zip(around, around[1:], strict=False):
            after[a].append(b)
            waiting[b] += 1
    ready = [i for i, w in enumerate(waiting) if w == 0]
    heapq.heapify(ready)
    order: list[int] = []
    while ready:
        i = heapq.heappop(ready)
        order.append(i)
        for j in after[i]:
            waiting[j] -= 1
            if waiting[j] == 0:
                heapq.heappush(ready, j)
    if len(order) != len(edges):
        raise ValueError("the route graph's neighbour orders admit no edge order")
    return [edges[i] for i in order]


def route_graph_arrays(rg: RouteGraph) -> dict[str, np.ndarray]:
    """The arrays :func:`route_graph_from_arrays` reads back into the same graph."""
    g = rg.graph
    order = _edge_order(g)
    lines = [
        np.asarray(g.edges[u, v]["polyline"], dtype=np.float64).reshape(-1, 2) for u, v in order
    ]
    starts = np.zeros(len(lines) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(line) for line in lines])
    places = list(rg.places.values())
    return {
        f"{_PREFIX}nodes": np.array([int(n) for n in g.nodes], dtype=np.int64),
        f"{_PREFIX}edges": np.array(order, dtype=np.int64).reshape(-1, 2),
        f"{_PREFIX}length_m": np.array([g.edges[u, v]["length_m"] for u, v in order], dtype=float),
        f"{_PREFIX}polylines": np.concatenate(lines) if lines else np.zeros((0, 2)),
        f"{_PREFIX}polyline_starts": starts,
        f"{_PREFIX}place_ids": np.array([p.id for p in places], dtype=np.int64),
        f"{_PREFIX}place_xy": np.array([p.xy for p in places], dtype=np.float64).reshape(-1, 2),
        f"{_PREFIX}place_degrees": np.array([p.degree for p in places], dtype=np.int64),
        f"{_PREFIX}skeleton": rg.skeleton,
        f"{_PREFIX}nearest_skeleton": rg.nearest_skeleton,
        f"{_PREFIX}clearance_m": rg.clearance_m,
    }


def route_graph_from_arrays(z: Mapping[str, np.ndarray]) -> RouteGraph:
    """The route graph of :func:`route_graph_arrays`' arrays (KeyError or ValueError when they
    are not)."""
    g = nx.Graph()
    g.add_nodes_from(int(n) for n in z[f"{_PREFIX}nodes"])
    edges, lengths = z[f"{_PREFIX}edges"], z[f"{_PREFIX}length_m"]
    lines, starts = np.asarray(z[f"{_PREFIX}polylines"]), z[f"{_PREFIX}polyline_starts"]
    if not (len(edges) == len(lengths) == len(starts) - 1):
        raise ValueError("the route graph's edges and their polylines differ in number")
    for i, (u, v) in enumerate(edges):
        line = np.array(lines[int(starts[i]) : int(starts[i + 1])])
        g.add_edge(int(u), int(v), length_m=float(lengths[i]), polyline=line)
    xy = z[f"{_PREFIX}place_xy"]
    places = {
        int(pid): Place(id=int(pid), xy=(float(xy[k, 0]), float(xy[k, 1])), degree=int(deg))
        for k, (pid, deg) in enumerate(
            zip(z[f"{_PREFIX}place_ids"], z[f"{_PREFIX}place_degrees"], strict=True)
        )
    }
    return RouteGraph(
        graph=g,
        places=places,
        skeleton=np.array(z[f"{_PREFIX}skeleton"], dtype=bool),
        nearest_skeleton=np.array(z[f"{_PREFIX}nearest_skeleton"], dtype=np.int64),
        clearance_m=np.array(z[f"{_PREFIX}clearance_m"], dtype=np.float64),
    )
