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
    /// `tau_1 - rho sum_k tau_2,k` (19).
    pub decay_19: f64,
    /// `lambda_min` of (20).
    pub output_20: f64,
    /// `min -lambda_max` over the 64 LMIs of (21) (times the vertices of the speed triangle).
    pub psi_21: f64,
    /// `max_k h_k^T X h_k` (must be <= 1: `E(P)` inside (16)).
    pub max_h_x_h: f64,
    /// `max_i |K_i X - V_i| / max_i |V_i|`: the gains given against (22), `K_i = V_i X^-1` recomputed by
    /// an LU factorisation of `X` (not the Cholesky of the synthesis); must be <= 1e-6.
    #[serde(default)]
    pub gain_consistency_22: f64,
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

/// `Psi_ij` of (21) in original coordinates at vertex `t` of the speed triangle, `(9 + n_w) x (9 + n_w)`
/// with `n_w` = [`Instance::n_columns`] (10 x 10 without curve channels): the w block holds one column
/// per channel and `-diag(tau_2,k) / 2` in `M_ij` (the box S-procedure).
pub fn psi_numeric(
    inst: &Instance,
    cert: &Certificate,
    i: usize,
    j: usize,
    t: usize,
) -> DMatrix<f64> {
    let x = dm(&cert.x);
    let a = dm(&inst.vertices.a[i]);
    let b = dm(&inst.vertices.b_u[i]);
    let c = dm(&inst.c);
    let n_w = inst.n_columns();
    let mut m = DMatrix::zeros(9 + n_w, 9 + n_w);
    let m11 = &a * &x + &b * dm(&cert.x31[j]) + &x * (inst.tau_1 / 2.0);
    m.view_mut((0, 0), (6, 6)).copy_from(&m11);
    m.view_mut((0, 6), (6, 1)).copy_from(&(&b * cert.x32[j]));
    m.view_mut((0, 7), (6, 1)).copy_from(&(&b * cert.x33[j]));
    m.view_mut((0, 8), (6, 1)).copy_from(&(&b * -cert.s[j]));
    for k in 0..n_w {
        m.view_mut((0, 9 + k), (6, 1))
            .copy_from(&dm(&inst.column(k, t, i)));
    }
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
    for (k, tau) in cert.tau_2_channels.iter().enumerate() {
        m[(10 + k, 10 + k)] = -tau / 2.0;
    }
    &m + m.transpose()
}

/// Relative tolerance of the (22) check.
pub const GAIN_TOLERANCE: f64 = 1e-6;

/// `max_i |K_i - V_i X^-1| / max_i |V_i X^-1|` with `V_i X^-1` solved from `X^T K^T = V^T` by LU.
fn gain_consistency(x: &Matrix6<f64>, v: &[RowVector6<f64>; R], k: &[RowVector6<f64>; R]) -> f64 {
    let lu = x.transpose().lu();
    let (mut err, mut size) = (0.0_f64, 0.0_f64);
    for (vi, ki_given) in v.iter().zip(k) {
        let Some(ki) = lu.solve(&vi.transpose()) else {
            return f64::INFINITY;
        };
        err = err.max((ki - ki_given.transpose()).abs().max());
        size = size.max(ki.abs().max());
    }
    if size > 0.0 {
        err / size
    } else {
        err
    }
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
    if cert.tau_2_channels.len() != inst.channels.len() {
        fail.push(format!(
            "{} channel multipliers for {} channels",
            cert.tau_2_channels.len(),
            inst.channels.len()
        ));
    }
    if let Some(&t) = cert
        .tau_2_channels
        .iter()
        .find(|&&t| t.is_nan() || t < half)
    {
        fail.push(format!("tau_2,k = {t:.3e} not positive"));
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
    v.decay_19 = inst.tau_1 - inst.rho * (cert.tau_2 + cert.tau_2_channels.iter().sum::<f64>());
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
    v.psi_21 = f64::INFINITY;
    if cert.tau_2_channels.len() == inst.channels.len() {
        for t in 0..inst.n_triangle() {
            let psis: Vec<Vec<DMatrix<f64>>> = (0..R)
                .map(|i| {
                    (0..R)
                        .map(|j| blockdiag_scale(&psi_numeric(inst, cert, i, j, t), d))
                        .collect()
                })
                .collect();
            #[allow(clippy::needless_range_loop)]
            // Psi_ii, Psi_ij and Psi_ji: both indices are needed
            for i in 0..R {
                v.psi_21 = v.psi_21.min(lambda_min(&(-&psis[i][i])));
                for j in (0..R).filter(|&j| j != i) {
                    let m = &psis[i][i] * kk + &psis[i][j] + &psis[j][i];
                    v.psi_21 = v.psi_21.min(lambda_min(&(-m)));
                }
            }
        }
    }
    if v.psi_21 < half {
        fail.push(format!("(21): -lambda_max {:.3e}", v.psi_21));
    }

    v.gain_consistency_22 = gain_consistency(&cert.x, &cert.v, k);
    if v.gain_consistency_22.is_nan() || v.gain_consistency_22 > GAIN_TOLERANCE {
        fail.push(format!(
            "(22): K_i = V_i X^-1 off by {:.3e} (relative)",
            v.gain_consistency_22
        ));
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

/// Re-verify a gain set from its own data: the instance rebuilt from its problem at its `tau_1` and
/// disturbance bounds, its certificate and its gains `K_i` (those the Step law uses) through [`verify`];
/// besides, the `P` it serves (the Step's `x'Px`) must be the inverse of the certificate's `X` (16)
/// (`|P X - I|` at most [`P_INVERSE_TOLERANCE`] entrywise), its `gamma` the certificate's and its
/// `output_bound` `sqrt(gamma)`.
/// What the server runs before it caches a gain set it did not synthesise itself.
pub fn verify_gain_set(g: &crate::GainSet) -> Result<Verification, crate::ControlError> {
    use crate::gainset::Matrix;
    use crate::synthesis::{instance, Bounds};
    let bad = |what: &str| crate::ControlError::VerificationFailed(format!("gain set: {what}"));
    let shape = |m: &Matrix, r: usize, c: usize, what: &str| {
        if m.rows as usize == r && m.cols as usize == c && m.data.len() == r * c {
            Ok(())
        } else {
            Err(bad(&format!(
                "{what} is {}x{}, not {r}x{c}",
                m.rows, m.cols
            )))
        }
    };
    let c = &g.certificate;
    shape(&c.x, 6, 6, "certificate.x")?;
    for (m, w) in [
        (&c.v, "certificate.v"),
        (&c.w, "certificate.w"),
        (&c.x21, "certificate.x21"),
        (&c.x31, "certificate.x31"),
        (&g.gains, "gains"),
    ] {
        shape(m, R, 6, w)?;
    }
    for (v, w) in [
        (&c.s, "certificate.s"),
        (&c.x22, "certificate.x22"),
        (&c.x23, "certificate.x23"),
        (&c.x32, "certificate.x32"),
        (&c.x33, "certificate.x33"),
    ] {
        if v.len() != R {
            return Err(bad(&format!("{w} has {} entries, not {R}", v.len())));
        }
    }
    let rows = |m: &Matrix| -> [RowVector6<f64>; R] {
        std::array::from_fn(|i| RowVector6::from_fn(|_, j| m.get(i, j)))
    };
    let arr = |v: &[f64]| -> [f64; R] { std::array::from_fn(|i| v[i]) };
    let cert = Certificate {
        x: Matrix6::from_fn(|i, j| c.x.get(i, j)),
        s: arr(&c.s),
        v: rows(&c.v),
        w: rows(&c.w),
        x21: rows(&c.x21),
        x22: arr(&c.x22),
        x23: arr(&c.x23),
        x31: rows(&c.x31),
        x32: arr(&c.x32),
        x33: arr(&c.x33),
        tau_2: c.tau2,
        tau_2_channels: c.tau2_channels.clone(),
        gamma: Some(c.gamma),
    };
    shape(&g.lyapunov_p, 6, 6, "lyapunov_p")?;
    let inst = instance(&g.problem, g.tau1, &Bounds::of(g), Objective::Gamma);
    let mut v = verify(
        &inst,
        &g.problem.vehicle,
        &g.problem.driver,
        &cert,
        &rows(&g.gains),
    );
    let p = Matrix6::from_fn(|i, j| g.lyapunov_p.get(i, j));
    // amax ignores NaN: a non-finite P fails on its own.
    let off = (p * cert.x - Matrix6::identity()).amax();
    if !p.iter().all(|e| e.is_finite()) || off > P_INVERSE_TOLERANCE {
        v.failures.push(format!(
            "(16): |P X - I| = {off:.3e} > {P_INVERSE_TOLERANCE:.0e}"
        ));
    }
    if g.gamma.to_bits() != c.gamma.to_bits() {
        v.failures.push(format!(
            "gamma {:e} is not the certificate's {:e}",
            g.gamma, c.gamma
        ));
    }
    if g.output_bound.to_bits() != g.gamma.sqrt().to_bits() {
        v.failures.push(format!(
            "output_bound {:e} is not sqrt(gamma) {:e}",
            g.output_bound,
            g.gamma.sqrt()
        ));
    }
    v.passed = v.failures.is_empty();
    Ok(v)
}

/// How far `P X` of a gain set may be from the identity, entrywise: P = X^-1 in f64 is exact to about
/// `cond(X)` x 1e-16, i.e. 1e-11 for the designs here.
pub const P_INVERSE_TOLERANCE: f64 = 1e-6;
