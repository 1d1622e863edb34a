//! `atan`, `atan2` and `sin_cos` for the small arguments the simulator's hot loop sees (slip-angle
//! arguments, bearings of the driver's points, steering angle, heading error), by short Taylor series where
//! they are exact to double precision (`|x| < 0.05` for `atan`, `|x| < 0.1` for `sin_cos`: the first
//! omitted term is below 1e-17 relative), and the libm functions elsewhere. Deterministic, within an ulp or
//! two of libm.
//!
//! The series are written as `x (1 + z P(z))` (`z = x^2`; this form keeps the sign of a zero argument)
//! with `P` in Estrin's form (powers `z^2`, `z^4` computed alongside): the same terms as Horner's rule,
//! about half its dependency chain. These functions sit on the critical path
//! of every RK4 stage (slip angle -> tyre force -> derivative), so latency, not instruction count, is what
//! they cost.

/// `atan(x)`.
#[inline]
pub fn atan(x: f64) -> f64 {
    if x.abs() >= 0.05 {
        return libm_atan(x);
    }
    atan_series(x)
}

// The libm fallbacks out of line and cold: the callers' fast paths then need not keep registers free for
// a call they rarely make.
#[cold]
#[inline(never)]
fn libm_atan(x: f64) -> f64 {
    x.atan()
}

#[cold]
#[inline(never)]
fn libm_atan2(y: f64, x: f64) -> f64 {
    y.atan2(x)
}

#[cold]
#[inline(never)]
fn libm_sin_cos(x: f64) -> (f64, f64) {
    x.sin_cos()
}

/// `atan(x)` for `|x| <= 0.05 (1 + 1e-15)`.
#[inline]
fn atan_series(x: f64) -> f64 {
    const C1: f64 = -1.0 / 3.0;
    const C2: f64 = 1.0 / 5.0;
    const C3: f64 = -1.0 / 7.0;
    const C4: f64 = 1.0 / 9.0;
    const C5: f64 = -1.0 / 11.0;
    const C6: f64 = 1.0 / 13.0;
    let z = x * x;
    let z2 = z * z;
    let z4 = z2 * z2;
    // C1 + C2 z + ... + C6 z^5; next term z^7 / 15 < 1e-20 relative.
    let p = (C1 + C2 * z) + z2 * (C3 + C4 * z) + z4 * (C5 + C6 * z);
    x * (1.0 + z * p)
}

/// `atan2(y, x)`: the series for `atan(y / x)` when the point is ahead (`x > 0`) within about 3 degrees of
/// the axis, libm otherwise.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if x > 0.0 && y.abs() < 0.05 * x {
        return atan_series(y / x);
    }
    libm_atan2(y, x)
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() >= 0.1 {
        return libm_sin_cos(x);
    }
    let z = x * x;
    let z2 = z * z;
    // sin: x (1 + z (S1 + S2 z + S3 z^2 + S4 z^3)); next term x^11 / 11!, below 3e-18 relative.
    const S1: f64 = -1.0 / 6.0;
    const S2: f64 = 1.0 / 120.0;
    const S3: f64 = -1.0 / 5040.0;
    const S4: f64 = 1.0 / 362_880.0;
    let ps = (S1 + S2 * z) + z2 * (S3 + S4 * z);
    let s = x * (1.0 + z * ps);
    // cos: 1 + z (C1 + C2 z + ... + C5 z^4); next term x^12 / 12!, below 3e-21.
    const C1: f64 = -0.5;
    const C2: f64 = 1.0 / 24.0;
    const C3: f64 = -1.0 / 720.0;
    const C4: f64 = 1.0 / 40_320.0;
    const C5: f64 = -1.0 / 3_628_800.0;
    let pc = (C1 + C2 * z) + z2 * ((C3 + C4 * z) + z2 * C5);
    let c = 1.0 + z * pc;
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
            for d in [1.0, 0.3, 25.0] {
                let (yy, xx) = (x * d, d); // y / x = x: the series and libm beyond 0.05
                let a = atan2(yy, xx);
                assert!(
                    (a - yy.atan2(xx)).abs() <= 4e-16 * x.abs(),
                    "atan2 {yy} {xx}"
                );
            }
        }
        for (y, x) in [
            (1.0, -1.0),
            (-0.01, -1.0),
            (0.0, -1.0),
            (1.0, 0.0),
            (0.0, 0.0),
            (-0.0, 1.0),
        ] {
            let (a, b) = (atan2(y, x), f64::atan2(y, x));
            assert!(a.to_bits() == b.to_bits(), "atan2({y}, {x}): {a} vs {b}");
        }
        for x in [0.0, -0.0] {
            assert!(atan(x).to_bits() == x.to_bits() && sin_cos(x).0.to_bits() == x.to_bits());
        }
    }
}
