//! Clarabel's PSD-triangle vectorisation: the upper triangle of a symmetric matrix, column by column,
//! off-diagonal entries times sqrt(2), so that `<svec(A), svec(B)> = trace(A B)`.

use std::f64::consts::SQRT_2;

/// Length of `svec` for an `n x n` matrix.
pub const fn svec_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Position of entry `(i, j)`, `i <= j`, in `svec`.
#[inline]
pub const fn svec_index(i: usize, j: usize) -> usize {
    j * (j + 1) / 2 + i
}

/// The factor entry `(i, j)` carries in `svec`.
#[inline]
pub fn svec_scale(i: usize, j: usize) -> f64 {
    if i == j {
        1.0
    } else {
        SQRT_2
    }
}

/// `svec` of a symmetric matrix given by an entry function.
pub fn svec(n: usize, entry: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    let mut out = vec![0.0; svec_len(n)];
    for j in 0..n {
        for i in 0..=j {
            out[svec_index(i, j)] = svec_scale(i, j) * entry(i, j);
        }
    }
    out
}

/// Inverse of [`svec`]: the full symmetric matrix, row-major.
pub fn smat(n: usize, v: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..=j {
            let x = v[svec_index(i, j)] / svec_scale(i, j);
            out[i * n + j] = x;
            out[j * n + i] = x;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_matches_clarabel_documentation() {
        // Clarabel's 3x3 example: rows (0,0), (0,1), (1,1), (0,2), (1,2), (2,2).
        let m = [[1.0, 2.0, 4.0], [2.0, 3.0, 5.0], [4.0, 5.0, 6.0]];
        let v = svec(3, |i, j| m[i][j]);
        let r = SQRT_2;
        assert_eq!(v, vec![1.0, 2.0 * r, 3.0, 4.0 * r, 5.0 * r, 6.0]);
        assert_eq!(smat(3, &v), m.concat());
    }

    #[test]
    fn inner_product_is_trace() {
        let a = |i: usize, j: usize| (1 + i + j) as f64 * if i == j { 2.0 } else { -0.5 };
        let b = |i: usize, j: usize| ((i * j) as f64).sin() + 1.0;
        let n = 5;
        let dot: f64 = svec(n, a).iter().zip(svec(n, b)).map(|(x, y)| x * y).sum();
        let trace: f64 = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| a(i, j) * b(j, i))
            .sum();
        assert!((dot - trace).abs() < 1e-12);
    }

    #[test]
    fn index_is_dense_and_unique() {
        let n = 7;
        let mut seen = vec![false; svec_len(n)];
        for j in 0..n {
            for i in 0..=j {
                assert!(!seen[svec_index(i, j)]);
                seen[svec_index(i, j)] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
