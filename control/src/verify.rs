//! Independent verification of a Theorem 1 solution: every LMI (17)-(21) re-assembled in f64 from the
//! certificate in original coordinates (plain dense algebra, not the expression builder the solver was fed),
//! its extreme eigenvalue checked against half the design margin after the congruence `diag(D^-1, I)`; the
//! ellipsoid `E(P)` inside the polyhedron (16); the frozen closed loop Hurwitz on a dense grid.

use nalgebra::{DMatrix, Matrix6, RowVector6};
use serde::{Deserialize, Serialize};

use crate::closed_loop::a_v_matrix;
use crate::params::{DriverParams, VehicleParams};
use crate::polytope::R;
use crate::theorem1::{Certificate, Instance, Objective};
use crate::vehicle::b_vector;

/// Speeds of the frozen-loop check's grid.
pub const GRID_SPEEDS: usize = 33;
/// Authorities `mu` of that grid.
pub const GRID_MUS: usize = 16;

/// What the verification measured (margins in scaled coordinates; positive is good).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct Verification {
    /// The margin the LMIs were imposed with; each check below must clear half of it.
    pub lmi_margin: f64,
    /// `lambda_min(X^)`.
    pub x_min_eigenvalue: f64,
    /// `min_i lambda_min` of (17) minus nothing: must be `>= lmi_margin / 2`.
    pub input_bound_17: f64,
    /// `min_k lambda_min` of (18).
    pub polyhedron_18: f64,
    /// `tau_1 - rho tau_2` (19).
    pub decay_19: f64,
    /// `lambda_min` of (20).
    pub output_20: f64,
    /// `min -lambda_max` over the 64 LMIs of (21).
    pub psi_21: f64,
    /// `max_k h_k^T X h_k` (must be <= 1: `E(P)` inside (16)).
    pub max_h_x_h: f64,
    /// Largest real part of the eigenvalues of `A_v + B_u K` over the grid (must be < 0).
    pub closed_loop_max_real_eigenvalue: f64,
    /// Points of the frozen-loop grid.
    pub grid_points: u32,
    /// Every check passed.
    pub passed: bool,
    /// Empty when passed; otherwise which checks failed.
    pub failures: Vec<String>,
}

fn lambda_min(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues().min()
}

fn blockdiag_scale(m: &DMatrix<f64>, d: &[f64; 6]) -> DMatrix<f64> {
    let n = m.nrows();
    let t = DMatrix::from_fn(n, n, |i, j| {
        if i != j {
            0.0
        } else if i < 6 {
            1.0 / d[i]
        } else {
            1.0
        }
    });
    &t * m * &t
}

fn dm<const C: usize, const RR: usize>(m: &nalgebra::SMatrix<f64, RR, C>) -> DMatrix<f64> {
    DMatrix::from_fn(RR, C, |i, j| m[(i, j)])
}

fn sym2(a: &DMatrix<f64>, b: &DMatrix<f64>, c: f64) -> DMatrix<f64> {
    // [a, b; b^T, c]
    let n = a.nrows();
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(a);
    m.view_mut((0, n), (n, 1)).copy_from(b);
    m.view_mut((n, 0), (1, n)).copy_from(&b.transpose());
    m[(n, n)] = c;
    m
}

/// `Psi_ij` of (21) in original coordinates, 10 x 10.
pub fn psi_numeric(inst: &Instance, cert: &Certificate, i: usize, j: usize) -> DMatrix<f64> {
    let x = dm(&cert.x);
    let a = dm(&inst.vertices.a[i]);
    let b = dm(&inst.vertices.b_u[i]);
    let bw = dm(&(inst.b_w * inst.wind_n));
    let c = dm(&inst.c);
    let mut m = DMatrix::zeros(10, 10);
    let m11 = &a * &x + &b * dm(&cert.x31[j]) + &x * (inst.tau_1 / 2.0);
    m.view_mut((0, 0), (6, 6)).copy_from(&m11);
    m.view_mut((0, 6), (6, 1)).copy_from(&(&b * cert.x32[j]));
    m.view_mut((0, 7), (6, 1)).copy_from(&(&b * cert.x33[j]));
    m.view_mut((0, 8), (6, 1)).copy_from(&(&b * -cert.s[j]));
    m.view_mut((0, 9), (6, 1)).copy_from(&bw);
    m.view_mut((6, 0), (1, 6))
        .copy_from(&(&c * &x - dm(&cert.x21[j])));
    m[(6, 6)] = -cert.x22[j];
    m[(6, 7)] = -cert.x23[j];
    m.view_mut((7, 0), (1, 6))
        .copy_from(&dm(&(cert.v[i] - cert.x31[j])));
    m[(7, 6)] = -cert.x32[j];
    m[(7, 7)] = -cert.x33[j];
    m.view_mut((8, 0), (1, 6)).copy_from(&dm(&cert.w[i]));
    m[(8, 8)] = -cert.s[j];
    m[(9, 9)] = -cert.tau_2 / 2.0;
    &m + m.transpose()
}

/// `K(v_x, mu) = sum eta_i K_i`.
pub fn blended_gain(
    inst: &Instance,
    k: &[RowVector6<f64>; R],
    v_x: f64,
    mu: f64,
) -> RowVector6<f64> {
    let eta = inst.vertices.premises.memberships(v_x, mu);
    (0..R).map(|i| k[i] * eta[i]).sum()
}

/// Verify `cert` (and the gains derived from it) for `inst`.
pub fn verify(
    inst: &Instance,
    vehicle: &VehicleParams,
    driver: &DriverParams,
    cert: &Certificate,
    k: &[RowVector6<f64>; R],
) -> Verification {
    let d = &inst.d;
    let eps = inst.margin;
    let half = eps / 2.0;
    let x = dm(&cert.x);
    let mut v = Verification {
        lmi_margin: eps,
        ..Default::default()
    };
    let mut fail = Vec::new();

    v.x_min_eigenvalue = lambda_min(&blockdiag_scale(&x, d));
    if v.x_min_eigenvalue < half {
        fail.push(format!(
            "X: lambda_min {:.3e} < {half:.1e}",
            v.x_min_eigenvalue
        ));
    }
    if let Some(&s) = cert.s.iter().find(|&&s| s < half) {
        fail.push(format!("S_j = {s:.3e} not positive"));
    }
    if cert.tau_2 < half {
        fail.push(format!("tau_2 = {:.3e} not positive", cert.tau_2));
    }

    v.input_bound_17 = (0..R)
        .map(|i| {
            let vw = dm(&(cert.v[i] - cert.w[i])).transpose();
            lambda_min(&blockdiag_scale(&sym2(&x, &vw, inst.u_max * inst.u_max), d))
        })
        .fold(f64::INFINITY, f64::min);
    if v.input_bound_17 < half {
        fail.push(format!("(17): lambda_min {:.3e}", v.input_bound_17));
    }

    v.polyhedron_18 = f64::INFINITY;
    v.max_h_x_h = f64::NEG_INFINITY;
    for h in &inst.h {
        let xh = &x * dm(h).transpose();
        v.polyhedron_18 = v
            .polyhedron_18
            .min(lambda_min(&blockdiag_scale(&sym2(&x, &xh, 1.0), d)));
        v.max_h_x_h = v.max_h_x_h.max((h * cert.x * h.transpose())[(0, 0)]);
    }
    if v.polyhedron_18 < half {
        fail.push(format!("(18): lambda_min {:.3e}", v.polyhedron_18));
    }
    if v.max_h_x_h > 1.0 {
        fail.push(format!(
            "E(P) leaves the polyhedron: max h'Xh = {:.6}",
            v.max_h_x_h
        ));
    }

    // (19) belongs to the capacity problem too (docs/theorem1.md, "Wind capacity"); (20) only to gamma.
    v.decay_19 = inst.tau_1 - inst.rho * cert.tau_2;
    if v.decay_19 < half {
        fail.push(format!("(19): tau_1 - rho tau_2 = {:.3e}", v.decay_19));
    }
    if inst.objective == Objective::Gamma {
        let gamma = cert.gamma.unwrap_or(f64::NAN);
        let xc = &x * dm(&inst.c).transpose();
        v.output_20 = lambda_min(&blockdiag_scale(&sym2(&x, &xc, gamma), d));
        if v.output_20.is_nan() || v.output_20 < half {
            fail.push(format!("(20): lambda_min {:.3e}", v.output_20));
        }
    }

    let kk = 2.0 / (R as f64 - 1.0);
    let psis: Vec<Vec<DMatrix<f64>>> = (0..R)
        .map(|i| {
            (0..R)
                .map(|j| blockdiag_scale(&psi_numeric(inst, cert, i, j), d))
                .collect()
        })
        .collect();
    v.psi_21 = f64::INFINITY;
    #[allow(clippy::needless_range_loop)] // Psi_ii, Psi_ij and Psi_ji: both indices are needed
    for i in 0..R {
        v.psi_21 = v.psi_21.min(lambda_min(&(-&psis[i][i])));
        for j in (0..R).filter(|&j| j != i) {
            let m = &psis[i][i] * kk + &psis[i][j] + &psis[j][i];
            v.psi_21 = v.psi_21.min(lambda_min(&(-m)));
        }
    }
    if v.psi_21 < half {
        fail.push(format!("(21): -lambda_max {:.3e}", v.psi_21));
    }

    let pr = inst.vertices.premises;
    let b = b_vector(vehicle);
    v.closed_loop_max_real_eigenvalue = f64::NEG_INFINITY;
    for kv in 0..GRID_SPEEDS {
        let v_x = pr.v_lo + (pr.v_hi - pr.v_lo) * kv as f64 / (GRID_SPEEDS - 1) as f64;
        let a_v = a_v_matrix(vehicle, driver, v_x);
        for km in 0..GRID_MUS {
            let mu = pr.mu_lo + (pr.mu_hi - pr.mu_lo) * km as f64 / (GRID_MUS - 1) as f64;
            let a_cl: Matrix6<f64> = a_v + (b * mu) * blended_gain(inst, k, v_x, mu);
            let re = a_cl
                .complex_eigenvalues()
                .iter()
                .map(|l| l.re)
                .fold(f64::NEG_INFINITY, f64::max);
            v.closed_loop_max_real_eigenvalue = v.closed_loop_max_real_eigenvalue.max(re);
            v.grid_points += 1;
        }
    }
    if v.closed_loop_max_real_eigenvalue.is_nan() || v.closed_loop_max_real_eigenvalue >= 0.0 {
        fail.push(format!(
            "frozen closed loop not Hurwitz: max Re = {:.3e}",
            v.closed_loop_max_real_eigenvalue
        ));
    }
    v.passed = fail.is_empty();
    v.failures = fail;
    v
}
