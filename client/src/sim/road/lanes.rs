//! OpenDRIVE lanes: the lane offset (`<laneOffset>` cubic records), lane sections and lane widths
//! (`<width>` cubic records), and the centre of one chosen lane as a lateral offset `t(s)` from the
//! reference line (`t > 0` to the left), with its first two derivatives.
//!
//! In a section, the centre of right lane `-n` lies at
//! `t = offset(s) - (w_-1 + ... + w_-(n-1) + w_-n / 2)`, of left lane `n` at
//! `t = offset(s) + (w_1 + ... + w_(n-1) + w_n / 2)`, each `w` the cubic of its `<width>` record in
//! `ds = s - s_section - sOffset`. The chosen lane is followed from section to section by its
//! `<successor>` link (the same id when there is none).

use super::Where;

/// A piecewise cubic of the road's station: records `(s_start, [a, b, c, d])`, each valid from its start
/// to the next one's (the first also before it, the last beyond it), in `ds = s - s_start`.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Piecewise {
    pub(super) records: Vec<(f64, [f64; 4])>,
}

impl Piecewise {
    /// Value, first and second derivative at `s` (all zero without records).
    pub(super) fn eval(&self, s: f64) -> [f64; 3] {
        if self.records.is_empty() {
            return [0.0; 3];
        }
        let i = self.records.partition_point(|r| r.0 <= s).saturating_sub(1);
        let (s0, [a, b, c, d]) = self.records[i];
        let x = s - s0;
        [
            a + x * (b + x * (c + x * d)),
            b + x * (2.0 * c + x * 3.0 * d),
            2.0 * c + 6.0 * d * x,
        ]
    }

    /// The record starts.
    pub(super) fn breaks(&self) -> impl Iterator<Item = f64> + '_ {
        self.records.iter().map(|r| r.0)
    }
}

/// One `<lane>` of a section.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LaneSpec {
    pub(super) id: i32,
    /// Its `type` (`driving`, `border`, `sidewalk`, ...).
    pub(super) kind: String,
    /// Width as a function of the road's station (the records' `sOffset` made absolute).
    pub(super) width: Piecewise,
    /// Its `<link><successor id>`, if any.
    pub(super) successor: Option<i32>,
    pub(super) at: Where,
}

/// One `<laneSection>`: its start and its side lanes (the centre lane has no width).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SectionSpec {
    pub(super) s: f64,
    pub(super) lanes: Vec<LaneSpec>,
    pub(super) at: Where,
}

/// The `<lanes>` of a road.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct LanesSpec {
    pub(super) offset: Piecewise,
    pub(super) sections: Vec<SectionSpec>,
}

/// Which line of an OpenDRIVE road the vehicle drives.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LaneChoice {
    /// The centre of the first lane on the right (id -1, -2, ... in that order) whose type is `driving`,
    /// in the first lane section.
    #[default]
    FirstRightDriving,
    /// The reference line itself (the plan view, no lanes): what the simulator drove before lanes.
    Reference,
    /// The centre of the lane with this id in the first section (`< 0` right, `> 0` left).
    Id(i32),
}

/// The command-line form [`LaneChoice::from_str`](std::str::FromStr) reads back.
impl std::fmt::Display for LaneChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::FirstRightDriving => f.write_str("right"),
            Self::Reference => f.write_str("reference"),
            Self::Id(id) => write!(f, "{id}"),
        }
    }
}

impl std::str::FromStr for LaneChoice {
    type Err = String;

    /// `right` (the default), `reference`, or a lane id such as `-1`, `-2`, `1`.
    fn from_str(v: &str) -> Result<Self, String> {
        match v.trim() {
            "right" | "default" => Ok(Self::FirstRightDriving),
            "reference" | "ref" | "0" => Ok(Self::Reference),
            other => other.parse::<i32>().map(Self::Id).map_err(|_| {
                format!("`{v}`: expected `right`, `reference` or a lane id such as -1")
            }),
        }
    }
}

/// The driven lane in each section: `(section start, lane index in that section)`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LanePath {
    /// For every section, the index of the driven lane in its `lanes`.
    picks: Vec<usize>,
    /// The id chosen in the first section.
    pub(super) first_id: i32,
}

/// Narrowest width of the driven lane accepted, m: lanes that begin or end (width to zero) are refused.
pub(super) const MIN_LANE_WIDTH_M: f64 = 1.0;
/// Largest jump of the lane centre accepted where width or offset records or sections change, m.
pub(super) const MAX_CENTRE_JUMP_M: f64 = 0.01;

impl LanesSpec {
    /// Follow the chosen lane through the sections. `None` for [`LaneChoice::Reference`].
    pub(super) fn path(&self, choice: LaneChoice) -> Result<Option<LanePath>, String> {
        let Some(first) = self.sections.first() else {
            return match choice {
                LaneChoice::Reference => Ok(None),
                _ => Err(
                    "the road has no <laneSection>: drive its reference line with --lane \
                          reference"
                        .into(),
                ),
            };
        };
        let id = match choice {
            LaneChoice::Reference => return Ok(None),
            LaneChoice::Id(0) => return Ok(None),
            LaneChoice::Id(id) => id,
            LaneChoice::FirstRightDriving => {
                let mut right: Vec<&LaneSpec> = first.lanes.iter().filter(|l| l.id < 0).collect();
                right.sort_by_key(|l| std::cmp::Reverse(l.id));
                right
                    .iter()
                    .find(|l| l.kind == "driving")
                    .map(|l| l.id)
                    .ok_or_else(|| {
                        format!(
                            "{}: no lane on the right has type=\"driving\"; choose one with --lane ID",
                            first.at
                        )
                    })?
            }
        };
        let mut picks = Vec::with_capacity(self.sections.len());
        let mut cur = id;
        for (k, sec) in self.sections.iter().enumerate() {
            let Some(i) = sec.lanes.iter().position(|l| l.id == cur) else {
                return Err(if k == 0 {
                    format!("{}: no lane with id {cur}", sec.at)
                } else {
                    format!(
                        "{}: the driven lane (id {cur} here) does not continue into this section; \
                         lanes that end are not supported",
                        sec.at
                    )
                });
            };
            // Every lane between the reference line and this one must be there to give its width.
            for inner in inner_ids(cur) {
                if !sec.lanes.iter().any(|l| l.id == inner) {
                    return Err(format!(
                        "{}: lane {inner} (between the reference line and lane {cur}) is missing",
                        sec.at
                    ));
                }
            }
            for l in sec
                .lanes
                .iter()
                .filter(|l| l.id == cur || inner_ids(cur).any(|j| j == l.id))
            {
                if l.width.records.is_empty() {
                    return Err(format!(
                        "{}: lane {} has no <width> record (lanes given by <border> are not supported)",
                        l.at, l.id
                    ));
                }
            }
            picks.push(i);
            cur = sec.lanes[i].successor.unwrap_or(cur);
            if cur == 0 {
                return Err(format!(
                    "{}: lane {} links to the centre lane",
                    sec.lanes[i].at, sec.lanes[i].id
                ));
            }
        }
        Ok(Some(LanePath {
            picks,
            first_id: id,
        }))
    }

    fn section_index(&self, s: f64) -> usize {
        self.sections
            .partition_point(|sec| sec.s <= s)
            .saturating_sub(1)
    }

    /// `(t, t', t'')` of the driven lane's centre at `s`, and that lane's width.
    pub(super) fn centre(&self, path: &LanePath, s: f64) -> ([f64; 3], f64) {
        let k = self.section_index(s);
        let sec = &self.sections[k];
        let lane = &sec.lanes[path.picks[k]];
        let sign = f64::from(lane.id.signum());
        let mut t = self.offset.eval(s);
        let w = lane.width.eval(s);
        let mut add = |v: [f64; 3], f: f64| {
            for j in 0..3 {
                t[j] += sign * f * v[j];
            }
        };
        add(w, 0.5);
        for inner in inner_ids(lane.id) {
            if let Some(l) = sec.lanes.iter().find(|l| l.id == inner) {
                add(l.width.eval(s), 1.0);
            }
        }
        (t, w[0])
    }

    /// Where the lane centre's formula changes: section starts, width and offset record starts.
    pub(super) fn breaks(&self, path: &LanePath) -> Vec<f64> {
        let mut b: Vec<f64> = self.offset.breaks().collect();
        for (sec, &i) in self.sections.iter().zip(&path.picks) {
            b.push(sec.s);
            let id = sec.lanes[i].id;
            for l in sec
                .lanes
                .iter()
                .filter(|l| l.id == id || inner_ids(id).any(|j| j == l.id))
            {
                b.extend(l.width.breaks());
            }
        }
        b.sort_by(|a, b| a.total_cmp(b));
        b.dedup();
        b
    }

    /// The section's or the driven lane's position for an error at station `s`.
    pub(super) fn where_at(&self, path: &LanePath, s: f64) -> &Where {
        let k = self.section_index(s);
        &self.sections[k].lanes[path.picks[k]].at
    }
}

/// The ids between the reference line and lane `id` (exclusive), nearest first.
fn inner_ids(id: i32) -> impl Iterator<Item = i32> {
    let sign = id.signum();
    (1..id.abs()).map(move |j| sign * j)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lane_choice_prints_as_it_is_read() {
        for c in [
            LaneChoice::FirstRightDriving,
            LaneChoice::Reference,
            LaneChoice::Id(-2),
            LaneChoice::Id(1),
        ] {
            assert_eq!(c.to_string().parse::<LaneChoice>(), Ok(c));
        }
    }

    fn lane(id: i32, kind: &str, w: f64) -> LaneSpec {
        LaneSpec {
            id,
            kind: kind.into(),
            width: Piecewise {
                records: vec![(0.0, [w, 0.0, 0.0, 0.0])],
            },
            successor: None,
            at: Where::line(1),
        }
    }

    fn spec(lanes: Vec<LaneSpec>) -> LanesSpec {
        LanesSpec {
            offset: Piecewise {
                records: vec![(0.0, [0.5, 0.01, 0.0, 0.0])],
            },
            sections: vec![SectionSpec {
                s: 0.0,
                lanes,
                at: Where::line(1),
            }],
        }
    }

    #[test]
    fn lane_centres_add_the_inner_widths_and_the_offset() {
        let l = spec(vec![
            lane(2, "driving", 3.0),
            lane(1, "driving", 3.5),
            lane(-1, "shoulder", 1.5),
            lane(-2, "driving", 3.25),
        ]);
        // Default: the first *driving* lane on the right is -2 here.
        let p = l.path(LaneChoice::FirstRightDriving).unwrap().unwrap();
        assert_eq!(p.first_id, -2);
        let ([t, dt, ddt], w) = l.centre(&p, 10.0);
        assert!((t - (0.5 + 0.1 - 1.5 - 3.25 / 2.0)).abs() < 1e-12);
        assert!((dt - 0.01).abs() < 1e-15 && ddt == 0.0 && w == 3.25);
        let p = l.path(LaneChoice::Id(2)).unwrap().unwrap();
        assert!((l.centre(&p, 0.0).0[0] - (0.5 + 3.5 + 1.5)).abs() < 1e-12);
        assert!(l.path(LaneChoice::Reference).unwrap().is_none());
        assert!(l
            .path(LaneChoice::Id(-3))
            .unwrap_err()
            .contains("no lane with id -3"));
        let no_driving = spec(vec![lane(1, "driving", 3.0), lane(-1, "border", 2.0)]);
        assert!(no_driving
            .path(LaneChoice::FirstRightDriving)
            .unwrap_err()
            .contains("driving"));
    }

    #[test]
    fn lane_choice_parses() {
        assert_eq!("right".parse(), Ok(LaneChoice::FirstRightDriving));
        assert_eq!("reference".parse(), Ok(LaneChoice::Reference));
        assert_eq!("-2".parse(), Ok(LaneChoice::Id(-2)));
        assert!("left".parse::<LaneChoice>().is_err());
    }
}
