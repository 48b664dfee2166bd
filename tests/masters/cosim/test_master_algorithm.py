"""Ordering rules of the master (escmrac.masters.cosim.algorithm): pure graph logic, plus the real FMUs'
declared dependencies."""

from __future__ import annotations

import pytest

from escmrac.masters.cosim.algorithm import (
    AlgebraicLoopError,
    Link,
    gauss_seidel,
    initialization_order,
    jacobi,
    output_dependencies,
    schedule,
)

ENGRAVING = ["ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment"]


def engraving_links() -> list[Link]:
    links = []
    for d in "12":
        links.append(Link("ReferenceSignal", f"r{d}", "ReferenceModel", f"r{d}"))
        links += [Link("ReferenceModel", f"{q}{d}_ref", "EscMracController", f"{q}{d}_ref") for q in "xva"]
        for q in "xv":
            links.append(Link("Plant", f"{q}{d}", "EscMracController", f"{q}{d}"))
            links.append(Link("Plant", f"{q}{d}", "ContactEnvironment", f"{q}{d}"))
        links.append(Link("EscMracController", f"u{d}", "Plant", f"u{d}"))
        links.append(Link("ContactEnvironment", f"fe{d}", "Plant", f"fe{d}"))
    return links


def engraving_feedthrough(link: Link) -> bool:
    # the contract of the context file: controller and environment outputs are direct feedthrough
    return link.src in ("EscMracController", "ContactEnvironment")


def test_engraving_order_steps_controller_and_environment_before_plant_and_reference_model_before_signal():
    s = gauss_seidel(ENGRAVING, engraving_links(), engraving_feedthrough)
    pos = {c: i for i, c in enumerate(s.order)}
    assert sorted(s.order) == sorted(ENGRAVING)
    assert pos["EscMracController"] < pos["Plant"] and pos["ContactEnvironment"] < pos["Plant"]
    # non-feedthrough sources are stepped after their readers: they read x_k, x*_k, r_k
    assert pos["EscMracController"] < pos["ReferenceModel"] < pos["ReferenceSignal"]
    assert pos["ContactEnvironment"] < pos["Plant"]
    assert s.delayed == frozenset()  # every soft constraint could be kept


def test_order_is_deterministic_and_independent_of_link_order():
    links = engraving_links()
    a = gauss_seidel(ENGRAVING, links, engraving_feedthrough).order
    b = gauss_seidel(ENGRAVING, list(reversed(links)), engraving_feedthrough).order
    assert a == b


def test_algebraic_loop_is_refused_naming_every_connection_on_it():
    links = [
        Link("A", "y", "B", "u"),
        Link("B", "y", "C", "u"),
        Link("C", "y", "A", "u"),
        Link("D", "y", "A", "w"),
    ]
    with pytest.raises(AlgebraicLoopError) as err:
        gauss_seidel(["A", "B", "C", "D"], links, lambda link: True)
    msg = str(err.value)
    for part in ("A.y -> B.u", "B.y -> C.u", "C.y -> A.u"):
        assert part in msg
    assert "D.y" not in msg
    assert isinstance(err.value, ValueError)  # the CLI prints ValueErrors as one line


def test_self_feedthrough_connection_is_a_loop():
    with pytest.raises(AlgebraicLoopError, match=r"A\.y -> A\.u"):
        gauss_seidel(["A"], [Link("A", "y", "A", "u")], lambda link: True)


def test_cycle_with_a_non_feedthrough_edge_drops_a_soft_constraint_and_delays_that_link():
    # A.y -> B.u (soft: B before A), B.y -> A.u (soft: A before B): one must be cut
    links = [Link("A", "y", "B", "u"), Link("B", "y", "A", "u")]
    s = gauss_seidel(["A", "B"], links, lambda link: False)
    assert len(s.delayed) == 1
    kept = 1 - next(iter(s.delayed))
    # the kept constraint is honoured: its reader comes first
    assert s.order.index(links[kept].dst) < s.order.index(links[kept].src)


def test_mixed_cycle_keeps_the_feedthrough_edge():
    # A.y (feedthrough) -> B.u: A before B; B.y (no feedthrough) -> A.u would want A before B too
    links = [Link("A", "y", "B", "u"), Link("B", "y", "A", "u")]
    s = gauss_seidel(["B", "A"], links, lambda link: link.src == "A")
    assert s.order == ("A", "B") and s.delayed == frozenset()
    # the opposite soft edge (B.y -> A.u with A needing B first) cannot be kept with A.y hard
    links = [Link("A", "y", "B", "u"), Link("B", "z", "C", "u"), Link("C", "y", "A", "w")]
    s = gauss_seidel(["A", "B", "C"], links, lambda link: link.src == "A")
    assert s.order.index("A") < s.order.index("B")


def test_jacobi_delays_every_link_and_unknown_algorithm_is_refused():
    links = engraving_links()
    s = jacobi(ENGRAVING, links, engraving_feedthrough)
    assert s.delayed == frozenset(range(len(links)))
    with pytest.raises(ValueError, match="unknown algorithm"):
        schedule("newton", ENGRAVING, links, engraving_feedthrough)


def test_initialization_order_follows_initial_dependencies_and_tolerates_cycles():
    links = [Link("B", "y", "C", "u"), Link("A", "y", "B", "u"), Link("C", "y", "A", "u")]
    # only A.y and B.y respond to inputs in Initialization Mode: C.y can be read at any time
    order = initialization_order(["C", "B", "A"], links, lambda link: link.src in ("A", "B"))
    assert order.index("A") < order.index("B") < order.index("C")
    # a cycle: all three, in given order
    order = initialization_order(["C", "B", "A"], links, lambda link: True)
    assert order == ("C", "B", "A")


def test_declared_dependencies_of_the_real_fmus(built_fmus):
    from fmpy import read_model_description

    md = {n: read_model_description(str(built_fmus[n]), validate=False) for n in ENGRAVING}
    deps = {n: output_dependencies(m) for n, m in md.items()}
    init = {n: output_dependencies(m, initial=True) for n, m in md.items()}
    assert deps["ContactEnvironment"]["fe1"] == {"x1", "v1"}
    assert deps["Plant"]["x1"] == frozenset() and deps["Plant"]["a1"] == frozenset()
    assert deps["ReferenceModel"]["a1_ref"] == frozenset()
    assert deps["EscMracController"]["u1"] and deps["EscMracController"]["u1"] <= {
        v.name for v in md["EscMracController"].modelVariables if v.causality == "input"
    }
    assert init["Plant"]["a1"] >= {"u1", "fe1"} and init["ReferenceModel"]["a1_ref"] >= {"r1"}
    assert init["Plant"]["x1"] == frozenset()
    # with the FMUs' own declarations the schedule is the contract's
    links = engraving_links()
    s = gauss_seidel(ENGRAVING, links, lambda link: bool(deps[link.src][link.output]))
    assert s.order == gauss_seidel(ENGRAVING, links, engraving_feedthrough).order
