"""The 1 ms sampled loop against a high-accuracy continuous-time solution (issue 2).

The continuous closed loop is written out here from the paper's equations — plant + environment
as the paper's A (4), reference model (5) with the prefilter, law (8)-(9), cost (13) and the
PESC integrators (10)-(12) as ODE states — and solved by scipy's DOP853 at tight tolerances.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from escmrac.controllers import design, presets
from escmrac.controllers.escmrac import EscMracSettings
from escmrac.fmus.models.reference import EngravingDemonstration
from escmrac.masters.monolithic import Scenario, simulate

STOP = 20.0


def continuous_closed_loop(t_eval):
    a, b = presets.A_PAPER, presets.B_PAPER
    a_star, b_star = presets.A_STAR_PAPER, presets.B_STAR_PAPER
    m = np.array([[15.0, 1.2], [2.0, 2.0]])
    beta, q = presets.BETA_DEFAULT, presets.Q_DEFAULT
    omega, c, g = presets.OMEGA_SIMULATION, presets.C_SIMULATION, presets.G_DEFAULT
    phi = design.demodulation_phases(beta, q, omega)
    signal = EngravingDemonstration()

    def rhs(t, y):
        x, xs, eta = y[:4], y[4:8], y[8:]
        r = signal(t)
        dxs = a_star @ xs + b_star @ (m @ r)
        e1, de1, e2, de2 = x - xs
        j = (q[0] * e1 + q[1] * de1) ** 2 + (q[2] * e2 + q[3] * de2) ** 2
        ac = eta + c * np.sin(omega * t)
        z1 = dxs[1] - beta[0] * e1 - beta[1] * de1
        z2 = dxs[3] - beta[4] * e2 - beta[5] * de2
        u1 = ac[0] * x[0] + ac[1] * x[1] + ac[2] * z1 + ac[3] * x[2] + ac[4] * x[3]
        u2 = ac[5] * x[2] + ac[6] * x[3] + ac[7] * z2 + ac[8] * x[0] + ac[9] * x[1]
        dx = a @ x + b @ np.array([u1, u2])
        deta = -g * np.sin(omega * t - phi) * j
        return np.concatenate([dx, dxs, deta])

    y0 = np.concatenate([np.zeros(8), presets.A_HAT_START_DEFAULT])
    sol = solve_ivp(
        rhs, (0.0, STOP), y0, method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-14, max_step=0.01
    )
    assert sol.success, sol.message
    return (sol.y[:4] - sol.y[4:8]).T[:, [0, 2]]


@pytest.mark.slow
def test_sampled_loop_converges_to_the_continuous_solution(monolithic_run):
    tr = monolithic_run("mimo")  # the shared 20 s, 1 ms run (conftest)
    assert tr.time[-1] == STOP
    sampled = {1e-3: (tr.time, tr.error[:, [0, 2]])}
    tr = simulate(Scenario(stop_time=STOP, step_size=5e-4, controller=EscMracSettings()))
    sampled[5e-4] = (tr.time, tr.error[:, [0, 2]])
    t_common = sampled[1e-3][0]
    exact = continuous_closed_loop(t_common)
    peak = np.max(np.abs(exact))
    diff = {}
    for h, (t, e) in sampled.items():
        e_on_grid = e[:: int(round(1e-3 / h))]
        diff[h] = np.max(np.abs(e_on_grid - exact))
    assert diff[1e-3] <= 0.02 * peak, (diff, peak)
    # first order in h: halving the step halves the difference
    assert 1.6 <= diff[1e-3] / diff[5e-4] <= 2.4, diff


if __name__ == "__main__":  # print the figures quoted in the notes
    for h in (1e-3, 5e-4):
        tr = simulate(Scenario(stop_time=STOP, step_size=h))
        ex = continuous_closed_loop(tr.time)
        print(
            f"h={h}: max|e_h - e_exact| = {np.max(np.abs(tr.error[:, [0, 2]] - ex)):.3e} m, "
            f"peak |e_exact| = {np.max(np.abs(ex)):.3e} m"
        )
