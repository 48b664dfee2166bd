"""The cost function (13) and its per-direction parts.

    J = (Q1 e)^T (Q1 e),   Q1 = [[q1, q2, 0, 0], [0, 0, q3, q4]]                (13)

so J = J1 + J2 with J1 = (q1 e1 + q2 ė1)², J2 = (q3 e2 + q4 ė2)² (Sec. II-B).
"""

from __future__ import annotations


def cost_terms(q, error) -> tuple[float, float]:
    """[J1, J2] for weights q = (q1..q4) and e = [e1, ė1, e2, ė2] [m², with q in 1 and s]."""
    # With Python floats a huge error squares to inf silently: callers treat inf as out of bound.
    s1 = q[0] * error[0] + q[1] * error[1]
    s2 = q[2] * error[2] + q[3] * error[3]
    return s1 * s1, s2 * s2


def cost(q, error) -> float:
    """Global J of eq. (13)."""
    return float(sum(cost_terms(q, error)))
