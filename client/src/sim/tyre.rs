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
/// 1e-10 of the peak force, the slope at zero is exactly `B C D`, and the hot loop avoids three
/// transcendental calls per tyre and stage. Each interval stores the Hermite cubic in power form
/// `c0 + t (c1 + t (c2 + t c3))`, so an evaluation is three multiply-adds after the lookup.
#[derive(Debug, Clone, PartialEq)]
pub struct MagicFormula {
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub e: f64,
    inv_h: f64,
    h: f64,
    /// `(TABLE_NODES - 1) as f64`: `alpha / h` below this is inside the table.
    last: f64,
    /// Interval `i` (`alpha` in `[i h, (i + 1) h]`, `t = alpha / h - i`): the Hermite cubic through
    /// `F(alpha_i)`, `F(alpha_{i+1})` with the slopes `F'(alpha_i)`, `F'(alpha_{i+1})`, as
    /// `[c0, c1, c2, c3]` of `c0 + c1 t + c2 t^2 + c3 t^3`. `TABLE_NODES - 1` intervals and one unused
    /// entry: a power-of-two array, indexed by a masked index without a bounds check.
    table: Box<[[f64; 4]; TABLE_NODES]>,
}

const TABLE_NODES: usize = 2048; // a power of two (see `table`)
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
            last: (TABLE_NODES - 1) as f64,
            table: vec![[0.0; 4]; TABLE_NODES]
                .into_boxed_slice()
                .try_into()
                .expect("TABLE_NODES entries"),
        };
        let h = TABLE_RANGE_RAD / (TABLE_NODES - 1) as f64;
        m.h = h;
        m.inv_h = 1.0 / h;
        // `(F(alpha_i), h F'(alpha_i))` at the nodes `alpha_i = i h`.
        let nodes: Vec<(f64, f64)> = (0..TABLE_NODES)
            .map(|i| {
                let (f, df) = m.exact(i as f64 * h);
                (f, h * df)
            })
            .collect();
        for (c, w) in m.table.iter_mut().zip(nodes.windows(2)) {
            let ((f0, m0), (f1, m1)) = (w[0], w[1]);
            *c = [
                f0,
                m0,
                3.0 * (f1 - f0) - 2.0 * m0 - m1,
                2.0 * (f0 - f1) + m0 + m1,
            ];
        }
        m.table[TABLE_NODES - 1] = m.table[TABLE_NODES - 2];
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
        // Compare as a float first (NaN, too, goes to the exact branch, with the same one comparison): the
        // index then fits in an `i32`, whose conversion is one instruction and a clamp, where a `usize` one
        // is a dozen.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(x < self.last) {
            return self.beyond_table(alpha);
        }
        let i = x as i32;
        let t = x - f64::from(i);
        // 0 <= i < TABLE_NODES - 1: the mask changes nothing, it only proves the index in bounds.
        let [c0, c1, c2, c3] = self.table[i as usize & (TABLE_NODES - 1)];
        let v = c0 + t * (c1 + t * (c2 + t * c3));
        v.copysign(alpha)
    }

    /// The force beyond the table (large slip), out of the hot path.
    #[cold]
    #[inline(never)]
    fn beyond_table(&self, alpha: f64) -> f64 {
        self.exact(alpha).0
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
