//! Theorem 1, conditions (17)-(21) with the ERRATA corrections, as one Clarabel conic problem, and the
//! exact wind-capacity problem of ERRATA "Feasibility". The full formulation is in docs/theorem1.md.

use nalgebra::{DMatrix, Matrix6, RowVector6, Vector6};

use crate::error::ControlError;
use crate::lmi::{default_settings, Affine, AffineMatrix, ConicBuilder, ConicSolution};
use crate::polytope::{Vertices, R};

/// What the conic problem optimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Minimise `gamma` of (20), with (17)-(21) at the instance's wind bound.
    Gamma,
    /// The wind capacity: the largest wind bound `f` for which (17)-(19) and (21) hold ((20) only bounds
    /// `gamma`, which is free); the instance's `wind_n` is the normalisation `f_ref`.
    WindCapacity,
    /// The capacity of curve channel `k` of [`Instance::channels`], like [`Objective::WindCapacity`]:
    /// its `bound` is the normalisation, the other channels and the wind stay at their bounds.
    ChannelCapacity(usize),
}

/// A disturbance channel of the error dynamics beyond the wind (docs/theorem1.md, "Channels"): a signal
/// `|w| <= bound` entering `de/dt` through a speed-dependent direction.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// The design field that sets its bound (named by [`ControlError::InfeasibleCurve`]).
    pub field: &'static str,
    /// `dirs[t][i]`: the direction per unit signal at vertex `t` of the speed triangle and rule `i`
    /// (its `v` and `1/v` parts at the rule's vertex, its `1/v^2`, `1/v^3` parts at the triangle's).
    pub dirs: Vec<[Vector6<f64>; R]>,
    /// The bound designed for ([`Objective::Gamma`]) or the normalisation of its capacity.
    pub bound: f64,
}

/// One instance of Theorem 1: the data every LMI is built from, in original coordinates.
#[derive(Debug, Clone)]
pub struct Instance {
    /// The vertex models (12)-(13).
    pub vertices: Vertices,
    /// `B_w` of (2), per newton.
    pub b_w: Vector6<f64>,
    /// Performance output `C` (z = C x).
    pub c: RowVector6<f64>,
    /// Rows `h_k` of the polyhedron (16).
    pub h: Vec<RowVector6<f64>>,
    /// Diagonal state scaling `d`, `x = diag(d) x^`.
    pub d: [f64; 6],
    /// The input bound `u_max` of (17), N m.
    pub u_max: f64,
    /// `tau_1` of (19).
    pub tau_1: f64,
    /// Disturbance level `rho` of (14), (19).
    pub rho: f64,
    /// LMI margin in scaled coordinates.
    pub margin: f64,
    /// The wind normalisation `f` (N): the design bound for [`Objective::Gamma`], `f_ref` for capacity.
    pub wind_n: f64,
    /// What is optimised.
    pub objective: Objective,
    /// The curve channels; empty: the wind-only problem of `dsas-theorem1/2`, solved by the reduced path
    /// with `tau_2` fixed.
    pub channels: Vec<Channel>,
}

impl Instance {
    /// Disturbance columns of (21): the wind and then the channels.
    pub fn n_columns(&self) -> usize {
        1 + self.channels.len()
    }

    /// Vertices of the speed triangle used (1 when there are no channels).
    pub fn n_triangle(&self) -> usize {
        self.channels.first().map_or(1, |c| c.dirs.len())
    }

    /// Column `k` at triangle vertex `t` and rule `i`, in original coordinates and scaled by its bound:
    /// `B_w f` for the wind (`k = 0`), `bound d_k` for channel `k - 1`.
    pub fn column(&self, k: usize, t: usize, i: usize) -> Vector6<f64> {
        if k == 0 {
            self.b_w * self.wind_n
        } else {
            let c = &self.channels[k - 1];
            c.dirs[t][i] * c.bound
        }
    }
}

/// The decision variables of Theorem 1 in original state coordinates (disturbance normalised by the
/// instance's `wind_n`, so `R~ = 1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// `X = P^-1`.
    pub x: Matrix6<f64>,
    /// `S_j` of (21).
    pub s: [f64; R],
    /// `V_i`: `K_i = V_i X^-1` (22).
    pub v: [RowVector6<f64>; R],
    /// `W_i` of (17) and (21) (ERRATA 1).
    pub w: [RowVector6<f64>; R],
    /// `X21_j` of (21).
    pub x21: [RowVector6<f64>; R],
    /// `X22_j` of (21).
    pub x22: [f64; R],
    /// `X23_j` of (21).
    pub x23: [f64; R],
    /// `X31_j` of (21).
    pub x31: [RowVector6<f64>; R],
    /// `X32_j` of (21).
    pub x32: [f64; R],
    /// `X33_j` of (21).
    pub x33: [f64; R],
    /// `tau_2` of the wind (for [`Objective::WindCapacity`]: `sigma`).
    pub tau_2: f64,
    /// `tau_2,k` of the curve channels (box S-procedure, one multiplier per channel); empty without.
    pub tau_2_channels: Vec<f64>,
    /// `gamma` (absent for [`Objective::WindCapacity`]).
    pub gamma: Option<f64>,
}

/// Variable offsets of the conic problem. `tau_2` is not a variable (see [`tau_2_max`]); the last variable
/// is `gamma` ([`Objective::Gamma`]) or `t = (f / f_ref)^2` ([`Objective::WindCapacity`]).
#[derive(Debug, Clone, Copy)]
struct Layout {
    x: usize,
    per_j: usize,
    per_i: usize,
    /// First of the `(tau_2,k, z_k)` pairs of the channel path (none on the reduced path).
    mult: usize,
    last: usize,
    n: usize,
}

const PER_J: usize = 8; // S, X31 (6), X33: the slacks of the z row are not variables (see `psi`)
const PER_I: usize = 12; // V (6), W (6)

impl Layout {
    /// `columns` multiplier pairs (0: the reduced wind-only path).
    fn new(columns: usize) -> Self {
        let per_j = 21;
        let per_i = per_j + R * PER_J;
        let mult = per_i + R * PER_I;
        let last = mult + 2 * columns;
        Self {
            x: 0,
            per_j,
            per_i,
            mult,
            last,
            n: last + 1,
        }
    }
    /// Multiplier pairs of the layout (0 on the reduced path).
    fn n_multipliers(&self) -> usize {
        (self.last - self.mult) / 2
    }
    fn tau(&self, k: usize) -> usize {
        self.mult + 2 * k
    }
    fn z(&self, k: usize) -> usize {
        self.mult + 2 * k + 1
    }
    fn s(&self, j: usize) -> usize {
        self.per_j + j * PER_J
    }
    fn x31(&self, j: usize) -> usize {
        self.s(j) + 1
    }
    fn x33(&self, j: usize) -> usize {
        self.s(j) + 7
    }
    fn v(&self, i: usize) -> usize {
        self.per_i + i * PER_I
    }
    fn w(&self, i: usize) -> usize {
        self.v(i) + 6
    }
}

/// `tau_2` of every solution: the largest value (19) admits with the margin, `(tau_1 - eps) / rho`.
///
/// `tau_2` enters (21) only as `-tau_2` on the diagonal of the w row (docs/theorem1.md), so raising it keeps
/// every (21) LMI satisfied; it is otherwise bounded only by (19) and `tau_2 >= eps`. Any feasible point
/// stays feasible, with the same `gamma`, when `tau_2` is raised to this value: fixing it loses nothing.
pub fn tau_2_max(inst: &Instance) -> f64 {
    (inst.tau_1 - inst.margin) / inst.rho
}

/// `X22_j` of the reconstructed certificate: with `X21_j = C X` and `X23_j = X32_j = 0` the z row and
/// column of every (21) LMI reduce to their diagonal entry, `-2 X22` for `Psi_ii` and `-2 (2/(r-1) + 2) X22`
/// for the combinations, i.e. `-1` and `-2.29`: far below `-eps`, so the full LMI holds with the margin of
/// its z-free principal submatrix.
pub const Z_ROW_X22: f64 = 0.5;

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

/// The part of `Psi_ij = He(M_ij)` of (21) (ERRATA 1 and 4, scaled coordinates) that carries variables:
/// its rows and columns x, u, phi (8 x 8), **without the z and w rows**. Both deletions are exact:
///
/// - The z row of `Psi_ij` is `[C X - X21_j + X32_j B_i^T, -2 X22_j, -X23_j - X32_j, 0, 0]`, and `X21_j`,
///   `X22_j`, `X23_j`, `X32_j` appear nowhere else. A feasible point of the full problem satisfies every
///   principal submatrix with the same margin (eigenvalue interlacing); a feasible point without them
///   becomes one of the full problem with `X21_j = C X`, `X23_j = X32_j = 0`, `X22_j = Z_ROW_X22`: the z
///   row is then its diagonal entry alone, in `Psi_ij` and in every combination of (21).
/// - The w row is `beta [B_w^T, 0, 0, -tau_2]` with `beta = 1` for `Psi_ii` and `2/(r-1) + 2` for the
///   combinations, and `tau_2` is fixed ([`tau_2_max`]). With `Q` the 8 x 8 part, the Schur complement is
///   exact, margin included: `[Q, beta b; beta b^T, -beta tau_2] + eps I <= 0` iff
///   `Q + eps I + beta^2 / (beta tau_2 - eps) b b^T <= 0` (as `beta tau_2 > eps`), `b = [B_w; 0; 0]`.
///
/// Same feasible set in the remaining variables, same optimum; 8 x 8 cones instead of 10 x 10 and 73
/// fewer variables. [`unscale`] reconstructs the slacks, and the verification re-checks the full
/// 10 x 10 LMIs from them.
fn psi(l: &Layout, sc: &Scaled, tau_1: f64, x: &AffineMatrix, i: usize, j: usize) -> AffineMatrix {
    let bi = &sc.b[i];
    let z11 = AffineMatrix::zeros(1, 1);
    let x31 = AffineMatrix::variable(1, 6, l.x31(j));
    let x33 = scalar(l.x33(j));
    let s_j = scalar(l.s(j));
    let v_i = AffineMatrix::variable(1, 6, l.v(i));
    let w_i = AffineMatrix::variable(1, 6, l.w(i));
    let m11 = x
        .left_mul(&sc.a[i])
        .add(&x31.left_mul(bi))
        .add(&x.scale(tau_1 / 2.0));
    let m = AffineMatrix::blocks(&[
        vec![m11, x33.left_mul(bi), s_j.left_mul(bi).scale(-1.0)],
        vec![v_i.sub(&x31), x33.scale(-1.0), z11.clone()],
        vec![w_i, z11.clone(), s_j.scale(-1.0)],
    ]);
    m.he()
}

/// `b b^T` with `b = [B^_w; 0; 0]` (8 x 8), the w column of (21) for the instance's `wind_n`.
fn wind_outer(sc: &Scaled) -> DMatrix<f64> {
    let mut b = DMatrix::zeros(8, 1);
    b.view_mut((0, 0), (6, 1)).copy_from(&sc.b_w);
    &b * b.transpose()
}

/// The column of the capacity problem (0 = wind), if `inst` is one.
fn capacity_column(inst: &Instance) -> Option<usize> {
    match inst.objective {
        Objective::Gamma => None,
        Objective::WindCapacity => Some(0),
        Objective::ChannelCapacity(k) => Some(k + 1),
    }
}

/// Build the conic problem of `inst`; returns it with its objective vector.
fn build(inst: &Instance) -> (ConicBuilder, Vec<f64>, Layout) {
    let l = Layout::new(if inst.channels.is_empty() {
        0
    } else {
        inst.n_columns()
    });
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
    // tau_2 >= eps and (19) tau_1 - rho tau_2 >= eps hold by the choice of tau_2 (`solve` checks the first).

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
        cb.nonneg(Affine {
            constant: -eps,
            terms: vec![(l.last, 1.0)],
        });
        // (20): [X, X C^T; C X, gamma] >= eps I (C_i = C for every rule: one LMI)
        let xc = x.right_mul(&sc.c.transpose());
        let m = AffineMatrix::blocks(&[
            vec![x.clone(), xc.clone()],
            vec![xc.transpose(), scalar(l.last)],
        ]);
        cb.psd(m.add_identity(-eps));
    }
    if inst.channels.is_empty() {
        wind_only_21(inst, &l, &sc, &x, &mut cb);
    } else {
        channels_21(inst, &l, &sc, &x, &mut cb);
    }
    let mut q = vec![0.0; l.n];
    q[l.last] = match inst.objective {
        Objective::Gamma => 1.0,
        _ => -1.0,
    };
    (cb, q, l)
}

/// (21) of the wind-only problem, each as `-(Q + beta^2 / (beta tau_2 - eps) s b b^T) - eps I >= 0` (see
/// `psi`), where `s = 1` for gamma (b at the design wind) and `s = t = (f / f_ref)^2` for the capacity (b
/// at `f_ref`), `tau_2` fixed at [`tau_2_max`].
fn wind_only_21(inst: &Instance, l: &Layout, sc: &Scaled, x: &AffineMatrix, cb: &mut ConicBuilder) {
    let eps = inst.margin;
    let tau_2 = tau_2_max(inst);
    let bb = wind_outer(sc);
    let wind_term = |beta: f64| {
        let c = beta * beta / (beta * tau_2 - eps);
        match inst.objective {
            Objective::Gamma => AffineMatrix::constant(&(&bb * c)),
            _ => AffineMatrix::variable_times(l.last, &(&bb * c)),
        }
    };
    let psis: Vec<Vec<AffineMatrix>> = (0..R)
        .map(|i| (0..R).map(|j| psi(l, sc, inst.tau_1, x, i, j)).collect())
        .collect();
    let k = 2.0 / (R as f64 - 1.0);
    let (w_ii, w_ij) = (wind_term(1.0), wind_term(k + 2.0));
    #[allow(clippy::needless_range_loop)] // Psi_ii, Psi_ij and Psi_ji: both indices are needed
    for i in 0..R {
        cb.psd(psis[i][i].add(&w_ii).scale(-1.0).add_identity(-eps));
        for j in 0..R {
            if i != j {
                let m = psis[i][i].scale(k).add(&psis[i][j]).add(&psis[j][i]);
                cb.psd(m.add(&w_ij).scale(-1.0).add_identity(-eps));
            }
        }
    }
}

/// (19) and (21) with curve channels: the box S-procedure, one multiplier `tau_2,k` per column (wind
/// first), the w rows eliminated by their Schur complement through `z_k >= s_k^2 / (tau_2,k - eps)`
/// (a 2 x 2 LMI, i.e. a rotated second-order cone), `s_k` the column's scale (1, or the capacity
/// variable), and (21) imposed at every vertex of the speed triangle (docs/theorem1.md, "Channels"):
///
/// `Q + eps I + sum_k bc_k bc_k^T / (beta tau_2,k - eps) <= 0` (exact Schur complement, `bc_k` the
/// combined column) follows from `Q + eps I + sum_k (z_k / beta) bc^_k bc^_k^T <= 0`, as
/// `beta tau - eps >= beta (tau - eps)` for `beta >= 1`; the verification checks the full LMIs.
fn channels_21(inst: &Instance, l: &Layout, sc: &Scaled, x: &AffineMatrix, cb: &mut ConicBuilder) {
    let eps = inst.margin;
    let n_cols = inst.n_columns();
    let cap = capacity_column(inst);
    let mut decay = Affine {
        constant: inst.tau_1 - eps,
        terms: Vec::new(),
    };
    for k in 0..n_cols {
        cb.nonneg(Affine {
            constant: -eps,
            terms: vec![(l.tau(k), 1.0)],
        });
        decay.terms.push((l.tau(k), -inst.rho));
        let s_k = if cap == Some(k) {
            scalar(l.last)
        } else {
            cst(1.0)
        };
        let tau_k = scalar(l.tau(k)).add(&cst(-eps));
        cb.psd(AffineMatrix::blocks(&[
            vec![scalar(l.z(k)), s_k.clone()],
            vec![s_k, tau_k],
        ]));
    }
    // (19): tau_1 - rho sum_k tau_2,k >= eps
    cb.nonneg(decay);
    let di = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        6,
        inst.d.iter().map(|x| 1.0 / x),
    ));
    let cols: Vec<Vec<Vec<DMatrix<f64>>>> = (0..n_cols)
        .map(|k| {
            (0..inst.n_triangle())
                .map(|t| (0..R).map(|i| &di * col(&inst.column(k, t, i))).collect())
                .collect()
        })
        .collect();
    let outer = |b: &DMatrix<f64>| {
        let mut v = DMatrix::zeros(8, 1);
        v.view_mut((0, 0), (6, 1)).copy_from(b);
        &v * v.transpose()
    };
    let psis: Vec<Vec<AffineMatrix>> = (0..R)
        .map(|i| (0..R).map(|j| psi(l, sc, inst.tau_1, x, i, j)).collect())
        .collect();
    let kk = 2.0 / (R as f64 - 1.0);
    for t in 0..inst.n_triangle() {
        #[allow(clippy::needless_range_loop)] // Psi_ii, Psi_ij and Psi_ji: both indices are needed
        for i in 0..R {
            let mut m = psis[i][i].clone();
            for (k, ck) in cols.iter().enumerate() {
                m = m.add(&AffineMatrix::variable_times(l.z(k), &outer(&ck[t][i])));
            }
            cb.psd(m.scale(-1.0).add_identity(-eps));
            for j in (0..R).filter(|&j| j != i) {
                let beta = kk + 2.0;
                let mut m = psis[i][i].scale(kk).add(&psis[i][j]).add(&psis[j][i]);
                for (k, ck) in cols.iter().enumerate() {
                    let bc = &ck[t][i] * (kk + 1.0) + &ck[t][j];
                    m = m.add(&AffineMatrix::variable_times(l.z(k), &(outer(&bc) / beta)));
                }
                cb.psd(m.scale(-1.0).add_identity(-eps));
            }
        }
    }
}

/// Result of solving one instance.
#[derive(Debug, Clone)]
pub struct Solved {
    /// The solver's outcome.
    pub solution: ConicSolution,
    /// Present when Clarabel reports `Solved` or `AlmostSolved`.
    pub certificate: Option<Certificate>,
    /// For a capacity objective with a certificate: the largest admissible bound of its column (`f*` in
    /// N for the wind); the certificate then holds with the column at that bound.
    pub capacity: Option<f64>,
    /// Seconds spent building the conic data.
    pub setup_seconds: f64,
}

/// Solve `inst` with Clarabel and map the solution back to original coordinates.
pub fn solve(inst: &Instance) -> Result<Solved, ControlError> {
    let infeasible = if inst.channels.is_empty() {
        tau_2_max(inst) <= inst.margin
    } else {
        inst.tau_1 <= inst.margin * (1.0 + inst.rho * inst.n_columns() as f64)
    };
    if infeasible {
        // tau_2 >= eps and (19) tau_1 - rho tau_2 >= eps exclude each other: infeasible without a solve.
        return Ok(Solved {
            solution: ConicSolution {
                status: clarabel::solver::SolverStatus::PrimalInfeasible,
                x: Vec::new(),
                objective: f64::NAN,
                iterations: 0,
                solve_seconds: 0.0,
            },
            certificate: None,
            capacity: None,
            setup_seconds: 0.0,
        });
    }
    let t0 = std::time::Instant::now();
    let (cb, q, l) = build(inst);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let solution = cb.minimise(&q, default_settings())?;
    let certificate = solution.solved().then(|| unscale(inst, &l, &solution.x));
    let capacity = match (capacity_column(inst), &certificate) {
        (Some(0), Some(_)) if inst.channels.is_empty() => {
            Some(inst.wind_n * solution.x[l.last].max(0.0).sqrt())
        }
        (Some(k), Some(_)) => {
            let reference = if k == 0 {
                inst.wind_n
            } else {
                inst.channels[k - 1].bound
            };
            Some(reference * solution.x[l.last].max(0.0))
        }
        _ => None,
    };
    Ok(Solved {
        solution,
        certificate,
        capacity,
        setup_seconds,
    })
}

fn unscale(inst: &Instance, l: &Layout, x: &[f64]) -> Certificate {
    let d = Matrix6::from_diagonal(&Vector6::from_column_slice(&inst.d));
    let xs = AffineMatrix::symmetric_variable(6, l.x).eval(x);
    let x_hat = Matrix6::from_fn(|i, j| xs[(i, j)]);
    let rowv = |k: usize| RowVector6::from_fn(|_, c| x[k + c]) * d;
    let x_orig = d * x_hat * d;
    // The z-row slacks, reconstructed (see `psi`): X21_j = C X, X22_j = Z_ROW_X22, X23_j = X32_j = 0.
    let cx = inst.c * x_orig;
    Certificate {
        x: x_orig,
        s: std::array::from_fn(|j| x[l.s(j)]),
        v: std::array::from_fn(|i| rowv(l.v(i))),
        w: std::array::from_fn(|i| rowv(l.w(i))),
        x21: [cx; R],
        x22: [Z_ROW_X22; R],
        x23: [0.0; R],
        x31: std::array::from_fn(|j| rowv(l.x31(j))),
        x32: [0.0; R],
        x33: std::array::from_fn(|j| x[l.x33(j)]),
        tau_2: if inst.channels.is_empty() {
            tau_2_max(inst)
        } else {
            x[l.tau(0)]
        },
        tau_2_channels: (1..l.n_multipliers()).map(|k| x[l.tau(k)]).collect(),
        gamma: (inst.objective == Objective::Gamma).then(|| x[l.last]),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthesis::Bounds;
    use crate::verify::psi_numeric;

    /// The default problem on straight roads only: the wind-only (reduced) path.
    fn wind_only() -> crate::Problem {
        let mut p = crate::Problem::default();
        p.design.lateral_accel_max_mps2 = 0.0;
        p
    }

    fn wind(f: f64) -> Bounds {
        Bounds {
            wind_n: f,
            ..Default::default()
        }
    }

    /// `diag(D^-1, I) m diag(D^-1, I)`: a 10 x 10 LMI of (21) in scaled coordinates.
    fn scaled(m: &DMatrix<f64>, d: &[f64; 6]) -> DMatrix<f64> {
        DMatrix::from_fn(10, 10, |i, j| {
            let s = |k: usize| if k < 6 { 1.0 / d[k] } else { 1.0 };
            s(i) * m[(i, j)] * s(j)
        })
    }

    fn lambda_max(m: &DMatrix<f64>) -> f64 {
        ((m + m.transpose()) * 0.5).symmetric_eigenvalues().max()
    }

    /// The reduced (21) of `psi` against the full 10 x 10 `Psi_ij` of the verification, on arbitrary values
    /// of the variables: the x, u, phi block is the same, the rebuilt z row is its diagonal entry alone, and
    /// the w row is `[B^_w^T, 0, 0, 0, 0, -tau_2]`.
    #[test]
    fn reduced_psi_is_the_full_psi_without_its_z_and_w_rows() {
        let inst = crate::synthesis::instance(&wind_only(), 0.5, &wind(150.0), Objective::Gamma);
        let (l, sc) = (Layout::new(0), Scaled::new(&inst));
        let vals: Vec<f64> = (0..l.n)
            .map(|k| ((k * 37 + 11) % 101) as f64 / 50.0 - 1.0)
            .collect();
        let cert = unscale(&inst, &l, &vals);
        let xm = AffineMatrix::symmetric_variable(6, l.x);
        let keep = [0, 1, 2, 3, 4, 5, 7, 8];
        for (i, j) in [(0, 0), (2, 5), (7, 1), (4, 4)] {
            let q = psi(&l, &sc, inst.tau_1, &xm, i, j).eval(&vals);
            let full = scaled(&psi_numeric(&inst, &cert, i, j, 0), &inst.d);
            let tol = 1e-12 * full.abs().max();
            for (a, &ra) in keep.iter().enumerate() {
                for (b, &rb) in keep.iter().enumerate() {
                    assert!(
                        (q[(a, b)] - full[(ra, rb)]).abs() <= tol,
                        "({i},{j}) [{ra},{rb}]"
                    );
                }
            }
            for k in 0..10 {
                let z = if k == 6 { -2.0 * Z_ROW_X22 } else { 0.0 };
                assert!(
                    (full[(6, k)] - z).abs() <= tol,
                    "({i},{j}) z row, column {k}"
                );
                let w = match k {
                    0..6 => sc.b_w[k],
                    9 => -tau_2_max(&inst),
                    _ => 0.0,
                };
                assert!(
                    (full[(9, k)] - w).abs() <= tol,
                    "({i},{j}) w row, column {k}"
                );
            }
        }
    }

    /// The Schur complement of the w row keeps the margin exactly: with `Q` shifted so that the reduced
    /// form sits just above or just below zero, the full `[Q, beta b; beta b^T, -beta tau_2] + eps I` does
    /// the same.
    #[test]
    fn w_row_elimination_keeps_the_margin() {
        let inst = crate::synthesis::instance(&wind_only(), 0.5, &wind(150.0), Objective::Gamma);
        let (l, sc) = (Layout::new(0), Scaled::new(&inst));
        let vals: Vec<f64> = (0..l.n)
            .map(|k| ((k * 53 + 7) % 89) as f64 / 44.0 - 1.0)
            .collect();
        let xm = AffineMatrix::symmetric_variable(6, l.x);
        let (eps, tau_2) = (inst.margin, tau_2_max(&inst));
        let bb = wind_outer(&sc);
        let k = 2.0 / (R as f64 - 1.0);
        let q0 = psi(&l, &sc, inst.tau_1, &xm, 3, 3).eval(&vals) * k
            + psi(&l, &sc, inst.tau_1, &xm, 3, 6).eval(&vals)
            + psi(&l, &sc, inst.tau_1, &xm, 6, 3).eval(&vals);
        for (beta, q0) in [
            (1.0, psi(&l, &sc, inst.tau_1, &xm, 3, 3).eval(&vals)),
            (k + 2.0, q0),
        ] {
            let reduced = |q: &DMatrix<f64>| {
                q + DMatrix::identity(8, 8) * eps + &bb * (beta * beta / (beta * tau_2 - eps))
            };
            let lmax0 = lambda_max(&reduced(&q0));
            for delta in [1e-7, -1e-7] {
                // lambda_max(reduced(q0 - s I)) = lmax0 - s = delta
                let q = &q0 - DMatrix::identity(8, 8) * (lmax0 - delta);
                assert!((lambda_max(&reduced(&q)) - delta).abs() < 1e-9);
                let mut full = DMatrix::zeros(9, 9);
                full.view_mut((0, 0), (8, 8)).copy_from(&q);
                for r in 0..6 {
                    full[(r, 8)] = beta * sc.b_w[r];
                    full[(8, r)] = beta * sc.b_w[r];
                }
                full[(8, 8)] = -beta * tau_2;
                let lmax_full = lambda_max(&(full + DMatrix::identity(9, 9) * eps));
                assert_eq!(
                    lmax_full > 0.0,
                    delta > 0.0,
                    "beta {beta}, delta {delta}: full lambda_max {lmax_full:e}"
                );
            }
        }
    }
}
