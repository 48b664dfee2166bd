"""Modelica → FMI 2.0 co-simulation FMU on this machine, with no Modelica tool installed.

OpenModelica and Dymola are not installable here, so `escmrac build` compiles the project's
Modelica sources (``fmus/modelica/*.mo``) itself:

1. **Flatten.** pymoca (pinned, see ``COMPILER``) parses the ``.mo`` file and every ``.mo``
   beside it, flattens the model and returns its equations as a CasADi residual
   ``r(ẋ, x, z, u, p) = 0`` (z: algebraic variables, outputs among them).
2. **Make it explicit.** The residual is solved for the unknowns ``w = (ẋ, z)``: CasADi's
   block-triangular form (Dulmage–Mendelsohn) orders the equations into blocks solved one
   after another; each block must be linear in its own unknowns (checked symbolically) and
   is solved by Cramer's rule (blocks of up to ``MAX_BLOCK`` unknowns; no pivoting needed, a
   zero determinant at run time is a singular model). The result is the explicit ODE
   ``ẋ = f(x, u, p)`` and the outputs ``y = g(x, u, p)``. So eq. (1) can be written as the
   paper writes it, ``M_d*der(v) = u − f_e − K_D v − K_P x``, not pre-solved for ``der(v)``.
3. **Generate code.** ``f`` (as one classical Runge–Kutta step, see below) and ``g`` are
   written as straight-line Python from CasADi's instruction list (``math`` module only: the
   FMU needs neither CasADi nor this project), and checked against CasADi's own evaluation at
   random points before anything is written (``CODEGEN_RTOL``).
4. **Pack.** A slave script with a unique module name subclasses
   :class:`escmrac.fmus.slaves.modelica_ode.ModelicaOdeSlave` and pythonfmu packs it.

Integration (the documented fixed-step method): each ``doStep(t, h)`` holds the inputs at the
values set before it (zero-order hold) and takes ``n = ceil(h / solver_step)`` classical RK4
steps of ``h/n`` (local error O((h/n)^5), global O((h/n)^4)). Outputs after the step are
``g(x(t+h), u_held)``: states at the end of the step and algebraic outputs as left limits, as
the Python Plant does (a1, a2). A model without states is a sampled feedthrough block: its
outputs after ``doStep(t, h)`` are ``g(u_held)`` and it declares the input dependencies, so a
Gauss-Seidel master steps it before the components reading it (the ContactEnvironment rule).

Why not Rumoca (measured with rumoca 0.10.2): its explicit-ODE targets (``casadi-ode``,
``c-ode``, ``jax-ode``, ``rust-ode``) refuse every model with an output that is not a state
("unsupported-feature:residual_equations ... checked algebraic refresh retains residual
projection stages"), i.e. both Plant (a1, a2) and ContactEnvironment (fe1, fe2; no states),
and its FMI targets are not compiled into the PyPI wheel ("FMI targets require the `fmi`
feature").
"""

from __future__ import annotations

import argparse
import math
import os
import pprint
import random
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ... import __version__
from . import build as fmu_build
from ..components import COMPONENTS
from ..models.units import UNITS

#: The compiler and the versions measured (pyproject optional dependency ``modelica``).
#: pymoca 0.12.0 calls ``MX.__div__``, which CasADi 3.8 removed: hence casadi < 3.8.
COMPILER = {"pymoca": "0.12.0", "casadi": "3.7.2"}
#: Largest block of simultaneous (linear) equations solved symbolically (Cramer: k! terms).
MAX_BLOCK = 4
#: Generated code must agree with CasADi's evaluation to this relative tolerance.
CODEGEN_RTOL = 1e-12
#: Default maximum internal step of the RK4 integrator [s] (an FMU parameter, ``solver_step``).
DEFAULT_SOLVER_STEP = 1e-3

MODELICA_DIR = Path(__file__).resolve().parents[1] / "modelica"
#: (model, .mo file) built by `escmrac build`; names are the FMUs' model identifiers.
PROJECT_MODELS = tuple((name, c.modelica) for name, c in COMPONENTS.items() if c.modelica)
#: Model identifiers get this suffix so the Modelica FMUs can sit beside the Python ones.
FMU_SUFFIX = "Modelica"


class ModelicaBuildError(ValueError):
    """A model the builder cannot turn into an FMU (message names the file and the problem)."""


# ------------------------------------------------------------------------------------------
# 1 + 2: flatten with pymoca, solve for the derivatives and algebraic variables
# ------------------------------------------------------------------------------------------
@dataclass
class Scalar:
    """One scalar FMU variable (array elements get FMI structured names ``A[i,j]``)."""

    name: str
    unit: str | None
    description: str
    start: float = 0.0


@dataclass
class OdeModel:
    """The explicit form of a flattened Modelica model: ẋ = f(x, u, p), y = g(x, u, p)."""

    name: str
    description: str
    source: str  # file it came from (for messages)
    states: list[Scalar]
    inputs: list[Scalar]
    outputs: list[Scalar]
    parameters: list[Scalar]
    f: object  # casadi.Function (x, u, p) -> ẋ
    g: object  # casadi.Function (x, u, p) -> y
    x0: object  # casadi.Function (p) -> x(0)
    output_inputs: dict[str, list[str]] = field(default_factory=dict)  # structural, in stepping
    initial_dependencies: dict[str, list[str]] = field(default_factory=dict)  # inputs + parameters


def require_compiler():
    try:
        import casadi as ca  # optional dependency (escmrac[modelica]), refused below when missing
        from pymoca import parser  # as casadi
        from pymoca.backends.casadi.api import generate_model  # as casadi
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ModelicaBuildError(
            f"the Modelica build needs pymoca=={COMPILER['pymoca']} and casadi=={COMPILER['casadi']} "
            f"(pip install 'escmrac[modelica]'): {exc}"
        ) from None
    return ca, parser, generate_model


def _element_names(name: str, shape: tuple[int, int]) -> list[tuple[str, tuple[int, int]]]:
    """FMI structured names of an array variable, row-major, Modelica (1-based) indices."""
    rows, cols = shape
    if (rows, cols) == (1, 1):
        return [(name, (0, 0))]
    if cols == 1:
        return [(f"{name}[{i + 1}]", (i, 0)) for i in range(rows)]
    return [(f"{name}[{i + 1},{j + 1}]", (i, j)) for i in range(rows) for j in range(cols)]


def _numeric(value, shape, what: str, src: str):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelicaBuildError(
            f"{src}: {what} is bound to an expression ({value}); the builder needs literal values "
            "(write the number, or make it a parameter of its own)"
        ) from None
    if arr.size == 1:
        arr = np.full(shape, float(arr.reshape(-1)[0]))
    if arr.shape != shape:
        arr = arr.reshape(shape)
    return arr


def compile_modelica(mo_file: str | os.PathLike, model: str) -> OdeModel:
    """Flatten ``model`` from ``mo_file`` (and the ``.mo`` files beside it) and make it explicit."""
    ca, parser, generate_model = require_compiler()
    mo_file = Path(mo_file)
    src = str(mo_file)
    if not mo_file.is_file():
        raise ModelicaBuildError(f"{src}: no such Modelica file")
    tree = None
    for path in sorted(mo_file.parent.glob("*.mo")):
        try:
            parsed = parser.parse(path.read_text(encoding="utf-8"))
        except Exception as exc:  # the ANTLR parser raises assorted errors on bad syntax
            if path == mo_file:
                raise ModelicaBuildError(f"{src}: cannot parse: {exc}") from None
            continue
        if parsed is None:
            if path == mo_file:
                raise ModelicaBuildError(f"{src}: cannot parse (syntax error)")
            continue
        tree = parsed if tree is None else (tree.extend(parsed) or tree)
    if tree is None or model not in tree.classes:
        raise ModelicaBuildError(f"{src}: model {model!r} not found")
    klass = tree.classes[model]
    comments = {name: (sym.comment or "") for name, sym in klass.symbols.items()}
    try:
        m = generate_model(tree, model, {"cache": False, "check_balanced": False})
    except Exception as exc:
        raise ModelicaBuildError(
            f"{src}: pymoca cannot flatten {model!r}: {type(exc).__name__}: {exc}"
        ) from None
    if m.delay_states:
        raise ModelicaBuildError(f"{src}: {model}: delay() is not supported")

    def shape(sym):
        return (sym.size1(), sym.size2())

    # SX stand-ins for every MX symbol, so the result is one flat scalar expression graph.
    mx_syms, sx_syms = [], []

    def sx_like(var, prefix=""):
        sym = var.symbol
        sx = ca.SX.sym(prefix + sym.name(), *shape(sym))
        mx_syms.append(sym)
        sx_syms.append(sx)
        return sx

    states = [(v, sx_like(v)) for v in m.states]
    ders = [(v, sx_like(v)) for v in m.der_states]
    algs = [(v, sx_like(v)) for v in m.alg_states]
    inputs = [(v, sx_like(v)) for v in m.inputs]
    params = [(v, sx_like(v)) for v in m.parameters]
    consts = [(v, sx_like(v)) for v in m.constants]
    for v, _ in states + ders + algs + inputs:
        if shape(v.symbol) != (1, 1):
            raise ModelicaBuildError(
                f"{src}: {model}: array variable {v.symbol.name()!r}: only "
                "scalar states, inputs, outputs and algebraic variables are supported"
            )
    residual_mx = ca.vertcat(*m.equations) if m.equations else ca.MX(0, 1)
    t_mx = m.time
    to_sx = ca.Function("r", [t_mx] + mx_syms, [residual_mx], {"allow_free": False})
    t_sx = ca.SX.sym("time")
    residual = to_sx(t_sx, *sx_syms)
    if ca.depends_on(residual, t_sx):
        raise ModelicaBuildError(
            f"{src}: {model}: equations depend on `time`; only autonomous "
            "models (time enters through inputs) are supported"
        )
    # Constants: their values.
    const_vals = [
        ca.DM(_numeric(v.value, shape(v.symbol), f"constant {v.symbol.name()}", src)) for v, _ in consts
    ]
    if consts:
        residual = ca.substitute(
            residual,
            ca.vertcat(*[ca.vec(s) for _, s in consts]),
            ca.vertcat(*[ca.vec(c) for c in const_vals]),
        )

    # Parameters: one scalar per array element, FMI structured names.
    p_scalars, p_info = [], []
    p_subst_from, p_subst_to = [], []
    for v, sx in params:
        name = v.symbol.name()
        shp = shape(v.symbol)
        values = _numeric(v.value, shp, f"parameter {name}", src)
        for elem_name, (i, j) in _element_names(name, shp):
            s = ca.SX.sym(elem_name)
            p_scalars.append(s)
            p_info.append(
                Scalar(elem_name, _unit(v, i * shp[1] + j), comments.get(name, ""), float(values[i, j]))
            )
            p_subst_from.append(sx[i, j])
            p_subst_to.append(s)
    if p_subst_from:
        residual = ca.substitute(residual, ca.vertcat(*p_subst_from), ca.vertcat(*p_subst_to))
    p = ca.vertcat(*p_scalars) if p_scalars else ca.SX(0, 1)
    x = ca.vertcat(*[s for _, s in states]) if states else ca.SX(0, 1)
    u = ca.vertcat(*[s for _, s in inputs]) if inputs else ca.SX(0, 1)
    unknown_syms = [s for _, s in ders] + [s for _, s in algs]
    unknown_names = [f"der({v.symbol.name()})" for v, _ in states] + [v.symbol.name() for v, _ in algs]
    w = ca.vertcat(*unknown_syms) if unknown_syms else ca.SX(0, 1)
    if residual.numel() != w.numel():
        raise ModelicaBuildError(
            f"{src}: {model} is not balanced: {residual.numel()} equations for "
            f"{w.numel()} unknowns ({', '.join(unknown_names)})"
        )
    solution = _solve_blocks(ca, residual, w, unknown_names, f"{src}: {model}")
    n_x = len(states)
    xdot = solution[:n_x]
    alg_value = {v.symbol.name(): solution[n_x + k] for k, (v, _) in enumerate(algs)}
    known = {v.symbol.name(): s for v, s in states + inputs}
    out_exprs, out_info = [], []
    meta = {v.symbol.name(): v for v, _ in states + algs + inputs}
    for name in m.outputs:
        if name in alg_value:
            expr = alg_value[name]
        elif name in known:
            expr = known[name]
        else:
            raise ModelicaBuildError(f"{src}: {model}: output {name!r} is neither a state nor computed")
        v = meta[name]
        out_exprs.append(expr)
        out_info.append(Scalar(name, _unit(v), comments.get(name, "")))
    y = ca.vertcat(*out_exprs) if out_exprs else ca.SX(0, 1)
    f = ca.Function("f", [x, u, p], [ca.vertcat(*xdot) if n_x else ca.SX(0, 1)])
    g = ca.Function("g", [x, u, p], [y])
    x0 = _initial_state(ca, m, states, mx_syms, sx_syms, p, (p_subst_from, p_subst_to), x, f"{src}: {model}")
    state_info = [Scalar(v.symbol.name(), _unit(v), comments.get(v.symbol.name(), "")) for v, _ in states]
    input_info = []
    for v, _ in inputs:
        start = v.start
        value = (
            0.0
            if start is None or isinstance(start, (ca.MX, ca.SX)) or math.isnan(float(start))
            else float(start)
        )
        input_info.append(Scalar(v.symbol.name(), _unit(v), comments.get(v.symbol.name(), ""), value))
    # Structural dependencies of each output on the inputs (in stepping), and on the inputs and
    # parameters in Initialization Mode (y = g(x0(p), u, p)).
    deps, initial_deps = {}, {}
    y0 = g(x0(p), u, p)
    for k, o in enumerate(out_info):
        deps[o.name] = [i.name for j, i in enumerate(input_info) if ca.depends_on(y[k], u[j])]
        initial_deps[o.name] = [i.name for j, i in enumerate(input_info) if ca.depends_on(y0[k], u[j])] + [
            q.name for j, q in enumerate(p_info) if ca.depends_on(y0[k], p[j])
        ]
    return OdeModel(
        model,
        klass.comment or "",
        src,
        state_info,
        input_info,
        out_info,
        p_info,
        f,
        g,
        x0,
        deps,
        initial_deps,
    )


def _unit(var, element: int = 0) -> str | None:
    """A pymoca variable's unit (per element for arrays declared with a unit array)."""
    unit = getattr(var, "unit", None)
    if isinstance(unit, (list, tuple)):
        unit = unit[element] if element < len(unit) else None
    return unit or None


def _initial_state(ca, m, states, mx_syms, sx_syms, p, p_subst, x, where: str):
    """x(0) as a function of the parameters: ``start`` values (fixed = true) or initial equations."""
    p_from, p_to = p_subst

    def to_sx(expr_mx):
        fn = ca.Function("e", mx_syms, [expr_mx], {"allow_free": False})
        e = fn(*sx_syms)
        return ca.substitute(e, ca.vertcat(*p_from), ca.vertcat(*p_to)) if p_from else e

    known, free = {}, []
    for k, (v, _) in enumerate(states):
        if v.fixed:
            start = v.start
            if isinstance(start, (ca.MX, ca.SX)):
                if start.numel() != 1:  # pymoca 0.12.0 turns start = x0[k] into the whole array x0
                    raise ModelicaBuildError(
                        f"{where}: start of {v.symbol.name()} is not a scalar ({start}); pymoca drops "
                        "subscripts in start bindings: use an initial equation instead"
                    )
                known[k] = to_sx(start)
            else:
                value = (
                    0.0 if start is None or (isinstance(start, float) and math.isnan(start)) else float(start)
                )
                known[k] = ca.SX(value)
        else:
            free.append(k)
    init = [to_sx(e) for e in m.initial_equations]
    if len(init) != len(free):
        names = [states[k][0].symbol.name() for k in free]
        raise ModelicaBuildError(
            f"{where}: {len(init)} initial equation(s) for {len(free)} state(s) without "
            f"fixed = true ({', '.join(names) or 'none'})"
        )
    if free:
        r0 = ca.vertcat(*init)
        if known:
            ks = sorted(known)
            r0 = ca.substitute(r0, ca.vertcat(*[x[k] for k in ks]), ca.vertcat(*[known[k] for k in ks]))
        xf = ca.vertcat(*[x[k] for k in free])
        try:  # CasADi refuses free symbols: anything but the free states and the parameters
            ca.Function("init", [xf, p], [r0])
        except RuntimeError:
            raise ModelicaBuildError(
                f"{where}: initial equations may involve only states and parameters"
            ) from None
        sol = _solve_blocks(
            ca, r0, xf, [states[k][0].symbol.name() for k in free], where + " (initial equations)"
        )
        known.update(zip(free, sol))
    return ca.Function(
        "x0", [p], [ca.vertcat(*[known[k] for k in range(len(states))]) if states else ca.SX(0, 1)]
    )


def _solve_blocks(ca, residual, w, names, where: str):
    """Solve r(w) = 0 for w, block by block (block-lower-triangular order), each block linear."""
    n = w.numel()
    if n == 0:
        return []
    jac = ca.jacobian(residual, w)
    sp = jac.sparsity()
    if ca.sprank(sp) < n:
        raise ModelicaBuildError(
            f"{where}: the equations are structurally singular in "
            f"{', '.join(names)} (some unknown is not determined)"
        )
    nb, rowperm, colperm, rowblock, colblock, _, _ = sp.btf()
    solved: dict[int, object] = {}
    for b in range(nb):
        rows = rowperm[rowblock[b] : rowblock[b + 1]]
        cols = colperm[colblock[b] : colblock[b + 1]]
        block_names = [names[c] for c in cols]
        rb = ca.vertcat(*[residual[r] for r in rows])
        if solved:
            idx = sorted(solved)
            rb = ca.substitute(rb, ca.vertcat(*[w[i] for i in idx]), ca.vertcat(*[solved[i] for i in idx]))
        wb = ca.vertcat(*[w[c] for c in cols])
        others = [w[i] for i in range(n) if i not in solved and i not in cols]
        if others and ca.depends_on(rb, ca.vertcat(*others)):
            raise ModelicaBuildError(f"{where}: internal error: block ordering of {block_names}")
        jb = ca.jacobian(rb, wb)
        if ca.depends_on(jb, wb):
            raise ModelicaBuildError(
                f"{where}: the equations for {', '.join(block_names)} are nonlinear "
                "in these unknowns; the builder solves linear systems only "
                "(write them explicitly, e.g. der(v) = ...)"
            )
        k = len(cols)
        if k > MAX_BLOCK:
            raise ModelicaBuildError(
                f"{where}: {k} simultaneous equations in {', '.join(block_names)}; "
                f"at most {MAX_BLOCK} are supported"
            )
        b0 = -ca.substitute(rb, wb, ca.SX.zeros(k))  # rb = jb wb − b0
        jb = ca.densify(jb)
        if k == 1:
            sol = [b0[0] / jb[0, 0]]
        else:
            det = ca.det(jb)
            sol = []
            for i in range(k):
                ji = ca.SX(jb)
                ji[:, i] = b0
                sol.append(ca.det(ji) / det)
        for c, s in zip(cols, sol):
            solved[c] = ca.simplify(s)
    return [solved[i] for i in range(n)]


# ------------------------------------------------------------------------------------------
# 3: straight-line Python from CasADi's instruction list
# ------------------------------------------------------------------------------------------
def _op_table(ca) -> dict[int, tuple[int, str]]:
    """CasADi op code -> (arity, Python format with {a}, {b})."""
    binary = {
        "OP_ADD": "{a} + {b}",
        "OP_SUB": "{a} - {b}",
        "OP_MUL": "{a} * {b}",
        "OP_DIV": "{a} / {b}",
        "OP_POW": "_pow({a}, {b})",
        "OP_CONSTPOW": "_pow({a}, {b})",
        "OP_FMIN": "min({a}, {b})",
        "OP_FMAX": "max({a}, {b})",
        "OP_ATAN2": "_m.atan2({a}, {b})",
        "OP_HYPOT": "_m.hypot({a}, {b})",
        "OP_FMOD": "_m.fmod({a}, {b})",
        "OP_COPYSIGN": "_m.copysign({a}, {b})",
        "OP_LT": "float({a} < {b})",
        "OP_LE": "float({a} <= {b})",
        "OP_EQ": "float({a} == {b})",
        "OP_NE": "float({a} != {b})",
        "OP_AND": "float({a} != 0.0 and {b} != 0.0)",
        "OP_OR": "float({a} != 0.0 or {b} != 0.0)",
        "OP_IF_ELSE_ZERO": "({b} if {a} != 0.0 else 0.0)",
    }
    unary = {
        "OP_NEG": "-{a}",
        "OP_SQ": "{a} * {a}",
        "OP_TWICE": "2.0 * {a}",
        "OP_INV": "1.0 / {a}",
        "OP_ASSIGN": "{a}",
        "OP_SQRT": "_m.sqrt({a})",
        "OP_EXP": "_m.exp({a})",
        "OP_LOG": "_m.log({a})",
        "OP_SIN": "_m.sin({a})",
        "OP_COS": "_m.cos({a})",
        "OP_TAN": "_m.tan({a})",
        "OP_ASIN": "_m.asin({a})",
        "OP_ACOS": "_m.acos({a})",
        "OP_ATAN": "_m.atan({a})",
        "OP_SINH": "_m.sinh({a})",
        "OP_COSH": "_m.cosh({a})",
        "OP_TANH": "_m.tanh({a})",
        "OP_ASINH": "_m.asinh({a})",
        "OP_ACOSH": "_m.acosh({a})",
        "OP_ATANH": "_m.atanh({a})",
        "OP_FABS": "abs({a})",
        "OP_SIGN": "float(({a} > 0.0) - ({a} < 0.0))",
        "OP_FLOOR": "float(_m.floor({a}))",
        "OP_CEIL": "float(_m.ceil({a}))",
        "OP_ERF": "_m.erf({a})",
        "OP_LOG1P": "_m.log1p({a})",
        "OP_EXPM1": "_m.expm1({a})",
        "OP_NOT": "float({a} == 0.0)",
    }
    table = {}
    for name, fmt in binary.items():
        if hasattr(ca, name):
            table[getattr(ca, name)] = (2, fmt)
    for name, fmt in unary.items():
        if hasattr(ca, name):
            table[getattr(ca, name)] = (1, fmt)
    return table


def python_function(fn, name: str, arg_names: list[str], scalar_args: tuple[str, ...] = ()) -> str:
    """Python source of ``def name(*arg_names)`` computing the CasADi SX function ``fn``.

    Arguments are lists of floats, except those in ``scalar_args`` (floats). Returns a list per
    output (dense, structural zeros included). Only ``_m`` (math) and
    ``_pow`` are referenced; the caller's module defines them.
    """
    import casadi as ca  # optional dependency (escmrac[modelica]): callers went through require_compiler

    ops = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    table = _op_table(ca)
    lines = [f"def {name}({', '.join(arg_names)}):"]
    outs = [f"o{i}" for i in range(fn.n_out())]
    for i, o in enumerate(outs):
        lines.append(f"    {o} = [0.0] * {fn.size1_out(i) * fn.size2_out(i)}")
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outk = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            arg = arg_names[ins[0]]
            lines.append(
                f"    w{outk[0]} = {arg}" if arg in scalar_args else f"    w{outk[0]} = {arg}[{ins[1]}]"
            )
        elif op == ca.OP_OUTPUT:
            lines.append(f"    {outs[outk[0]]}[{outk[1]}] = w{ins[0]}")
        elif op == ca.OP_CONST:
            c = float(fn.instruction_constant(k))
            lines.append(f"    w{outk[0]} = {c!r}" if math.isfinite(c) else f"    w{outk[0]} = float('{c}')")
        elif op in table:
            arity, fmt = table[op]
            a = f"w{ins[0]}"
            b = f"w{ins[1]}" if arity == 2 else ""
            lines.append(f"    w{outk[0]} = {fmt.format(a=a, b=b)}")
        else:
            raise ModelicaBuildError(f"{name}: CasADi operation {ops.get(op, op)} has no Python form")
    lines.append(f"    return {', '.join(outs)}" if len(outs) > 1 else f"    return {outs[0]}")
    return "\n".join(lines) + "\n"


def rk4_function(ode: OdeModel):
    """One classical Runge–Kutta step x(t+dt) with u held, as a CasADi SX function."""
    import casadi as ca  # optional dependency (escmrac[modelica]): callers went through require_compiler

    n_x, n_u, n_p = len(ode.states), len(ode.inputs), len(ode.parameters)
    x, u, p, dt = ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("p", n_p), ca.SX.sym("dt")
    f = ode.f
    k1 = f(x, u, p)
    k2 = f(x + dt / 2 * k1, u, p)
    k3 = f(x + dt / 2 * k2, u, p)
    k4 = f(x + dt * k3, u, p)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u, p, dt], [ca.cse(x_next)])


def _check_generated(code: str, functions: dict, n_trials: int = 20) -> None:
    """Compare each generated function with CasADi's evaluation at random points.

    ``functions``: name -> (CasADi function, indices of the arguments passed as floats).
    """
    import casadi as ca  # optional dependency (escmrac[modelica]): callers went through require_compiler

    env = _runtime_namespace()
    exec(compile(code, "<generated>", "exec"), env)  # our own generated source
    rng = random.Random(1)
    for name, (fn, scalars) in functions.items():
        for _ in range(n_trials):
            args = [[rng.uniform(0.5, 2.0) for _ in range(fn.size1_in(i))] for i in range(fn.n_in())]
            want = [float(v) for v in ca.DM(fn(*[ca.DM(a) for a in args])).full().reshape(-1, order="F")]
            got = env[name](*[a[0] if i in scalars else a for i, a in enumerate(args)])
            if len(got) != len(want) or any(
                abs(a - b) > CODEGEN_RTOL * max(1.0, abs(b)) for a, b in zip(got, want)
            ):
                raise ModelicaBuildError(f"generated {name} disagrees with CasADi: {got} vs {want}")


def _runtime_namespace() -> dict:
    def _pow(a, b):
        return math.pow(a, b)

    return {"_m": math, "_pow": _pow}


# ------------------------------------------------------------------------------------------
# 4: the slave script and the FMU
# ------------------------------------------------------------------------------------------
_SCRIPT = '''\
"""{title}

Generated by escmrac {version} (fmus/toolchain/modelica_build.py) from {source}
with {compiler}. Do not edit: rebuild with `escmrac build`.

ẋ = f(x, u, p) is integrated by classical RK4 with the inputs held over each communication
step, ceil(h / solver_step) equal internal steps. Needs only Python (math); no CasADi.
"""

import math as _m

from escmrac.fmus.slaves.modelica_ode import ModelicaOdeSlave


def _pow(a, b):
    return _m.pow(a, b)


{functions}

SPEC = {spec}


class {cls}(ModelicaOdeSlave):
    model_identifier = {identifier!r}
    description = {description!r}
    spec = SPEC
    rk4_step = staticmethod(rk4)
    output_function = staticmethod(outputs)
    start_function = staticmethod(start)
'''


def slave_script(ode: OdeModel, identifier: str, solver_step: float = DEFAULT_SOLVER_STEP) -> str:
    """The pythonfmu slave script (module source) of one Modelica model."""
    for var in ode.parameters + ode.inputs + ode.outputs:
        if var.unit is not None and var.unit not in UNITS:
            raise ModelicaBuildError(
                f"{ode.source}: {ode.name}: unit {var.unit!r} of {var.name!r} is not one "
                f"the FMUs define ({', '.join(sorted(UNITS))})"
            )
    rk4 = rk4_function(ode)
    functions = {"rk4": (rk4, {3}), "outputs": (ode.g, set()), "start": (ode.x0, set())}
    code = (
        python_function(rk4, "rk4", ["x", "u", "p", "dt"], ("dt",))
        + "\n\n"
        + python_function(ode.g, "outputs", ["x", "u", "p"])
        + "\n\n"
        + python_function(ode.x0, "start", ["p"])
    )
    _check_generated(code, functions)
    stateless = not ode.states
    spec = {
        "states": [s.name for s in ode.states],
        "inputs": [(s.name, s.start, s.unit, s.description) for s in ode.inputs],
        "outputs": [
            (
                s.name,
                s.unit,
                s.description,
                tuple(ode.output_inputs.get(s.name, ())),
                tuple(ode.initial_dependencies.get(s.name, ())),
            )
            for s in ode.outputs
        ],
        "parameters": [(s.name, s.start, s.unit, s.description) for s in ode.parameters],
        "sampled_feedthrough": stateless,
        "solver_step": solver_step,
    }
    description = (
        f"{ode.description} (Modelica model {ode.name}, built by escmrac from "
        f"{Path(ode.source).name}; RK4, inputs held over the step)"
    )
    return _SCRIPT.format(
        title=f"{identifier}: FMU slave generated from the Modelica model {ode.name}.",
        version=__version__,
        source=Path(ode.source).name,
        compiler=", ".join(f"{k} {v}" for k, v in COMPILER.items()),
        functions=code,
        spec=pprint.pformat(spec, width=100, sort_dicts=False),
        cls=re.sub(r"\W", "_", identifier),
        identifier=identifier,
        description=description,
    )


def module_name(identifier: str) -> str:
    """Unique slave module name per generated FMU."""
    return "escmrac_modelica_" + re.sub(r"\W", "_", identifier).lower()


def build_modelica_fmu(
    mo_file: str | os.PathLike,
    model: str,
    output_dir: str | os.PathLike,
    identifier: str | None = None,
    solver_step: float = DEFAULT_SOLVER_STEP,
) -> Path:
    """Compile ``model`` from ``mo_file`` and write ``<identifier>.fmu`` into ``output_dir``.

    The FMU bundles the generated slave script, the generic slave and the escmrac base class
    (through :func:`escmrac.fmus.toolchain.build.build_fmu`) and, for the record, the ``.mo`` source
    under ``resources/modelica/``.
    """
    identifier = identifier or model + FMU_SUFFIX
    if not re.fullmatch(r"[A-Za-z_]\w*", identifier):
        raise ModelicaBuildError(f"{identifier!r}: an FMU model identifier must be a C identifier")
    ode = compile_modelica(mo_file, model)
    script = slave_script(ode, identifier, solver_step)
    name = module_name(identifier)
    # A module of that name imported earlier (e.g. by an FMU instantiated in this process) would
    # be taken instead of the script just generated.
    sys.modules.pop(name, None)
    with tempfile.TemporaryDirectory(prefix="escmrac-modelica-") as tmp:
        (Path(tmp) / f"{name}.py").write_text(script, encoding="utf-8")
        sys.path.insert(0, tmp)
        try:
            # the generic slave (escmrac/fmus/slaves/modelica_ode.py) is in every FMU's bundle
            return fmu_build.build_fmu(
                name,
                output_dir,
                extra_resources={
                    f"modelica/{Path(mo_file).name}": Path(mo_file),
                },
            )
        finally:
            sys.path.remove(tmp)
            sys.modules.pop(name, None)


def build_modelica_fmus(
    output_dir: str | os.PathLike, solver_step: float = DEFAULT_SOLVER_STEP
) -> dict[str, Path]:
    """The project's Modelica FMUs (PlantModelica, ContactEnvironmentModelica): {identifier: path}."""
    out = {}
    for model, filename in PROJECT_MODELS:
        identifier = model + FMU_SUFFIX
        out[identifier] = build_modelica_fmu(
            MODELICA_DIR / filename, model, output_dir, identifier, solver_step
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m escmrac.fmus.toolchain.modelica_build FILE.mo --model NAME [--output DIR]``: any model."""
    parser = argparse.ArgumentParser(
        prog="python -m escmrac.fmus.toolchain.modelica_build",
        description="Compile a Modelica model into an FMI 2.0 co-simulation FMU "
        "(pymoca + generated Python, RK4 with inputs held).",
    )
    parser.add_argument("mo_file", type=Path)
    parser.add_argument("--model", required=True, help="model (class) name in the file")
    parser.add_argument("--identifier", help="FMU model identifier (default: MODEL + 'Modelica')")
    parser.add_argument("--output", "-o", type=Path, default=Path("build") / "fmus")
    parser.add_argument(
        "--solver-step",
        type=float,
        default=DEFAULT_SOLVER_STEP,
        help=f"default maximum internal RK4 step [s] (default {DEFAULT_SOLVER_STEP})",
    )
    args = parser.parse_args(argv)
    try:
        path = build_modelica_fmu(args.mo_file, args.model, args.output, args.identifier, args.solver_step)
    except (ValueError, OSError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
