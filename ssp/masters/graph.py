"""The connection graph of a system: direct feedthrough, algebraic loops, the order of a
sequential (Gauss-Seidel) pass."""
from __future__ import annotations

import collections
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..reader import System
    from .lifecycle import Unit


def feedthrough(u: Unit) -> dict[str, set[str] | None]:
    """Output name -> the input names it depends on directly, from the FMU's
    ModelStructure <Outputs> ``dependencies`` (None: the attribute is absent, the
    dependency is not declared)."""
    out: dict[str, set[str] | None] = {}
    for unk in u.md.outputs or []:
        deps = unk.dependencies
        out[unk.variable.name] = (None if deps is None else
                                  {d.name for d in deps if d.causality == "input"})
    return out


def strongly_connected(succ: dict) -> list[list]:
    """Strongly connected components (iterative Tarjan) of the graph node -> successors, in the
    order Tarjan closes them; every node (with or without successors) is in one."""
    index: dict = {}
    low: dict = {}
    on_stack: set = set()
    stack: list = []
    sccs: list[list] = []
    counter = 0
    nodes = list(succ) + [w for vs in list(succ.values()) for w in vs]
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(succ.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ.get(w, ()))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    sccs.append(comp)
    return sccs


def algebraic_loops(system: System, units: list[Unit]) -> list[list[str]]:
    """Algebraic loops of the connection graph: cycles in which every FMU's output
    depends directly (declared ModelStructure dependencies) on the input the cycle
    enters it by.  Each loop is the list of its component names in SSD order.
    Outputs without a ``dependencies`` attribute count as not feeding through
    (undeclared: the cycle is broken as any other, see topological_order)."""
    by_name = {u.name: u for u in units}
    succ: dict[tuple[str, str], list[tuple[str, str]]] = collections.defaultdict(list)
    for conn in system.connections:
        src = by_name[conn.start_element].comp.connector(conn.start_connector)
        if src.kind == "output":
            succ[(conn.start_element, conn.start_connector)].append(
                (conn.end_element, conn.end_connector))
    for u in units:
        for oname, deps in feedthrough(u).items():
            for iname in deps or ():
                succ[(u.name, iname)].append((u.name, oname))
    sccs = [comp for comp in strongly_connected(succ) if len(comp) > 1 or comp[0] in succ.get(comp[0], ())]
    pos = {u.name: i for i, u in enumerate(units)}
    return [sorted({c for c, _ in comp}, key=pos.__getitem__) for comp in sccs]


def kahn_order(names: list[str], edges, break_cycle=None) -> list[str]:
    """Kahn's algorithm over the edges (a, b) among `names`, ties by the order of `names` (the
    SSD's). A cycle raises ValueError, or break_cycle(remaining) names the candidates to pick
    from (the first in `names` order is taken; none: any remaining). The one topological sort:
    the master's Gauss-Seidel order and the monolithic references use it."""
    pos = {n: i for i, n in enumerate(names)}
    succ: dict[str, set[str]] = {n: set() for n in names}
    for a, b in edges:
        if a in succ and b in succ and a != b:
            succ[a].add(b)
    indeg = {n: 0 for n in names}
    for a in names:
        for b in succ[a]:
            indeg[b] += 1
    remaining = set(names)
    order: list[str] = []
    while remaining:
        ready = [n for n in remaining if indeg[n] == 0]
        if not ready:
            if break_cycle is None:
                raise ValueError(f"cannot order the cycle among {sorted(remaining)}")
            ready = break_cycle(remaining)
        pick = min(ready or remaining, key=pos.__getitem__)
        remaining.discard(pick)
        order.append(pick)
        for b in succ[pick]:
            if b in remaining:
                indeg[b] -= 1
    return order


def topological_order(system: System, units: list[Unit]) -> list[str]:
    """Kahn's algorithm over the component graph; cycles are broken by SSD order;
    components annotated as sampled first (see below).

    Only cycles without direct feedthrough can be broken (each FMU in it then
    sees one input a step late, which is what Gauss-Seidel does with any
    cycle); an algebraic loop (see algebraic_loops) has no such order, and
    Simulation.run(master="gauss-seidel") refuses it by name."""
    by_name = {u.name: u for u in units}
    names = [u.name for u in units]
    edges: list[tuple[str, str]] = []
    ft_pred: dict[str, set[str]] = {n: set() for n in names}  # a -> b enters b's feedthrough
    fed = {u.name: {i for deps in feedthrough(u).values() for i in deps or ()}
           for u in units}
    for conn in system.connections:
        src = by_name[conn.start_element].comp.connector(conn.start_connector)
        if src.kind != "output":
            continue  # parameters are constant after initialization
        if conn.start_element != conn.end_element:
            edges.append((conn.start_element, conn.end_element))
            if conn.end_connector in fed[conn.end_element]:
                ft_pred[conn.end_element].add(conn.start_element)
    # a cycle: break it where no direct feedthrough is waiting
    order = kahn_order(names, edges, lambda remaining: [n for n in remaining if not (ft_pred[n] & remaining)])
    # Sampled-data components (SSD annotation org.hydroleg.sampled) step first, in this
    # order among themselves: a digital controller samples its inputs at the START of the
    # step, so it must see its producers' values at t, not the t + h values they publish
    # after their own step; its output (a sample held over the step) then reaches the
    # components stepped after it within the same step, as in the monolithic system.
    # Kept in place when a non-sampled component feeds it through directly.
    sampled = {u.name for u in units if u.comp.sampled and not (ft_pred[u.name] - {
        v.name for v in units if v.comp.sampled})}
    return [n for n in order if n in sampled] + [n for n in order if n not in sampled]
