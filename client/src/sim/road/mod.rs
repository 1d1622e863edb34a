//! Road reference lines: built-in (straights, arcs, clothoids), CSV (`csv.rs`: `s, x, y, curvature,
//! heading` or `s, curvature`) and the plan view of an OpenDRIVE `.xodr` file (`xodr.rs`: line, arc,
//! spiral).
//!
//! A road is a table of samples `(s, x, y, heading, curvature)` (heading unwrapped, curvature > 0 a left
//! turn). Between samples the position is a cubic Hermite curve through the sample positions with the
//! sample headings as tangents, the heading is linear in `s`, and the geometric curvature used by the
//! vehicle's road-relative (Frenet) kinematics is the slope of that heading, `(h_{i+1} - h_i) / ds`, so the
//! kinematics and the geometry agree exactly. Beyond either end the road continues straight.

use std::path::Path;

use serde::Serialize;

use crate::error::ClientError;

mod csv;
mod cubic;
mod lanes;
mod xodr;

pub use lanes::LaneChoice;

/// One piece of a built-in road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "camelCase", tag = "type")]
pub enum Segment {
    Straight {
        length: f64,
    },
    Arc {
        length: f64,
        curvature: f64,
    },
    /// Curvature linear in `s` from `curvature_start` to `curvature_end` (an Euler spiral).
    Clothoid {
        length: f64,
        curvature_start: f64,
        curvature_end: f64,
    },
}

impl Segment {
    pub fn length(&self) -> f64 {
        match *self {
            Segment::Straight { length }
            | Segment::Arc { length, .. }
            | Segment::Clothoid { length, .. } => length,
        }
    }

    /// Curvature at `sigma` metres into the segment.
    fn curvature(&self, sigma: f64) -> f64 {
        match *self {
            Segment::Straight { .. } => 0.0,
            Segment::Arc { curvature, .. } => curvature,
            Segment::Clothoid {
                length,
                curvature_start,
                curvature_end,
            } => curvature_start + (curvature_end - curvature_start) * sigma / length,
        }
    }
}

/// The road and vehicle pose at one station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadPoint {
    pub x: f64,
    pub y: f64,
    /// Unit tangent.
    pub tx: f64,
    pub ty: f64,
    /// Heading (rad, unwrapped).
    pub heading: f64,
}

fn err(msg: impl Into<String>) -> ClientError {
    ClientError::Road(msg.into())
}

/// One sample of the reference line and the interval `[s, s_next)` that starts at it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    s: f64,
    x: f64,
    y: f64,
    h: f64,
    tx: f64,
    ty: f64,
    /// Curvature as given (file) or exact (built-in, OpenDRIVE); for reports and speed profiles.
    k: f64,
    /// `(h_{i+1} - h_i) / (s_{i+1} - s_i)`, the curvature of the interpolated heading on `[s_i, s_{i+1})`
    /// (0 at the last sample).
    k_geo: f64,
    /// End of the run of intervals from this one on with the same `k_geo` (at most the last station): the
    /// kinematic curvature is `k_geo` on all of `[s, k_geo_until)`.
    k_geo_until: f64,
}

/// A station interval `[lo, hi)` on which the kinematic curvature is `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CurvatureCell {
    lo: f64,
    hi: f64,
    k: f64,
}

/// Where on the road the last kinematic-curvature lookup was: the search hint and the interval of constant
/// curvature found. The integrator's stages and consecutive steps stay within centimetres of each other,
/// so most lookups are two comparisons ([`Road::kinematic_curvature_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadCursor {
    hint: usize,
    cell: CurvatureCell,
}

impl Default for RoadCursor {
    fn default() -> Self {
        Self {
            hint: 0,
            // Empty: the first lookup searches.
            cell: CurvatureCell {
                lo: f64::INFINITY,
                hi: f64::NEG_INFINITY,
                k: 0.0,
            },
        }
    }
}

/// A sampled reference line.
///
/// The samples are one array of [`Node`]s (not one array per column): a lookup in the hot loop touches one
/// or two cache lines and one bounds check.
#[derive(Debug, Clone)]
pub struct Road {
    name: String,
    nodes: Vec<Node>,
}

/// How to read an OpenDRIVE road: which line to drive and, in a file of several roads, which road.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RoadOptions {
    /// The line driven: a lane's centre (default: the first driving lane on the right) or the reference
    /// line.
    pub lane: LaneChoice,
    /// The `id` of the `<road>` to drive; needed when the file has several (links and junctions are not
    /// followed).
    pub road_id: Option<String>,
}

/// Default sample spacing of built-in and OpenDRIVE roads, m.
pub const SAMPLE_SPACING_M: f64 = 0.5;

impl Road {
    /// Build from samples. `heading` is unwrapped here; `s` must be strictly increasing.
    pub fn from_samples(
        name: impl Into<String>,
        s: Vec<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
        heading: Vec<f64>,
        curvature: Vec<f64>,
    ) -> Result<Self, ClientError> {
        let n = s.len();
        if n < 2 {
            return Err(err("a road needs at least two samples"));
        }
        if [x.len(), y.len(), heading.len(), curvature.len()] != [n; 4] {
            return Err(err("road columns have different lengths"));
        }
        if s.windows(2).any(|w| w[1] <= w[0]) {
            return Err(err("road stations s must be strictly increasing"));
        }
        let all = s
            .iter()
            .chain(&x)
            .chain(&y)
            .chain(&heading)
            .chain(&curvature);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(err("road samples must be finite numbers"));
        }
        let mut h = heading;
        for i in 1..n {
            let tau = std::f64::consts::TAU;
            let d = h[i] - h[i - 1];
            h[i] -= tau * (d / tau).round();
        }
        let nodes = (0..n)
            .map(|i| Node {
                s: s[i],
                x: x[i],
                y: y[i],
                h: h[i],
                tx: h[i].cos(),
                ty: h[i].sin(),
                k: curvature[i],
                k_geo: if i + 1 < n {
                    (h[i + 1] - h[i]) / (s[i + 1] - s[i])
                } else {
                    0.0
                },
                k_geo_until: 0.0,
            })
            .collect::<Vec<Node>>();
        let mut nodes = nodes;
        let mut until = s[n - 1];
        for i in (0..n - 1).rev() {
            if i + 1 < n - 1 && nodes[i + 1].k_geo.to_bits() != nodes[i].k_geo.to_bits() {
                until = nodes[i + 1].s;
            }
            nodes[i].k_geo_until = until;
        }
        nodes[n - 1].k_geo_until = s[n - 1];
        Ok(Self {
            name: name.into(),
            nodes,
        })
    }

    /// Integrate a chain of segments from the pose `(x0, y0, heading0)`, sampled every `ds` metres.
    pub fn from_segments(
        name: impl Into<String>,
        start: (f64, f64, f64),
        segments: &[Segment],
        ds: f64,
    ) -> Result<Self, ClientError> {
        if let Some(bad) = segments
            .iter()
            .find(|g| g.length().is_nan() || g.length() <= 0.0)
        {
            return Err(err(format!("segment length must be positive: {bad:?}")));
        }
        let pieces: Vec<Piece> = segments.iter().map(|g| Piece::Seg(*g)).collect();
        integrate(start, &pieces, ds, &[])?.into_road(name)
    }

    /// Load a road from `.csv` or `.xodr` (by extension), an OpenDRIVE file with the default
    /// [`RoadOptions`] (the centre of the first driving lane on the right).
    pub fn from_file(path: &Path) -> Result<Self, ClientError> {
        Self::from_file_with(path, &RoadOptions::default())
    }

    /// Load a road from `.csv` or `.xodr` (by extension); `opts` says how to read an OpenDRIVE file
    /// (a CSV is a line already).
    pub fn from_file_with(path: &Path, opts: &RoadOptions) -> Result<Self, ClientError> {
        let text = std::fs::read_to_string(path).map_err(|e| ClientError::io("read", path, e))?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "xodr" => Self::from_xodr_with(&name, &text, opts),
            "csv" => Self::from_csv(&name, &text),
            _ => Err(err("expected a .csv or .xodr extension")),
        }
        .map_err(|e| ClientError::input("road file", path, e))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    #[inline]
    pub fn length(&self) -> f64 {
        self.end_s() - self.start_s()
    }

    #[inline]
    pub fn start_s(&self) -> f64 {
        self.nodes[0].s
    }

    #[inline]
    pub fn end_s(&self) -> f64 {
        self.nodes[self.nodes.len() - 1].s
    }

    /// Index `i` with `s_i <= s < s_{i+1}` (clamped to the table), searched from `hint` and stored back.
    #[inline(always)]
    fn index(&self, s: f64, hint: &mut usize) -> usize {
        let nd = &self.nodes;
        let n = nd.len();
        let i = (*hint).min(n - 2);
        // The common cases: the same interval as last time, or the next one.
        if s >= nd[i].s {
            if s < nd[i + 1].s {
                return i;
            }
            if i + 2 < n && s < nd[i + 2].s {
                *hint = i + 1;
                return i + 1;
            }
        }
        self.index_walk(s, hint)
    }

    /// [`Road::index`] beyond the next interval: walk from the hint, or bisect if far.
    #[cold]
    #[inline(never)]
    fn index_walk(&self, s: f64, hint: &mut usize) -> usize {
        let nd = &self.nodes;
        let n = nd.len();
        let mut i = (*hint).min(n - 2);
        if s >= nd[i].s {
            if i + 2 < n && s >= nd[i + 1].s {
                if s - nd[i + 1].s > 64.0 * (nd[i + 1].s - nd[i].s) {
                    i = self.search(s);
                } else {
                    while i + 2 < n && s >= nd[i + 1].s {
                        i += 1;
                    }
                }
            }
        } else if nd[i].s - s > 64.0 * (nd[i + 1].s - nd[i].s) {
            i = self.search(s);
        } else {
            while i > 0 && s < nd[i].s {
                i -= 1;
            }
        }
        *hint = i;
        i
    }

    /// Index `i` with `s_i <= s < s_{i+1}` (clamped), by bisection.
    #[cold]
    fn search(&self, s: f64) -> usize {
        self.nodes
            .partition_point(|v| v.s <= s)
            .saturating_sub(1)
            .min(self.nodes.len() - 2)
    }

    /// Curvature of the interpolated heading at `s` (0 beyond the ends): the one the kinematics use.
    #[inline(always)]
    pub fn kinematic_curvature(&self, s: f64, hint: &mut usize) -> f64 {
        if s < self.start_s() || s >= self.end_s() {
            return 0.0;
        }
        self.nodes[self.index(s, hint)].k_geo
    }

    /// [`Road::kinematic_curvature`] through a cursor: the same value, searched only when `s` leaves the
    /// cursor's interval of constant curvature.
    #[inline(always)]
    pub fn kinematic_curvature_at(&self, s: f64, cursor: &mut RoadCursor) -> f64 {
        let c = &cursor.cell;
        if s >= c.lo && s < c.hi {
            return c.k;
        }
        self.curvature_cell(s, cursor)
    }

    /// Find the interval of constant kinematic curvature around `s`, store it in the cursor, return `k`.
    /// Cold: the integrator's fast path then keeps its registers across the rare call.
    #[cold]
    #[inline(never)]
    fn curvature_cell(&self, s: f64, cursor: &mut RoadCursor) -> f64 {
        let (start, end) = (self.start_s(), self.end_s());
        let cell = if s < start {
            CurvatureCell {
                lo: f64::NEG_INFINITY,
                hi: start,
                k: 0.0,
            }
        } else if s >= end {
            CurvatureCell {
                lo: end,
                hi: f64::INFINITY,
                k: 0.0,
            }
        } else if s.is_nan() {
            // No interval contains NaN: answer as `kinematic_curvature` does, keep the cursor.
            return self.kinematic_curvature(s, &mut cursor.hint);
        } else {
            let a = &self.nodes[self.index(s, &mut cursor.hint)];
            CurvatureCell {
                lo: a.s,
                hi: a.k_geo_until,
                k: a.k_geo,
            }
        };
        cursor.cell = cell;
        cell.k
    }

    /// Curvature as given by the source, linear between samples (0 beyond the ends).
    #[inline]
    pub fn curvature(&self, s: f64, hint: &mut usize) -> f64 {
        if s < self.start_s() || s > self.end_s() {
            return 0.0;
        }
        let i = self.index(s, hint);
        let (a, b) = (&self.nodes[i], &self.nodes[i + 1]);
        let u = (s - a.s) / (b.s - a.s);
        a.k + u * (b.k - a.k)
    }

    /// Heading at `s` (rad, unwrapped): linear between samples, constant beyond the ends (the road
    /// continues straight). The same as [`Road::point`]'s.
    #[inline]
    pub fn heading(&self, s: f64, hint: &mut usize) -> f64 {
        let (first, last) = (&self.nodes[0], &self.nodes[self.nodes.len() - 1]);
        if s < first.s {
            return first.h;
        }
        if s >= last.s {
            return last.h;
        }
        let i = self.index(s, hint);
        let (a, b) = (&self.nodes[i], &self.nodes[i + 1]);
        a.h + (s - a.s) / (b.s - a.s) * (b.h - a.h)
    }

    /// Mean curvature over the stations `[from, to]` (the look-ahead window `[s, s + l_s]`): the
    /// heading change over the window divided by its length, `(h(to) - h(from)) / (to - from)`. This
    /// is exactly the mean of the curvature the vehicle's kinematics use ([`Road::kinematic_curvature`],
    /// constant between samples), whatever the window; against the source's curvature (exact at the
    /// samples, linear between them) it is exact for windows that start and end on samples, and to
    /// within that linear interpolation at the two ends otherwise. An empty window (`to == from`) gives
    /// the kinematic curvature at `from`. Beyond the ends the road is straight (curvature 0).
    pub fn mean_curvature(&self, from: f64, to: f64) -> f64 {
        let mut hint = self.search(from.clamp(self.start_s(), self.end_s()));
        if to == from {
            return self.kinematic_curvature(from, &mut hint);
        }
        let h0 = self.heading(from, &mut hint);
        let mut hint = self.search(to.clamp(self.start_s(), self.end_s()));
        (self.heading(to, &mut hint) - h0) / (to - from)
    }

    /// Position, tangent and heading at station `s`.
    #[inline]
    pub fn point(&self, s: f64, hint: &mut usize) -> RoadPoint {
        self.point_and_curvature(s, hint).0
    }

    /// [`Road::point`] and [`Road::kinematic_curvature`] at `s`, with one lookup. Always inlined: each caller
    /// uses a part of it (the bearings neither the heading nor the curvature), the rest is then not computed.
    #[inline(always)]
    fn point_and_curvature(&self, s: f64, hint: &mut usize) -> (RoadPoint, f64) {
        let end = |a: &Node, d: f64| RoadPoint {
            x: a.x + d * a.tx,
            y: a.y + d * a.ty,
            tx: a.tx,
            ty: a.ty,
            heading: a.h,
        };
        let first = &self.nodes[0];
        if s < first.s {
            return (end(first, s - first.s), 0.0);
        }
        let last = &self.nodes[self.nodes.len() - 1];
        if s >= last.s {
            return (end(last, s - last.s), 0.0);
        }
        let i = self.index(s, hint);
        let (a, b) = (&self.nodes[i], &self.nodes[i + 1]);
        let dl = b.s - a.s;
        let u = (s - a.s) / dl;
        let (u2, u3) = (u * u, u * u * u);
        let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
        let h10 = (u3 - 2.0 * u2 + u) * dl;
        let h01 = -2.0 * u3 + 3.0 * u2;
        let h11 = (u3 - u2) * dl;
        let x = h00 * a.x + h10 * a.tx + h01 * b.x + h11 * b.tx;
        let y = h00 * a.y + h10 * a.ty + h01 * b.y + h11 * b.ty;
        let heading = a.h + u * (b.h - a.h);
        // Tangent: normalised chord of the two sample tangents (cheaper than sin/cos, same to O(ds^2 k^2)).
        let (ax, ay) = (a.tx + u * (b.tx - a.tx), a.ty + u * (b.ty - a.ty));
        let inv = 1.0 / (ax * ax + ay * ay).sqrt();
        (
            RoadPoint {
                x,
                y,
                tx: ax * inv,
                ty: ay * inv,
                heading,
            },
            a.k_geo,
        )
    }

    /// The station and signed lateral offset (> 0 left of the line) of point `(px, py)`, by Newton's method
    /// on `(p - c(s)) . t(s) = 0` started at `s_guess`.
    #[inline]
    pub fn project(&self, px: f64, py: f64, s_guess: f64, hint: &mut usize) -> (f64, f64) {
        let mut s = s_guess;
        let mut lat = 0.0;
        for _ in 0..12 {
            let (p, k) = self.point_and_curvature(s, hint);
            let (dx, dy) = (px - p.x, py - p.y);
            let along = dx * p.tx + dy * p.ty;
            lat = p.tx * dy - p.ty * dx;
            let denom = (1.0 - k * lat).max(0.1);
            let step = along / denom;
            s += step;
            // The lateral offset moves by O(step * heading change) with the last step: below 1e-8 m.
            if step.abs() < 1e-7 {
                break;
            }
        }
        (s, lat)
    }
}

/// From the pose `(x, y, heading)`, `len` metres along a curve whose curvature goes linearly from `ka`
/// to `kb`: the heading exactly, the position by Simpson's rule on 8 panels. The one integrator of the
/// built-in, OpenDRIVE and curvature-only CSV roads.
fn advance((x, y, h): (f64, f64, f64), ka: f64, kb: f64, len: f64) -> (f64, f64, f64) {
    let head = |sig: f64| h + ka * sig + (kb - ka) * sig * sig / (2.0 * len);
    let n = 8;
    let step = len / n as f64;
    let (mut sx, mut sy) = (0.0, 0.0);
    for j in 0..=n {
        let w = if j == 0 || j == n {
            1.0
        } else if j % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let a = head(j as f64 * step);
        sx += w * a.cos();
        sy += w * a.sin();
    }
    (x + sx * step / 3.0, y + sy * step / 3.0, head(len))
}

/// Where an element of a source file is, for errors: `<laneSection> (line 52)`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Where {
    element: String,
    line: u32,
}

impl Where {
    #[cfg(test)]
    fn line(line: u32) -> Self {
        Self {
            element: "test".into(),
            line,
        }
    }
}

impl std::fmt::Display for Where {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "<{}> (line {})", self.element, self.line)
    }
}

/// One piece of a plan view: a built-in segment (line, arc, clothoid: curvature linear in `s`,
/// integrated by [`advance`]) or a parametric cubic (`poly3`, `paramPoly3`: exact position and heading).
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    Seg(Segment),
    Cubic(cubic::Cubic),
}

impl Piece {
    fn length(&self) -> f64 {
        match self {
            Piece::Seg(g) => g.length(),
            Piece::Cubic(c) => c.length(),
        }
    }

    /// Curvature at `sigma` metres into the piece.
    fn curvature(&self, sigma: f64) -> f64 {
        match self {
            Piece::Seg(g) => g.curvature(sigma),
            Piece::Cubic(c) => c.curvature(sigma),
        }
    }

    /// Rate of the curvature along the piece, 1/m^2.
    fn curvature_rate(&self, sigma: f64) -> f64 {
        match *self {
            Piece::Seg(Segment::Clothoid {
                length,
                curvature_start,
                curvature_end,
            }) => (curvature_end - curvature_start) / length,
            Piece::Seg(_) => 0.0,
            Piece::Cubic(ref c) => c.curvature_rate(sigma),
        }
    }
}

/// A plan view integrated and sampled: the stations, the poses and curvatures at them, and where each
/// piece starts (its station and its origin pose: the pose at its start for a segment, the local frame's
/// origin for a cubic).
#[derive(Debug, Clone)]
struct Samples {
    s: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
    h: Vec<f64>,
    k: Vec<f64>,
    bounds: Vec<f64>,
    origins: Vec<(f64, f64, f64)>,
    pieces: Vec<Piece>,
}

impl Samples {
    fn into_road(self, name: impl Into<String>) -> Result<Road, ClientError> {
        Road::from_samples(name, self.s, self.x, self.y, self.h, self.k)
    }

    /// Index of the piece that holds station `s` (the later one at a boundary).
    fn piece_at(&self, s: f64) -> usize {
        let n = self.pieces.len();
        match self.bounds.iter().rposition(|&b| b <= s) {
            Some(i) if i < n => i,
            Some(_) => n - 1,
            None => 0,
        }
    }

    /// Curvature and its rate at station `s`.
    fn curvature_and_rate(&self, s: f64) -> (f64, f64) {
        let i = self.piece_at(s);
        let sigma = s - self.bounds[i];
        (
            self.pieces[i].curvature(sigma),
            self.pieces[i].curvature_rate(sigma),
        )
    }
}

/// `pose` composed with the local pose `(u, v, theta)`.
fn compose((x, y, h): (f64, f64, f64), (u, v, th): (f64, f64, f64)) -> (f64, f64, f64) {
    let (sn, cs) = h.sin_cos();
    (x + u * cs - v * sn, y + u * sn + v * cs, h + th)
}

/// The origin whose composition with `local` is `pose`.
fn origin_of((x, y, h): (f64, f64, f64), (u, v, th): (f64, f64, f64)) -> (f64, f64, f64) {
    let h0 = h - th;
    let (sn, cs) = h0.sin_cos();
    (x - (u * cs - v * sn), y - (u * sn + v * cs), h0)
}

/// Integrate a chain of pieces from the pose `start`, sampled every `ds` metres and at the piece
/// boundaries and the `extra` stations. Each piece starts where the previous one ends (position and
/// heading): segments by [`advance`], cubics placed so that their start and start tangent continue the
/// chain.
fn integrate(
    start: (f64, f64, f64),
    pieces: &[Piece],
    ds: f64,
    extra: &[f64],
) -> Result<Samples, ClientError> {
    if pieces.is_empty() {
        return Err(err("a road needs at least one segment"));
    }
    if ds.is_nan() || ds <= 0.0 {
        return Err(err("sample spacing must be positive"));
    }
    // Piece boundaries in s.
    let mut bounds = vec![0.0];
    for g in pieces {
        bounds.push(bounds.last().unwrap() + g.length());
    }
    let total = *bounds.last().unwrap();
    let mut out = Samples {
        s: Vec::new(),
        x: Vec::new(),
        y: Vec::new(),
        h: Vec::new(),
        k: Vec::new(),
        bounds,
        origins: vec![start; pieces.len()],
        pieces: pieces.to_vec(),
    };
    let kappa = |s: f64| -> f64 {
        let i = out.piece_at(s);
        pieces[i].curvature(s - out.bounds[i])
    };
    // Stations: a uniform grid plus the piece boundaries (and the extra stations), so each interval has
    // one smooth curvature.
    let mut st: Vec<f64> = (0..)
        .map(|i| i as f64 * ds)
        .take_while(|&s| s < total - 1e-9)
        .collect();
    st.extend_from_slice(&out.bounds[1..]);
    st.extend(extra.iter().copied().filter(|&s| s > 0.0 && s < total));
    st.sort_by(|a, b| a.total_cmp(b));
    st.dedup_by(|a, b| (*a - *b).abs() < 1e-6 * ds);

    let (mut x, mut y, mut h) = start;
    let mut xs = vec![x];
    let mut ys = vec![y];
    let mut hs = vec![h];
    let mut ks = vec![kappa(0.0)];
    let mut entered = vec![false; pieces.len()];
    let mut origins = vec![start; pieces.len()];
    for w in st.windows(2) {
        let (a, b) = (w[0], w[1]);
        let i = out.piece_at(a + 1e-9 * (b - a));
        let b0 = out.bounds[i];
        match &pieces[i] {
            Piece::Seg(_) => {
                if !entered[i] {
                    entered[i] = true;
                    origins[i] = (x, y, h);
                }
                // Curvature is linear on [a, b].
                let (ka, kb) = (kappa_right(&kappa, a, b), kappa_left(&kappa, a, b));
                (x, y, h) = advance((x, y, h), ka, kb, b - a);
            }
            Piece::Cubic(c) => {
                if !entered[i] {
                    entered[i] = true;
                    origins[i] = origin_of((x, y, h), c.local(a - b0));
                }
                (x, y, h) = compose(origins[i], c.local(b - b0));
            }
        }
        xs.push(x);
        ys.push(y);
        hs.push(h);
        ks.push(kappa(b.min(total - 1e-12)));
    }
    out.origins = origins;
    (out.s, out.x, out.y, out.h, out.k) = (st, xs, ys, hs, ks);
    Ok(out)
}

/// Simpson's rule on 8 panels of `f` over `[a, b]`, the end nodes nudged inside the interval (so a
/// piecewise formula is taken on the interval's side).
fn simpson8(mut f: impl FnMut(f64) -> f64, a: f64, b: f64) -> f64 {
    let n = 8;
    let step = (b - a) / n as f64;
    let mut sum = 0.0;
    for j in 0..=n {
        let w = if j == 0 || j == n {
            1.0
        } else if j % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let s = if j == 0 {
            a + 1e-9 * (b - a)
        } else if j == n {
            b - 1e-9 * (b - a)
        } else {
            a + j as f64 * step
        };
        sum += w * f(s);
    }
    sum * step / 3.0
}

/// The centre of a lane as a road: at each station `s` of the reference line, the point `t(s)` to its
/// left, with heading `h + atan2(t', 1 - k t)` and curvature
/// `(k (a^2 + b^2) + a b' - b a') / (a^2 + b^2)^(3/2)`, `a = 1 - k t`, `b = t'` (the offset curve's; with
/// constant `t` it is `k / (1 - k t)` and the heading is the reference line's); stations are the lane
/// centre's own arc length `integral sqrt(a^2 + b^2) ds` (Simpson, 8 panels per interval).
fn lane_centre_road(
    name: String,
    smp: &Samples,
    lanes: &lanes::LanesSpec,
    path: &lanes::LanePath,
) -> Result<Road, ClientError> {
    let centre = |s: f64| lanes.centre(path, s);
    // The lane centre must be a curve: away from the reference line's centres of curvature, and the lane
    // must not close.
    let check = |s: f64| -> Result<f64, ClientError> {
        let ([t, _, _], w) = centre(s);
        let (k, _) = smp.curvature_and_rate(s);
        if w.is_nan() || w < lanes::MIN_LANE_WIDTH_M {
            return Err(err(format!(
                "{}: lane {} is {w:.3} m wide at s = {s:.3} m; lanes that narrow below {} m (begin or \
                 end) are not supported",
                lanes.where_at(path, s),
                path.first_id,
                lanes::MIN_LANE_WIDTH_M
            )));
        }
        let a = 1.0 - k * t;
        if a.is_nan() || a < 0.1 {
            return Err(err(format!(
                "{}: the lane centre at s = {s:.3} m (offset {t:.3} m) lies beyond the reference line's \
                 centre of curvature (radius {:.3} m)",
                lanes.where_at(path, s),
                1.0 / k.abs()
            )));
        }
        Ok(a)
    };
    for b in lanes.breaks(path) {
        let (lo, hi) = (smp.s[0], smp.s[smp.s.len() - 1]);
        if b <= lo || b >= hi {
            continue;
        }
        let jump = centre(b).0[0] - centre(b - 1e-9 * (1.0 + b.abs())).0[0];
        if jump.abs() > lanes::MAX_CENTRE_JUMP_M {
            return Err(err(format!(
                "{}: the centre of lane {} jumps by {jump:.3} m at s = {b:.3} m (widths or offsets that \
                 do not continue are not supported)",
                lanes.where_at(path, b),
                path.first_id
            )));
        }
    }
    let n = smp.s.len();
    let (mut sc, mut xs, mut ys, mut hs, mut ks) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let mut s_c = 0.0;
    for j in 0..n {
        let s = smp.s[j];
        if j > 0 {
            let (a, b) = (smp.s[j - 1], s);
            let mut bad = None;
            let len = simpson8(
                |q| {
                    let ([t, dt, _], _) = centre(q);
                    let (k, _) = smp.curvature_and_rate(q);
                    if let Err(e) = check(q) {
                        bad.get_or_insert(e);
                    }
                    (1.0 - k * t).hypot(dt)
                },
                a,
                b,
            );
            if let Some(e) = bad {
                return Err(e);
            }
            s_c += len;
        }
        let a = check(s)?;
        let ([t, dt, ddt], _) = centre(s);
        let (k, dk) = smp.curvature_and_rate(s);
        let (h, (sn, cs)) = (smp.h[j], smp.h[j].sin_cos());
        let da = -(dk * t + k * dt);
        let q = a * a + dt * dt;
        sc.push(s_c);
        xs.push(smp.x[j] - t * sn);
        ys.push(smp.y[j] + t * cs);
        hs.push(h + dt.atan2(a));
        ks.push((k * q + a * ddt - dt * da) / (q * q.sqrt()));
    }
    Road::from_samples(name, sc, xs, ys, hs, ks)
}

fn kappa_right(kappa: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    kappa(a + 1e-9 * (b - a))
}

fn kappa_left(kappa: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    kappa(b - 1e-9 * (b - a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_is_a_circle_and_projection_inverts_offsets() {
        let r = 200.0;
        let road = Road::from_segments(
            "arc",
            (0.0, 0.0, 0.0),
            &[Segment::Arc {
                length: 600.0,
                curvature: 1.0 / r,
            }],
            0.5,
        )
        .unwrap();
        let mut hint = 0;
        for s in [0.0, 13.37, 250.0, 599.0] {
            let p = road.point(s, &mut hint);
            // centre of the circle at (0, r)
            let d = ((p.x).powi(2) + (p.y - r).powi(2)).sqrt();
            assert!((d - r).abs() < 1e-6, "s = {s}: {d}");
            assert!((p.heading - s / r).abs() < 1e-9);
            assert!((road.kinematic_curvature(s, &mut hint) - 1.0 / r).abs() < 1e-9);
            for off in [-1.5, 0.3, 2.0] {
                let q = (p.x - off * p.ty, p.y + off * p.tx);
                let (s2, lat) = road.project(q.0, q.1, s + 3.0, &mut hint);
                assert!((s2 - s).abs() < 1e-5, "{s} vs {s2}");
                assert!((lat - off).abs() < 1e-6, "{off} vs {lat}");
            }
        }
    }

    /// A straight, a clothoid into an arc of 100 m radius, the arc: the test roads' start.
    pub(super) fn straight_clothoid_arc() -> Vec<Segment> {
        vec![
            Segment::Straight { length: 20.0 },
            Segment::Clothoid {
                length: 50.0,
                curvature_start: 0.0,
                curvature_end: 0.01,
            },
            Segment::Arc {
                length: 30.0,
                curvature: 0.01,
            },
        ]
    }

    #[test]
    fn cursor_gives_the_kinematic_curvature() {
        let mut segs = straight_clothoid_arc();
        segs.push(Segment::Straight { length: 10.0 });
        let road = Road::from_segments("c", (1.0, 2.0, 0.3), &segs, 0.5).unwrap();
        let mut cursor = RoadCursor::default();
        let mut hint = 0;
        // Forwards in small steps, backwards, jumps, beyond both ends, and the sample stations themselves.
        let mut stations: Vec<f64> = (-100..=1200).map(|i| i as f64 * 0.1013).collect();
        stations.extend((0..=1200).rev().map(|i| i as f64 * 0.0977));
        stations.extend([
            55.0,
            3.0,
            99.9,
            110.0,
            110.0 - 1e-12,
            0.0,
            -1.0,
            500.0,
            20.0,
            70.0,
        ]);
        stations.extend((0..=220).map(|i| i as f64 * 0.5));
        for s in stations {
            let want = road.kinematic_curvature(s, &mut hint);
            let got = road.kinematic_curvature_at(s, &mut cursor);
            assert_eq!(got.to_bits(), want.to_bits(), "s = {s}");
        }
        assert!(road
            .kinematic_curvature_at(f64::NAN, &mut cursor)
            .is_finite());
    }
}
