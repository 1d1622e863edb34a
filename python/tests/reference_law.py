"""The shared-steering law written again from the paper's equations, in numpy, from a gain set's arrays and
problem: driver activity (11), weighting (9), memberships (13), the PDC law (15), sat and T_c = mu sat(u)
(8). An independent check of what the server's Step returns (it shares no code with dsas-control)."""

from __future__ import annotations

import numpy as np

import dsas


def evaluate(g: dsas.GainSet, x: np.ndarray, v_x: float, t_d: float, ds: float) -> dict[str, float]:
    p = g.problem
    drv, des = p["driver"], p["design"]
    w = des["weighting"]
    # (11)
    t_dn = abs(t_d / drv["maxTorqueNm"])
    theta = 1.0 - np.exp(-((drv["sigma1"] * t_dn) ** drv["sigma2"]) * min(max(ds, 0.0), 1.0) ** drv["sigma3"])
    # (9)
    z = abs((theta - w["omega3"]) / w["omega1"])
    if w["omega2"] < 0:
        t = z ** (-2.0 * w["omega2"])
        bell = t / (t + 1.0)
    else:
        bell = 1.0 / (1.0 + z ** (2.0 * w["omega2"]))
    mu = bell + w["muMin"]
    # (13): vertex i has v = v_lo/v_hi (bit 2), 1/v = 1/v_hi or 1/v_lo (bit 1), mu = lo/hi (bit 0)
    v_lo, v_hi, m_lo, m_hi = des["speedMinMps"], des["speedMaxMps"], des["muLo"], des["muHi"]
    v = min(max(v_x, v_lo), v_hi)
    m = min(max(mu, m_lo), m_hi)
    f1 = (v_hi - v) / (v_hi - v_lo)
    f2 = (1.0 / v_lo - 1.0 / v) / (1.0 / v_lo - 1.0 / v_hi)
    f3 = (m_hi - m) / (m_hi - m_lo)
    eta = np.array(
        [
            (f1 if i & 4 == 0 else 1 - f1) * (f2 if i & 2 == 0 else 1 - f2) * (f3 if i & 1 == 0 else 1 - f3)
            for i in range(8)
        ]
    )
    # (15), sat, (8)
    u = float(eta @ (g.gains @ x))
    u_max = des["uMaxNm"]
    u_sat = min(max(u, -u_max), u_max)
    return {"torque": mu * u_sat, "u": u, "u_sat": u_sat, "mu": mu, "theta_d": theta, "lyapunov": x @ g.lyapunov_p @ x}
