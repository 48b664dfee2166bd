"""Solving an algebraic loop within one macro step: x = G(x) for the values on its torn links.

``G(x)`` is one Gauss-Seidel sweep over the components of the loop (`algorithm.Loop`), each FMU
first rolled back to its state at the start of the macro step (get/set FMU state, `execution`):
the torn inputs read ``x``, the sweep gives their sources' new outputs. :func:`solve` finds a
fixed point of G:

1. relaxed fixed-point iteration x <- x + w (G(x) - x) while the residual shrinks at least by
   half per iteration (a contraction: one evaluation per iteration);
2. else Newton's method on F(x) = G(x) - x with a forward-difference Jacobian (one evaluation
   per unknown), then Broyden's rank-one updates of it; a step that does not reduce the
   residual recomputes the Jacobian, and a fresh Jacobian's step that does not is halved (up to
   four times).

Converged when every |F_i(x)| <= tolerance * max(1, |x_i|), at the evaluation just made, so the
FMUs are left in the state of the accepted sweep. Every evaluation of G counts as an iteration.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

#: Algebraic loops under Gauss-Seidel: solved to this tolerance (relative to max(1, |x|)) in at
#: most this many sweeps per macro step; run_system(loop_tolerance=None) refuses them.
DEFAULT_LOOP_TOLERANCE = 1e-10
DEFAULT_LOOP_ITERATIONS = 100
#: fixed-point iterations that may each shrink the residual by less than half before Newton
FIXED_POINT_PATIENCE = 1
#: halvings of a Newton step (fresh Jacobian) before it is taken anyway
HALVINGS = 4


class NotConverged(Exception):
    """No fixed point within the iteration limit: ``residual`` (max |F_i|) at the last x."""

    def __init__(self, iterations: int, residual: float):
        super().__init__(f"{iterations} iterations, residual {residual:.3g}")
        self.iterations, self.residual = iterations, residual


def solve(
    G: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    *,
    tolerance: float,
    max_iterations: int,
    relaxation: float = 1.0,
) -> int:
    """Iterate until x = G(x) (module docstring); the number of evaluations of G. Raises
    `NotConverged` after ``max_iterations`` evaluations."""
    count = 0

    def F(x):
        nonlocal count
        if count >= max_iterations:
            raise NotConverged(count, float(np.max(np.abs(r))) if r is not None else float("nan"))
        count += 1
        return G(x) - x

    def done(x, res):
        return bool(np.all(np.abs(res) <= tolerance * np.maximum(1.0, np.abs(x))))

    r = None
    x = np.array(x0, dtype=float)
    r = F(x)
    if done(x, r):
        return count
    slow = 0
    while True:  # 1. relaxed fixed point while it contracts
        x_new = x + relaxation * r
        r_new = F(x_new)
        if done(x_new, r_new):
            return count
        shrinking = np.max(np.abs(r_new)) <= 0.5 * np.max(np.abs(r))
        better = np.max(np.abs(r_new)) < np.max(np.abs(r))
        if better:
            x, r = x_new, r_new
        slow = 0 if shrinking else slow + 1
        if slow >= FIXED_POINT_PATIENCE:
            break
    J, fresh = _jacobian(F, x, r), True  # 2. Newton, then Broyden
    while True:
        dx = _newton_step(J, r)
        for _ in range(HALVINGS + 1):
            x_new = x + dx
            r_new = F(x_new)
            if done(x_new, r_new):
                return count
            if np.max(np.abs(r_new)) < np.max(np.abs(r)) or not fresh:
                break
            dx = dx / 2
        if np.max(np.abs(r_new)) < np.max(np.abs(r)):
            J = J + np.outer((r_new - r) - J @ dx, dx) / float(dx @ dx)  # Broyden's good update
            x, r, fresh = x_new, r_new, False
        elif fresh:  # even the halved steps did not help: take the last one
            x, r = x_new, r_new
            J = _jacobian(F, x, r)
        else:  # Broyden's Jacobian misled the step: a fresh one at x
            J, fresh = _jacobian(F, x, r), True


def _jacobian(F, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """dF/dx by forward differences, steps sqrt(eps) * max(1, |x_j|)."""
    J = np.empty((len(r), len(x)))
    for j in range(len(x)):
        step = np.sqrt(np.finfo(float).eps) * max(1.0, abs(x[j]))
        xj = x.copy()
        xj[j] += step
        J[:, j] = (F(xj) - r) / step
    return J


def _newton_step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """-J^-1 r (least squares where J is singular)."""
    try:
        return -np.linalg.solve(J, r)
    except np.linalg.LinAlgError:
        return -np.linalg.lstsq(J, r, rcond=None)[0]
