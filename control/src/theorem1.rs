//! Theorem 1, conditions (17)-(21) with the ERRATA corrections, as one Clarabel conic problem, and the
//! exact wind-capacity problem of ERRATA "Feasibility". The full formulation is in docs/theorem1.md.

use nalgebra::{DMatrix, Matrix6, RowVector6, Vector6};

use crate::error::ControlError;
use crate::lmi::{default_settings, Affine, AffineMatrix, ConicBuilder, ConicSolution};
use crate::polytope::{Vertices, R};

/// What the conic problem minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// `gamma` of (20), with (17)-(21) at the instance's wind bound.
    Gamma,
    /// The wind capacity: `sigma` (stored in the `tau_2` slot) with (19) and (20) dropped.
    WindCapacity,
}

/// One instance of Theorem 1: the data every LMI is built from, in original coordinates.
#[derive(Debug, Clone)]
pub struct Instance {
    pub vertices: Vertices,
    /// `B_w` of (2), per newton.
    pub b_w: Vector6<f64>,
    /// Performance output `C` (z = C x).
    pub c: RowVector6<f64>,
    /// Rows `h_k` of the polyhedron (16).
    pub h: Vec<RowVector6<f64>>,
    /// Diagonal state scaling `d`, `x = diag(d) x^`.
    pub d: [f64; 6],
    pub u_max: f64,
    pub tau_1: f64,
    /// Disturbance level `rho` of (14), (19).
    pub rho: f64,
    /// LMI margin in scaled coordinates.
    pub margin: f64,
    /// The wind normalisation `f` (N): the design bound for [`Objective::Gamma`], `f_ref` for capacity.
    pub wind_n: f64,
    pub objective: Objective,
}

/// The decision variables of Theorem 1 in original state coordinates (disturbance normalised by the
/// instance's `wind_n`, so `R~ = 1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    pub x: Matrix6<f64>,
    pub s: [f64; R],
    pub v: [RowVector6<f64>; R],
    pub w: [RowVector6<f64>; R],
    pub x21: [RowVector6<f64>; R],
    pub x22: [f64; R],
    pub x23: [f64; R],
    pub x31: [RowVector6<f64>; R],
    pub x32: [f64; R],
    pub x33: [f64; R],
    /// `tau_2` (for [`Objective::WindCapacity`]: `sigma`).
    pub tau_2: f64,
    /// `gamma` (absent for [`Objective::WindCapacity`]).
    pub gamma: Option<f64>,
}

/// Variable offsets of the conic problem.
#[derive(Debug, Clone, Copy)]
struct Layout {
    x: usize,
    per_j: usize,
    per_i: usize,
    tau_2: usize,
    gamma: usize,
    n: usize,
}

const PER_J: usize = 17; // S, X21 (6), X22, X23, X31 (6), X32, X33
const PER_I: usize = 12; // V (6), W (6)

impl Layout {
    fn new(objective: Objective) -> Self {
        let per_j = 21;
        let per_i = per_j + R * PER_J;
        let tau_2 = per_i + R * PER_I;
        let gamma = tau_2 + 1;
        let n = if objective == Objective::Gamma {
            gamma + 1
        } else {
            gamma
        };
        Self {
            x: 0,
            per_j,
            per_i,
            tau_2,
            gamma,
            n,
        }
    }
    fn s(&self, j: usize) -> usize {
        self.per_j + j * PER_J
    }
    fn x21(&self, j: usize) -> usize {
        self.s(j) + 1
    }
    fn x22(&self, j: usize) -> usize {
        self.s(j) + 7
    }
    fn x23(&self, j: usize) -> usize {
        self.s(j) + 8
    }
    fn x31(&self, j: usize) -> usize {
        self.s(j) + 9
    }
    fn x32(&self, j: usize) -> usize {
        self.s(j) + 15
    }
    fn x33(&self, j: usize) -> usize {
        self.s(j) + 16
    }
    fn v(&self, i: usize) -> usize {
        self.per_i + i * PER_I
    }
    fn w(&self, i: usize) -> usize {
        self.v(i) + 6
    }
}

fn dm6(m: &Matrix6<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(6, 6, |i, j| m[(i, j)])
}
fn col(v: &Vector6<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(6, 1, |i, _| v[i])
}
fn row(v: &RowVector6<f64>) -> DMatrix<f64> {
    DMatrix::from_fn(1, 6, |_, j| v[j])
}
fn scalar(k: usize) -> AffineMatrix {
    AffineMatrix::variable(1, 1, k)
}
fn cst(c: f64) -> AffineMatrix {
    AffineMatrix::constant(&DMatrix::from_element(1, 1, c))
}

/// The scaled data `A^_i = D^-1 A_i D`, `B^_i = D^-1 B_i`, `B^_w = D^-1 B_w f`, `C^ = C D`, `h^ = h D`.
struct Scaled {
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    b_w: DMatrix<f64>,
    c: DMatrix<f64>,
    h: Vec<DMatrix<f64>>,
}

impl Scaled {
    fn new(inst: &Instance) -> Self {
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&inst.d));
        let di = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            6,
            inst.d.iter().map(|x| 1.0 / x),
        ));
        Self {
            a: inst.vertices.a.iter().map(|a| &di * dm6(a) * &d).collect(),
            b: inst.vertices.b_u.iter().map(|b| &di * col(b)).collect(),
            b_w: &di * col(&inst.b_w) * inst.wind_n,
            c: row(&inst.c) * &d,
            h: inst.h.iter().map(|h| row(h) * &d).collect(),
        }
    }
}

/// `Psi_ij = He(M_ij)` of (21), ERRATA 1 and 4, in scaled coordinates.
fn psi(l: &Layout, sc: &Scaled, tau_1: f64, x: &AffineMatrix, i: usize, j: usize) -> AffineMatrix {
    let (bi, bw) = (&sc.b[i], &sc.b_w);
    let z16 = AffineMatrix::zeros(1, 6);
    let z11 = AffineMatrix::zeros(1, 1);
    let x21 = AffineMatrix::variable(1, 6, l.x21(j));
    let x31 = AffineMatrix::variable(1, 6, l.x31(j));
    let (x22, x23, x32, x33) = (
        scalar(l.x22(j)),
        scalar(l.x23(j)),
        scalar(l.x32(j)),
        scalar(l.x33(j)),
    );
    let s_j = scalar(l.s(j));
    let v_i = AffineMatrix::variable(1, 6, l.v(i));
    let w_i = AffineMatrix::variable(1, 6, l.w(i));
    let m11 = x
        .left_mul(&sc.a[i])
        .add(&x31.left_mul(bi))
        .add(&x.scale(tau_1 / 2.0));
    let m = AffineMatrix::blocks(&[
        vec![
            m11,
            x32.left_mul(bi),
            x33.left_mul(bi),
            s_j.left_mul(bi).scale(-1.0),
            AffineMatrix::constant(bw),
        ],
        vec![
            x.left_mul(&sc.c).sub(&x21),
            x22.scale(-1.0),
            x23.scale(-1.0),
            z11.clone(),
            z11.clone(),
        ],
        vec![
            v_i.sub(&x31),
            x32.scale(-1.0),
            x33.scale(-1.0),
            z11.clone(),
            z11.clone(),
        ],
        vec![w_i, z11.clone(), z11.clone(), s_j.scale(-1.0), z11.clone()],
        vec![
            z16,
            z11.clone(),
            z11.clone(),
            z11.clone(),
            scalar(l.tau_2).scale(-0.5),
        ],
    ]);
    m.he()
}

/// Build the conic problem of `inst`; returns it with its objective vector.
fn build(inst: &Instance) -> (ConicBuilder, Vec<f64>, Layout) {
    let l = Layout::new(inst.objective);
    let sc = Scaled::new(inst);
    let eps = inst.margin;
    let mut cb = ConicBuilder::new(l.n);
    let x = AffineMatrix::symmetric_variable(6, l.x);

    cb.psd(x.add_identity(-eps));
    for j in 0..R {
        cb.nonneg(Affine {
            constant: -eps,
            terms: vec![(l.s(j), 1.0)],
        });
    }
    cb.nonneg(Affine {
        constant: -eps,
        terms: vec![(l.tau_2, 1.0)],
    });

    // (17): [X, (V_i - W_i)^T; V_i - W_i, u_max^2] >= eps I
    for i in 0..R {
        let vw = AffineMatrix::variable(1, 6, l.v(i)).sub(&AffineMatrix::variable(1, 6, l.w(i)));
        let m = AffineMatrix::blocks(&[
            vec![x.clone(), vw.transpose()],
            vec![vw, cst(inst.u_max * inst.u_max)],
        ]);
        cb.psd(m.add_identity(-eps));
    }
    // (18): [X, X h^T; h X, 1] >= eps I
    for h in &sc.h {
        let xh = x.right_mul(&h.transpose());
        let m =
            AffineMatrix::blocks(&[vec![x.clone(), xh.clone()], vec![xh.transpose(), cst(1.0)]]);
        cb.psd(m.add_identity(-eps));
    }
    if inst.objective == Objective::Gamma {
        // (19): tau_1 - rho tau_2 >= eps
        cb.nonneg(Affine {
            constant: inst.tau_1 - eps,
            terms: vec![(l.tau_2, -inst.rho)],
        });
        cb.nonneg(Affine {
            constant: -eps,
            terms: vec![(l.gamma, 1.0)],
        });
        // (20): [X, X C^T; C X, gamma] >= eps I (C_i = C for every rule: one LMI)
        let xc = x.right_mul(&sc.c.transpose());
        let m = AffineMatrix::blocks(&[
            vec![x.clone(), xc.clone()],
            vec![xc.transpose(), scalar(l.gamma)],
        ]);
        cb.psd(m.add_identity(-eps));
    }
    // (21)
    let psis: Vec<Vec<AffineMatrix>> = (0..R)
        .map(|i| (0..R).map(|j| psi(&l, &sc, inst.tau_1, &x, i, j)).collect())
        .collect();
    let k = 2.0 / (R as f64 - 1.0);
    #[allow(clippy::needless_range_loop)] // Psi_ii, Psi_ij and Psi_ji: both indices are needed
    for i in 0..R {
        cb.psd(psis[i][i].scale(-1.0).add_identity(-eps));
        for j in 0..R {
            if i != j {
                let m = psis[i][i].scale(k).add(&psis[i][j]).add(&psis[j][i]);
                cb.psd(m.scale(-1.0).add_identity(-eps));
            }
        }
    }
    let mut q = vec![0.0; l.n];
    match inst.objective {
        Objective::Gamma => q[l.gamma] = 1.0,
        Objective::WindCapacity => q[l.tau_2] = 1.0,
    }
    (cb, q, l)
}

/// Result of solving one instance.
#[derive(Debug, Clone)]
pub struct Solved {
    pub solution: ConicSolution,
    /// Present when Clarabel reports `Solved` or `AlmostSolved`.
    pub certificate: Option<Certificate>,
    /// Seconds spent building the conic data.
    pub setup_seconds: f64,
}

/// Solve `inst` with Clarabel and map the solution back to original coordinates.
pub fn solve(inst: &Instance) -> Result<Solved, ControlError> {
    let t0 = std::time::Instant::now();
    let (cb, q, l) = build(inst);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let solution = cb.minimise(&q, default_settings())?;
    let certificate = solution.solved().then(|| unscale(inst, &l, &solution.x));
    Ok(Solved {
        solution,
        certificate,
        setup_seconds,
    })
}

fn unscale(inst: &Instance, l: &Layout, x: &[f64]) -> Certificate {
    let d = Matrix6::from_diagonal(&Vector6::from_column_slice(&inst.d));
    let xs = AffineMatrix::symmetric_variable(6, l.x).eval(x);
    let x_hat = Matrix6::from_fn(|i, j| xs[(i, j)]);
    let rowv = |k: usize| RowVector6::from_fn(|_, c| x[k + c]) * d;
    Certificate {
        x: d * x_hat * d,
        s: std::array::from_fn(|j| x[l.s(j)]),
        v: std::array::from_fn(|i| rowv(l.v(i))),
        w: std::array::from_fn(|i| rowv(l.w(i))),
        x21: std::array::from_fn(|j| rowv(l.x21(j))),
        x22: std::array::from_fn(|j| x[l.x22(j)]),
        x23: std::array::from_fn(|j| x[l.x23(j)]),
        x31: std::array::from_fn(|j| rowv(l.x31(j))),
        x32: std::array::from_fn(|j| x[l.x32(j)]),
        x33: std::array::from_fn(|j| x[l.x33(j)]),
        tau_2: x[l.tau_2],
        gamma: (inst.objective == Objective::Gamma).then(|| x[l.gamma]),
    }
}

/// Gains (22) `K_i = V_i X^-1` and `P = X^-1`, computed through the scaled `X^` (better conditioned):
/// `K_i = V^_i X^^-1 D^-1`, `P = D^-1 X^^-1 D^-1`.
pub fn gains(
    cert: &Certificate,
    d: &[f64; 6],
) -> Result<([RowVector6<f64>; R], Matrix6<f64>), ControlError> {
    let di = Matrix6::from_diagonal(&Vector6::from_iterator(d.iter().map(|x| 1.0 / x)));
    let x_hat = di * cert.x * di;
    let chol = x_hat
        .cholesky()
        .ok_or_else(|| ControlError::VerificationFailed("X is not positive definite".into()))?;
    let x_hat_inv = chol.inverse();
    let p = di * x_hat_inv * di;
    let k = std::array::from_fn(|i| cert.v[i] * di * x_hat_inv * di);
    Ok((k, p))
}
