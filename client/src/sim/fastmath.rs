//! `atan` and `sin_cos` for the small arguments the simulator's hot loop sees (slip-angle arguments,
//! steering angle, heading error), by short Taylor series where they are exact to double precision
//! (`|x| < 0.05` for `atan`, `|x| < 0.1` for `sin_cos`: the first omitted term is below 1e-17 relative),
//! and the libm functions elsewhere. Deterministic, within an ulp or two of libm.

/// `atan(x)`.
#[inline]
pub fn atan(x: f64) -> f64 {
    if x.abs() >= 0.05 {
        return x.atan();
    }
    let z = x * x;
    // x (1 - z/3 + z^2/5 - z^3/7 + z^4/9 - z^5/11 + z^6/13); next term 0.05^15/15 < 1e-20.
    x * (1.0
        + z * (-1.0 / 3.0
            + z * (1.0 / 5.0
                + z * (-1.0 / 7.0 + z * (1.0 / 9.0 + z * (-1.0 / 11.0 + z * (1.0 / 13.0)))))))
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() >= 0.1 {
        return x.sin_cos();
    }
    let z = x * x;
    // Next terms: 0.1^15/15! and 0.1^16/16!, below 1e-27.
    let s = x
        * (1.0
            + z * (-1.0 / 6.0
                + z * (1.0 / 120.0
                    + z * (-1.0 / 5040.0
                        + z * (1.0 / 362_880.0
                            + z * (-1.0 / 39_916_800.0 + z * (1.0 / 6_227_020_800.0)))))));
    let c = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40_320.0
                        + z * (-1.0 / 3_628_800.0
                            + z * (1.0 / 479_001_600.0 + z * (-1.0 / 87_178_291_200.0)))))));
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_libm() {
        for k in -3000..=3000 {
            let x = k as f64 * 1e-4; // [-0.3, 0.3], across both branches
            assert!((atan(x) - x.atan()).abs() <= 3e-16 * x.abs(), "atan {x}");
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() <= 3e-16 * x.abs(), "sin {x}");
            assert!((c - x.cos()).abs() <= 3e-16, "cos {x}");
        }
    }
}
