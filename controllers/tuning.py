"""The paper's parameter-setting procedure (Sec. III-B-3) as a design check.

    (i)   set β so that E of (17) is Hurwitz;
    (ii)  compute P1 from  Eᵀ P1 + P1 E = −L,  L = I (the paper prints diag([1 1 1]); E is 4×4);
    (iii) set q as desired;
    (iv)  tune g, c, φ and P2 so that condition (28) holds:

        w2 A_sᵀ B_eᵀ P1 = 2 w1 (AVG(f Q*))ᵀ                                     (28)

with w1 = 1_6, w2 ∈ R^{1×10} chosen by the user, f = w2 P2 m_g, m_g = [g_j m_j],
m_j = d_j sin(ω_j t − φ_j) (14), Q* = Q B_e P, Q = Q1ᵀ Q1 (13), P the dither matrix of (18)
(p_j = c_j sin(ω_j t) in the layout of eq. (6)), B_e = [0 1/a2 0 0; 0 0 0 1/a7]ᵀ (17) and
A_s = [1_5 0_5; 0_5 1_5].

Averages. Over the common period, AVG(sin(ω_i t + θ_i − φ_i) sin(ω_j t + θ_j)) is
½ cos(θ_i − φ_i − θ_j) when ω_i = ω_j and 0 otherwise (θ: 0 for a sine loop, π/2 for a cosine
loop of the distinct-loops option, `controllers.esc.quadrature_offsets`). So AVG(f P) has the
entry Σ_i (w2 P2)_i g_i d_i c_j ½ cos(θ_i − φ_i − θ_j) over the loops i sharing ω_j.

Consequence worth knowing: with d_j = 0 (the project's default compensator) m = 0, so the right
side of (28) is zero and (28) holds only if w2 A_sᵀ = 0, i.e. if the user's w2 sums to zero in
each direction. The check reports the residual as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .law import error_matrix

#: A_s of (27): sums the parameters of u1 (j = 0..4) and of u2 (j = 5..9).
A_S = np.zeros((2, 10))
A_S[0, :5] = 1.0
A_S[1, 5:] = 1.0

#: Position (row, column) of p_j in P (2×6, columns v = [x1, ẋ1, z1, x2, ẋ2, z2]) of (18).
P_LAYOUT = ((0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 3), (1, 4), (1, 5), (1, 0), (1, 1))


def is_hurwitz(matrix) -> bool:
    """All eigenvalues in the open left half plane."""
    return bool(np.all(np.linalg.eigvals(np.asarray(matrix, float)).real < 0))


def lyapunov(e, l=None) -> np.ndarray:  # noqa: E741  (L of step ii)
    """P1 solving Eᵀ P1 + P1 E = −L (step ii), by the Kronecker form; L = I by default."""
    e = np.asarray(e, float)
    n = e.shape[0]
    l = np.eye(n) if l is None else np.asarray(l, float)  # noqa: E741
    kron = np.kron(np.eye(n), e.T) + np.kron(e.T, np.eye(n))  # vec(EᵀP + PE), column-major vec
    p = np.linalg.solve(kron, -l.reshape(-1, order="F")).reshape(n, n, order="F")
    return 0.5 * (p + p.T)


def b_e(a2: float, a7: float) -> np.ndarray:
    """B_e of (17) for the inertia parameters a2, a7."""
    out = np.zeros((4, 2))
    out[1, 0] = 1.0 / a2
    out[3, 1] = 1.0 / a7
    return out


def q_matrix(q) -> np.ndarray:
    """Q = Q1ᵀ Q1 of (13)/(24)."""
    q1 = np.array([[q[0], q[1], 0.0, 0.0], [0.0, 0.0, q[2], q[3]]])
    return q1.T @ q1


def average_f_p(omega, c, g, d, phi, w2, p2, theta=None) -> np.ndarray:
    """AVG(f P) (2×6) with f = w2 P2 m_g, exact for sinusoids (module docstring)."""
    omega, c, g, d, phi = (np.asarray(v, float) for v in (omega, c, g, d, phi))
    theta = np.zeros(len(omega)) if theta is None else np.asarray(theta, float)
    weights = (
        (np.asarray(w2, float) @ np.asarray(p2, float)) * g * d
    )  # coefficient of sin(ω_i t + θ_i − φ_i) in f
    out = np.zeros((2, 6))
    for j, (row, col) in enumerate(P_LAYOUT):
        same = omega == omega[j]
        out[row, col] = 0.5 * c[j] * float(np.sum(weights[same] * np.cos(theta[same] - phi[same] - theta[j])))
    return out


@dataclass
class Condition28:
    """The report of steps (i), (ii) and (iv) for one parameter set."""

    hurwitz: bool
    eigenvalues: np.ndarray
    p1: np.ndarray
    lhs: np.ndarray  # w2 A_sᵀ B_eᵀ P1 (1×4)
    rhs: np.ndarray  # 2 w1 AVG(f Q*)ᵀ (1×4)
    best_p2_scale: float  # s minimising |lhs − s·rhs(P2)| (P2 → s P2); nan if rhs = 0
    best_residual: float

    @property
    def residual(self) -> np.ndarray:
        return self.lhs - self.rhs

    @property
    def residual_norm(self) -> float:
        return float(np.linalg.norm(self.residual))

    @property
    def relative_residual(self) -> float:
        """|lhs − rhs| / |lhs| (0: (28) holds; 1: the right side contributes nothing)."""
        scale = float(np.linalg.norm(self.lhs))
        return self.residual_norm / scale if scale > 0 else self.residual_norm

    def satisfied(self, tol: float = 1e-6) -> bool:
        return self.hurwitz and self.relative_residual <= tol

    def lines(self) -> list[str]:
        fmt = lambda v: "[" + ", ".join(f"{x + 0.0:.6g}" for x in np.ravel(v)) + "]"  # noqa: E731  (+0.0: no "-0")
        return [
            f"(i)  E Hurwitz: {'yes' if self.hurwitz else 'NO'}; "
            f"eigenvalues {fmt(np.round(self.eigenvalues, 6))}",
            f"(ii) P1 (E^T P1 + P1 E = -I): {fmt(self.p1)}",
            f"(28) left  w2 A_s^T B_e^T P1  = {fmt(self.lhs)}",
            f"(28) right 2 w1 AVG(f Q*)^T   = {fmt(self.rhs)}",
            f"(28) residual {fmt(self.residual)}, |residual| = {self.residual_norm:.6g}, "
            f"relative {self.relative_residual:.6g}",
            (
                f"(iv) best scalar P2 -> s P2: s = {self.best_p2_scale:.6g}, "
                f"relative residual {self.best_residual:.6g}"
                if np.isfinite(self.best_p2_scale)
                else "(iv) the right side is zero for any P2 (d_j = 0: m = 0): "
                "(28) needs w2 A_s^T B_e^T P1 = 0"
            ),
            f"condition (28) {'SATISFIED' if self.satisfied() else 'NOT satisfied'}",
        ]


def condition_28(
    beta,
    q,
    omega,
    c,
    g,
    d,
    phi,
    a2: float = 1.0,
    a7: float = 1.0,
    w2=None,
    p2=None,
    theta=None,
    l=None,  # noqa: E741
) -> Condition28:
    """Evaluate steps (i), (ii) and (28) for one parameter set (a2, a7: inertias in B_e)."""
    e = error_matrix(beta)
    eig = np.linalg.eigvals(e)
    hurwitz = bool(np.all(eig.real < 0))
    p1 = lyapunov(e, l) if hurwitz else np.full((4, 4), np.nan)
    w2 = np.ones(10) if w2 is None else np.asarray(w2, float)
    p2 = np.eye(10) if p2 is None else np.asarray(p2, float)
    be = b_e(a2, a7)
    lhs = w2 @ A_S.T @ be.T @ p1
    avg_fq = q_matrix(q) @ be @ average_f_p(omega, c, g, d, phi, w2, p2, theta)  # AVG(f Q*), 4×6
    rhs = 2.0 * np.ones(6) @ avg_fq.T
    denom = float(rhs @ rhs)
    if denom > 0 and hurwitz:
        s = float(lhs @ rhs) / denom
        best = float(np.linalg.norm(lhs - s * rhs) / max(np.linalg.norm(lhs), 1e-300))
    else:
        s, best = float("nan"), float("nan")
    return Condition28(hurwitz, eig, p1, lhs, rhs, s, best)


def w2_direction_sums(w2) -> np.ndarray:
    """w2 A_sᵀ: the sums of w2 over the loops of u1 and of u2 (zero: that direction drops out of (28))."""
    return A_S @ np.asarray(w2, float)


def range_residual(lhs, q, a2: float = 1.0, a7: float = 1.0) -> float:
    """|lhs − its projection on range(Q B_e)| / |lhs|: a lower bound of (28)'s relative residual.

    The right side 2 w1 AVG(f Q*)ᵀ = 2 Q B_e (AVG(f P) 1_6) lies in range(Q B_e) (the row space of
    Q1 when q2, q4 ≠ 0) whatever g, c, d, φ, w2 and P2 are, so no choice of them removes the part of
    the left side outside it. With no cross β that part is zero only if P1 b_i ∥ Q1[i]ᵀ per
    direction, i.e. q1/q2 = p12/p22 > 0 (q3/q4 likewise): q1 < 0 (Sec. IV-B) excludes it.
    """
    lhs = np.asarray(lhs, float)
    norm = float(np.linalg.norm(lhs))
    if not norm > 0:
        return 0.0
    basis = q_matrix(q) @ b_e(a2, a7)
    y, *_ = np.linalg.lstsq(basis, lhs, rcond=None)
    return float(np.linalg.norm(lhs - basis @ y)) / norm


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
    from scipy.optimize import least_squares  # start-up time (scipy: ~1 s), only the P2 search needs it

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
