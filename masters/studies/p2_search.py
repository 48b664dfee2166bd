"""The search for a diagonal positive P2 that satisfies condition (28) (step (iv) of Sec. III-B-3),
by scipy's least_squares on P2's log-diagonal. Here, not in `escmrac.controllers.tuning`, because
the controllers package is bundled into the FMUs, which need only numpy (`escmrac design` uses it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ...controllers.tuning import condition_28, range_residual


@dataclass
class P2Search:
    """A diagonal positive P2 for (28), searched on its log-diagonal (`search_p2`)."""

    found: bool
    p2_diagonal: np.ndarray | None  # the best diagonal reached (None: nothing to search)
    relative_residual: float  # of (28) at that P2
    note: str

    def lines(self) -> list[str]:
        if self.found:
            diag = ", ".join(f"{x:.6g}" for x in self.p2_diagonal)
            return [
                f"(iv) P2 search: found P2 = diag([{diag}]), relative residual {self.relative_residual:.3g}"
            ]
        return [f"(iv) P2 search: no diagonal positive P2 satisfies (28): {self.note}"]


def search_p2(
    beta, q, omega, c, g, d, phi, a2=1.0, a7=1.0, w2=None, theta=None, tol: float = 1e-6, bound: float = 40.0
) -> P2Search:
    """Search P2 = diag(exp(x)), |x_i| ≤ bound, minimising (28)'s residual (scipy least_squares).

    (28) is linear in P2's diagonal: right side = R p, R's column i the right side with P2 = e_i e_iᵀ.
    Starts: P2 = I and the best scalar P2 of `condition_28`; found when the relative residual at
    the optimum, re-evaluated by `condition_28`, is ≤ tol. The margin maximised is −residual.
    """
    n = len(omega)
    w2 = np.ones(n) if w2 is None else np.asarray(w2, float)
    base = condition_28(beta, q, omega, c, g, d, phi, a2, a7, w2=w2, theta=theta)
    if not base.hurwitz:
        return P2Search(False, None, float("nan"), "E is not Hurwitz (no P1)")
    scale = float(np.linalg.norm(base.lhs))
    if not scale > 0:
        return P2Search(True, np.ones(n), 0.0, "the left side is zero (w2 sums to zero per direction)")
    columns = []
    for i in range(n):
        unit = np.zeros((n, n))
        unit[i, i] = 1.0
        columns.append(condition_28(beta, q, omega, c, g, d, phi, a2, a7, w2=w2, p2=unit, theta=theta).rhs)
    r = np.array(columns).T  # (4, n)
    if not np.any(r):
        return P2Search(False, None, 1.0, "the right side is zero for every P2 (g_j d_j w2_j = 0: m = 0)")

    def residual(x):
        return (base.lhs - r @ np.exp(x)) / scale

    def jacobian(x):
        return -r * np.exp(x) / scale

    starts = [np.zeros(n)]
    if np.isfinite(base.best_p2_scale) and base.best_p2_scale > 0:
        starts.append(np.full(n, np.clip(np.log(base.best_p2_scale), -bound, bound)))
    best = None
    for x0 in starts:
        fit = least_squares(
            residual, x0, jac=jacobian, bounds=(-bound, bound), xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
        if best is None or fit.cost < best.cost:
            best = fit
    p = np.exp(best.x)
    check = condition_28(beta, q, omega, c, g, d, phi, a2, a7, w2=w2, p2=np.diag(p), theta=theta)
    rel = check.relative_residual
    floor = range_residual(base.lhs, q, a2, a7)
    if rel <= tol:
        return P2Search(True, p, rel, "")
    note = f"the best reached leaves relative residual {rel:.3g}"
    if floor > tol:
        note += f" (no P2 can go below {floor:.3g}: the left side is not in range(Q B_e), see range_residual)"
    return P2Search(False, p, rel, note)
