"""Resolved connections and the order they impose on the instances.

A :class:`Link` is one connection resolved to instance positions and value references
(:func:`cam_cosim.scenario.resolve.resolve` makes them); :func:`gauss_seidel_order` orders
the instances along the connection graph and :func:`delayed_links` names the connections
that carry the previous macro step's value under Gauss-Seidel (``check`` warns of them).
Pure functions of the system's structure: no FMU, no time.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Iterable, Sequence

__all__ = ["Link", "gauss_seidel_order", "delayed_links", "components"]


@dataclass(frozen=True)
class Link:
    """A resolved connection: ``target = gain * source + offset``.

    Attributes
    ----------
    source, target : int
        Instance indices (positions in the algorithm's slave list).
    source_vr, target_vr : int
        Value references of the source output and the target input.
    gain, offset : float
        Linear transformation (converts units when the ends differ).
    source_name, target_name : str
        Variable names (within their instances), for messages.
    """

    source: int
    source_vr: int
    target: int
    target_vr: int
    gain: float = 1.0
    offset: float = 0.0
    source_name: str = ""
    target_name: str = ""


def gauss_seidel_order(n: int, links: Sequence[Link]) -> list[int]:
    """Order instances for Gauss-Seidel: topological order of the connection graph.

    An edge goes from a link's source instance to its target instance. Strongly connected
    components (cycles) are found with Tarjan's algorithm and ordered topologically; when
    several components are ready, the one holding the earliest-declared instance goes first.
    Inside a cycle the instances keep their declaration order, which is where the cycle is
    broken: a connection from a later- to an earlier-declared instance of the same cycle
    carries the value of the previous macro step.

    Parameters
    ----------
    n : int
        Number of instances (indices ``0..n-1`` are declaration order).
    links : sequence of Link

    Returns
    -------
    list of int
        A permutation of ``range(n)``.
    """
    return [i for comp in components(n, [(ln.source, ln.target) for ln in links])
            for i in comp]


def components(n: int, edges: Iterable[tuple[int, int]]) -> list[list[int]]:
    """The strongly connected components of a graph, in topological order.

    Found with Tarjan's algorithm (iterative) and ordered by Kahn's over the condensation:
    a component before every one it reaches; when several are ready, the one holding the
    lowest node first. Each component's nodes are in increasing order.

    Parameters
    ----------
    n : int
        Number of nodes, ``0..n-1``.
    edges : iterable of (int, int)
        ``(source, target)``; an edge of a node to itself changes nothing.

    Returns
    -------
    list of list of int
        Every node once.
    """
    succ: list[set[int]] = [set() for _ in range(n)]
    for a, b in edges:
        if a != b:
            succ[a].add(b)

    # Tarjan, iterative (no recursion limit on big systems).
    index = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    stack: list[int] = []
    comp = [-1] * n
    comps: list[list[int]] = []
    counter = 0
    for root in range(n):
        if index[root] != -1:
            continue
        work = [(root, iter(sorted(succ[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if index[w] == -1:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, iter(sorted(succ[w]))))
                    advanced = True
                    break
                if on_stack[w]:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                members = []
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp[w] = len(comps)
                    members.append(w)
                    if w == v:
                        break
                comps.append(sorted(members))

    # Kahn over the condensation, earliest-declared component first.
    nc = len(comps)
    indeg = [0] * nc
    csucc: list[set[int]] = [set() for _ in range(nc)]
    for v in range(n):
        for w in succ[v]:
            a, b = comp[v], comp[w]
            if a != b and b not in csucc[a]:
                csucc[a].add(b)
                indeg[b] += 1
    ready = [(comps[c][0], c) for c in range(nc) if indeg[c] == 0]
    heapq.heapify(ready)
    order: list[list[int]] = []
    while ready:
        _, c = heapq.heappop(ready)
        order.append(comps[c])
        for d in csucc[c]:
            indeg[d] -= 1
            if indeg[d] == 0:
                heapq.heappush(ready, (comps[d][0], d))
    return order


def delayed_links(n: int, links: Sequence[Link]) -> list[int]:
    """Links that carry the previous macro step's value under Gauss-Seidel.

    Gauss-Seidel steps the instances in :func:`gauss_seidel_order`. A link whose source
    instance comes later in that order than its target (so, inside a cycle of the
    connection graph), or that feeds its own instance, is read by the target before the
    source has stepped: it breaks the cycle and delays its value by one macro step, as
    every link does under Jacobi.

    Parameters
    ----------
    n : int
        Number of instances.
    links : sequence of Link

    Returns
    -------
    list of int
        Indices into ``links``, in order.
    """
    position = {inst: p for p, inst in enumerate(gauss_seidel_order(n, links))}
    return [i for i, ln in enumerate(links) if position[ln.source] >= position[ln.target]]
