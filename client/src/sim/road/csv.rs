//! Roads from CSV: a header naming the columns `s, curvature` and optionally `x, y, heading`.

use super::{advance, err, Road};
use crate::error::ClientError;

impl Road {
    /// CSV with a header naming the columns: `s, curvature` and optionally `x, y, heading` (all three).
    /// Without positions the line is integrated from the curvature, starting at the origin heading east.
    pub fn from_csv(name: &str, text: &str) -> Result<Self, ClientError> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        let headers = rdr
            .headers()
            .map_err(|e| err(format!("CSV header: {e}")))?
            .clone();
        let col = |n: &str| headers.iter().position(|h| h.eq_ignore_ascii_case(n));
        let (Some(is), Some(ik)) = (col("s"), col("curvature")) else {
            return Err(err(
                "CSV needs columns `s` and `curvature` (and optionally `x`, `y`, `heading`)",
            ));
        };
        let pos = match (col("x"), col("y"), col("heading")) {
            (Some(a), Some(b), Some(c)) => Some((a, b, c)),
            (None, None, None) => None,
            _ => {
                return Err(err(
                    "CSV columns `x`, `y`, `heading` come together or not at all",
                ))
            }
        };
        let (mut s, mut k, mut x, mut y, mut h) = (vec![], vec![], vec![], vec![], vec![]);
        for (line, rec) in rdr.records().enumerate() {
            let rec = rec.map_err(|e| err(format!("CSV record {}: {e}", line + 2)))?;
            let num = |i: usize| -> Result<f64, ClientError> {
                let f = rec.get(i).unwrap_or("");
                f.parse::<f64>()
                    .map_err(|_| err(format!("CSV line {}: `{f}` is not a number", line + 2)))
            };
            s.push(num(is)?);
            k.push(num(ik)?);
            if let Some((a, b, c)) = pos {
                x.push(num(a)?);
                y.push(num(b)?);
                h.push(num(c)?);
            }
        }
        if pos.is_some() {
            return Self::from_samples(name, s, x, y, h, k);
        }
        // Integrate: curvature linear between rows.
        let n = s.len();
        if n < 2 {
            return Err(err("a road needs at least two samples"));
        }
        let (mut xx, mut yy, mut hh) = (0.0, 0.0, 0.0);
        x.push(0.0);
        y.push(0.0);
        h.push(0.0);
        for i in 1..n {
            let len = s[i] - s[i - 1];
            if len.is_nan() || len <= 0.0 {
                return Err(err("road stations s must be strictly increasing"));
            }
            (xx, yy, hh) = advance((xx, yy, hh), k[i - 1], k[i], len);
            x.push(xx);
            y.push(yy);
            h.push(hh);
        }
        Self::from_samples(name, s, x, y, h, k)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::straight_clothoid_arc;
    use super::*;

    #[test]
    fn clothoid_heading_and_csv_round_trip() {
        let segs = straight_clothoid_arc();
        let road = Road::from_segments("c", (1.0, 2.0, 0.3), &segs, 0.5).unwrap();
        let mut hint = 0;
        // heading after the clothoid: 0.3 + 0.5 * 0.01 * 50
        let p = road.point(70.0, &mut hint);
        assert!((p.heading - (0.3 + 0.25)).abs() < 1e-9);
        assert!((road.curvature(45.0, &mut hint) - 0.005).abs() < 1e-9);
        // s, curvature CSV integrates to the same shape (up to the start pose).
        let mut csv = String::from("s,curvature\n");
        for i in 0..=200 {
            let s = i as f64 * 0.5;
            csv += &format!("{s},{}\n", road.curvature(s, &mut hint));
        }
        let r2 = Road::from_csv("c2", &csv).unwrap();
        let a = road.point(100.0, &mut hint);
        let b = r2.point(100.0, &mut 0);
        assert!((b.heading - (a.heading - 0.3)).abs() < 1e-6);
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let (dx, dy) = (a.x - 1.0, a.y - 2.0);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        assert!((lx - b.x).abs() < 1e-3 && (ly - b.y).abs() < 1e-3);
    }

    #[test]
    fn heading_is_unwrapped() {
        let csv = "s,x,y,curvature,heading\n0,0,0,0,3.1\n1,-1,0,0,-3.1\n2,-2,0,0,-3.0\n";
        let r = Road::from_csv("w", csv).unwrap();
        let p = r.point(1.5, &mut 0);
        assert!((p.heading - (std::f64::consts::TAU - 3.05)).abs() < 1e-12);
    }
}
