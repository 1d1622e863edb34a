#!/usr/bin/env python3
"""Independent cvxpy implementation of the Theorem 1 LMI synthesis of docs/theorem1.md, solved with Clarabel
(default) or SDPA (`--solver sdpa`).

Every matrix is built here from the physical parameters (paper (2)-(3), corrected driver model (4)-(7),
8-rule T-S polytope, constraints (24), scaled coordinates), so the figures can be compared with the Rust
implementation in control/ (control/tests/cvxpy_reference.rs says to what precision).

Subcommands (each prints one JSON object on stdout; gamma, capacity and synth take --solver):
  gamma    --problem F --tau1 T --wind N [--jerk J] [--speed-change S] [--gains]
  capacity --problem F --tau1 T [--jerk J] [--speed-change S] [--column wind|jerk|speed-change --wind N]
  synth    --problem F
  problem  --problem F      (the problem as read, defaults filled in)

Solvers: Clarabel, the interior-point method the Rust synthesis uses too (here through cvxpy, on this
script's unreduced problem), and SDPA (a primal-dual interior-point method for semidefinite programs
of another lineage: HKM search direction, Mehrotra predictor-corrector, its own standard form). Each
result carries the solver's own dual value (`gammaDualValue`, `capacityDualValue`): by weak duality a
bound on the optimum (from below for gamma, from above for a capacity) as far as the solver's dual point
is feasible, which the solver's residual (`solverResidual`) measures only in part; the verified primal
value bounds it from the other side. On the curve design Clarabel stops 2.5 % above the optimum with
`Solved` and a dual value that SDPA's verified primal point undercuts; SDPA brackets the optimum to
about 4e-5 (docs/theorem1.md, "The cvxpy reference on the curve design").

Curves (docs/theorem1.md, "Curves"): with design.lateralAccelMaxMps2 > 0 the input bound of (17) is the
feedback's budget, the rows of (24) are shrunk by the cornering equilibrium's share, and the lateral-jerk
(--jerk, m/s^3) and speed-change (--speed-change, m^2/s^4) channels enter (21) beside the wind, with one
S-procedure multiplier each, at the three vertices of the speed triangle. Everything curve-related is
computed here from the equilibrium solved numerically (numpy) on a speed grid and least-squares fits,
not from the closed forms of control/src/cornering.rs.

The problem file uses the camelCase keys of control/src/params.rs (`Problem { vehicle, driver, design }`);
missing keys take the params.rs defaults; a gain-set object with a `problem` key is accepted too.
"""

from __future__ import annotations

import argparse
import copy
import ctypes
import json
import math
import os
import sys
import tempfile
import time

import numpy as np

import cvxpy as cp
import sdpap
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL as _CvxpyClarabel

NX = 6
R_RULES = 8
F_REF_N = 100.0  # reference wind of the capacity problem (docs/theorem1.md, "Wind capacity")

# ---------------------------------------------------------------------------------------------------------
# Problem data: defaults of control/src/params.rs, written with the Rust (snake_case) field names.
# ---------------------------------------------------------------------------------------------------------

DEFAULTS = {
    "vehicle": {
        "mass_kg": 1500.0,
        "front_axle_distance_m": 1.0065,
        "rear_axle_distance_m": 1.4625,
        "wind_arm_m": 0.4,
        "look_ahead_m": 5.0,
        "tire_contact_length_m": 0.13,
        "yaw_inertia_kg_m2": 2454.0,
        "steering_inertia_kg_m2": 0.05,
        "steering_ratio": 16.0,
        "steering_damping_nms_per_rad": 15.0,
        "front_cornering_stiffness_n_per_rad": 94270.0,
        "rear_cornering_stiffness_n_per_rad": 113272.0,
        "drag_coefficient_x": 0.35,
        "drag_coefficient_y": 0.45,
        "time_to_tangent_s": 0.5,
        "preview_time_s": 0.8,
    },
    "driver": {
        "k_d1_nm_per_rad": 15.0,
        "k_d2_nm_per_rad": 1.0,
        "max_torque_nm": 5.0,
        "sigma_1": 2.0,
        "sigma_2": 3.0,
        "sigma_3": 3.0,
    },
    "design": {
        "speed_min_mps": 9.0,
        "speed_max_mps": 25.0,
        "mu_lo": 0.25,
        "mu_hi": 1.0,
        "u_max_nm": 15.0,
        "wind_bound_n": None,
        "disturbance_level": 1.0,
        "constraints": {
            "y_front_m": 1.75,
            "yaw_rate_rad_s": 0.51,
            "heading_error_rad": 0.087,
            "steering_rate_rad_s": 0.1047,
        },
        "tau_1_candidates": [0.3, 0.5, 0.8],
        "lmi_margin": 1e-6,
        "state_scaling": [0.5, 0.51, 0.087, 1.75, 0.02, 0.1047],
        "weighting": {"omega_1": 0.38, "omega_2": -2.0, "omega_3": 0.5, "mu_min": 0.25},
        "lateral_accel_max_mps2": 0.0,
        "lateral_jerk_bound_mps3": None,
        "longitudinal_accel_max_mps2": 0.05,
    },
}


def camel(snake: str) -> str:
    """serde `rename_all = "camelCase"`: every `_x` becomes `X`, the first letter stays lower case."""
    out, up = [], False
    for ch in snake:
        if ch == "_":
            up = True
        elif up:
            out.append(ch.upper())
            up = False
        else:
            out.append(ch)
    return "".join(out)


def camel_keys(d: dict) -> dict:
    """`d` with every key in camelCase, recursively (the serde form of params.rs)."""
    return {camel(k): camel_keys(v) if isinstance(v, dict) else v for k, v in d.items()}


def _merge(defaults: dict, given: dict | None, where: str) -> dict:
    """Snake-keyed defaults overridden by the camelCase keys of `given` (serde `default` semantics)."""
    given = {} if given is None else given
    if not isinstance(given, dict):
        raise SystemExit(f"{where}: expected an object, got {type(given).__name__}")
    known = {camel(k): k for k in defaults}
    for key in given:
        if key not in known:
            print(f"warning: unknown key {where}.{key} ignored", file=sys.stderr)
    out = {}
    for ck, sk in known.items():
        dv = defaults[sk]
        if isinstance(dv, dict):
            out[sk] = _merge(dv, given.get(ck), f"{where}.{ck}")
        elif ck in given:
            out[sk] = given[ck]
        else:
            out[sk] = copy.deepcopy(dv)
    return out


def load_problem(path: str) -> dict:
    with open(path, encoding="utf-8") as fh:
        raw = json.load(fh)
    if isinstance(raw, dict) and isinstance(raw.get("problem"), dict):
        raw = raw["problem"]
    p = _merge(DEFAULTS, raw, "problem")
    d = p["design"]
    if len(d["state_scaling"]) != NX:
        raise SystemExit("design.stateScaling must have 6 entries")
    if not d["tau_1_candidates"]:
        raise SystemExit("design.tau1Candidates is empty")
    return p


# ---------------------------------------------------------------------------------------------------------
# Model: A_v split in v_x and 1/v_x, vertices, memberships, B, B_w, C, h_k, D.
# ---------------------------------------------------------------------------------------------------------


class Model:
    def __init__(self, p: dict):
        v, dr, de = p["vehicle"], p["driver"], p["design"]
        self.M = v["mass_kg"]
        self.lf = v["front_axle_distance_m"]
        self.lr = v["rear_axle_distance_m"]
        self.lw = v["wind_arm_m"]
        self.ls = v["look_ahead_m"]
        self.eta_t = v["tire_contact_length_m"]
        self.Iz = v["yaw_inertia_kg_m2"]
        self.Is = v["steering_inertia_kg_m2"]
        self.Rs = v["steering_ratio"]
        self.Bs = v["steering_damping_nms_per_rad"]
        self.Cf = v["front_cornering_stiffness_n_per_rad"]
        self.Cr = v["rear_cornering_stiffness_n_per_rad"]
        self.tau_a = v["time_to_tangent_s"]
        self.Tp = v["preview_time_s"]
        self.Kd1 = dr["k_d1_nm_per_rad"]
        self.Kd2 = dr["k_d2_nm_per_rad"]
        self.vmin, self.vmax = de["speed_min_mps"], de["speed_max_mps"]
        self.mu_lo, self.mu_hi = de["mu_lo"], de["mu_hi"]
        self.u_max = de["u_max_nm"]
        self.rho = de["disturbance_level"]
        self.eps = de["lmi_margin"]
        self.d = np.array(de["state_scaling"], dtype=float)
        c = de["constraints"]

        # column input gain rho_s = 1/(I_s R_s)
        self.rho_s = 1.0 / (self.Is * self.Rs)
        e6 = np.zeros((NX, 1))
        e6[5, 0] = 1.0
        self.e6 = e6
        self.Bw = np.array([[1.0 / self.M], [self.lw / self.Iz], [0.0], [0.0], [0.0], [0.0]])
        self.C = np.zeros((1, NX))
        self.C[0, 3] = 1.0  # z = y_l
        h1 = np.zeros(NX)
        h1[2] = self.lf - self.ls
        h1[3] = 1.0
        h1 /= c["y_front_m"]
        h2 = np.zeros(NX)
        h2[1] = 1.0 / c["yaw_rate_rad_s"]
        h3 = np.zeros(NX)
        h3[2] = 1.0 / c["heading_error_rad"]
        h4 = np.zeros(NX)
        h4[5] = 1.0 / c["steering_rate_rad_s"]
        self.h = [h1.reshape(NX, 1), h2.reshape(NX, 1), h3.reshape(NX, 1), h4.reshape(NX, 1)]

        # vertices, i = 4a + 2b + c
        vs = (self.vmin, self.vmax)
        ivs = (1.0 / self.vmax, 1.0 / self.vmin)
        mus = (self.mu_lo, self.mu_hi)
        self.A = []
        self.B = []
        self.vertex = []
        for i in range(R_RULES):
            a, b, cc = (i >> 2) & 1, (i >> 1) & 1, i & 1
            self.A.append(self.Av_split(vs[a], ivs[b]))
            self.B.append(mus[cc] * self.rho_s * e6)
            self.vertex.append({"vx": vs[a], "invVx": ivs[b], "mu": mus[cc]})
        self.a_max = de["lateral_accel_max_mps2"]
        self.vdot_max = de["longitudinal_accel_max_mps2"]
        self.curves = self.a_max > 0
        self.u_fb = self.u_max
        self.shares = [0.0] * len(self.h)
        if self.curves:
            self._curves()

    def equilibrium(self, vx: float) -> tuple[np.ndarray, float]:
        """x_ss and T_ff per unit curvature at `vx`: [A_v, B; e_4^T, 0] [x; T] = [-E(v); 0] solved by numpy,
        with E(v) = -v (e_3 + l_s e_4) (mean lane curvature over the look-ahead window, (1c))."""
        Mx = np.zeros((NX + 1, NX + 1))
        Mx[:NX, :NX] = self.Av(vx)
        Mx[:NX, NX] = self.rho_s * self.e6[:, 0]
        Mx[NX, 3] = 1.0
        E = np.zeros(NX)
        E[2], E[3] = -vx, -vx * self.ls
        sol = np.linalg.solve(Mx, np.concatenate([-E, [0.0]]))
        return sol[:NX], float(sol[NX])

    def _curves(self):
        vs = np.linspace(self.vmin, self.vmax, 2001)
        eq = [self.equilibrium(v) for v in vs]
        # Feedforward budget over |kappa| <= a_max / v^2, and the feedback's share of u_max in (17).
        self.ff_budget = self.a_max * max(abs(t) / v**2 for v, (_, t) in zip(vs, eq))
        self.u_fb = self.u_max - self.ff_budget / self.mu_hi
        # Equilibrium per lateral acceleration, h(v) = x_ss / a_y, and each row's share of (24).
        hv = np.array([x / v**2 for v, (x, _) in zip(vs, eq)])
        self.shares = [self.a_max * float(np.max(np.abs(hv @ hk[:, 0]))) for hk in self.h]
        self.h = [hk / (1.0 - c) for hk, c in zip(self.h, self.shares)]
        # Least-squares fit h(v) = h0 + v h1 + h2 / v + h3 / v^2 (exact in theory: the residual is printed).
        Phi = np.stack([np.ones_like(vs), vs, 1 / vs, 1 / vs**2], axis=1)
        coef, *_ = np.linalg.lstsq(Phi, hv, rcond=None)
        self.fit_residual = float(np.max(np.abs(Phi @ coef - hv)))
        h0, h1, h2, h3 = coef
        G = np.zeros(NX)
        G[2] = self.ls / 2.0  # curvature-rate input of (1c)
        z = np.zeros(NX)
        # Bases over [1, v, 1/v, 1/v^2, 1/v^3]: jerk G/v^2 - h(v), speed change -(2G/v^3 + h'(v)).
        self.jerk_basis = [-h0, -h1, -h2, G - h3, z]
        self.speed_basis = [-h1, z, z, h2, 2 * h3 - 2 * G]
        # The triangle around (1/v^2, 1/v^3): the two ends and the intersection of the end tangents.
        s1, s2 = 1 / self.vmax, 1 / self.vmin
        ends = [(s1**2, s1**3), (s2**2, s2**3)]
        A = np.array([[1.5 * s1, -1.0], [1.5 * s2, -1.0]])
        rhs = np.array([1.5 * s1 * s1**2 - s1**3, 1.5 * s2 * s2**2 - s2**3])
        p, q = np.linalg.solve(A, rhs)
        self.triangle = ends + [(float(p), float(q))]

    def channel_dirs(self, basis) -> list:
        """dirs[t][i]: the basis at rule i's (v, 1/v) and triangle vertex t's (1/v^2, 1/v^3)."""
        out = []
        for (pt, qt) in self.triangle:
            out.append([(basis[0] + self.vertex[i]["vx"] * basis[1] + self.vertex[i]["invVx"] * basis[2]
                         + pt * basis[3] + qt * basis[4]).reshape(NX, 1) for i in range(R_RULES)])
        return out

    def Av_split(self, vx: float, iv: float) -> np.ndarray:
        """A_v with the v_x terms evaluated at `vx` and the 1/v_x terms at `iv` (A_0 + vx A_1 + iv A_2)."""
        M, Iz, Cf, Cr, lf, lr = self.M, self.Iz, self.Cf, self.Cr, self.lf, self.lr
        a11 = -(Cr + Cf) / M * iv
        a12 = -vx + (lr * Cr - lf * Cf) / M * iv
        b1 = Cf / M
        a21 = (lr * Cr - lf * Cf) / Iz * iv
        a22 = -(lr**2 * Cr + lf**2 * Cf) / Iz * iv
        b2 = lf * Cf / Iz
        k = Cf * self.eta_t / (self.Is * self.Rs**2)
        ts1 = k * iv
        ts2 = k * lf * iv
        ts3 = -k
        ts4 = -self.Bs / self.Is
        ta = self.tau_a
        td1 = self.Kd2 * ta**2 * a21
        td2 = self.Kd2 * (ta + ta**2 * a22)
        td3 = self.Kd1 / self.Tp * iv
        td4 = self.Kd2 * ta**2 * b2
        rs = self.rho_s
        return np.array(
            [
                [a11, a12, 0.0, 0.0, b1, 0.0],
                [a21, a22, 0.0, 0.0, b2, 0.0],
                [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                [1.0, self.ls, vx, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                [ts1 - rs * td1, ts2 - rs * td2, -rs * self.Kd1, -rs * td3, ts3 - rs * td4, ts4],
            ]
        )

    def Av(self, vx: float) -> np.ndarray:
        return self.Av_split(vx, 1.0 / vx)

    def memberships(self, vx: float, mu: float) -> np.ndarray:
        def f0(z, lo, hi):
            return (hi - z) / (hi - lo)

        f1 = f0(vx, self.vmin, self.vmax)
        f2 = f0(1.0 / vx, 1.0 / self.vmax, 1.0 / self.vmin)
        f3 = f0(mu, self.mu_lo, self.mu_hi)
        w1, w2, w3 = (f1, 1 - f1), (f2, 1 - f2), (f3, 1 - f3)
        return np.array([w1[(i >> 2) & 1] * w2[(i >> 1) & 1] * w3[i & 1] for i in range(R_RULES)])


# ---------------------------------------------------------------------------------------------------------
# The conic problem in scaled coordinates.
# ---------------------------------------------------------------------------------------------------------

# The solver's own account of its last solve (cvxpy maps several statuses to one name and keeps no dual
# objective): status, iterations, primal and dual objective of the minimisation cvxpy hands it, and the
# larger of its primal and dual residuals as it measures them (Clarabel: relative, of its scaled problem;
# SDPA: absolute infinity norms, the dual one of `c - A'y` only). A value that is not finite is None.
_LAST_SOLVE = {}
_orig_invert = _CvxpyClarabel.invert


def _finite(*values) -> float | None:
    """The largest of `values` if every one is a finite number, else None."""
    try:
        xs = [float(v) for v in values]
    except (TypeError, ValueError):
        return None
    return max(xs) if all(math.isfinite(x) for x in xs) else None


def _recording_invert(self, solution, inverse_data):
    _LAST_SOLVE.update({"status": str(solution.status), "iterations": int(solution.iterations),
                        "primal": _finite(solution.obj_val), "dual": _finite(solution.obj_val_dual),
                        "residual": _finite(solution.r_prim, solution.r_dual)})
    return _orig_invert(self, solution, inverse_data)


class _StdoutToStderr:
    """File descriptor 1 (and Python's sys.stdout) sent to stderr while SDPA runs: its C++ core and
    sdpap's Python code print to stdout, which carries this script's one JSON object."""

    def __enter__(self):
        sys.stdout.flush()
        self.saved = os.dup(1)
        os.dup2(2, 1)
        self.py = sys.stdout
        sys.stdout = sys.stderr
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        ctypes.CDLL(None).fflush(None)  # C stdio buffers, before fd 1 points back at stdout
        sys.stdout = self.py
        os.dup2(self.saved, 1)
        os.close(self.saved)
        return False


_CvxpyClarabel.invert = _recording_invert
_orig_sdpa_solve = sdpap.solve


def _recording_sdpa_solve(*args, **kwargs):
    with _StdoutToStderr():
        out = _orig_sdpa_solve(*args, **kwargs)
    if out is None:  # sdpap refused the data
        raise cp.error.SolverError("sdpap.solve returned nothing")
    info, sdpainfo = out[2], out[4]
    _LAST_SOLVE.update({"status": str(info.get("phasevalue")), "iterations": sdpainfo.get("iteration"),
                        "primal": _finite(info.get("primalObj")), "dual": _finite(info.get("dualObj")),
                        "residual": _finite(info.get("primalError"), info.get("dualError"))})
    return out


sdpap.solve = _recording_sdpa_solve


def _z(r, c):
    return np.zeros((r, c))


def m_block(Ah, Bh, Bwh, Ch, X, V, W, S, X21, X22, X23, X31, X32, X33, T, tau1):
    """M_ij of docs/theorem1.md ((9 + n_w) square, blocks 6,1,1,1,n_w): `Bwh` the 6 x n_w disturbance
    columns, `T` the n_w x n_w diagonal of the multipliers tau_2,k (box S-procedure; n_w = 1: the wind
    alone, 10 x 10); works on cvxpy expressions or numpy arrays."""
    numeric = isinstance(X, np.ndarray)
    bm = np.block if numeric else cp.bmat
    nw = T.shape[0]
    return bm(
        [
            [Ah @ X + Bh @ X31 + (tau1 / 2.0) * X, Bh @ X32, Bh @ X33, -(Bh @ S), Bwh],
            [Ch @ X - X21, -X22, -X23, _z(1, 1), _z(1, nw)],
            [V - X31, -X32, -X33, _z(1, 1), _z(1, nw)],
            [W, _z(1, 1), _z(1, 1), -S, _z(1, nw)],
            [_z(nw, NX), _z(nw, 1), _z(nw, 1), _z(nw, 1), -T / 2.0],
        ]
    )


def columns(model: "Model", wind: float, jerk: float, speed: float) -> list:
    """cols[t][i]: the 6 x n_w disturbance columns in original coordinates at triangle vertex t, rule i,
    scaled by their bounds: the wind first, then the curve channels with a positive bound."""
    chans = []
    if model.curves and jerk > 0:
        chans.append((model.channel_dirs(model.jerk_basis), jerk))
    if model.curves and speed > 0:
        chans.append((model.channel_dirs(model.speed_basis), speed))
    nt = 3 if chans else 1
    return [[np.hstack([wind * model.Bw] + [d[t][i] * b for d, b in chans]) for i in range(R_RULES)]
            for t in range(nt)]


SOLVERS = {"clarabel": cp.CLARABEL, "sdpa": cp.SDPA}
SOLVER = "clarabel"  # --solver
# SDPA's own threads: one (sdpap's default is every core; the tests run solves side by side). The OpenBLAS
# bundled with sdpa-python keeps its own setting (OPENBLAS_NUM_THREADS).
SOLVER_DEFAULTS = {"clarabel": {}, "sdpa": {"numThreads": 1}}
SOLVER_OPTS: dict = {}  # extra solver settings (--solver-opt); empty = the solver's defaults
SDPA_INTEGER_OPTIONS = {"maxIteration", "numThreads", "mpfPrecision"}


def solve(model: Model, tau1: float, mode: str, wind: float | None = None, jerk: float = 0.0,
          speed: float = 0.0, column: str = "wind") -> dict:
    """mode 'gamma' (wind bound `wind`, minimise gamma) or 'capacity' (the wind bound a variable, maximised).

    Capacity (docs/theorem1.md, "Wind capacity"): the largest f for which (17)-(19) and (21) hold, with
    B~_w = f B_w (R~ = 1) and tau_2 free; f enters linearly, as phi = f / f_ref for conditioning.
    The curve channels (bounds `jerk`, `speed`) stay at their bounds; with `column` "jerk" or
    "speed-change" the capacity of that channel is maximised instead (its bound argument is then the
    normalisation), the wind at `wind`."""
    t0 = time.perf_counter()
    eps = model.eps
    D = np.diag(model.d)
    Di = np.diag(1.0 / model.d)
    phi = cp.Variable((1, 1), name="phi") if mode == "capacity" else None
    Ah = [Di @ A @ D for A in model.A]
    Bh = [Di @ B for B in model.B]
    cap_wind = mode == "capacity" and column == "wind"
    cols = columns(model, F_REF_N if cap_wind else wind, jerk, speed)
    nw = cols[0][0].shape[1]
    kcap = {"wind": 0, "jerk": 1, "speed-change": nw - 1}[column]
    ref = {"wind": F_REF_N, "jerk": jerk, "speed-change": speed}[column]

    def bw_scaled(t, i):
        c = Di @ cols[t][i]
        if mode == "gamma":
            return c
        return cp.hstack([c[:, k:k + 1] @ phi if k == kcap else c[:, k:k + 1] for k in range(nw)])

    Ch = model.C @ D
    hh = [D @ h for h in model.h]

    X = cp.Variable((NX, NX), symmetric=True, name="X")
    S = [cp.Variable((1, 1), name=f"S{j}") for j in range(R_RULES)]
    X21 = [cp.Variable((1, NX), name=f"X21_{j}") for j in range(R_RULES)]
    X22 = [cp.Variable((1, 1), name=f"X22_{j}") for j in range(R_RULES)]
    X23 = [cp.Variable((1, 1), name=f"X23_{j}") for j in range(R_RULES)]
    X31 = [cp.Variable((1, NX), name=f"X31_{j}") for j in range(R_RULES)]
    X32 = [cp.Variable((1, 1), name=f"X32_{j}") for j in range(R_RULES)]
    X33 = [cp.Variable((1, 1), name=f"X33_{j}") for j in range(R_RULES)]
    V = [cp.Variable((1, NX), name=f"V{i}") for i in range(R_RULES)]
    W = [cp.Variable((1, NX), name=f"W{i}") for i in range(R_RULES)]
    t = cp.Variable(nw, name="tau2")
    T = cp.diag(t)
    gamma = cp.Variable((1, 1), name="gamma") if mode == "gamma" else None

    I = np.eye
    cons = [X - eps * I(NX) >> 0, t >= eps]
    cons += [S[j] >= eps for j in range(R_RULES)]
    for i in range(R_RULES):  # (17)
        e = V[i] - W[i]
        cons.append(cp.bmat([[X, e.T], [e, np.array([[model.u_fb**2]])]]) - eps * I(NX + 1) >> 0)
    for hk in hh:  # (18)
        cons.append(cp.bmat([[X, X @ hk], [hk.T @ X, np.ones((1, 1))]]) - eps * I(NX + 1) >> 0)
    cons.append(tau1 - model.rho * cp.sum(t) >= eps)  # (19)
    if mode == "gamma":
        cons.append(gamma >= eps)
        cons.append(cp.bmat([[X, X @ Ch.T], [Ch @ X, gamma]]) - eps * I(NX + 1) >> 0)  # (20)

    nb = NX + 3 + nw
    for tv in range(len(cols)):  # (21) at every vertex of the speed triangle
        psi = {}
        for i in range(R_RULES):
            for j in range(R_RULES):
                Mij = m_block(Ah[i], Bh[i], bw_scaled(tv, i), Ch, X, V[i], W[i], S[j], X21[j], X22[j],
                              X23[j], X31[j], X32[j], X33[j], T, tau1)
                psi[i, j] = Mij + Mij.T
        for i in range(R_RULES):
            cons.append(-psi[i, i] - eps * I(nb) >> 0)
            for j in range(R_RULES):
                if i != j:
                    cons.append(-((2.0 / (R_RULES - 1)) * psi[i, i] + psi[i, j] + psi[j, i])
                                - eps * I(nb) >> 0)

    obj = cp.Minimize(gamma) if mode == "gamma" else cp.Maximize(phi)
    prob = cp.Problem(obj, cons)
    build = time.perf_counter() - t0
    _LAST_SOLVE.clear()
    t1 = time.perf_counter()
    opts = dict(SOLVER_DEFAULTS[SOLVER], **SOLVER_OPTS)
    try:
        prob.solve(solver=SOLVERS[SOLVER], **opts)
    except cp.error.SolverError as exc:
        print(f"warning: solver error: {exc}", file=sys.stderr)
    wall = time.perf_counter() - t1
    stats = prob.solver_stats
    solve_s = float(stats.solve_time) if stats is not None and stats.solve_time is not None else wall
    comp = float(getattr(prob, "compilation_time", 0.0) or 0.0)
    out = {
        "status": prob.status if prob.status is not None else "solver_error",
        "solverStatus": _LAST_SOLVE.get("status"),
        "iterations": _LAST_SOLVE.get("iterations"),
        "solverResidual": _LAST_SOLVE.get("residual"),
        "tau1": tau1,
        "setupSeconds": build + comp,
        "solveSeconds": solve_s,
        "solveWallSeconds": wall,
    }
    if prob.status not in ("optimal", "optimal_inaccurate") or X.value is None:
        return out

    # Back to original coordinates.
    cert = {
        "X": D @ X.value @ D,
        "V": [V[i].value @ D for i in range(R_RULES)],
        "W": [W[i].value @ D for i in range(R_RULES)],
        "X21": [X21[j].value @ D for j in range(R_RULES)],
        "X31": [X31[j].value @ D for j in range(R_RULES)],
        "S": [S[j].value for j in range(R_RULES)],
        "X22": [X22[j].value for j in range(R_RULES)],
        "X23": [X23[j].value for j in range(R_RULES)],
        "X32": [X32[j].value for j in range(R_RULES)],
        "X33": [X33[j].value for j in range(R_RULES)],
        "t": [float(x) for x in t.value],
    }
    # The solver's dual value, in the units of the result: a bound on the optimum by weak duality as far
    # as its dual point is feasible, from below for gamma, from above for a capacity (cvxpy minimises
    # -phi). Not trusted: the caller compares it with verified primal points.
    dual = _LAST_SOLVE.get("dual")
    if mode == "gamma":
        cert["gamma"] = float(gamma.value[0, 0])
        out["gammaDualValue"] = dual
    else:
        cert["f"] = ref * float(phi.value[0, 0])
        out["capacityDualValue"] = None if dual is None else -ref * dual
    out["_cert"] = cert
    return out


# ---------------------------------------------------------------------------------------------------------
# Verification, independent of the solver: original coordinates, congruence by diag(D^-1, I).
# ---------------------------------------------------------------------------------------------------------


def verify(model: Model, tau1: float, mode: str, f: float, cert: dict, jerk: float = 0.0,
           speed: float = 0.0) -> dict:
    eps = model.eps
    Di = np.diag(1.0 / model.d)
    X = cert["X"]
    t = cert["t"]
    margins = []  # (name, signed margin: lambda_min for >=, -lambda_max for <=)

    def ge(name, L, ndx=NX):
        T = np.eye(L.shape[0])
        T[:ndx, :ndx] = Di
        Ls = T @ L @ T
        Ls = 0.5 * (Ls + Ls.T)
        margins.append((name, float(np.linalg.eigvalsh(Ls)[0])))

    def le(name, L, ndx=NX):
        T = np.eye(L.shape[0])
        T[:ndx, :ndx] = Di
        Ls = T @ L @ T
        Ls = 0.5 * (Ls + Ls.T)
        margins.append((name, float(-np.linalg.eigvalsh(Ls)[-1])))

    ge("X", X)
    margins.append(("tau2", min(t)))
    margins.append(("(19)", tau1 - model.rho * sum(t)))
    for j in range(R_RULES):
        margins.append((f"S{j + 1}", float(cert["S"][j][0, 0])))
    for i in range(R_RULES):
        e = cert["V"][i] - cert["W"][i]
        ge(f"(17) i={i + 1}", np.block([[X, e.T], [e, np.array([[model.u_fb**2]])]]))
    for k, hk in enumerate(model.h):
        ge(f"(18) k={k + 1}", np.block([[X, X @ hk], [hk.T @ X, np.ones((1, 1))]]))
    if mode == "gamma":
        g = cert["gamma"]
        margins.append(("gamma", g))
        ge("(20)", np.block([[X, X @ model.C.T], [model.C @ X, np.array([[g]])]]))

    cols = columns(model, f, jerk, speed)
    T = np.diag(t)
    for tv in range(len(cols)):
        psi = {}
        for i in range(R_RULES):
            for j in range(R_RULES):
                Mij = m_block(model.A[i], model.B[i], cols[tv][i], model.C, X, cert["V"][i], cert["W"][i],
                              cert["S"][j], cert["X21"][j], cert["X22"][j], cert["X23"][j], cert["X31"][j],
                              cert["X32"][j], cert["X33"][j], T, tau1)
                psi[i, j] = Mij + Mij.T
        for i in range(R_RULES):
            le(f"(21) t={tv} ii i={i + 1}", psi[i, i])
            for j in range(R_RULES):
                if i != j:
                    le(f"(21) t={tv} ij i={i + 1} j={j + 1}",
                       (2.0 / (R_RULES - 1)) * psi[i, i] + psi[i, j] + psi[j, i])

    worst_name, worst = min(margins, key=lambda m: m[1])
    hxh = max(float((hk.T @ X @ hk)[0, 0]) for hk in model.h)
    P = np.linalg.inv(X)
    p_min = float(np.linalg.eigvalsh(0.5 * (P + P.T))[0])
    K = [cert["V"][i] @ P for i in range(R_RULES)]
    max_re = -math.inf
    for vx in np.linspace(model.vmin, model.vmax, 33):
        Av = model.Av(vx)
        for mu in np.linspace(model.mu_lo, model.mu_hi, 16):
            eta = model.memberships(vx, mu)
            Kx = sum(eta[i] * K[i] for i in range(R_RULES))
            Acl = Av + mu * model.rho_s * model.e6 @ Kx
            max_re = max(max_re, float(np.max(np.linalg.eigvals(Acl).real)))
    ok = worst >= eps / 2 and hxh <= 1.0 and p_min > 0 and max_re < 0
    return {
        "verifyWorst": worst,
        "verifyWorstLmi": worst_name,
        "verifyThreshold": eps / 2,
        "maxHXh": hxh,
        "minEigP": p_min,
        "maxClosedLoopRealPart": max_re,
        "verified": bool(ok),
        "_K": K,
    }


def certificate_of_gain_set(g: dict) -> dict:
    """The certificate of a dsas gain set (the JSON of `dsas synth --json`, original coordinates) in the
    form :func:`verify` takes: the multipliers in channel order (wind, then the curve channels)."""
    c = g["certificate"]

    def mat(m: dict) -> np.ndarray:
        return np.array(m["data"], dtype=float).reshape(m["rows"], m["cols"])

    rows = {k: mat(c[k]) for k in ("v", "w", "x21", "x31")}
    one = lambda xs: [np.array([[float(x)]]) for x in xs]  # noqa: E731
    return {
        "X": mat(c["x"]),
        "t": [float(c["tau2"]), *map(float, c.get("tau2Channels", []))],
        "S": one(c["s"]),
        "V": [rows["v"][i:i + 1] for i in range(R_RULES)],
        "W": [rows["w"][i:i + 1] for i in range(R_RULES)],
        "X21": [rows["x21"][i:i + 1] for i in range(R_RULES)],
        "X22": one(c["x22"]),
        "X23": one(c["x23"]),
        "X31": [rows["x31"][i:i + 1] for i in range(R_RULES)],
        "X32": one(c["x32"]),
        "X33": one(c["x33"]),
        "gamma": float(c["gamma"]),
    }


def run_verify_gain_set(path: str) -> dict:
    """This script's verification (its own model, every LMI of the full problem) of a dsas gain set's
    certificate at the gain set's own bounds."""
    with open(path, encoding="utf-8") as fh:
        g = json.load(fh)
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
        json.dump(g["problem"], fh)
    model = Model(load_problem(fh.name))
    os.unlink(fh.name)
    r = verify(model, float(g["tau1"]), "gamma", float(g["windBoundN"]), certificate_of_gain_set(g),
               float(g.get("lateralJerkBoundMps3", 0.0)), float(g.get("speedChangeBound", 0.0)))
    r.pop("_K", None)
    r.update({"gainSetId": g["id"], "tau1": g["tau1"], "gamma": g["gamma"]})
    return r


# ---------------------------------------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------------------------------------


def curve_info(model: Model) -> dict:
    if not model.curves:
        return {}
    return {"feedforwardBudgetNm": model.ff_budget, "feedbackInputBudgetNm": model.u_fb,
            "equilibriumShares": model.shares, "equilibriumFitResidual": model.fit_residual}


def run_gamma(model: Model, tau1: float, wind: float, gains: bool = False, jerk: float = 0.0,
              speed: float = 0.0) -> dict:
    r = solve(model, tau1, "gamma", wind, jerk, speed)
    out = {k: v for k, v in r.items() if not k.startswith("_")}
    out.update({"gamma": None, "tau2": None, "windBoundN": wind, "jerkBoundMps3": jerk,
                "speedChangeBound": speed})
    out.update(curve_info(model))
    cert = r.get("_cert")
    if cert is not None:
        out["gamma"] = cert["gamma"]
        out["tau2"] = cert["t"]
        t0 = time.perf_counter()
        v = verify(model, tau1, "gamma", wind, cert, jerk, speed)
        out["verifySeconds"] = time.perf_counter() - t0
        out["lambdaMaxCXC"] = float((model.C @ cert["X"] @ model.C.T)[0, 0])
        K = v.pop("_K")
        out.update(v)
        if gains:
            out["gains"] = [k.ravel().tolist() for k in K]
            out["X"] = cert["X"].tolist()
    return out


def run_capacity(model: Model, tau1: float, jerk: float = 0.0, speed: float = 0.0, column: str = "wind",
                 wind: float = 0.0) -> dict:
    """The capacity of `column` at `tau1`; for a curve channel its bound argument is the normalisation."""
    r = solve(model, tau1, "capacity", wind, jerk, speed, column)
    out = {k: v for k, v in r.items() if not k.startswith("_")}
    out.update({"tau2": None, "windCapacityN": None, "column": column, "capacity": None})
    out.update(curve_info(model))
    cert = r.get("_cert")
    if cert is not None:
        out["tau2"] = cert["t"]
        out["capacity"] = cert["f"]
        if column == "wind":
            out["windCapacityN"] = cert["f"]
        at = {"wind": (cert["f"], jerk, speed), "jerk": (wind, cert["f"], speed),
              "speed-change": (wind, jerk, cert["f"])}[column]
        t0 = time.perf_counter()
        v = verify(model, tau1, "capacity", at[0], cert, at[1], at[2])
        out["verifySeconds"] = time.perf_counter() - t0
        v.pop("_K")
        out.update(v)
    return out


JERK_REF = 0.1  # normalisations of the channel capacities, as control/src/synthesis.rs
SPEED_REF = 0.1


def run_synth_curves(model: Model, p: dict) -> tuple[dict, int]:
    """The synthesis of docs/theorem1.md, "Bounds": per candidate the capacities of the wind, jerk and
    speed-change channels (explicit bounds at their values, unset ones at 0), the unset bounds 0.95/n of
    the capacities at the candidate of the largest product, gamma where the bounds are admissible."""
    t0 = time.perf_counter()
    de = p["design"]
    speed = model.vdot_max * model.a_max
    explicit = {"wind": de["wind_bound_n"], "jerk": de["lateral_jerk_bound_mps3"], "speed-change": speed}
    fixed = {k: (v if v is not None else 0.0) for k, v in explicit.items()}
    cols = ["wind", "jerk"] + (["speed-change"] if speed > 0 else [])
    unset = [c for c in cols if explicit[c] is None]
    solved, rows = 0, []
    for tau1 in [float(x) for x in de["tau_1_candidates"]]:
        row = {"tau1": tau1}
        for c in cols:
            args = dict(fixed)
            if c == "jerk":
                args["jerk"] = JERK_REF
            if c == "speed-change":
                args["speed-change"] = SPEED_REF
            r = run_capacity(model, tau1, args["jerk"], args["speed-change"], c, args["wind"])
            solved += 1
            row[c] = r["capacity"] if r.get("verified") else 0.0
        rows.append(row)
    best = max(rows, key=lambda r: math.prod(r[c] for c in unset)) if unset else rows[0]
    bounds = dict(fixed)
    for c in unset:
        bounds[c] = 0.95 / len(unset) * best[c]
    out = {"tau1": None, "gamma": None, "windBoundN": bounds["wind"], "jerkBoundMps3": bounds["jerk"],
           "speedChangeBound": bounds["speed-change"]}
    for r in rows:
        ok = all(bounds[c] < r[c] for c in cols if c not in unset) and (
            not unset or sum(bounds[c] / r[c] if r[c] > 0 else math.inf for c in unset) < 1)
        if ok:
            g = run_gamma(model, r["tau1"], bounds["wind"], False, bounds["jerk"], bounds["speed-change"])
            solved += 1
            r.update({"gamma": g["gamma"], "verified": g.get("verified", False)})
    ok = [r for r in rows if r.get("verified")]
    code = 0
    if ok:
        b = min(ok, key=lambda r: r["gamma"])
        out["tau1"], out["gamma"] = b["tau1"], b["gamma"]
    else:
        out["error"] = "no gamma problem gave a verified solution"
        code = 1
    out["wallSeconds"] = time.perf_counter() - t0
    out["problemsSolved"] = solved
    out["candidates"] = rows
    return out, code


def run_synth(model: Model, p: dict) -> tuple[dict, int]:
    if model.curves:
        return run_synth_curves(model, p)
    t0 = time.perf_counter()
    cands = [float(x) for x in p["design"]["tau_1_candidates"]]
    solved = 0
    rows = []
    for tau1 in cands:
        c = run_capacity(model, tau1)
        solved += 1
        # A capacity that fails verification is not used (docs/theorem1.md, "Verification").
        cap = c["windCapacityN"] if c.get("verified") else None
        rows.append({"tau1": tau1, "windCapacityN": cap, "capacityStatus": c["status"],
                     "capacitySolverStatus": c["solverStatus"], "capacityTau2": c["tau2"],
                     "unverifiedWindCapacityN": c["windCapacityN"], "capacityVerified": c.get("verified", False),
                     "capacityVerifyWorst": c.get("verifyWorst"), "capacityVerifyWorstLmi": c.get("verifyWorstLmi"),
                     "capacitySolveSeconds": c["solveSeconds"]})
    caps = [r["windCapacityN"] for r in rows if r["windCapacityN"] is not None]
    f_star = max(caps) if caps else 0.0
    wb = p["design"]["wind_bound_n"]
    f = float(wb) if wb is not None else 0.95 * f_star
    out = {"tau1": None, "gamma": None, "windBoundN": f, "windCapacityN": f_star}
    code = 0
    if not caps or f >= f_star:
        best = max(rows, key=lambda r: r["windCapacityN"] or 0.0)
        g = run_gamma(model, best["tau1"], f)
        solved += 1
        best.update({"gamma": g["gamma"], "gammaStatus": g["status"], "solverStatus": g["solverStatus"],
                     "verifyWorst": g.get("verifyWorst"), "verified": g.get("verified", False)})
        out["error"] = (f"wind bound {f} N is not below the wind capacity {f_star} N; "
                        f"gamma problem at tau1={best['tau1']}: {g['solverStatus']}")
        code = 1
    else:
        for r in rows:
            if r["windCapacityN"] is not None and r["windCapacityN"] > f:
                g = run_gamma(model, r["tau1"], f)
                solved += 1
                r.update({"gamma": g["gamma"], "tau2": g["tau2"], "gammaStatus": g["status"],
                          "verifyWorst": g.get("verifyWorst"), "verifyWorstLmi": g.get("verifyWorstLmi"),
                          "verified": g.get("verified", False), "gammaSolveSeconds": g["solveSeconds"]})
        ok = [r for r in rows if r.get("verified")]
        if ok:
            best = min(ok, key=lambda r: r["gamma"])
            out["tau1"], out["gamma"] = best["tau1"], best["gamma"]
        else:
            out["error"] = "no gamma problem gave a verified solution"
            code = 1
    out["wallSeconds"] = time.perf_counter() - t0
    out["problemsSolved"] = solved
    out["candidates"] = rows
    return out, code


def solver_settings() -> dict:
    if SOLVER == "sdpa":
        from importlib.metadata import version

        from sdpap.param import param

        keys = ["maxIteration", "epsilonStar", "epsilonDash", "lambdaStar", "numThreads"]
        with _StdoutToStderr():  # param() prints its complaints about a mistyped option
            s = param(dict(SOLVER_DEFAULTS["sdpa"], **SOLVER_OPTS))
        return {"solver": "SDPA (sdpa-python " + version("sdpa-python") + ")", "cvxpy": cp.__version__,
                "sdpaSettings": {k: s[k] for k in keys}, "solverOverrides": dict(SOLVER_OPTS)}
    import clarabel

    s = clarabel.DefaultSettings()
    keys = ["max_iter", "tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_infeas_abs", "tol_infeas_rel",
            "tol_ktratio"]
    for k, v in SOLVER_OPTS.items():
        setattr(s, k, v)
    return {"solver": "CLARABEL " + clarabel.__version__, "cvxpy": cp.__version__,
            "clarabelSettings": {camel(k): getattr(s, k) for k in keys},
            "solverOverrides": {camel(k): v for k, v in SOLVER_OPTS.items()}}


def main(argv=None) -> int:
    global SOLVER
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("gamma", help="gamma synthesis at one tau_1 and wind bound")
    g.add_argument("--problem", required=True)
    g.add_argument("--tau1", type=float, required=True)
    g.add_argument("--wind", type=float, required=True, help="wind bound f, N")
    g.add_argument("--gains", action="store_true", help="also print K_i and X (original units)")
    c = sub.add_parser("capacity", help="wind capacity at one tau_1")
    c.add_argument("--problem", required=True)
    c.add_argument("--tau1", type=float, required=True)
    c.add_argument("--column", choices=["wind", "jerk", "speed-change"], default="wind",
                   help="whose capacity (a curve channel's bound argument is then its normalisation)")
    c.add_argument("--wind", type=float, default=0.0, help="wind bound for a channel's capacity, N")
    for sp in (g, c):
        sp.add_argument("--jerk", type=float, default=0.0, help="lateral jerk bound, m/s^3 (curves)")
        sp.add_argument("--speed-change", type=float, default=0.0,
                        help="speed-change bound |dv_x/dt a_y|, m^2/s^4 (curves)")
    pr = sub.add_parser("problem", help="print the problem as this script reads it (defaults filled in)")
    pr.add_argument("--problem", required=True)
    vg = sub.add_parser("verify-gain-set", help="verify a dsas gain set's certificate with this model")
    vg.add_argument("--gain-set", required=True, help="the JSON of `dsas synth --json`")
    s = sub.add_parser("synth", help="whole tau_1 / wind-bound search")
    s.add_argument("--problem", required=True)
    for sp in (g, c, s):
        sp.add_argument("--solver", choices=sorted(SOLVERS), default="clarabel",
                        help="the conic solver (default: clarabel, as the Rust synthesis)")
        sp.add_argument("--solver-opt", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setting of the solver (e.g. tol_feas=1e-10 for Clarabel, "
                             "epsilonStar=1e-9 for SDPA); default: the solver's own defaults")
    a = ap.parse_args(argv)
    if a.cmd == "problem":
        json.dump(camel_keys(load_problem(a.problem)), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
        return 0
    if a.cmd == "verify-gain-set":
        out = run_verify_gain_set(a.gain_set)
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
        return 0 if out["verified"] else 1
    SOLVER = a.solver
    for kv in a.solver_opt:
        k, _, v = kv.partition("=")
        SOLVER_OPTS[k] = json.loads(v) if v not in ("True", "False") else v == "True"
        if SOLVER == "sdpa" and type(SOLVER_OPTS[k]) is int and k not in SDPA_INTEGER_OPTIONS:
            SOLVER_OPTS[k] = float(SOLVER_OPTS[k])  # sdpap ignores an int where it expects a float

    p = load_problem(a.problem)
    model = Model(p)
    code = 0
    if a.cmd == "gamma":
        out = run_gamma(model, a.tau1, a.wind, a.gains, a.jerk, a.speed_change)
    elif a.cmd == "capacity":
        out = run_capacity(model, a.tau1, a.jerk, a.speed_change, a.column, a.wind)
    else:
        out, code = run_synth(model, p)
    out.update(solver_settings())
    out["lmiMargin"] = model.eps
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return code


if __name__ == "__main__":
    sys.exit(main())
