//! The gain set: everything Theorem 1 produced for one [`Problem`], in the shape of the protobuf
//! `dsas.v1.GainSet` (serde names are its proto3 JSON names).

use serde::{Deserialize, Serialize};

use crate::params::Problem;
use crate::verify::Verification;

/// A dense matrix, row-major (`data[i * cols + j]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct Matrix {
    pub rows: u32,
    pub cols: u32,
    pub data: Vec<f64>,
}

impl Matrix {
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

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.cols as usize + j]
    }
}

/// One vertex of the premise box (vertex order of the gains).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct Vertex {
    pub index: u32,
    pub speed_mps: f64,
    pub inverse_speed_s_per_m: f64,
    pub mu: f64,
}

/// One `tau_1` candidate tried.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct TauTrial {
    pub tau_1: f64,
    pub wind_capacity_n: f64,
    pub capacity_status: String,
    /// 0 when the gamma problem was not solved for this candidate.
    pub gamma: f64,
    pub gamma_status: String,
    pub verified: bool,
}

/// Solver statistics of the whole synthesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct SolverStats {
    pub solver: String,
    /// Status of the winning gamma solve.
    pub status: String,
    pub iterations: u32,
    pub solve_seconds: f64,
    pub setup_seconds: f64,
    pub total_seconds: f64,
    pub problems_solved: u32,
    pub trials: Vec<TauTrial>,
}

/// Every decision variable of Theorem 1 in original state coordinates; rows of the per-rule matrices are
/// rules `i` (or `j`) in vertex order. The disturbance is normalised by `windBoundN` (`R~ = 1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct CertificateData {
    pub x: Matrix,
    pub s: Vec<f64>,
    pub v: Matrix,
    pub w: Matrix,
    pub x21: Matrix,
    pub x22: Vec<f64>,
    pub x23: Vec<f64>,
    pub x31: Matrix,
    pub x32: Vec<f64>,
    pub x33: Vec<f64>,
    pub tau2: f64,
    pub gamma: f64,
}

/// The premise box (23) as used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct PremiseRanges {
    pub speed_min_mps: f64,
    pub speed_max_mps: f64,
    pub inverse_speed_min: f64,
    pub inverse_speed_max: f64,
    pub mu_lo: f64,
    pub mu_hi: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct GainSet {
    /// Content address (hex SHA-256 of the canonical problem and the algorithm version); set by the store.
    pub id: String,
    pub algorithm_version: String,
    /// The complete, defaulted problem solved.
    pub problem: Problem,
    pub premises: PremiseRanges,
    pub vertices: Vec<Vertex>,
    /// `C` of the performance output `z = C x` (1 x 6).
    pub performance_output: Matrix,
    /// Rows `h_k` of the polyhedron (16) (4 x 6).
    pub constraint_rows: Matrix,
    /// `K_i` (8 x 6), original state units, vertex order.
    pub gains: Matrix,
    /// `P = X^-1` (6 x 6).
    pub lyapunov_p: Matrix,
    pub gamma: f64,
    /// `sqrt(gamma)`: guaranteed bound on `|z|` from `x(0) = 0` under the wind bound.
    pub output_bound: f64,
    pub tau1: f64,
    pub tau2: f64,
    /// The wind bound the gains are guaranteed for, N.
    pub wind_bound_n: f64,
    /// `design` (set by the request) or `capacity` (95 % of the wind capacity).
    pub wind_bound_source: String,
    /// Largest admissible wind bound over the `tau_1` candidates, N.
    pub wind_capacity_n: f64,
    pub verification: Verification,
    pub solver: SolverStats,
    pub certificate: CertificateData,
}
