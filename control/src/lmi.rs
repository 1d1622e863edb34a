//! Affine matrix expressions in the decision variables, and their assembly into one Clarabel conic
//! problem `min q'x  s.t.  A x + s = b,  s in K` with a non-negative cone and PSD-triangle cones.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

use crate::error::ControlError;
use crate::svec::{svec_index, svec_len, svec_scale};

/// A scalar affine expression `constant + sum coef * x[var]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Affine {
    /// The constant term.
    pub constant: f64,
    /// `(variable, coefficient)` pairs.
    pub terms: Vec<(usize, f64)>,
}

impl Affine {
    /// Variable `k` alone.
    pub fn var(k: usize) -> Self {
        Self {
            constant: 0.0,
            terms: vec![(k, 1.0)],
        }
    }

    /// The constant `c`.
    pub fn constant(c: f64) -> Self {
        Self {
            constant: c,
            terms: Vec::new(),
        }
    }

    fn axpy(&mut self, a: f64, other: &Affine) {
        if a == 0.0 {
            return;
        }
        self.constant += a * other.constant;
        self.terms
            .extend(other.terms.iter().map(|&(k, c)| (k, a * c)));
    }

    /// Merge repeated variables and drop zero coefficients.
    fn compact(&mut self) {
        self.terms.sort_by_key(|t| t.0);
        let mut out: Vec<(usize, f64)> = Vec::with_capacity(self.terms.len());
        for &(k, c) in &self.terms {
            match out.last_mut() {
                Some(last) if last.0 == k => last.1 += c,
                _ => out.push((k, c)),
            }
        }
        out.retain(|t| t.1 != 0.0);
        self.terms = out;
    }

    /// Its value at the point `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(k, c)| c * x[k]).sum::<f64>()
    }
}

/// A matrix of [`Affine`] entries, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineMatrix {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    entries: Vec<Affine>,
}

impl AffineMatrix {
    /// The zero matrix.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            entries: vec![Affine::default(); rows * cols],
        }
    }

    /// The constant matrix `m`.
    pub fn constant(m: &DMatrix<f64>) -> Self {
        let mut out = Self::zeros(m.nrows(), m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                out.entries[i * m.ncols() + j] = Affine::constant(m[(i, j)]);
            }
        }
        out
    }

    /// A full `rows x cols` unknown whose entry `(i, j)` is variable `first + i cols + j`.
    pub fn variable(rows: usize, cols: usize, first: usize) -> Self {
        let mut out = Self::zeros(rows, cols);
        for (k, e) in out.entries.iter_mut().enumerate() {
            *e = Affine::var(first + k);
        }
        out
    }

    /// `x[k] m`: the constant matrix `m` times one variable.
    pub fn variable_times(k: usize, m: &DMatrix<f64>) -> Self {
        let mut out = Self::zeros(m.nrows(), m.ncols());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                let e = &mut out.entries[i * m.ncols() + j];
                e.axpy(m[(i, j)], &Affine::var(k));
                e.compact();
            }
        }
        out
    }

    /// A symmetric `n x n` unknown: entry `(i, j)` is variable `first + svec_index(min, max)`.
    pub fn symmetric_variable(n: usize, first: usize) -> Self {
        let mut out = Self::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                out.entries[i * n + j] = Affine::var(first + svec_index(i.min(j), i.max(j)));
            }
        }
        out
    }

    /// Entry `(i, j)`.
    pub fn get(&self, i: usize, j: usize) -> &Affine {
        &self.entries[i * self.cols + j]
    }

    /// `m * self`.
    pub fn left_mul(&self, m: &DMatrix<f64>) -> Self {
        assert_eq!(m.ncols(), self.rows, "left_mul dimensions");
        let mut out = Self::zeros(m.nrows(), self.cols);
        for i in 0..m.nrows() {
            for j in 0..self.cols {
                let e = &mut out.entries[i * self.cols + j];
                for k in 0..self.rows {
                    e.axpy(m[(i, k)], self.get(k, j));
                }
                e.compact();
            }
        }
        out
    }

    /// `self * m`.
    pub fn right_mul(&self, m: &DMatrix<f64>) -> Self {
        assert_eq!(self.cols, m.nrows(), "right_mul dimensions");
        let mut out = Self::zeros(self.rows, m.ncols());
        for i in 0..self.rows {
            for j in 0..m.ncols() {
                let e = &mut out.entries[i * m.ncols() + j];
                for k in 0..self.cols {
                    e.axpy(m[(k, j)], self.get(i, k));
                }
                e.compact();
            }
        }
        out
    }

    /// `a self + b other`.
    pub fn combine(&self, a: f64, other: &Self, b: f64) -> Self {
        assert_eq!(
            (self.rows, self.cols),
            (other.rows, other.cols),
            "combine dimensions"
        );
        let mut out = Self::zeros(self.rows, self.cols);
        for (k, e) in out.entries.iter_mut().enumerate() {
            e.axpy(a, &self.entries[k]);
            e.axpy(b, &other.entries[k]);
            e.compact();
        }
        out
    }

    /// `self + other`.
    pub fn add(&self, other: &Self) -> Self {
        self.combine(1.0, other, 1.0)
    }

    /// `self - other`.
    pub fn sub(&self, other: &Self) -> Self {
        self.combine(1.0, other, -1.0)
    }

    /// `a self`.
    pub fn scale(&self, a: f64) -> Self {
        self.combine(a, &Self::zeros(self.rows, self.cols), 0.0)
    }

    /// The transpose.
    pub fn transpose(&self) -> Self {
        let mut out = Self::zeros(self.cols, self.rows);
        for i in 0..self.rows {
            for j in 0..self.cols {
                out.entries[j * self.rows + i] = self.get(i, j).clone();
            }
        }
        out
    }

    /// `He(M) = M + M^T`.
    pub fn he(&self) -> Self {
        self.add(&self.transpose())
    }

    /// `self + c I`.
    pub fn add_identity(&self, c: f64) -> Self {
        let mut out = self.clone();
        for i in 0..self.rows.min(self.cols) {
            out.entries[i * self.cols + i].constant += c;
        }
        out
    }

    /// Assemble a block matrix; every block of a block-row has the same row count, every block of a
    /// block-column the same column count.
    pub fn blocks(grid: &[Vec<AffineMatrix>]) -> Self {
        let rows: Vec<usize> = grid.iter().map(|r| r[0].rows).collect();
        let cols: Vec<usize> = grid[0].iter().map(|b| b.cols).collect();
        let mut out = Self::zeros(rows.iter().sum(), cols.iter().sum());
        let mut r0 = 0;
        for (bi, row) in grid.iter().enumerate() {
            let mut c0 = 0;
            assert_eq!(row.len(), cols.len(), "ragged block row");
            for (bj, b) in row.iter().enumerate() {
                assert_eq!(
                    (b.rows, b.cols),
                    (rows[bi], cols[bj]),
                    "block ({bi}, {bj}) size"
                );
                for i in 0..b.rows {
                    for j in 0..b.cols {
                        out.entries[(r0 + i) * out.cols + c0 + j] = b.get(i, j).clone();
                    }
                }
                c0 += b.cols;
            }
            r0 += rows[bi];
        }
        out
    }

    /// Its value at the point `x`.
    pub fn eval(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| self.get(i, j).eval(x))
    }
}

/// Outcome of one Clarabel solve.
#[derive(Debug, Clone)]
pub struct ConicSolution {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// The primal point.
    pub x: Vec<f64>,
    /// The objective there.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solve time, s.
    pub solve_seconds: f64,
}

impl ConicSolution {
    /// Clarabel reports `Solved` or `AlmostSolved`.
    pub fn solved(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }
}

/// Collects `expr >= 0` and `M >= 0` (PSD) constraints over `n_vars` variables.
#[derive(Debug, Clone)]
pub struct ConicBuilder {
    n_vars: usize,
    nonneg: Vec<Affine>,
    psd: Vec<AffineMatrix>,
}

impl ConicBuilder {
    /// No constraints yet over `n_vars` variables.
    pub fn new(n_vars: usize) -> Self {
        Self {
            n_vars,
            nonneg: Vec::new(),
            psd: Vec::new(),
        }
    }

    /// `e >= 0`.
    pub fn nonneg(&mut self, e: Affine) {
        self.nonneg.push(e);
    }

    /// `m >= 0` in the PSD sense; `m` must be symmetric (its upper triangle is used).
    pub fn psd(&mut self, m: AffineMatrix) {
        assert_eq!(m.rows, m.cols, "PSD constraint must be square");
        self.psd.push(m);
    }

    /// Rows of the assembled constraint matrix.
    pub fn n_rows(&self) -> usize {
        self.nonneg.len() + self.psd.iter().map(|m| svec_len(m.rows)).sum::<usize>()
    }

    /// Clarabel data `(A, b, cones)` with `s = b - A x = [e; svec(M)...]`.
    pub fn assemble(&self) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
        let m = self.n_rows();
        let (mut ri, mut cj, mut vv) = (Vec::new(), Vec::new(), Vec::new());
        let mut b = Vec::with_capacity(m);
        let mut push = |row: usize, scale: f64, e: &Affine, b: &mut Vec<f64>| {
            b.push(scale * e.constant);
            for &(k, c) in &e.terms {
                ri.push(row);
                cj.push(k);
                vv.push(-scale * c);
            }
        };
        let mut row = 0;
        for e in &self.nonneg {
            let mut e = e.clone();
            e.compact();
            push(row, 1.0, &e, &mut b);
            row += 1;
        }
        let mut cones = Vec::new();
        if !self.nonneg.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(self.nonneg.len()));
        }
        for mat in &self.psd {
            let n = mat.rows;
            for j in 0..n {
                for i in 0..=j {
                    push(
                        row + svec_index(i, j),
                        svec_scale(i, j),
                        mat.get(i, j),
                        &mut b,
                    );
                }
            }
            row += svec_len(n);
            cones.push(SupportedConeT::PSDTriangleConeT(n));
        }
        debug_assert_eq!(b.len(), m, "svec order is row order");
        let a = CscMatrix::new_from_triplets(m, self.n_vars, ri, cj, vv);
        (a, b, cones)
    }

    /// Minimise `q' x` with Clarabel.
    pub fn minimise(
        &self,
        q: &[f64],
        settings: DefaultSettings<f64>,
    ) -> Result<ConicSolution, ControlError> {
        let (a, b, cones) = self.assemble();
        let p = CscMatrix::zeros((self.n_vars, self.n_vars));
        serial_blas();
        let mut solver = DefaultSolver::new(&p, q, &a, &b, &cones, settings)
            .map_err(|e| ControlError::Solver(format!("clarabel setup: {e}")))?;
        solver.solve();
        let s = &solver.solution;
        Ok(ConicSolution {
            status: s.status,
            x: s.x.clone(),
            objective: s.obj_val,
            iterations: s.iterations,
            solve_seconds: s.solve_time,
        })
    }
}

extern "C" {
    /// OpenBLAS's own control of its thread pool (the library build.rs links).
    fn openblas_set_num_threads(num_threads: std::ffi::c_int);
}

/// Run OpenBLAS on the calling thread only, once per process. Clarabel's PSD cones call BLAS and LAPACK on
/// 8 x 8 to 10 x 10 matrices, far too small to gain from threads; Debian's pthread OpenBLAS still starts
/// one worker per core, and its workers spin in `sched_yield` between calls, which took about 40 % of
/// the CPU samples of a synthesis on the 2-core machine (perf, BENCHMARKS.md) and competes with the
/// concurrent solves of [`crate::synthesis`].
// The workspace denies unsafe code; this FFI call is the one exception (see the SAFETY note).
#[allow(unsafe_code)]
pub fn serial_blas() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: a plain setter of OpenBLAS's thread count without preconditions. dsas calls BLAS only through
    // Clarabel, and `Once` makes every solve wait until it has run, so no call of ours is in flight.
    ONCE.call_once(|| unsafe { openblas_set_num_threads(1) });
}

/// Clarabel settings used by dsas: default tolerances, quiet, bounded iterations, the supernodal faer
/// KKT solver (every LMI block is dense, so the factor fills in; faer's supernodal LDL was 4-6x faster
/// than the default QDLDL on Theorem 1, BENCHMARKS.md) on one thread, no chordal decomposition (nothing to decompose).
pub fn default_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .chordal_decomposition_enable(false)
        .direct_solve_method("faer".to_string())
        // One thread per solve: concurrency comes from solving several problems at once (the server's
        // synthesis pool); two multi-threaded faer solves in one process were seen to stall.
        .max_threads(1)
        .max_iter(200)
        .build()
        .expect("static Clarabel settings are valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expression_algebra_evaluates_like_dense_algebra() {
        let x: Vec<f64> = (0..10).map(|k| 0.3 * k as f64 - 1.0).collect();
        let s = AffineMatrix::symmetric_variable(3, 0); // vars 0..6
        let v = AffineMatrix::variable(1, 3, 6); // vars 6..9
        let m = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.5, -1.0, 0.0, 3.0]);
        let n = DMatrix::from_row_slice(3, 1, &[2.0, -1.0, 4.0]);
        let lhs = s.left_mul(&m).right_mul(&n).eval(&x);
        let rhs = &m * s.eval(&x) * &n;
        assert!((lhs - rhs).abs().max() < 1e-12);
        let blk = AffineMatrix::blocks(&[
            vec![s.clone(), v.transpose()],
            vec![v.clone(), AffineMatrix::zeros(1, 1)],
        ]);
        let be = blk.eval(&x);
        assert_eq!(be.nrows(), 4);
        assert_eq!(be[(3, 1)], x[7]);
        assert_eq!(be[(1, 3)], x[7]);
        assert!((blk.he().eval(&x) - (&be + be.transpose())).abs().max() < 1e-12);
        let vt = AffineMatrix::variable_times(4, &m).eval(&x);
        assert_eq!(vt, &m * x[4]);
    }

    #[test]
    fn a_tiny_sdp_has_the_textbook_answer() {
        // max t s.t. [[1, t], [t, 1]] >= 0  ->  t = 1 (the largest correlation).
        let mut c = ConicBuilder::new(1);
        let t = Affine::var(0);
        let one = Affine::constant(1.0);
        let mut m = AffineMatrix::zeros(2, 2);
        m.entries = vec![one.clone(), t.clone(), t, one];
        c.psd(m);
        let sol = c.minimise(&[-1.0], default_settings()).unwrap();
        assert!(sol.solved(), "{:?}", sol.status);
        assert!((sol.x[0] - 1.0).abs() < 1e-6, "{}", sol.x[0]);
    }

    #[test]
    fn lambda_max_by_sdp_matches_eigen_decomposition() {
        // min g s.t. g I - M >= 0 gives lambda_max(M).
        let m = DMatrix::from_row_slice(3, 3, &[2.0, -1.0, 0.5, -1.0, 3.0, 0.2, 0.5, 0.2, -1.0]);
        let mut c = ConicBuilder::new(1);
        let mut g = AffineMatrix::zeros(3, 3);
        for i in 0..3 {
            g.entries[i * 3 + i] = Affine::var(0);
        }
        c.psd(g.sub(&AffineMatrix::constant(&m)));
        let sol = c.minimise(&[1.0], default_settings()).unwrap();
        let lmax = m.symmetric_eigenvalues().max();
        assert!((sol.x[0] - lmax).abs() < 1e-6, "{} vs {lmax}", sol.x[0]);
    }
}
