//! The campaign's plots (plotters, PNG and SVG): the share of runs with (24) respected against the wind
//! amplitude; each run's largest `|y_l|` against the certified `sqrt(gamma)`; each run's time outside
//! E(P). Runs inside the certified envelope are drawn apart from the others.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{CampaignSummary, RunRow};
use crate::error::ClientError;
use crate::report::plot::ensure_font;

const INSIDE: RGBColor = RGBColor(31, 119, 180);
const OUTSIDE: RGBColor = RGBColor(255, 127, 14);
const BOUND: RGBColor = RGBColor(214, 39, 40);

/// One chart: x the wind amplitude (N), y from `y_range`; the certified wind bound as a dashed vertical
/// line and, if given, a dashed horizontal bound.
/// A named, coloured set of points.
type Points<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

#[derive(Clone, Copy)]
struct Chart<'a> {
    title: &'a str,
    y_label: &'a str,
    x_max: f64,
    y_range: (f64, f64),
    wind_bound: f64,
    y_bound: Option<(f64, &'a str)>,
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart<'_>,
    series: &[Points<'_>],
    joined: bool,
) -> Result<(), ClientError> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ClientError::Plot(x.to_string());
    let mut chart = ChartBuilder::on(root)
        .caption(c.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..c.x_max, c.y_range.0..c.y_range.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("wind amplitude |f_w| [N]")
        .y_desc(c.y_label)
        .light_line_style(RGBColor(235, 235, 235))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    let dashed = |pts: Vec<(f64, f64)>| DashedLineSeries::new(pts, 6, 4, BOUND.stroke_width(1));
    chart
        .draw_series(dashed(vec![
            (c.wind_bound, c.y_range.0),
            (c.wind_bound, c.y_range.1),
        ]))
        .map_err(e)?
        .label("certified wind bound")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BOUND));
    if let Some((b, name)) = c.y_bound {
        chart
            .draw_series(dashed(vec![(0.0, b), (c.x_max, b)]))
            .map_err(e)?
            .label(name)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BOUND));
    }
    for (name, color, pts) in series {
        let color = *color;
        if joined {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(e)?;
        }
        chart
            .draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 2, color.mix(0.6).filled())),
            )
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 3, color.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)
}

/// The chart alone, or beside it the same chart up to `zoom` N of wind (the points there only, the y
/// range fitted to them).
fn figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    c: &Chart<'_>,
    series: &[Points<'_>],
    joined: bool,
    zoom: Option<f64>,
) -> Result<(), ClientError> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| ClientError::Plot(x.to_string());
    root.fill(&WHITE).map_err(e)?;
    match zoom {
        None => draw(&root, c, series, joined)?,
        Some(x_max) => {
            let (a, b) = root.split_horizontally(root.dim_in_pixel().0 / 2);
            draw(&a, c, series, joined)?;
            let near: Vec<Points<'_>> = series
                .iter()
                .map(|(n, col, pts)| {
                    (
                        *n,
                        *col,
                        pts.iter().copied().filter(|p| p.0 <= x_max).collect(),
                    )
                })
                .collect();
            let floor = c.y_bound.map_or(1e-3, |b| b.0);
            let y_hi = upper(near.iter().flat_map(|s| s.2.iter().map(|p| p.1)), floor);
            let title = format!("the same up to {x_max:.0} N");
            draw(
                &b,
                &Chart {
                    title: &title,
                    x_max,
                    y_range: (0.0, y_hi),
                    ..*c
                },
                &near,
                joined,
            )?;
        }
    }
    root.present().map_err(e)
}

fn write(
    dir: &Path,
    stem: &str,
    c: &Chart<'_>,
    series: &[Points<'_>],
    joined: bool,
    zoom: Option<f64>,
) -> Result<Vec<PathBuf>, ClientError> {
    let size = if zoom.is_some() {
        (1600, 600)
    } else {
        (1000, 600)
    };
    let png = dir.join(format!("{stem}.png"));
    figure(
        BitMapBackend::new(&png, size).into_drawing_area(),
        c,
        series,
        joined,
        zoom,
    )?;
    let svg = dir.join(format!("{stem}.svg"));
    figure(
        SVGBackend::new(&svg, size).into_drawing_area(),
        c,
        series,
        joined,
        zoom,
    )?;
    Ok(vec![png, svg])
}

fn upper(v: impl Iterator<Item = f64>, floor: f64) -> f64 {
    let m = v.fold(floor, f64::max);
    if m.is_finite() {
        1.08 * m
    } else {
        floor
    }
}

/// Draw the three plots into `dir`; returns the files.
pub fn plot_campaign(
    dir: &Path,
    s: &CampaignSummary,
    rows: &[RunRow],
) -> Result<Vec<PathBuf>, ClientError> {
    ensure_font()?;
    let bound = s.wind_bound_n;
    let x_max = upper(rows.iter().map(|r| r.wind_n.abs()), bound);
    let split = |f: &dyn Fn(&RunRow) -> f64| {
        let pts = |inside: bool| {
            rows.iter()
                .filter(|r| r.in_envelope == inside)
                .map(|r| (r.wind_n.abs(), f(r)))
                .collect::<Vec<_>>()
        };
        vec![
            ("outside the certified envelope", OUTSIDE, pts(false)),
            ("inside it", INSIDE, pts(true)),
        ]
    };
    let mut files = Vec::new();

    let share: Vec<(f64, f64)> = s
        .by_wind
        .iter()
        .filter(|b| b.runs > 0)
        .map(|b| {
            (
                0.5 * (b.fraction_lo + b.fraction_hi) * bound,
                100.0 * b.constraints_respected_share,
            )
        })
        .collect();
    files.extend(write(
        dir,
        "constraints-vs-wind",
        &Chart {
            title: "Runs with (24) respected, by wind amplitude",
            y_label: "(24) respected [% of runs]",
            x_max,
            y_range: (0.0, 105.0),
            wind_bound: bound,
            y_bound: None,
        },
        &[("all runs of the bin", INSIDE, share)],
        true,
        None,
    )?);

    let y_max = upper(rows.iter().map(|r| r.max_abs_y_l), s.output_bound_m);
    files.extend(write(
        dir,
        "max-y_l-vs-bound",
        &Chart {
            title: "Largest |y_l| of each run against the certified sqrt(gamma)",
            y_label: "max |y_l| [m]",
            x_max,
            y_range: (0.0, y_max),
            wind_bound: bound,
            y_bound: Some((s.output_bound_m, "sqrt(gamma)")),
        },
        &split(&|r| r.max_abs_y_l),
        false,
        Some(3.0 * bound),
    )?);

    let t_max = upper(rows.iter().map(|r| r.time_outside_invariant_set_s), 1.0);
    files.extend(write(
        dir,
        "time-outside-E(P)",
        &Chart {
            title: "Time outside E(P) of each run",
            y_label: "time with x'Px > 1 [s]",
            x_max,
            y_range: (0.0, t_max),
            wind_bound: bound,
            y_bound: None,
        },
        &split(&|r| r.time_outside_invariant_set_s),
        false,
        Some(3.0 * bound),
    )?);
    Ok(files)
}
