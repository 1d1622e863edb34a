//! Roads from OpenDRIVE: the plan view of the first `<road>` (`line`, `arc` and `spiral` geometries).

use super::{err, Road, Segment, SAMPLE_SPACING_M};
use crate::error::ClientError;

impl Road {
    /// The plan view of the first `<road>` of an OpenDRIVE file: `line`, `arc` and `spiral` geometries.
    pub fn from_xodr(name: &str, text: &str) -> Result<Self, ClientError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| err(format!("XML: {e}")))?;
        let road = doc
            .descendants()
            .find(|n| n.has_tag_name("road"))
            .ok_or_else(|| err("no <road> element"))?;
        let plan = road
            .children()
            .find(|n| n.has_tag_name("planView"))
            .ok_or_else(|| err("<road> has no <planView>"))?;
        let attr = |n: roxmltree::Node, a: &str| -> Result<f64, ClientError> {
            let v = n
                .attribute(a)
                .ok_or_else(|| err(format!("<{}> lacks attribute `{a}`", n.tag_name().name())))?;
            v.trim().parse::<f64>().map_err(|_| {
                err(format!(
                    "<{}> {a}=\"{v}\" is not a number",
                    n.tag_name().name()
                ))
            })
        };
        let mut segs = Vec::new();
        let mut start = None;
        for g in plan.children().filter(|n| n.has_tag_name("geometry")) {
            let length = attr(g, "length")?;
            if start.is_none() {
                start = Some((attr(g, "x")?, attr(g, "y")?, attr(g, "hdg")?));
            }
            let kind = g
                .children()
                .find(|n| n.is_element())
                .ok_or_else(|| err("<geometry> without a shape"))?;
            let seg = match kind.tag_name().name() {
                "line" => Segment::Straight { length },
                "arc" => Segment::Arc {
                    length,
                    curvature: attr(kind, "curvature")?,
                },
                "spiral" => Segment::Clothoid {
                    length,
                    curvature_start: attr(kind, "curvStart")?,
                    curvature_end: attr(kind, "curvEnd")?,
                },
                other => {
                    return Err(err(format!(
                        "geometry <{other}> is not supported (line, arc and spiral are)"
                    )))
                }
            };
            if length > 1e-9 {
                segs.push(seg);
            }
        }
        let start = start.ok_or_else(|| err("<planView> has no <geometry>"))?;
        Self::from_segments(name, start, &segs, SAMPLE_SPACING_M)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xodr_rejects_unknown_geometry() {
        let x = r#"<OpenDRIVE><road><planView><geometry s="0" x="0" y="0" hdg="0" length="10"><poly3 a="0"/></geometry></planView></road></OpenDRIVE>"#;
        let e = Road::from_xodr("p", x).unwrap_err();
        assert!(e.to_string().contains("poly3"), "{e}");
    }
}
