"""Co-simulation algorithms: in which order the master steps the components and where each input reads.

A master with a fixed communication step h advances every component from t_k = k h to t_{k+1}.
Two orderings are offered:

* **Gauss-Seidel** (the default): components are stepped one after the other; a component's
  inputs are set from the latest outputs just before its own ``doStep``. For a connection
  ``A.y -> B.u``

  - if ``y`` has *direct feedthrough* (its ModelStructure/Outputs ``dependencies`` name an input of
    A, or are omitted, which FMI 2.0 defines as "depends on all inputs"), A is stepped before B:
    B reads the value A computed in its step from t_k (a sampled-data controller's u_k held over
    [t_k, t_k + h));
  - otherwise ``y`` is an end-of-step value (a plant's state x_{k+1}) and B must read the value at
    t_k, so B is stepped before A (a *soft* constraint).

  A cycle made only of feedthrough edges is an algebraic loop: no step order satisfies it. With
  ``solve_loops`` its components (a strongly connected component of the feedthrough graph) are
  one :class:`Loop` in the order, solved by iteration at each macro step
  (`escmrac.masters.cosim.loops`); without, it is refused with an :class:`AlgebraicLoopError`
  naming the connections. Soft constraints that would close a cycle are dropped; the inputs they
  fed then read the source's value saved at the start of the macro step (``Schedule.delayed``),
  so the result does not depend on the order chosen. For the engraving system this gives the
  sampled-data loop of `escmrac.masters.monolithic` exactly: u_k and fe_k are computed from x_k,
  then the plant holds them over the step.

* **Jacobi**: every component reads the outputs of the previous macro step, then all are stepped
  (libcosim's and ecos' fixed-step algorithm). Feedthrough paths see one step of delay.

The initialization order is computed separately from the ``InitialUnknowns`` dependencies (outputs
that respond to inputs in Initialization Mode); see :func:`initialization_order`.

Everything here is pure graph logic on names: the FMI details are read by :func:`output_dependencies`.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

from ..errors import AlgebraicLoopError

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
ALGORITHMS = (GAUSS_SEIDEL, JACOBI)


@dataclass(frozen=True)
class Link:
    """One connection ``src.output -> dst.input`` as the algorithm sees it."""

    src: str
    output: str
    dst: str
    input: str


@dataclass(frozen=True)
class Schedule:
    """How one macro step is executed.

    ``order``: components in stepping order. ``delayed``: indices (into the links given) of the
    connections whose input reads the source's value from the start of the macro step rather than
    the latest one (all links in Jacobi; dropped soft constraints in Gauss-Seidel).
    ``feedthrough``: indices of links whose source output has direct feedthrough.
    """

    algorithm: str
    order: tuple[str, ...]
    delayed: frozenset[int] = field(default_factory=frozenset)
    feedthrough: frozenset[int] = field(default_factory=frozenset)
    loops: tuple["Loop", ...] = ()


@dataclass(frozen=True)
class Loop:
    """An algebraic loop of a Gauss-Seidel schedule: ``order``, its components, consecutive in
    the schedule's order and swept in this order at each iteration; ``links``, the indices of the
    feedthrough links between them; ``tears``, those whose input reads the iterate (the source is
    stepped after its destination, or is it); the others read the value just computed."""

    order: tuple[str, ...]
    links: tuple[int, ...]
    tears: frozenset[int]


def output_dependencies(model_description, initial: bool = False) -> dict[str, frozenset[str] | None]:
    """Map each output name to the inputs it depends on (None = all inputs, FMI default).

    ``initial=False`` reads ModelStructure/Outputs (dependencies while stepping: direct
    feedthrough); ``initial=True`` reads ModelStructure/InitialUnknowns (dependencies in
    Initialization Mode). Outputs absent from the list: stepping -> all inputs (conservative);
    initial -> none (an output not listed as initial unknown has initial="exact": its start value).
    """
    inputs = {v.name for v in model_description.modelVariables if v.causality == "input"}
    unknowns = model_description.initialUnknowns if initial else model_description.outputs
    listed: dict[str, frozenset[str] | None] = {}
    for unknown in unknowns or ():
        var = unknown.variable
        if var is None or var.causality != "output":
            continue
        if unknown.dependencies is None:
            listed[var.name] = None
        else:
            listed[var.name] = frozenset(d.name for d in unknown.dependencies if d.name in inputs)
    result: dict[str, frozenset[str] | None] = {}
    for v in model_description.modelVariables:
        if v.causality != "output":
            continue
        if v.name in listed:
            result[v.name] = listed[v.name]
        elif initial and model_description.initialUnknowns:
            result[v.name] = frozenset()
        else:
            result[v.name] = None
    return result


def has_feedthrough(deps: dict[str, frozenset[str] | None], output: str, n_inputs: int) -> bool:
    """True if ``output`` depends on at least one input (None = all inputs: true if any exist)."""
    d = deps.get(output)
    if d is None:
        return n_inputs > 0
    return bool(d)


def gauss_seidel(
    components: Sequence[str],
    links: Sequence[Link],
    feedthrough: Callable[[Link], bool],
    solve_loops: bool = False,
) -> Schedule:
    """Gauss-Seidel schedule (module docstring). ``feedthrough(link)`` says whether the link's
    source output has direct feedthrough. Ties are broken by the order of ``components``.
    ``solve_loops``: algebraic loops become `Loop` s of the schedule instead of an error."""
    index = {c: i for i, c in enumerate(components)}
    ft = frozenset(i for i, link in enumerate(links) if feedthrough(link))
    hard: dict[str, set[str]] = {c: set() for c in components}
    witness: dict[tuple[str, str], Link] = {}
    looped: set[str] = set()  # components whose output feeds their own input directly
    for i in sorted(ft):
        link = links[i]
        if link.src == link.dst:
            if not solve_loops:
                raise AlgebraicLoopError([(link.src, link.output, link.dst, link.input)])
            looped.add(link.src)
            continue
        hard[link.src].add(link.dst)
        witness.setdefault((link.src, link.dst), link)
    if not solve_loops:
        cycle = _find_cycle(components, hard)
        if cycle:
            raise AlgebraicLoopError(
                [_as_tuple(witness[(a, b)]) for a, b in zip(cycle, cycle[1:] + cycle[:1])]
            )
    # The order runs over the strongly connected components of the feedthrough graph (single
    # components unless a loop is solved). Soft constraints (B before A for a non-feedthrough
    # A.y -> B.u) are kept while they close no cycle; inside a loop they read the value at t_k.
    sccs = [sorted(scc, key=index.__getitem__) for scc in _sccs(components, hard)]
    group = {c: n for n, scc in enumerate(sccs) for c in scc}
    graph: dict[int, set[int]] = {n: set() for n in range(len(sccs))}
    for a, succ in hard.items():
        graph[group[a]].update(group[b] for b in succ if group[b] != group[a])
    delayed = set()
    for i, link in enumerate(links):
        if i in ft:
            continue
        if link.src == link.dst:  # reads its own end-of-step output: the value at t_k is the current one
            continue
        a, b = group[link.src], group[link.dst]
        if a == b:
            delayed.add(i)
        elif a in graph[b] or not _reaches(graph, a, b):
            graph[b].add(a)
        else:
            delayed.add(i)
    first = {n: index[scc[0]] for n, scc in enumerate(sccs)}
    groups = _topological(list(range(len(sccs))), graph, first)
    loops = []
    for n in groups:
        members = sccs[n]
        if len(members) == 1 and members[0] not in looped:
            continue
        pos = {c: j for j, c in enumerate(members)}
        on = tuple(i for i in sorted(ft) if links[i].src in pos and links[i].dst in pos)
        tears = frozenset(i for i in on if pos[links[i].src] >= pos[links[i].dst])
        loops.append(Loop(tuple(members), on, tears))
    order = tuple(c for n in groups for c in sccs[n])
    return Schedule(GAUSS_SEIDEL, order, frozenset(delayed), ft, tuple(loops))


def jacobi(
    components: Sequence[str], links: Sequence[Link], feedthrough: Callable[[Link], bool] | None = None
) -> Schedule:
    """Jacobi schedule: every input reads the previous macro step's outputs."""
    ft = frozenset(i for i, link in enumerate(links) if feedthrough and feedthrough(link))
    return Schedule(JACOBI, tuple(components), frozenset(range(len(links))), ft)


def schedule(
    algorithm: str,
    components: Sequence[str],
    links: Sequence[Link],
    feedthrough: Callable[[Link], bool],
    solve_loops: bool = False,
) -> Schedule:
    if algorithm == GAUSS_SEIDEL:
        return gauss_seidel(components, links, feedthrough, solve_loops)
    if algorithm == JACOBI:
        return jacobi(components, links, feedthrough)
    raise ValueError(f"unknown algorithm {algorithm!r} (choose from {', '.join(ALGORITHMS)})")


def initialization_order(
    components: Sequence[str], links: Sequence[Link], depends_initially: Callable[[Link], bool]
) -> tuple[str, ...]:
    """Order in which to exchange values in Initialization Mode.

    A.y -> B.u puts A before B when y responds to A's inputs during initialization
    (``depends_initially(link)``); outputs that do not can be read at any time. Cycles are
    allowed here (the master iterates the exchange until the values settle); components on one
    strongly connected component keep the order of ``components``.
    """
    index = {c: i for i, c in enumerate(components)}
    graph: dict[str, set[str]] = {c: set() for c in components}
    for link in links:
        if link.src != link.dst and depends_initially(link):
            graph[link.src].add(link.dst)
    sccs = _sccs(components, graph)
    comp_of = {c: n for n, scc in enumerate(sccs) for c in scc}
    cgraph: dict[int, set[int]] = {n: set() for n in range(len(sccs))}
    for a, succ in graph.items():
        for b in succ:
            if comp_of[a] != comp_of[b]:
                cgraph[comp_of[a]].add(comp_of[b])
    first = {n: min(index[c] for c in scc) for n, scc in enumerate(sccs)}
    order = _topological(list(range(len(sccs))), cgraph, first)
    return tuple(c for n in order for c in sorted(sccs[n], key=index.__getitem__))


# --- graph helpers ---------------------------------------------------------------------------


def _as_tuple(link: Link) -> tuple[str, str, str, str]:
    return (link.src, link.output, link.dst, link.input)


def _reaches(graph: dict, start, goal) -> bool:
    stack, seen = [start], {start}
    while stack:
        n = stack.pop()
        if n == goal:
            return True
        for m in graph[n]:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    return False


def _topological(nodes: Iterable, graph: dict, priority: dict) -> list:
    """Kahn's algorithm; among ready nodes the one with the lowest priority value goes first."""
    nodes = list(nodes)
    indeg = {n: 0 for n in nodes}
    for n in nodes:
        for m in graph[n]:
            indeg[m] += 1
    ready = [(priority[n], n) for n in nodes if indeg[n] == 0]
    heapq.heapify(ready)
    out = []
    while ready:
        _, n = heapq.heappop(ready)
        out.append(n)
        for m in graph[n]:
            indeg[m] -= 1
            if indeg[m] == 0:
                heapq.heappush(ready, (priority[m], m))
    if len(out) != len(nodes):  # cannot happen for the acyclic graphs built here
        raise AssertionError("graph has a cycle")
    return out


def _find_cycle(nodes: Sequence[str], graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as a node list [a, b, ..., z] (z -> a closes it), or None; deterministic."""
    index = {c: i for i, c in enumerate(nodes)}
    state = {n: 0 for n in nodes}  # 0 new, 1 on stack, 2 done
    for root in nodes:
        if state[root]:
            continue
        path = [root]
        iters = [iter(sorted(graph[root], key=index.__getitem__))]
        state[root] = 1
        while iters:
            nxt = next(iters[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                iters.pop()
            elif state[nxt] == 1:
                return path[path.index(nxt) :]
            elif state[nxt] == 0:
                state[nxt] = 1
                path.append(nxt)
                iters.append(iter(sorted(graph[nxt], key=index.__getitem__)))
    return None


def _sccs(nodes: Sequence[str], graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components (Tarjan, iterative)."""
    index_of: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    result: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in index_of:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index_of[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            nxt = next(it, None)
            if nxt is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index_of[node]:
                    scc = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        scc.append(m)
                        if m == node:
                            break
                    result.append(scc)
            elif nxt not in index_of:
                index_of[nxt] = low[nxt] = counter
                counter += 1
                stack.append(nxt)
                on_stack.add(nxt)
                work.append((nxt, iter(sorted(graph[nxt]))))
            elif nxt in on_stack:
                low[node] = min(low[node], index_of[nxt])
    return result
