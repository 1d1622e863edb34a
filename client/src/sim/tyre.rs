//! Lateral tyre force: Pacejka's magic formula `F = D sin(C atan(B a - E (B a - atan(B a))))`.
//!
//! `B` is chosen so that the small-slip slope `B C D` equals the cornering stiffness of Table 1: the
//! linear model (1)-(3) is the linearisation of the simulator at zero slip (tested in `sim::vehicle`).

use serde::{Deserialize, Serialize};

/// Shape of the magic formula shared by both axles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct TyreShape {
    /// Shape factor `C` (1.3 is typical for lateral force: a mild peak, then a plateau near 0.89 D).
    pub c: f64,
    /// Curvature factor `E` (<= 1).
    pub e: f64,
    /// Road friction coefficient: peak force `D = friction * F_z`.
    pub friction: f64,
}

impl Default for TyreShape {
    fn default() -> Self {
        Self {
            c: 1.3,
            e: 0.0,
            friction: 1.0,
        }
    }
}

/// One axle's lateral characteristic.
///
/// Evaluated by cubic Hermite interpolation on a table of the exact formula and its exact slope (2048
/// nodes over `|alpha| <= 0.5` rad; odd symmetry; exact evaluation beyond): the interpolation error is below
/// 1e-10 of the peak force, the slope at zero is exactly `B C D`, and the hot loop avoids three transcendental calls per
/// tyre and stage.
#[derive(Debug, Clone, PartialEq)]
pub struct MagicFormula {
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub e: f64,
    inv_h: f64,
    h: f64,
    /// `(F(alpha_i), h F'(alpha_i))` at `alpha_i = i h`.
    table: Vec<(f64, f64)>,
}

const TABLE_NODES: usize = 2048;
const TABLE_RANGE_RAD: f64 = 0.5;

impl MagicFormula {
    /// The axle with cornering stiffness `c_alpha` (N/rad) and normal load `f_z` (N).
    pub fn from_stiffness(c_alpha: f64, f_z: f64, shape: &TyreShape) -> Self {
        let d = shape.friction * f_z;
        let mut m = Self {
            b: c_alpha / (shape.c * d),
            c: shape.c,
            d,
            e: shape.e,
            inv_h: 0.0,
            h: 0.0,
            table: Vec::new(),
        };
        let h = TABLE_RANGE_RAD / (TABLE_NODES - 1) as f64;
        m.h = h;
        m.inv_h = 1.0 / h;
        m.table = (0..TABLE_NODES)
            .map(|i| {
                let (f, df) = m.exact(i as f64 * h);
                (f, h * df)
            })
            .collect();
        m
    }

    /// The formula and its slope, evaluated directly.
    pub fn exact(&self, alpha: f64) -> (f64, f64) {
        let ba = self.b * alpha;
        let g = ba - self.e * (ba - ba.atan());
        let dg = self.b - self.e * (self.b - self.b / (1.0 + ba * ba));
        let a = self.c * g.atan();
        (
            self.d * a.sin(),
            self.d * a.cos() * self.c * dg / (1.0 + g * g),
        )
    }

    /// Lateral force (N) at slip angle `alpha` (rad); the force has the sign of `alpha`.
    #[inline]
    pub fn force(&self, alpha: f64) -> f64 {
        let x = alpha.abs() * self.inv_h;
        let i = x as usize;
        if i + 1 >= self.table.len() {
            return self.exact(alpha).0;
        }
        let t = x - i as f64;
        let (f0, m0) = self.table[i];
        let (f1, m1) = self.table[i + 1];
        let t2 = t * t;
        let t3 = t2 * t;
        let v = (2.0 * t3 - 3.0 * t2 + 1.0) * f0
            + (t3 - 2.0 * t2 + t) * m0
            + (3.0 * t2 - 2.0 * t3) * f1
            + (t3 - t2) * m1;
        v.copysign(alpha)
    }

    /// Slip angle of the force peak (rad), `tan(pi / (2C)) / B` for `E = 0`.
    pub fn peak_slip(&self) -> f64 {
        (std::f64::consts::FRAC_PI_2 / self.c).tan() / self.b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_at_zero_is_the_cornering_stiffness_and_force_saturates() {
        for shape in [
            TyreShape::default(),
            TyreShape {
                c: 1.5,
                e: -0.5,
                friction: 0.8,
            },
        ] {
            let t = MagicFormula::from_stiffness(94270.0, 8700.0, &shape);
            let h = 1e-7;
            let slope = (t.force(h) - t.force(-h)) / (2.0 * h);
            assert!((slope / 94270.0 - 1.0).abs() < 1e-9, "{slope}");
            let peak = (0..2000)
                .map(|k| t.force(k as f64 * 1e-3))
                .fold(0.0_f64, f64::max);
            assert!(peak <= t.d * (1.0 + 1e-12) && peak > 0.99 * t.d);
            assert_eq!(t.force(-0.1), -t.force(0.1));
            for k in 0..=4000 {
                let a = k as f64 * 1.5e-4; // [0, 0.6] rad: table and beyond
                let err = (t.force(a) - t.exact(a).0).abs();
                assert!(err < 1e-10 * t.d, "alpha = {a}: error {err} N");
            }
        }
    }
}
