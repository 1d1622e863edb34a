//! Plots in the spirit of the paper's Figures 4-7, as PNG and SVG (plotters): the torques `T_d`, `T_c`;
//! `mu`, `theta_d`, `DS`; the constrained states `y_front`, `r`, `psi_l`, `delta_dot` with the bounds of
//! (24); and the scenario's context (wind, road curvature or the lane change, `u` against `u_max`).
//!
//! PNG text needs a TrueType font, loaded at run time from `DSAS_FONT` or Debian's `fonts-dejavu-core`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use dsas_control::GainSet;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::ClientError;
use crate::scenario::{Scenario, ScenarioKind};
use crate::sim::Sample;

/// Where the font is looked for when `DSAS_FONT` is unset.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// `None` once the font is registered, else why not.
static FONT: OnceLock<Option<String>> = OnceLock::new();

/// Register the plot font once; a clear error when it is missing.
pub fn ensure_font() -> Result<(), ClientError> {
    let failed = FONT.get_or_init(|| {
        let path = std::env::var("DSAS_FONT").unwrap_or_else(|_| DEFAULT_FONT.to_string());
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) => {
                return Some(format!(
                    "plots need a TrueType font and {path} cannot be read ({e}): install Debian's \
                     fonts-dejavu-core (apt-get install -y fonts-dejavu-core), set DSAS_FONT=/path/to/font.ttf, \
                     or pass --no-plots"
                ))
            }
        };
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .err()
            .map(|_| format!("{path} is not a usable TrueType/OpenType font"))
    });
    match failed {
        None => Ok(()),
        Some(m) => Err(ClientError::Plot(m.clone())),
    }
}

const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const BOUND: RGBColor = RGBColor(214, 39, 40);
const GREY: RGBColor = RGBColor(110, 110, 110);

struct Series {
    name: &'static str,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

struct Panel {
    title: String,
    y_label: &'static str,
    series: Vec<Series>,
    /// Symmetric bound drawn as two dashed lines.
    bound: Option<f64>,
    y_range: Option<(f64, f64)>,
}

/// At most ~2 points per bucket (min and max, in time order): keeps the envelope of 10^5 samples.
fn decimate(trace: &[Sample], f: impl Fn(&Sample) -> f64) -> Vec<(f64, f64)> {
    let buckets = 1200usize;
    let per = trace.len().div_ceil(buckets).max(1);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in trace.chunks(per) {
        let (mut lo, mut hi) = (0usize, 0usize);
        for (i, s) in chunk.iter().enumerate() {
            if f(s) < f(&chunk[lo]) {
                lo = i;
            }
            if f(s) > f(&chunk[hi]) {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push((chunk[a].t, f(&chunk[a])));
        if b != a {
            out.push((chunk[b].t, f(&chunk[b])));
        }
    }
    out
}

fn series(
    name: &'static str,
    color: RGBColor,
    trace: &[Sample],
    f: impl Fn(&Sample) -> f64,
) -> Series {
    Series {
        name,
        color,
        points: decimate(trace, f),
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    t_range: (f64, f64),
) -> Result<(), ClientError> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ClientError::Plot(x.to_string());
    let (mut lo, mut hi) = p.y_range.unwrap_or_else(|| {
        let vals = p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1));
        let (a, b) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (a, b) = match p.bound {
            Some(m) => (a.min(-m), b.max(m)),
            None => (a, b),
        };
        (a, b)
    });
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (-1.0, 1.0);
    }
    if hi - lo < 1e-9 {
        lo -= 0.5;
        hi += 0.5;
    }
    let pad = 0.08 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t_range.0..t_range.1, (lo - pad)..(hi + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(p.y_label)
        .light_line_style(RGBColor(235, 235, 235))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    if let Some(b) = p.bound {
        let line = |y: f64| {
            DashedLineSeries::new(
                vec![(t_range.0, y), (t_range.1, y)],
                6,
                4,
                BOUND.stroke_width(1),
            )
        };
        chart
            .draw_series(line(b))
            .map_err(e)?
            .label("bound (24)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BOUND));
        chart.draw_series(line(-b)).map_err(e)?;
    }
    for s in &p.series {
        let c = s.color;
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(e)?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(GREY)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    cols: usize,
    t_range: (f64, f64),
) -> Result<(), ClientError> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ClientError::Plot(x.to_string());
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let rows = panels.len().div_ceil(cols);
    let areas = root.split_evenly((rows, cols));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p, t_range)?;
    }
    root.present().map_err(e)
}

fn write_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    panels: &[Panel],
    cols: usize,
    t_range: (f64, f64),
) -> Result<Vec<PathBuf>, ClientError> {
    let rows = panels.len().div_ceil(cols) as u32;
    let size = (560 * cols as u32, 60 + 300 * rows);
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw_figure(
        BitMapBackend::new(&png, size).into_drawing_area(),
        title,
        panels,
        cols,
        t_range,
    )
    .map_err(|e| e.context(png.display().to_string()))?;
    draw_figure(
        SVGBackend::new(&svg, size).into_drawing_area(),
        title,
        panels,
        cols,
        t_range,
    )
    .map_err(|e| e.context(svg.display().to_string()))?;
    Ok(vec![png, svg])
}

/// Write the four figures of a run into `dir`; returns the files.
pub fn plot_scenario(
    dir: &Path,
    scn: &Scenario,
    g: &GainSet,
    trace: &[Sample],
) -> Result<Vec<PathBuf>, ClientError> {
    ensure_font()?;
    if trace.is_empty() {
        return Ok(vec![]);
    }
    let c = g.problem.design.constraints;
    let t_range = (trace[0].t, trace[trace.len() - 1].t);
    let name = &scn.name;
    let mut files = Vec::new();

    files.extend(write_figure(
        dir,
        "torques",
        &format!("{name}: driver and assistance torques"),
        &[Panel {
            title: "torques".into(),
            y_label: "N m",
            series: vec![
                series("T_d (driver)", BLUE, trace, |s| s.driver_torque),
                series("T_c (assistance)", ORANGE, trace, |s| s.assist_torque),
            ],
            bound: None,
            y_range: None,
        }],
        1,
        t_range,
    )?);

    files.extend(write_figure(
        dir,
        "activity",
        &format!("{name}: authority weighting and driver activity"),
        &[Panel {
            title: "mu(theta_d), theta_d, DS".into(),
            y_label: "",
            series: vec![
                series("mu", ORANGE, trace, |s| s.mu),
                series("theta_d", BLUE, trace, |s| s.theta_d),
                series("DS", GREEN, trace, |s| s.driver_state),
            ],
            bound: None,
            y_range: Some((0.0, 1.0)),
        }],
        1,
        t_range,
    )?);

    let state = |title: &str, unit: &'static str, b: f64, f: fn(&Sample) -> f64| Panel {
        title: format!("{title} (|.| <= {b})"),
        y_label: unit,
        series: vec![series("simulated", BLUE, trace, f)],
        bound: Some(b),
        y_range: None,
    };
    files.extend(write_figure(
        dir,
        "constraints",
        &format!("{name}: constrained states of (24)"),
        &[
            state("y_l + (l_f - l_s) psi_l", "m", c.y_front_m, |s| s.y_front),
            state("yaw rate r", "rad/s", c.yaw_rate_rad_s, |s| s.r),
            state("heading error psi_l", "rad", c.heading_error_rad, |s| {
                s.psi_l
            }),
            state(
                "steering rate delta_dot",
                "rad/s",
                c.steering_rate_rad_s,
                |s| s.delta_dot,
            ),
        ],
        2,
        t_range,
    )?);

    let u_max = g.problem.design.u_max_nm;
    let control = Panel {
        title: format!("fictive torque u and sat(u) (|sat(u)| <= {u_max})"),
        y_label: "N m",
        series: vec![
            series("u", GREY, trace, |s| s.u.clamp(-4.0 * 15.0, 4.0 * 15.0)),
            series("sat(u)", ORANGE, trace, |s| s.u_sat),
        ],
        bound: None,
        y_range: Some((-1.2 * u_max, 1.2 * u_max)),
    };
    let context = match scn.kind {
        ScenarioKind::WindGust => Panel {
            title: "lateral wind force".into(),
            y_label: "N",
            series: vec![series("f_w", BLUE, trace, |s| s.wind_n)],
            bound: None,
            y_range: None,
        },
        ScenarioKind::LaneChange => Panel {
            title: "lateral offset of the centre of gravity".into(),
            y_label: "m",
            series: vec![
                series("offset", BLUE, trace, |s| s.offset),
                series("driver's target", GREEN, trace, |s| s.target_offset),
            ],
            bound: None,
            y_range: None,
        },
        ScenarioKind::AssistanceLevels | ScenarioKind::LaneKeeping => Panel {
            title: "road curvature".into(),
            y_label: "1/m",
            series: vec![series("curvature", BLUE, trace, |s| s.road_curvature)],
            bound: None,
            y_range: None,
        },
    };
    let offset = Panel {
        title: "look-ahead offset y_l and lateral offset".into(),
        y_label: "m",
        series: vec![
            series("y_l", BLUE, trace, |s| s.y_l),
            series("offset (CG)", GREEN, trace, |s| s.offset),
        ],
        bound: None,
        y_range: None,
    };
    files.extend(write_figure(
        dir,
        "context",
        &format!("{name}: scenario and control input"),
        &[context, control, offset],
        1,
        t_range,
    )?);
    Ok(files)
}
