//! Roads from OpenDRIVE: one `<road>`'s plan view (every geometry kind: `line`, `arc`, `spiral`,
//! `poly3`, `paramPoly3` with either `pRange`) and its lanes (`laneOffset`, lane sections, lane
//! `width` records), driven on the centre of a chosen lane or on the reference line.
//!
//! Read with `roxmltree`, which gives every element's text position, so each error names the element
//! and its line. (The `opendrive` crate was evaluated and not used: see client/README.md.)

use super::cubic::Cubic;
use super::lanes::{LaneSpec, LanesSpec, Piecewise, SectionSpec};
use super::{
    err, integrate, lane_centre_road, Piece, Road, RoadOptions, Segment, Where, SAMPLE_SPACING_M,
};
use crate::error::ClientError;

/// Largest gap accepted between where a geometry starts (its `x`, `y`, `s`) and where the previous one
/// ends, m; and between the headings, rad.
const CONTINUITY_M: f64 = 0.01;
const CONTINUITY_RAD: f64 = 1e-3;

/// The geometry kinds of OpenDRIVE 1.7's plan view (all are supported).
const GEOMETRY_KINDS: [&str; 5] = ["line", "arc", "spiral", "poly3", "paramPoly3"];

fn where_of(doc: &roxmltree::Document, n: roxmltree::Node) -> Where {
    Where {
        element: n.tag_name().name().to_string(),
        line: doc.text_pos_at(n.range().start).row,
    }
}

fn children<'a, 'i>(
    n: roxmltree::Node<'a, 'i>,
    tag: &'a str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> + 'a {
    n.children().filter(move |c| c.has_tag_name(tag))
}

/// Choose the road (by `road_id`, or the only one); refuse what is not supported, naming the element
/// and its line.
fn scan<'a, 'i>(
    doc: &'a roxmltree::Document<'i>,
    opts: &RoadOptions,
) -> Result<roxmltree::Node<'a, 'i>, ClientError> {
    let roads: Vec<roxmltree::Node> = children(doc.root_element(), "road").collect();
    let index = match (&opts.road_id, roads.len()) {
        (_, 0) => return Err(err("no <road> element")),
        (None, 1) => 0,
        (None, n) => {
            return Err(err(format!(
                "the file has {n} <road> elements (the second: {}); links and junctions are not \
                 followed: choose one with --road-id (ids: {})",
                where_of(doc, roads[1]),
                ids(&roads)
            )))
        }
        (Some(id), _) => roads
            .iter()
            .position(|r| r.attribute("id").map(str::trim) == Some(id.trim()))
            .ok_or_else(|| err(format!("no <road> with id \"{id}\" (ids: {})", ids(&roads))))?,
    };
    let road = roads[index];
    if let Some(plan) = children(road, "planView").next() {
        for g in children(plan, "geometry") {
            let at = where_of(doc, g);
            let kinds = g
                .children()
                .filter(|c| c.is_element() && GEOMETRY_KINDS.contains(&c.tag_name().name()))
                .count();
            if kinds != 1 {
                let other = g
                    .children()
                    .find(|c| c.is_element() && !c.has_tag_name("userData"))
                    .map(|c| format!("<{}> ({})", c.tag_name().name(), where_of(doc, c)));
                return Err(err(format!(
                    "{at}: {}; supported: {}",
                    match other {
                        Some(o) if kinds == 0 => format!("geometry {o} is not supported"),
                        _ => "a geometry needs exactly one shape".to_string(),
                    },
                    GEOMETRY_KINDS.join(", ")
                )));
            }
        }
    }
    Ok(road)
}

fn ids(roads: &[roxmltree::Node]) -> String {
    roads
        .iter()
        .map(|r| r.attribute("id").unwrap_or("?"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A number attribute of `n`; the error names the element, its line and the attribute.
fn num(doc: &roxmltree::Document, n: roxmltree::Node, a: &str) -> Result<f64, ClientError> {
    let v = n
        .attribute(a)
        .ok_or_else(|| err(format!("{} lacks attribute `{a}`", where_of(doc, n))))?;
    let x = v
        .trim()
        .parse::<f64>()
        .map_err(|_| err(format!("{}: {a}=\"{v}\" is not a number", where_of(doc, n))))?;
    if !x.is_finite() {
        return Err(err(format!(
            "{}: {a}=\"{v}\" is not finite",
            where_of(doc, n)
        )));
    }
    Ok(x)
}

/// The cubic `[a, b, c, d]` of a record element.
fn abcd(doc: &roxmltree::Document, n: roxmltree::Node) -> Result<[f64; 4], ClientError> {
    Ok([
        num(doc, n, "a")?,
        num(doc, n, "b")?,
        num(doc, n, "c")?,
        num(doc, n, "d")?,
    ])
}

/// The pieces of a `<planView>`: `(piece, file start pose, file s, where)` for every geometry of
/// positive length.
#[allow(clippy::type_complexity)]
fn plan_view(
    doc: &roxmltree::Document,
    plan: roxmltree::Node,
) -> Result<Vec<(Piece, (f64, f64, f64), f64, Where)>, ClientError> {
    let mut out = Vec::new();
    for g in children(plan, "geometry") {
        let at = where_of(doc, g);
        let length = num(doc, g, "length")?;
        if length < 0.0 {
            return Err(err(format!("{at}: length {length} is negative")));
        }
        let pose = (num(doc, g, "x")?, num(doc, g, "y")?, num(doc, g, "hdg")?);
        let s = num(doc, g, "s")?;
        // `scan` has checked that there is exactly one shape.
        let Some(k) = g
            .children()
            .find(|c| c.is_element() && GEOMETRY_KINDS.contains(&c.tag_name().name()))
        else {
            return Err(err(format!("{at}: a geometry needs exactly one shape")));
        };
        let piece = match k.tag_name().name() {
            "line" => Piece::Seg(Segment::Straight { length }),
            "arc" => Piece::Seg(Segment::Arc {
                length,
                curvature: num(doc, k, "curvature")?,
            }),
            "spiral" => Piece::Seg(Segment::Clothoid {
                length,
                curvature_start: num(doc, k, "curvStart")?,
                curvature_end: num(doc, k, "curvEnd")?,
            }),
            _ if length <= 1e-9 => continue,
            "poly3" => Piece::Cubic(
                Cubic::poly3(abcd(doc, k)?, length)
                    .map_err(|e| err(format!("{at} <poly3>: {e}")))?,
            ),
            _ => {
                let normalized = match k.attribute("pRange").map(str::trim) {
                    Some("normalized") => true,
                    Some("arcLength") => false,
                    other => {
                        return Err(err(format!(
                            "{}: pRange={other:?}; \"arcLength\" or \"normalized\" expected",
                            where_of(doc, k)
                        )))
                    }
                };
                let c = |n: &str| num(doc, k, n);
                Piece::Cubic(
                    Cubic::param_poly3(
                        [c("aU")?, c("bU")?, c("cU")?, c("dU")?],
                        [c("aV")?, c("bV")?, c("cV")?, c("dV")?],
                        length,
                        normalized,
                    )
                    .map_err(|e| err(format!("{at} <paramPoly3>: {e}")))?,
                )
            }
        };
        if length > 1e-9 {
            out.push((piece, pose, s, at));
        }
    }
    Ok(out)
}

/// The road's `<lanes>` as a [`LanesSpec`], stations made relative to `s0` (the plan view's start).
fn lanes_spec(
    doc: &roxmltree::Document,
    road: roxmltree::Node,
    s0: f64,
) -> Result<LanesSpec, ClientError> {
    let mut spec = LanesSpec::default();
    for lanes in children(road, "lanes") {
        for o in children(lanes, "laneOffset") {
            spec.offset
                .records
                .push((num(doc, o, "s")? - s0, abcd(doc, o)?));
        }
        for sec in children(lanes, "laneSection") {
            let start = num(doc, sec, "s")? - s0;
            let mut out = SectionSpec {
                s: start,
                lanes: Vec::new(),
                at: where_of(doc, sec),
            };
            for side in ["left", "right"] {
                for lane in children(sec, side).flat_map(|n| children(n, "lane")) {
                    let at = where_of(doc, lane);
                    let id = lane
                        .attribute("id")
                        .and_then(|v| v.trim().parse::<i32>().ok())
                        .ok_or_else(|| err(format!("{at}: id is not a lane id")))?;
                    let mut records = Vec::new();
                    for w in children(lane, "width") {
                        records.push((start + num(doc, w, "sOffset")?, abcd(doc, w)?));
                    }
                    records.sort_by(|a: &(f64, [f64; 4]), b| a.0.total_cmp(&b.0));
                    let successor = children(lane, "link")
                        .flat_map(|l| children(l, "successor"))
                        .next()
                        .and_then(|n| n.attribute("id"))
                        .and_then(|v| v.trim().parse::<i32>().ok());
                    out.lanes.push(LaneSpec {
                        id,
                        kind: lane.attribute("type").unwrap_or("").trim().to_string(),
                        width: Piecewise { records },
                        successor,
                        at,
                    });
                }
            }
            spec.sections.push(out);
        }
    }
    spec.offset.records.sort_by(|a, b| a.0.total_cmp(&b.0));
    spec.sections.sort_by(|a, b| a.s.total_cmp(&b.s));
    Ok(spec)
}

impl Road {
    /// One road of an OpenDRIVE file with the default [`RoadOptions`]: the centre of the first driving
    /// lane on the right of the file's only road.
    pub fn from_xodr(name: &str, text: &str) -> Result<Self, ClientError> {
        Self::from_xodr_with(name, text, &RoadOptions::default())
    }

    /// One road of an OpenDRIVE file: its plan view, driven on the line `opts.lane` chooses.
    pub fn from_xodr_with(name: &str, text: &str, opts: &RoadOptions) -> Result<Self, ClientError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
        let road = scan(&doc, opts)?;
        let road_at = where_of(&doc, road);
        let plan = children(road, "planView")
            .next()
            .ok_or_else(|| err(format!("{road_at}: no <planView>")))?;
        let first = children(plan, "geometry")
            .next()
            .ok_or_else(|| err(format!("{road_at}: <planView> has no <geometry>")))?;
        let start = (
            num(&doc, first, "x")?,
            num(&doc, first, "y")?,
            num(&doc, first, "hdg")?,
        );
        let s0 = num(&doc, first, "s")?;
        let geoms = plan_view(&doc, plan)?;
        if geoms.is_empty() {
            return Err(err(format!("{road_at}: every <geometry> has zero length")));
        }
        let pieces: Vec<Piece> = geoms.iter().map(|g| g.0.clone()).collect();

        // The lanes, their stations relative to the first geometry's s.
        let lanes = lanes_spec(&doc, road, s0)?;
        let path = lanes.path(opts.lane).map_err(err)?;
        let extra = path.as_ref().map(|p| lanes.breaks(p)).unwrap_or_default();
        let smp = integrate(start, &pieces, SAMPLE_SPACING_M, &extra)?;

        // Each geometry must start where the previous one ended.
        for (i, (_, (gx, gy, gh), gs, at)) in geoms.iter().enumerate().skip(1) {
            let (x, y, h) = smp.origins[i];
            let gap = (gx - x).hypot(gy - y);
            let tau = std::f64::consts::TAU;
            let dh = gh - h;
            let turn = (dh - tau * (dh / tau).round()).abs();
            let ds = (gs - s0 - smp.bounds[i]).abs();
            if !(gap <= CONTINUITY_M && turn <= CONTINUITY_RAD && ds <= CONTINUITY_M) {
                return Err(err(format!(
                    "{at}: the plan view is not continuous here: the geometry starts {gap:.4} m and \
                     {turn:.5} rad from where the previous one ends, s {ds:.4} m off (at most \
                     {CONTINUITY_M} m and {CONTINUITY_RAD} rad are accepted)"
                )));
            }
        }
        match path {
            None => smp.into_road(name),
            Some(p) => {
                let label = format!("{name} (lane {})", p.first_id);
                lane_centre_road(label, &smp, &lanes, &p)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{LaneChoice, Road, RoadOptions, Segment};
    use super::*;

    fn test_road(file: &str, lane: LaneChoice) -> Road {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/roads")
            .join(file);
        Road::from_file_with(
            &path,
            &RoadOptions {
                lane,
                road_id: None,
            },
        )
        .unwrap_or_else(|e| panic!("{file}: {e}"))
    }

    /// The largest change of the kinematic curvature from one sample interval to the next, and of the
    /// heading's slope: a road without jumps has small ones.
    fn max_steps(road: &Road) -> (f64, f64) {
        let (mut dk, mut dh) = (0.0f64, 0.0f64);
        let mut hint = 0;
        let (mut k0, mut h0) = (road.kinematic_curvature(0.0, &mut hint), 0.0);
        let mut s = 0.05;
        while s < road.end_s() {
            let k = road.kinematic_curvature(s, &mut hint);
            let h = road.heading(s, &mut hint);
            dk = dk.max((k - k0).abs());
            if s > 0.1 {
                dh = dh.max((h - h0).abs());
            }
            (k0, h0) = (k, h);
            s += 0.05;
        }
        (dk, dh)
    }

    #[test]
    fn circle_lane_centres_are_concentric_circles() {
        let r = 300.0;
        for (lane, t) in [
            (LaneChoice::Reference, 0.0),
            (LaneChoice::FirstRightDriving, -1.75),
            (LaneChoice::Id(1), 1.75),
        ] {
            let road = test_road("circle_r300.xodr", lane);
            let rc = r - t;
            assert!(
                (road.length() - std::f64::consts::TAU * rc).abs() < 1e-6,
                "{lane:?}"
            );
            let mut hint = 0;
            for s in [0.0, 10.3, 500.0, 1234.5, road.end_s() - 1.0] {
                let p = road.point(s, &mut hint);
                // The circle's centre is (0, 300); the lane centre's radius is 300 - t.
                let d = p.x.hypot(p.y - r);
                assert!((d - rc).abs() < 1e-6, "{lane:?} s = {s}: {d}");
                assert!((p.heading - s / rc).abs() < 1e-9, "{lane:?} s = {s}");
                assert!((road.curvature(s, &mut hint) - 1.0 / rc).abs() < 1e-12);
                assert!((road.kinematic_curvature(s, &mut hint) - 1.0 / rc).abs() < 1e-9);
                // kappa_c = kappa / (1 - kappa t) and the mean over a look-ahead window is the same.
                // (Within the road: beyond its end the road continues straight.)
                if s + 15.3 <= road.end_s() {
                    let mean = road.mean_curvature(s, s + 15.3);
                    assert!((mean - (1.0 / r) / (1.0 - t / r)).abs() < 1e-9, "{mean}");
                }
            }
        }
    }

    #[test]
    fn clothoid_curve_is_the_builtin_chain_bit_for_bit() {
        let road = test_road("curve_r100_clothoids.xodr", LaneChoice::Reference);
        let built = Road::from_segments(
            "b",
            (0.0, 0.0, 0.0),
            &[
                Segment::Straight { length: 100.0 },
                Segment::Clothoid {
                    length: 50.0,
                    curvature_start: 0.0,
                    curvature_end: 0.01,
                },
                Segment::Arc {
                    length: 100.0,
                    curvature: 0.01,
                },
                Segment::Clothoid {
                    length: 50.0,
                    curvature_start: 0.01,
                    curvature_end: 0.0,
                },
                Segment::Straight { length: 100.0 },
            ],
            SAMPLE_SPACING_M,
        )
        .unwrap();
        assert_eq!(road.nodes, built.nodes);
        // Heading at the end: two clothoids of 0.25 rad and the arc's 1 rad.
        assert!((road.heading(road.end_s(), &mut 0) - 1.5).abs() < 1e-12);
        // The lane centre: curvature continuous (steps of the sampled clothoid only), heading too.
        let lane = test_road("curve_r100_clothoids.xodr", LaneChoice::FirstRightDriving);
        let (dk, dh) = max_steps(&lane);
        assert!(dk < 0.01 / 50.0 * 0.6 && dh < 0.011 * 0.06, "{dk} {dh}");
        let mut hint = 0;
        let k = lane.curvature(200.0, &mut hint);
        assert!((k - 0.01 / (1.0 + 0.0175)).abs() < 1e-12, "{k}");
        assert!((lane.mean_curvature(180.0, 200.0) - 0.01 / (1.0 + 0.0175)).abs() < 1e-9);
    }

    #[test]
    fn param_poly3_arcs_in_both_ranges_match_arcs() {
        // The generator writes a 200 m radius left arc of 0.4 rad as a normalized paramPoly3 and a
        // 150 m radius right arc of 0.4 rad as an arcLength one (cubic Beziers: not exact circles).
        let road = test_road("param_poly3.xodr", LaneChoice::Reference);
        let arcs = Road::from_segments(
            "a",
            (0.0, 0.0, 0.0),
            &[
                Segment::Straight { length: 50.0 },
                Segment::Arc {
                    length: 80.0,
                    curvature: 1.0 / 200.0,
                },
                Segment::Arc {
                    length: 60.0,
                    curvature: -1.0 / 150.0,
                },
                Segment::Straight { length: 50.0 },
            ],
            SAMPLE_SPACING_M,
        )
        .unwrap();
        assert!((road.length() - arcs.length()).abs() < 1e-4);
        let (mut h1, mut h2) = (0, 0);
        for i in 0..=240 {
            let s = i as f64;
            let (a, b) = (road.point(s, &mut h1), arcs.point(s, &mut h2));
            assert!((a.x - b.x).hypot(a.y - b.y) < 2e-4, "s = {s}");
            assert!((a.heading - b.heading).abs() < 1e-5, "s = {s}");
            let (ka, kb) = (road.curvature(s, &mut h1), arcs.curvature(s, &mut h2));
            if !(49.5..=50.5).contains(&s)
                && !(129.5..=130.5).contains(&s)
                && !(189.5..=190.5).contains(&s)
            {
                assert!(
                    (ka - kb).abs() < 2e-3 * kb.abs().max(1e-3),
                    "s = {s}: {ka} {kb}"
                );
            }
        }
        let mean = road.mean_curvature(60.0, 120.0);
        assert!((mean - 1.0 / 200.0).abs() < 1e-6, "{mean}");
        let (dk, dh) = max_steps(&road);
        assert!(dk < 0.0117 && dh < 0.008, "{dk} {dh}");
        // The lane centre drives too.
        let lane = test_road("param_poly3.xodr", LaneChoice::FirstRightDriving);
        assert!(
            (lane.mean_curvature(60.0, 120.0) - (1.0 / 200.0) / (1.0 + 1.75 / 200.0)).abs() < 1e-5
        );
    }

    #[test]
    fn poly3_road_is_continuous_and_has_the_graph_curvature() {
        let road = test_road("poly3.xodr", LaneChoice::Reference);
        let d = 0.005 / 600.0;
        let mut hint = 0;
        // Where the poly3 reaches u = 60: curvature 6 d u / (1 + (3 d u^2)^2)^(3/2).
        let (u, slope) = (60.0f64, 3.0 * d * 3600.0);
        let k_expect = 6.0 * d * u / (1.0 + slope * slope).powf(1.5);
        // Its station: 50 m of line plus the graph's arc length to u = 60.
        let n = 100_000;
        let arc: f64 = (0..n)
            .map(|i| {
                let x = (i as f64 + 0.5) * u / n as f64;
                (1.0 + (3.0 * d * x * x).powi(2)).sqrt() * u / n as f64
            })
            .sum();
        // The road's curvature is sampled every 0.5 m and linear between samples: 1e-8 of 3e-3.
        let k = road.curvature(50.0 + arc, &mut hint);
        assert!((k - k_expect).abs() < 1e-8, "{k} {k_expect}");
        let p = road.point(50.0 + arc, &mut hint);
        assert!(
            (p.x - (50.0 + u)).abs() < 1e-6 && (p.y - d * u.powi(3)).abs() < 1e-6,
            "{p:?}"
        );
        // Curvature continuous across the poly3 -> arc joint.
        let (dk, dh) = max_steps(&road);
        assert!(dk < 1e-4 && dh < 0.005 * 0.06, "{dk} {dh}");
    }

    #[test]
    fn lanes_offset_and_widths_place_the_lane_centres() {
        let rf = test_road("lanes_offset.xodr", LaneChoice::Reference);
        let offset = |s: f64| {
            let x = ((s - 100.0) / 50.0).clamp(0.0, 1.0);
            0.5 * (3.0 * x * x - 2.0 * x * x * x)
        };
        let w_m1 = |s: f64| 3.5 + 0.0025 * (s - 200.0).clamp(0.0, 100.0);
        let cases: [(LaneChoice, &dyn Fn(f64) -> f64); 4] = [
            (LaneChoice::FirstRightDriving, &|s| {
                offset(s) - w_m1(s) / 2.0
            }),
            (LaneChoice::Id(-2), &|s| offset(s) - w_m1(s) - 3.25 / 2.0),
            (LaneChoice::Id(1), &|s| offset(s) + 1.75),
            (LaneChoice::Id(2), &|s| offset(s) + 3.5 + 3.25 / 2.0),
        ];
        for (lane, t) in cases {
            let road = test_road("lanes_offset.xodr", lane);
            let (mut h, mut hr) = (0, 0);
            let mut s_ref_prev: f64 = -1.0;
            let mut s = 0.0;
            while s < road.end_s() {
                let p = road.point(s, &mut h);
                let (s_ref, lat) = rf.project(p.x, p.y, s_ref_prev.max(0.0) + 0.1, &mut hr);
                // The lane centre is sampled every 0.5 m: across the kink of lane -1's width at
                // s = 300 m (its slope 0.0025 ends there) the chord is off by up to ~3e-4 m.
                assert!(
                    (lat - t(s_ref)).abs() < 3e-4,
                    "{lane:?} s = {s}: {lat} vs {}",
                    t(s_ref)
                );
                assert!(s_ref > s_ref_prev);
                s_ref_prev = s_ref;
                s += 3.7;
            }
            // On the arc (R = 250 m, after the offset has settled) kappa_c = kappa / (1 - kappa t).
            let (s_ref, _) = rf.project(
                road.point(250.0, &mut h).x,
                road.point(250.0, &mut h).y,
                250.0,
                &mut hr,
            );
            let k = road.curvature(250.0, &mut h);
            let tt = t(s_ref);
            let kc = (1.0 / 250.0) / (1.0 - tt / 250.0);
            // The widening lane -1 has t' != 0: the offset curve's curvature then differs slightly.
            assert!((k - kc).abs() < 2e-6, "{lane:?}: {k} vs {kc}");
        }
    }

    fn doc(plan: &str, lanes: &str) -> String {
        format!(
            "<OpenDRIVE>\n<header revMajor=\"1\" revMinor=\"7\"/>\n<road id=\"1\" length=\"100\" \
             junction=\"-1\">\n<planView>\n{plan}</planView>\n<lanes>\n{lanes}</lanes>\n</road>\n\
             </OpenDRIVE>\n"
        )
    }

    const LINE: &str =
        "<geometry s=\"0\" x=\"0\" y=\"0\" hdg=\"0\" length=\"100\"><line/></geometry>\n";

    fn section(right: &str) -> String {
        format!(
            "<laneSection s=\"0\">\n<center><lane id=\"0\" type=\"none\"/></center>\n<right>\n{right}\
             </right>\n</laneSection>\n"
        )
    }

    #[test]
    fn what_is_not_supported_is_named_with_its_line() {
        let lane = |w: &str| {
            section(&format!(
                "<lane id=\"-1\" type=\"driving\">\n<width sOffset=\"0\" {w}/>\n</lane>\n"
            ))
        };
        let ok = lane("a=\"3.5\" b=\"0\" c=\"0\" d=\"0\"");
        assert!(Road::from_xodr("ok", &doc(LINE, &ok)).is_ok());
        let cases = [
            // An unknown geometry kind.
            (
                doc(
                    "<geometry s=\"0\" x=\"0\" y=\"0\" hdg=\"0\" length=\"10\">\n<clothoid2/>\n\
                     </geometry>\n",
                    &ok,
                ),
                vec!["<clothoid2>", "line 6", "not supported"],
            ),
            // A lane that narrows to zero.
            (
                doc(LINE, &lane("a=\"3.5\" b=\"-0.04\" c=\"0\" d=\"0\"")),
                vec!["<lane> (line 11)", "narrow"],
            ),
            // A lane given by its border.
            (
                doc(
                    LINE,
                    &section(
                        "<lane id=\"-1\" type=\"driving\">\n<border sOffset=\"0\" a=\"3\" b=\"0\" \
                         c=\"0\" d=\"0\"/>\n</lane>\n",
                    ),
                ),
                vec!["<lane> (line 11)", "<border>"],
            ),
            // No driving lane on the right.
            (
                doc(
                    LINE,
                    &section(
                        "<lane id=\"-1\" type=\"sidewalk\">\n<width sOffset=\"0\" a=\"2\" b=\"0\" \
                         c=\"0\" d=\"0\"/>\n</lane>\n",
                    ),
                ),
                vec!["<laneSection> (line 8)", "driving"],
            ),
            // A gap in the plan view.
            (
                doc(
                    &format!(
                        "{LINE}<geometry s=\"100\" x=\"100.5\" y=\"0\" hdg=\"0\" length=\"10\">\
                         <line/></geometry>\n"
                    ),
                    &ok,
                ),
                vec!["<geometry> (line 6)", "not continuous"],
            ),
            // A paramPoly3 whose curve is not as long as its geometry.
            (
                doc(
                    "<geometry s=\"0\" x=\"0\" y=\"0\" hdg=\"0\" length=\"100\">\n<paramPoly3 \
                     aU=\"0\" bU=\"50\" cU=\"0\" dU=\"0\" aV=\"0\" bV=\"0\" cV=\"0\" dV=\"0\" \
                     pRange=\"normalized\"/>\n</geometry>\n",
                    &ok,
                ),
                vec!["<geometry> (line 5)", "paramPoly3", "differs"],
            ),
        ];
        for (text, needles) in cases {
            let e = Road::from_xodr("bad", &text).unwrap_err().to_string();
            for n in needles {
                assert!(e.contains(n), "`{n}` not in: {e}");
            }
        }
        // Two roads: the second is named; --road-id chooses.
        let two = doc(LINE, &ok).replace(
            "</road>\n",
            "</road>\n<road id=\"7\" length=\"100\" junction=\"-1\">\n<planView>\n<geometry s=\"0\" \
             x=\"0\" y=\"5\" hdg=\"0\" length=\"50\"><line/></geometry>\n</planView>\n<lanes>\n\
             </lanes>\n</road>\n",
        );
        let e = Road::from_xodr("two", &two).unwrap_err().to_string();
        assert!(
            e.contains("<road> (line 18)") && e.contains("--road-id"),
            "{e}"
        );
        let opts = RoadOptions {
            lane: LaneChoice::Reference,
            road_id: Some("7".into()),
        };
        let r = Road::from_xodr_with("two", &two, &opts).unwrap();
        assert_eq!(r.length(), 50.0);
    }
}
