//! Parametric cubic plan-view curves: OpenDRIVE `<paramPoly3>` (both `pRange` forms) and `<poly3>`.
//!
//! A curve is `c(p) = (u(p), v(p))` in the geometry's local frame, `u` and `v` cubics in `p`. Its local
//! heading is `theta(p) = atan2(v'(p), u'(p))`, its curvature `(u' v'' - v' u'') / (u'^2 + v'^2)^(3/2)`
//! and the rate of that curvature along the arc from the third derivatives. The arc length `L(p)` is
//! integrated numerically (Gauss-Legendre, 5 nodes on panels of at most 0.5 m) and inverted by Newton's
//! method, so a station `sigma` along the geometry maps to its parameter `p` whatever the
//! parameterisation:
//!
//! - `paramPoly3 pRange="normalized"`: `p` in `[0, 1]`;
//! - `paramPoly3 pRange="arcLength"`: `p` in `[0, length]`, which the standard takes as the arc length;
//!   it is one only approximately for a fitted cubic, so the integrated arc length is used here too;
//! - `poly3` (`v = a + b u + c u^2 + d u^3`, `u` the parameter): `p` in `[0, u_end]` with
//!   `L(u_end) = length`, found by Newton's method.
//!
//! For the two `paramPoly3` forms the station is the integrated arc length scaled by
//! `length / L(p_end)` so that the geometry spans exactly its declared `length` (the following geometries
//! and the lanes are placed by it); a file whose curve differs from its `length` by more than
//! [`LENGTH_TOLERANCE`] (relative) is refused.

/// Largest relative difference between a `paramPoly3`'s integrated arc length and its `length`.
pub(super) const LENGTH_TOLERANCE: f64 = 1e-3;

/// Longest parameter panel of the arc-length table, in metres of arc (about).
const PANEL_M: f64 = 0.5;

/// Gauss-Legendre nodes and weights on `[-1, 1]`, 5 points (exact for degree 9).
const GL_X: [f64; 5] = [
    0.0,
    -0.538_469_310_105_683_1,
    0.538_469_310_105_683_1,
    -0.906_179_845_938_664,
    0.906_179_845_938_664,
];
const GL_W: [f64; 5] = [
    0.568_888_888_888_888_9,
    0.478_628_670_499_366_47,
    0.478_628_670_499_366_47,
    0.236_926_885_056_189_08,
    0.236_926_885_056_189_08,
];

/// A cubic `a + b p + c p^2 + d p^3`, as `[a, b, c, d]`.
#[inline]
fn val(k: &[f64; 4], p: f64) -> f64 {
    k[0] + p * (k[1] + p * (k[2] + p * k[3]))
}

#[inline]
fn d1(k: &[f64; 4], p: f64) -> f64 {
    k[1] + p * (2.0 * k[2] + p * 3.0 * k[3])
}

#[inline]
fn d2(k: &[f64; 4], p: f64) -> f64 {
    2.0 * k[2] + 6.0 * k[3] * p
}

#[inline]
fn d3(k: &[f64; 4]) -> f64 {
    6.0 * k[3]
}

/// A parametric cubic plan-view curve with its arc-length table.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Cubic {
    u: [f64; 4],
    v: [f64; 4],
    /// The geometry's declared length: the station span.
    length: f64,
    /// `length / L(p_end)`: stations per metre of arc.
    scale: f64,
    /// Parameter knots `p_0 = 0 < ... < p_n = p_end` and the arc length `L(p_i)` at each.
    knots: Vec<f64>,
    arc: Vec<f64>,
}

impl Cubic {
    /// `<paramPoly3>` with coefficients `u = [aU, bU, cU, dU]`, `v = [aV, bV, cV, dV]`; `normalized` is
    /// `pRange="normalized"` (`p` in `[0, 1]`), else `p` in `[0, length]`. `Err` says what is wrong.
    pub(super) fn param_poly3(
        u: [f64; 4],
        v: [f64; 4],
        length: f64,
        normalized: bool,
    ) -> Result<Self, String> {
        let p_end = if normalized { 1.0 } else { length };
        let mut c = Self::with_table(u, v, length, p_end)?;
        let total = *c.arc.last().unwrap_or(&0.0);
        if (total - length).abs() > LENGTH_TOLERANCE * length {
            return Err(format!(
                "its arc length {total:.6} m differs from the geometry's length {length:.6} m by more \
                 than {} %",
                LENGTH_TOLERANCE * 100.0
            ));
        }
        c.scale = length / total;
        Ok(c)
    }

    /// `<poly3>`: `v(u) = a + b u + c u^2 + d u^3` over the `u` whose arc length is `length`.
    pub(super) fn poly3(coeffs: [f64; 4], length: f64) -> Result<Self, String> {
        let u = [0.0, 1.0, 0.0, 0.0];
        // The speed is at least 1, so the end lies in [0, length].
        let probe = Self::with_table(u, coeffs, length, length)?;
        let u_end = probe.param_of_arc(length);
        // (NaN too.)
        if u_end.is_nan() || u_end <= 0.0 {
            return Err("no positive u reaches the geometry's length".into());
        }
        let mut c = Self::with_table(u, coeffs, length, u_end)?;
        let total = *c.arc.last().unwrap_or(&0.0);
        c.scale = length / total;
        Ok(c)
    }

    fn with_table(u: [f64; 4], v: [f64; 4], length: f64, p_end: f64) -> Result<Self, String> {
        if u.iter().chain(&v).any(|x| !x.is_finite()) {
            return Err("its coefficients must be finite numbers".into());
        }
        if !(length.is_finite() && length > 0.0 && p_end.is_finite() && p_end > 0.0) {
            return Err("its length must be a positive number".into());
        }
        let n = ((length / PANEL_M).ceil() as usize).clamp(8, 1_000_000);
        let mut c = Self {
            u,
            v,
            length,
            scale: 1.0,
            knots: Vec::with_capacity(n + 1),
            arc: Vec::with_capacity(n + 1),
        };
        let h = p_end / n as f64;
        let mut total = 0.0;
        c.knots.push(0.0);
        c.arc.push(0.0);
        for i in 0..n {
            let (a, b) = (
                i as f64 * h,
                if i + 1 == n {
                    p_end
                } else {
                    (i + 1) as f64 * h
                },
            );
            total += c.arc_between(a, b);
            c.knots.push(b);
            c.arc.push(total);
        }
        // A cusp (zero speed) has no tangent: refuse it rather than divide by zero later.
        let min_speed = (0..=4 * n)
            .map(|j| c.speed(p_end * j as f64 / (4 * n) as f64))
            .fold(f64::INFINITY, f64::min);
        if min_speed.is_nan() || min_speed <= 1e-9 * length / p_end {
            return Err("the curve has a cusp (its tangent vanishes)".into());
        }
        Ok(c)
    }

    /// `|c'(p)|`.
    #[inline]
    fn speed(&self, p: f64) -> f64 {
        d1(&self.u, p).hypot(d1(&self.v, p))
    }

    /// Arc length between parameters `a` and `b` (Gauss-Legendre, 5 nodes).
    fn arc_between(&self, a: f64, b: f64) -> f64 {
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        r * GL_X
            .iter()
            .zip(GL_W)
            .map(|(x, w)| w * self.speed(m + r * x))
            .sum::<f64>()
    }

    /// The parameter at arc length `l` (clamped to the curve), by Newton's method in its panel.
    fn param_of_arc(&self, l: f64) -> f64 {
        let n = self.knots.len() - 1;
        if l <= 0.0 {
            return 0.0;
        }
        if l >= self.arc[n] {
            return self.knots[n];
        }
        let i = self
            .arc
            .partition_point(|&a| a <= l)
            .saturating_sub(1)
            .min(n - 1);
        let (pa, pb) = (self.knots[i], self.knots[i + 1]);
        let (la, lb) = (self.arc[i], self.arc[i + 1]);
        let mut p = pa + (pb - pa) * (l - la) / (lb - la);
        for _ in 0..20 {
            let f = la + self.arc_between(pa, p) - l;
            let step = f / self.speed(p);
            p = (p - step).clamp(pa, pb);
            if step.abs() <= 1e-14 * (1.0 + p.abs()) {
                break;
            }
        }
        p
    }

    /// The parameter at station `sigma` along the geometry.
    #[inline]
    fn param(&self, sigma: f64) -> f64 {
        self.param_of_arc(sigma / self.scale)
    }

    /// The declared length (the station span).
    pub(super) fn length(&self) -> f64 {
        self.length
    }

    /// Local pose `(u, v, theta)` at station `sigma`.
    pub(super) fn local(&self, sigma: f64) -> (f64, f64, f64) {
        let p = self.param(sigma);
        (
            val(&self.u, p),
            val(&self.v, p),
            d1(&self.v, p).atan2(d1(&self.u, p)),
        )
    }

    /// Curvature at station `sigma` per metre of station (the heading's rate along the station, which is
    /// the geometric curvature divided by the length scale).
    pub(super) fn curvature(&self, sigma: f64) -> f64 {
        let p = self.param(sigma);
        let (u1, v1) = (d1(&self.u, p), d1(&self.v, p));
        let (u2, v2) = (d2(&self.u, p), d2(&self.v, p));
        let dd = u1 * u1 + v1 * v1;
        (u1 * v2 - v1 * u2) / (dd * dd.sqrt()) / self.scale
    }

    /// Rate of [`Cubic::curvature`] along the station, 1/m^2.
    pub(super) fn curvature_rate(&self, sigma: f64) -> f64 {
        let p = self.param(sigma);
        let (u1, v1) = (d1(&self.u, p), d1(&self.v, p));
        let (u2, v2) = (d2(&self.u, p), d2(&self.v, p));
        let (u3, v3) = (d3(&self.u), d3(&self.v));
        let dd = u1 * u1 + v1 * v1;
        let num = u1 * v2 - v1 * u2;
        let num_p = u1 * v3 - v1 * u3;
        let dd_p = 2.0 * (u1 * u2 + v1 * v2);
        // d kappa / dp, then / (ds/dp) with ds = |c'| dp, and the station scale twice.
        let dk_dp = num_p / (dd * dd.sqrt()) - 1.5 * num * dd_p / (dd * dd * dd.sqrt());
        dk_dp / dd.sqrt() / (self.scale * self.scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A circular arc of radius `r` and angle `phi` as a cubic Bezier (control distance
    /// `4/3 tan(phi/4) r`), written as paramPoly3 over `p` in `[0, 1]`.
    pub(in super::super) fn bezier_arc(r: f64, phi: f64) -> ([f64; 4], [f64; 4]) {
        let k = 4.0 / 3.0 * (phi / 4.0).tan() * r;
        let p0 = (0.0, 0.0);
        let p1 = (k, 0.0);
        let p3 = (r * phi.sin(), r * (1.0 - phi.cos()));
        let p2 = (p3.0 - k * phi.cos(), p3.1 - k * phi.sin());
        let coef = |a: f64, b: f64, c: f64, d: f64| {
            [
                a,
                3.0 * (b - a),
                3.0 * (a - 2.0 * b + c),
                d - a + 3.0 * (b - c),
            ]
        };
        (coef(p0.0, p1.0, p2.0, p3.0), coef(p0.1, p1.1, p2.1, p3.1))
    }

    #[test]
    fn a_straight_param_poly3_is_exact_in_both_ranges() {
        // u = 2 p over [0, 1] (normalized) and u = p over [0, 2] (arcLength): a 2 m line.
        let a = Cubic::param_poly3([0.0, 2.0, 0.0, 0.0], [0.0; 4], 2.0, true).unwrap();
        let b = Cubic::param_poly3([0.0, 1.0, 0.0, 0.0], [0.0; 4], 2.0, false).unwrap();
        for c in [a, b] {
            let (u, v, th) = c.local(1.25);
            assert!((u - 1.25).abs() < 1e-14 && v == 0.0 && th == 0.0);
            assert_eq!(c.curvature(0.7), 0.0);
        }
    }

    #[test]
    fn non_uniform_parameter_is_mapped_by_arc_length() {
        // u = p^2 + p over [0, 1]: a 2 m line travelled at speed 1 + 2p; the station is the arc length.
        let c = Cubic::param_poly3([0.0, 1.0, 1.0, 0.0], [0.0; 4], 2.0, true).unwrap();
        for s in [0.0, 0.3, 1.0, 1.7, 2.0] {
            assert!(
                (c.local(s).0 - s).abs() < 1e-12,
                "s = {s}: {:?}",
                c.local(s)
            );
        }
    }

    #[test]
    fn bezier_arc_matches_the_circle() {
        let (r, phi) = (100.0, 0.5);
        let (u, v) = bezier_arc(r, phi);
        // The Bezier's own arc length (close to r phi).
        let probe = Cubic::with_table(u, v, r * phi, 1.0).unwrap();
        let len = *probe.arc.last().unwrap();
        assert!((len - r * phi).abs() < 1e-3 * r * phi);
        let c = Cubic::param_poly3(u, v, len, true).unwrap();
        for j in 0..=20 {
            let s = len * j as f64 / 20.0;
            let (x, y, th) = c.local(s);
            // On the circle of centre (0, r), tangent at right angles to the radius, curvature 1/r.
            assert!(
                ((x * x + (y - r).powi(2)).sqrt() - r).abs() < 2e-4,
                "s = {s}"
            );
            assert!((th - x.atan2(r - y)).abs() < 2e-5, "s = {s}");
            assert!(
                (c.curvature(s) * r - 1.0).abs() < 2e-3,
                "s = {s}: {}",
                c.curvature(s)
            );
            assert!(c.curvature_rate(s).abs() < 1e-5);
            // The heading of a station step agrees with the curvature (the derivatives are right).
            if s + 1e-3 <= len {
                let th2 = c.local(s + 1e-3).2;
                assert!(((th2 - th) / 1e-3 - c.curvature(s + 5e-4)).abs() < 1e-7);
                let rate = (c.curvature(s + 1e-3) - c.curvature(s)) / 1e-3;
                assert!((rate - c.curvature_rate(s + 5e-4)).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn poly3_reaches_its_length_and_has_the_graph_curvature() {
        let (a, b, cc, d) = (0.0, 0.0, 1e-3, -4e-6);
        let c = Cubic::poly3([a, b, cc, d], 120.0).unwrap();
        let (u_end, v_end, _) = c.local(120.0);
        // The arc length of the graph from 0 to u_end, by a fine trapezoid rule, is the length.
        let n = 200_000;
        let slope = |u: f64| b + 2.0 * cc * u + 3.0 * d * u * u;
        let mut l = 0.0;
        for i in 0..n {
            let (u0, u1) = (
                u_end * i as f64 / n as f64,
                u_end * (i + 1) as f64 / n as f64,
            );
            l += 0.5
                * (u1 - u0)
                * ((1.0 + slope(u0).powi(2)).sqrt() + (1.0 + slope(u1).powi(2)).sqrt());
        }
        assert!((l - 120.0).abs() < 1e-6, "{l}");
        assert!((v_end - (a + b * u_end + cc * u_end * u_end + d * u_end.powi(3))).abs() < 1e-12);
        // Curvature of a graph: v'' / (1 + v'^2)^(3/2).
        let (u, _, th) = c.local(60.0);
        let k = (2.0 * cc + 6.0 * d * u) / (1.0 + slope(u).powi(2)).powf(1.5);
        assert!((c.curvature(60.0) - k).abs() < 1e-12);
        assert!((th - slope(u).atan()).abs() < 1e-12);
    }

    #[test]
    fn bad_curves_are_refused() {
        assert!(
            Cubic::param_poly3([0.0, 1.0, 0.0, 0.0], [0.0; 4], 2.0, true)
                .unwrap_err()
                .contains("differs")
        );
        assert!(Cubic::param_poly3([0.0; 4], [0.0; 4], 2.0, true).is_err());
        assert!(Cubic::poly3([0.0, f64::NAN, 0.0, 0.0], 2.0).is_err());
    }
}
