"""The paper's Test 1 (a 1200 N lateral wind step, 70-76 s, 15 m/s, straight road) closed through the dsas
server's Step stream at 1 kHz, with a vehicle model nobody here wrote: the single-track model
``vehicle_dynamics_st`` of the ``commonroad-vehicle-models`` package (TUM), plus the paper's steering
column (3) and the paper's linear driver (6).

    python examples/commonroad_wind_gust.py --server http://127.0.0.1:50051 [--csv out.csv]

What comes from where:

- CommonRoad's ``vehicle_dynamics_st`` (state ``[x, y, delta, v, psi, psi_dot, beta]``, inputs steering
  rate and longitudinal acceleration) with its BMW 320i parameter set, of which mass, axle distances and
  yaw inertia are set to the paper's Table 1. Its tyres have one normalised cornering coefficient ``C_S``
  for both axles (axle stiffness ``C_S F_z``); it is fitted to Table 1's total ``C_f + C_r = C_S M g``.
  That makes the car neutral-steering, where Table 1's (``l_r C_r > l_f C_f``) understeers: the main
  model difference from the Rust simulator.
- The wind force ``F_w`` at ``l_w`` ahead of the centre of gravity, which CommonRoad's model has no input
  for, enters its right-hand side as (2) has it: ``dbeta/dt += F_w / (M v)``, ``dr/dt += l_w F_w / I_z``.
- The steering column of (3): ``I_s ddelta = (T_c + T_d) / R_s - B_s ddelta - C_f eta_t alpha_f / R_s^2``
  with the front slip angle ``alpha_f = delta - atan((v sin beta + l_f r) / (v cos beta))`` and the front
  axle stiffness of the CommonRoad tyres; its ``ddelta`` is the ST model's steering-rate input.
- The driver (6): ``T_d = -(K_d1 theta_near + K_d2 theta_far)`` on the measured lane state, as
  ``dsas run --linear-driver`` drives.
- The assistance ``T_c`` from ``a.step`` once per 1 ms step, held over the step (zero-order hold); the
  state is integrated by RK4 at 1 ms.

The run starts at 60 s from the straight-ahead state (the Rust run is still at rest there: no wind, no
curve) and ends at 90 s.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass, field

from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

import dsas

G = 9.81


@dataclass
class Table1:
    """The paper's Table 1 (the defaults of ``dsas.v1.VehicleParams``)."""

    m: float = 1500.0
    lf: float = 1.0065
    lr: float = 1.4625
    lw: float = 0.4
    ls: float = 5.0
    eta_t: float = 0.13
    iz: float = 2454.0
    i_s: float = 0.05
    r_s: float = 16.0
    b_s: float = 15.0
    c_f: float = 94270.0
    c_r: float = 113272.0
    tau_a: float = 0.5
    t_p: float = 0.8


@dataclass
class Result:
    t: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)  # lateral offset of the centre of gravity, m
    y_l: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)
    delta: list[float] = field(default_factory=list)
    driver_torque: list[float] = field(default_factory=list)
    assist_torque: list[float] = field(default_factory=list)
    mu: list[float] = field(default_factory=list)
    outages: int = 0
    faults: int = 0
    step_seconds: list[float] = field(default_factory=list)


def commonroad_parameters(v: Table1):
    p = parameters_vehicle2()
    p.m, p.a, p.b, p.I_z = v.m, v.lf, v.lr, v.iz
    c_s = (v.c_f + v.c_r) / (v.m * G)  # the fitted normalised cornering coefficient, 1/rad
    p.tire.p_dy1 = 1.0  # friction coefficient mu of the ST model
    p.tire.p_ky1 = -c_s  # vehicle_dynamics_st takes C_S = -p_ky1 / p_dy1
    return p, c_s


def simulate(
    assist: dsas.Assist,
    driver: dict[str, float],
    v_x: float = 15.0,
    wind_n: float = 1200.0,
    t_start: float = 60.0,
    t_end: float = 90.0,
    dt: float = 1e-3,
) -> Result:
    v = Table1()
    p, c_s = commonroad_parameters(v)
    c_f = c_s * v.m * G * v.lr / (v.lf + v.lr)  # the CommonRoad front axle stiffness, N/rad
    # The driver's internal model (6) uses (3)'s coefficients of Table 1 at v_x.
    a21 = (v.lr * v.c_r - v.lf * v.c_f) / (v.iz * v_x)
    a22 = -(v.lr**2 * v.c_r + v.lf**2 * v.c_f) / (v.iz * v_x)
    b2 = v.lf * v.c_f / v.iz
    k1, k2 = driver["kD1NmPerRad"], driver["kD2NmPerRad"]

    def rhs(z: list[float], torque: float, wind: float) -> list[float]:
        # z = [x, y, delta, v, psi, psi_dot, beta, delta_dot]
        f = vehicle_dynamics_st(z[:7], [z[7], 0.0], p)
        speed, r, beta, delta = z[3], z[5], z[6], z[2]
        f[5] += v.lw * wind / v.iz
        f[6] += wind / (v.m * speed)
        alpha_f = delta - math.atan2(speed * math.sin(beta) + v.lf * r, speed * math.cos(beta))
        dd = (torque / v.r_s - v.b_s * z[7] - c_f * v.eta_t * alpha_f / v.r_s**2) / v.i_s
        return f + [dd]

    z = [0.0, 0.0, 0.0, v_x, 0.0, 0.0, 0.0, 0.0]
    out = Result()
    n = round((t_end - t_start) / dt)
    for k in range(n):
        t = round(t_start / dt) * dt + k * dt
        speed, psi, r, beta, delta, ddelta = z[3], z[4], z[5], z[6], z[2], z[7]
        x = [speed * math.sin(beta), r, psi, z[1] + v.ls * math.sin(psi), delta, ddelta]
        theta_near = x[3] / (speed * v.t_p) + x[2]
        theta_far = v.tau_a**2 * a21 * x[0] + (v.tau_a + v.tau_a**2 * a22) * x[1] + v.tau_a**2 * b2 * x[4]
        t_d = -(k1 * theta_near + k2 * theta_far)
        s = assist.step(x, v_x=speed, driver_torque=t_d, driver_state=1.0, curvature=0.0, t=t)
        out.step_seconds.append(s.latency_s)
        torque = t_d + s.torque
        wind = wind_n if 70.0 <= t < 76.0 else 0.0
        # RK4, inputs held over the step
        k_1 = rhs(z, torque, wind)
        k_2 = rhs([a + 0.5 * dt * b for a, b in zip(z, k_1)], torque, wind)
        k_3 = rhs([a + 0.5 * dt * b for a, b in zip(z, k_2)], torque, wind)
        k_4 = rhs([a + dt * b for a, b in zip(z, k_3)], torque, wind)
        for name, value in (
            ("t", t),
            ("y", z[1]),
            ("y_l", x[3]),
            ("psi", psi),
            ("delta", delta),
            ("driver_torque", t_d),
            ("assist_torque", s.torque),
            ("mu", s.mu),
        ):
            getattr(out, name).append(value)
        z = [a + dt / 6.0 * (b1 + 2 * b2_ + 2 * b3 + b4) for a, b1, b2_, b3, b4 in zip(z, k_1, k_2, k_3, k_4)]
    out.outages, out.faults = assist.outages, assist.faults
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", default="http://127.0.0.1:50051")
    ap.add_argument("--token", default=None)
    ap.add_argument("--csv", default=None, help="write the run (every step) to this file")
    a = ap.parse_args()
    with dsas.Client(a.server, token=a.token) as c:
        g = c.synthesize()  # the paper's controller: the gain set `dsas run wind-gust` uses
        with c.assist(g, step_timeout=0.1) as assist:
            t0 = time.perf_counter()
            r = simulate(assist, g.problem["driver"])
            wall = time.perf_counter() - t0
    peak = max(range(len(r.t)), key=lambda i: abs(r.y[i]))
    steps = sorted(r.step_seconds)
    print(f"gain set {g.id[:12]}: {len(r.t)} steps in {wall:.1f} s, outages {r.outages}, faults {r.faults}")
    print(f"peak lateral offset {r.y[peak]:+.4f} m at t = {r.t[peak]:.3f} s")
    print(f"peak assistance torque {max(r.assist_torque, key=abs):+.3f} N m")
    print(f"Step round trip: median {steps[len(steps) // 2] * 1e6:.0f} us, p99 {steps[int(0.99 * len(steps))] * 1e6:.0f} us")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t", "y", "y_l", "psi", "delta", "driver_torque", "assist_torque", "mu"])
            w.writerows(zip(r.t, r.y, r.y_l, r.psi, r.delta, r.driver_torque, r.assist_torque, r.mu))
    return 0


if __name__ == "__main__":
    sys.exit(main())
