//! The gain set: everything Theorem 1 produced for one [`Problem`], in the shape of the protobuf
//! `dsas.v1.GainSet` (serde names are its proto3 JSON names).

use serde::{Deserialize, Serialize};

use crate::params::Problem;
use crate::verify::Verification;

/// A dense matrix, row-major (`data[i * cols + j]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct Matrix {
    /// Number of rows.
    pub rows: u32,
    /// Number of columns.
    pub cols: u32,
    /// The entries, row after row.
    pub data: Vec<f64>,
}

impl Matrix {
    /// The `rows x cols` matrix with entries `f(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(f(i, j));
            }
        }
        Self {
            rows: rows as u32,
            cols: cols as u32,
            data,
        }
    }

    /// Entry `(i, j)`; panics outside the matrix.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.cols as usize + j]
    }
}

/// One vertex of the premise box (vertex order of the gains).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct Vertex {
    /// Its index `i` (0-based), the row of its gains `K_i`.
    pub index: u32,
    /// `v_x` at the vertex, m/s.
    pub speed_mps: f64,
    /// `1/v_x` at the vertex (a premise of its own in (12)), s/m.
    pub inverse_speed_s_per_m: f64,
    /// `mu` at the vertex.
    pub mu: f64,
}

/// One `tau_1` candidate tried.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct TauTrial {
    /// The candidate `tau_1` of (19).
    pub tau_1: f64,
    /// The largest admissible wind bound at this `tau_1`, N.
    pub wind_capacity_n: f64,
    /// The solver status of the capacity problem.
    pub capacity_status: String,
    /// 0 when the gamma problem was not solved for this candidate.
    pub gamma: f64,
    /// The solver status of the gamma problem (empty when not solved).
    pub gamma_status: String,
    /// Its solution passed [`crate::verify`].
    pub verified: bool,
    /// The largest admissible lateral jerk bound at this `tau_1` (0: channel not designed), m/s^3.
    #[serde(default)]
    pub jerk_capacity_mps3: f64,
    /// The largest admissible speed-change bound at this `tau_1` (0: channel not designed).
    #[serde(default)]
    pub speed_change_capacity: f64,
}

/// Solver statistics of the whole synthesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct SolverStats {
    /// The solver's name (`clarabel`).
    pub solver: String,
    /// Status of the winning gamma solve.
    pub status: String,
    /// Its iterations.
    pub iterations: u32,
    /// Its solve time, s.
    pub solve_seconds: f64,
    /// Its setup time, s.
    pub setup_seconds: f64,
    /// Wall time of the whole synthesis (every candidate, the verification), s.
    pub total_seconds: f64,
    /// Conic problems solved in all.
    pub problems_solved: u32,
    /// Every `tau_1` candidate tried, in order.
    pub trials: Vec<TauTrial>,
}

/// Every decision variable of Theorem 1 in original state coordinates; rows of the per-rule matrices are
/// rules `i` (or `j`) in vertex order. The disturbance is normalised by `windBoundN` (`R~ = 1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct CertificateData {
    /// `X = P^-1` (6 x 6).
    pub x: Matrix,
    /// `S_j` of (21), one per rule `j`.
    pub s: Vec<f64>,
    /// `V_i` (8 x 6), one row per rule `i`: `K_i = V_i X^-1` (22).
    pub v: Matrix,
    /// `W_i` (8 x 6) of (17) and (21) (ERRATA 1), one row per rule `i`.
    pub w: Matrix,
    /// `X21_j` (8 x 6) of (21), one row per rule `j`.
    pub x21: Matrix,
    /// `X22_j` of (21), one per rule `j`.
    pub x22: Vec<f64>,
    /// `X23_j` of (21), one per rule `j`.
    pub x23: Vec<f64>,
    /// `X31_j` (8 x 6) of (21), one row per rule `j`.
    pub x31: Matrix,
    /// `X32_j` of (21), one per rule `j`.
    pub x32: Vec<f64>,
    /// `X33_j` of (21), one per rule `j`.
    pub x33: Vec<f64>,
    /// `tau_2` of (19) (the wind's multiplier).
    pub tau2: f64,
    /// `tau_2,k` of the curve channels (jerk, then speed change, those designed).
    #[serde(default)]
    pub tau2_channels: Vec<f64>,
    /// `gamma` of (20).
    pub gamma: f64,
}

/// The premise box (23) as used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct PremiseRanges {
    /// Lowest speed, m/s.
    pub speed_min_mps: f64,
    /// Highest speed, m/s.
    pub speed_max_mps: f64,
    /// `1 / speed_max_mps`, s/m.
    pub inverse_speed_min: f64,
    /// `1 / speed_min_mps`, s/m.
    pub inverse_speed_max: f64,
    /// Lowest authority `mu`.
    pub mu_lo: f64,
    /// Highest authority `mu`.
    pub mu_hi: f64,
}

/// Everything Theorem 1 produced for one problem: the PDC gains, `P`, the guaranteed bounds, how they
/// were found and the certificate that lets them be checked again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct GainSet {
    /// Content address (hex SHA-256 of the canonical problem and the algorithm version); set by the store.
    pub id: String,
    /// The synthesis algorithm ([`crate::ALGORITHM_VERSION`]).
    pub algorithm_version: String,
    /// The complete, defaulted problem solved.
    pub problem: Problem,
    /// The premise box (23).
    pub premises: PremiseRanges,
    /// The 8 vertices, in the order of the gains' rows.
    pub vertices: Vec<Vertex>,
    /// `C` of the performance output `z = C x` (1 x 6).
    pub performance_output: Matrix,
    /// Rows `h_k` of the polyhedron (16) (4 x 6).
    pub constraint_rows: Matrix,
    /// `K_i` (8 x 6), original state units, vertex order.
    pub gains: Matrix,
    /// `P = X^-1` (6 x 6).
    pub lyapunov_p: Matrix,
    /// `gamma` of (20): the squared bound on `|z|`.
    pub gamma: f64,
    /// `sqrt(gamma)`: guaranteed bound on `|z|` from `x(0) = 0` under the wind bound.
    pub output_bound: f64,
    /// `tau_1` of (19), the candidate chosen.
    pub tau1: f64,
    /// `tau_2` of (19).
    pub tau2: f64,
    /// The wind bound the gains are guaranteed for, N.
    pub wind_bound_n: f64,
    /// `design` (set by the request) or `capacity` (95 % of the wind capacity).
    pub wind_bound_source: String,
    /// Largest admissible wind bound over the `tau_1` candidates, N.
    pub wind_capacity_n: f64,
    /// `a_max` of the design, m/s^2: the curvature the feedforward and the certificate cover is
    /// `|kappa| <= a_max / v_x^2`. 0 (also for gain sets older than `dsas-theorem1/3`): no feedforward.
    #[serde(default)]
    pub lateral_accel_max_mps2: f64,
    /// Feedforward budget `F = a_max max_v |t(v)/v^2|`, N m (docs/theorem1.md, "Budget").
    #[serde(default)]
    pub feedforward_budget_nm: f64,
    /// The feedback's share of the input bound in (17), `u_max - F / mu_hi`, N m.
    #[serde(default)]
    pub feedback_input_budget_nm: f64,
    /// The lateral jerk bound `|d a_y/dt|` the gains are guaranteed for, m/s^3 (0: channel not designed).
    #[serde(default)]
    pub lateral_jerk_bound_mps3: f64,
    /// `design` (set by the request) or `capacity` (a fraction of its capacity: docs/theorem1.md,
    /// "Bounds"); empty when the channel is not designed.
    #[serde(default)]
    pub lateral_jerk_bound_source: String,
    /// Largest admissible jerk bound at the chosen `tau_1`, with the channels the request sets at their
    /// bounds and the others at 0, m/s^3.
    #[serde(default)]
    pub lateral_jerk_capacity_mps3: f64,
    /// The bound of the speed-change channel `|dv_x/dt a_y|`, m^2/s^4 (0: channel not designed).
    #[serde(default)]
    pub speed_change_bound: f64,
    /// Largest admissible speed-change bound at the chosen `tau_1`, with the channels the request sets at
    /// their bounds and the others at 0.
    #[serde(default)]
    pub speed_change_capacity: f64,
    /// What the independent verification measured.
    pub verification: Verification,
    /// How the solver got there.
    pub solver: SolverStats,
    /// Every decision variable, to check the LMIs again.
    pub certificate: CertificateData,
}
