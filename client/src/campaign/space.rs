//! The declared space of a campaign and the runs drawn from it.
//!
//! Run `i` of a campaign with seed `S` is drawn by its own ChaCha generator keyed by `(S, i)`
//! ([`RunSpec::draw`]): it does not depend on the number of runs, on the order they run in or on the
//! other runs, so any run can be replayed alone (`dsas campaign --seed S --replay i`). Every draw takes
//! every value in the same order, whatever the branch, so a run's speed does not change when, say, the
//! share of linear drivers does.

use rand::rngs::ChaCha12Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::ClientError;

/// How far inside the premise range the default speeds are drawn, m/s.
pub const SPEED_MARGIN_MPS: f64 = 0.5;

/// A closed interval `[lo, hi]`.
pub type Range = [f64; 2];

/// What a campaign draws from (`--space FILE`, JSON with these camelCase keys; a missing key keeps its
/// default). Fractions of the wind are of the gain set's certified wind bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default, deny_unknown_fields)]
pub struct Space {
    /// Length of each run, s.
    pub duration_s: f64,
    /// Integration step, s.
    pub dt_s: f64,
    /// Speed, m/s; `None`: the gain set's premise range `[v_min, v_max]` less 0.5 m/s at either end (the
    /// speed regulator's small deviations under wind stay inside it). Constant on straight roads, the cap
    /// of the road's speed profile on road files.
    pub speed_mps: Option<Range>,
    /// Wind amplitude as a fraction of the certified bound (`> 1` is beyond it); its sign is drawn.
    pub wind_fraction: Range,
    /// Share of runs whose wind is drawn within the bound (`[lo, min(hi, 1)]`); the others are drawn
    /// beyond it (`[max(lo, 1), hi]`). Where one side is empty, every run is drawn from the other.
    pub wind_within_bound_share: f64,
    /// When the wind step starts, s.
    pub wind_onset_s: Range,
    /// How long it lasts, s.
    pub wind_length_s: Range,
    /// Share of runs driven by the linear driver (6) of the synthesis at engagement 1; the others by the
    /// human driver model with the parameters below.
    pub linear_driver_share: f64,
    /// The human driver's engagement (0 hands off, 1 ordinary, > 1 highly involved).
    pub engagement: Range,
    /// A factor on the human driver's anticipation and compensation gains (`k_p`, `k_c`).
    pub driver_gain_scale: Range,
    /// The human driver's processing delay, s.
    pub driver_delay_s: Range,
    /// The driver monitor's `DS` at the start.
    pub driver_state: Range,
    /// Share of runs whose `DS` steps to a second level (drawn from `driver_state`) during the run.
    pub driver_state_change_share: f64,
    /// Share of runs on a road file of `--roads` (the others on a straight road); ignored without roads.
    pub road_share: f64,
}

impl Default for Space {
    fn default() -> Self {
        Space {
            duration_s: 20.0,
            dt_s: 1e-3,
            speed_mps: None,
            wind_fraction: [0.0, 16.0],
            wind_within_bound_share: 0.5,
            wind_onset_s: [1.0, 12.0],
            wind_length_s: [0.5, 6.0],
            linear_driver_share: 0.5,
            engagement: [0.0, 1.5],
            driver_gain_scale: [0.7, 1.3],
            driver_delay_s: [0.02, 0.2],
            driver_state: [0.0, 1.0],
            driver_state_change_share: 0.3,
            road_share: 0.5,
        }
    }
}

impl Space {
    /// Every range ordered and finite, every share in `[0, 1]`, the step and duration usable; the speed
    /// range inside the gain set's premise range `[v_min, v_max]`.
    pub fn validate(&self, v_min: f64, v_max: f64) -> Result<(), ClientError> {
        let bad =
            |field: &str, why: &str| ClientError::usage(format!("campaign space {field}: {why}"));
        let range = |field: &str, r: Range, lo: f64, hi: f64| {
            if r.iter().all(|v| v.is_finite()) && r[0] <= r[1] && r[0] >= lo && r[1] <= hi {
                Ok(())
            } else {
                Err(bad(
                    field,
                    &format!("must be [lo, hi] with {lo} <= lo <= hi <= {hi}"),
                ))
            }
        };
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return Err(bad("durationS", "must be in (0, 3600] s"));
        }
        if !(self.dt_s >= 1e-5 && self.dt_s <= 0.01) {
            return Err(bad("dtS", "must be in [1e-5, 0.01] s"));
        }
        if let Some(v) = self.speed_mps {
            range("speedMps", v, 0.0, f64::MAX)?;
            if v[0] < v_min || v[1] > v_max {
                return Err(bad(
                    "speedMps",
                    &format!("must lie in the gain set's premise range [{v_min}, {v_max}] m/s"),
                ));
            }
        }
        range("windFraction", self.wind_fraction, 0.0, 100.0)?;
        range("windOnsetS", self.wind_onset_s, 0.0, 3600.0)?;
        range("windLengthS", self.wind_length_s, 0.0, 3600.0)?;
        range("engagement", self.engagement, 0.0, 10.0)?;
        range("driverGainScale", self.driver_gain_scale, 0.0, 10.0)?;
        range("driverDelayS", self.driver_delay_s, 0.0, 2.0)?;
        range("driverState", self.driver_state, 0.0, 1.0)?;
        for (field, v) in [
            ("windWithinBoundShare", self.wind_within_bound_share),
            ("linearDriverShare", self.linear_driver_share),
            ("driverStateChangeShare", self.driver_state_change_share),
            ("roadShare", self.road_share),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(field, "a share lies in [0, 1]"));
            }
        }
        Ok(())
    }
}

/// Who drives a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "type")]
pub enum DriverSpec {
    /// The linear driver (6) the synthesis assumed, engagement 1.
    Linear,
    /// The human driver model, its gains scaled, with this delay and engagement.
    Human {
        engagement: f64,
        gain_scale: f64,
        delay_s: f64,
    },
}

/// One run of a campaign: everything it is a function of besides the gain set and the roads.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSpec {
    pub run: u64,
    /// The campaign's seed (with `run`, the key of this run's draws).
    pub seed: u64,
    /// Speed (straight road) or speed cap (road file), m/s.
    pub speed_mps: f64,
    /// The wind step's force, N (signed).
    pub wind_n: f64,
    /// `|wind_n|` over the certified bound.
    pub wind_fraction: f64,
    pub wind_onset_s: f64,
    pub wind_length_s: f64,
    pub driver: DriverSpec,
    pub driver_state_start: f64,
    /// A second `DS` level and when it starts.
    pub driver_state_change: Option<(f64, f64)>,
    /// Index into the campaign's road files; `None`: a straight road.
    pub road: Option<usize>,
}

/// `[lo, hi]` at `u` in `[0, 1)`.
fn at(r: Range, u: f64) -> f64 {
    r[0] + (r[1] - r[0]) * u
}

impl RunSpec {
    /// Run `run` of the campaign with `seed` over `space`, for a gain set certified up to
    /// `wind_bound_n` with premise speeds `[v_min, v_max]`, with `roads` road files.
    pub fn draw(
        space: &Space,
        seed: u64,
        run: u64,
        wind_bound_n: f64,
        (v_min, v_max): (f64, f64),
        roads: usize,
    ) -> Self {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..16].copy_from_slice(&run.to_le_bytes());
        let mut rng = ChaCha12Rng::from_seed(key);
        // Always the same draws in the same order (see the module's doc).
        let mut u = [0.0f64; 15];
        for v in u.iter_mut() {
            *v = rng.random::<f64>();
        }
        let road_pick = rng.random_range(0..roads.max(1));
        let speed = at(
            space
                .speed_mps
                .unwrap_or([v_min + SPEED_MARGIN_MPS, v_max - SPEED_MARGIN_MPS]),
            u[0],
        );
        let [lo, hi] = space.wind_fraction;
        let within = [lo, hi.min(1.0)];
        let beyond = [lo.max(1.0), hi];
        let fraction = match (lo <= 1.0, hi > 1.0) {
            (true, true) if u[14] < space.wind_within_bound_share => at(within, u[1]),
            (true, true) => at(beyond, u[1]),
            _ => at(space.wind_fraction, u[1]),
        };
        let sign = if u[2] < 0.5 { -1.0 } else { 1.0 };
        let driver = if u[3] < space.linear_driver_share {
            DriverSpec::Linear
        } else {
            DriverSpec::Human {
                engagement: at(space.engagement, u[4]),
                gain_scale: at(space.driver_gain_scale, u[5]),
                delay_s: at(space.driver_delay_s, u[6]),
            }
        };
        let change = (u[7] < space.driver_state_change_share).then(|| {
            (
                at(space.driver_state, u[8]),
                at([0.0, space.duration_s], u[9]),
            )
        });
        RunSpec {
            run,
            seed,
            speed_mps: speed,
            wind_n: sign * fraction * wind_bound_n,
            wind_fraction: fraction,
            wind_onset_s: at(space.wind_onset_s, u[10]),
            wind_length_s: at(space.wind_length_s, u[11]),
            driver,
            driver_state_start: at(space.driver_state, u[12]),
            driver_state_change: change,
            road: (roads > 0 && u[13] < space.road_share).then_some(road_pick),
        }
    }

    /// Inside the certified envelope: the linear driver (6), the wind within the certified bound, the
    /// speed inside the premise range, a straight road (and, as every run, from rest on the lane centre,
    /// `x(0) = 0` inside E(P)). Theorem 1 then says no sample leaves E(P) (for the model (2); the
    /// simulator's vehicle is the nonlinear one, which is what the empirical check is about).
    pub fn in_envelope(&self, wind_bound_n: f64, (v_min, v_max): (f64, f64)) -> bool {
        self.driver == DriverSpec::Linear
            && self.wind_n.abs() <= wind_bound_n
            && (v_min..=v_max).contains(&self.speed_mps)
            && self.road.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_depends_on_its_seed_and_index_only() {
        let s = Space::default();
        let a = RunSpec::draw(&s, 7, 3, 200.0, (9.0, 25.0), 2);
        assert_eq!(a, RunSpec::draw(&s, 7, 3, 200.0, (9.0, 25.0), 2));
        assert_ne!(a, RunSpec::draw(&s, 7, 4, 200.0, (9.0, 25.0), 2));
        assert_ne!(a, RunSpec::draw(&s, 8, 3, 200.0, (9.0, 25.0), 2));
        // Another share of linear drivers changes who drives, not the speed or the wind.
        let other = Space {
            linear_driver_share: 1.0 - s.linear_driver_share,
            ..s.clone()
        };
        let b = RunSpec::draw(&other, 7, 3, 200.0, (9.0, 25.0), 2);
        assert_eq!((a.speed_mps, a.wind_n), (b.speed_mps, b.wind_n));
    }

    #[test]
    fn draws_stay_in_the_declared_space() {
        let s = Space::default();
        let (mut linear, mut within) = (0, 0);
        for i in 0..2000 {
            let r = RunSpec::draw(&s, 1, i, 200.0, (9.0, 25.0), 3);
            assert!((9.5..=24.5).contains(&r.speed_mps));
            assert!(r.wind_fraction >= 0.0 && r.wind_fraction <= 16.0);
            within += u32::from(r.wind_fraction <= 1.0);
            assert!((r.wind_n.abs() - 200.0 * r.wind_fraction).abs() < 1e-9);
            assert!(r.road.is_none_or(|k| k < 3));
            if let DriverSpec::Human {
                engagement,
                gain_scale,
                delay_s,
            } = r.driver
            {
                assert!((0.0..=1.5).contains(&engagement));
                assert!((0.7..=1.3).contains(&gain_scale));
                assert!((0.02..=0.2).contains(&delay_s));
            } else {
                linear += 1;
            }
        }
        // A share of 0.5 over 2000 draws: far outside [900, 1100] would be a broken draw.
        assert!((900..=1100).contains(&linear), "{linear}");
        assert!((900..=1100).contains(&within), "{within}");
        // No roads: every run on the straight road.
        assert!(
            (0..100).all(|i| RunSpec::draw(&s, 1, i, 200.0, (9.0, 25.0), 0)
                .road
                .is_none())
        );
    }

    #[test]
    fn the_envelope_is_the_certificate_s() {
        let s = Space::default();
        let mut r = RunSpec::draw(&s, 1, 0, 200.0, (9.0, 25.0), 0);
        r.driver = DriverSpec::Linear;
        r.wind_n = -200.0;
        r.speed_mps = 25.0;
        assert!(r.in_envelope(200.0, (9.0, 25.0)));
        r.wind_n = 200.1;
        assert!(!r.in_envelope(200.0, (9.0, 25.0)));
        r.wind_n = 10.0;
        r.road = Some(0);
        assert!(!r.in_envelope(200.0, (9.0, 25.0)));
        r.road = None;
        r.driver = DriverSpec::Human {
            engagement: 1.0,
            gain_scale: 1.0,
            delay_s: 0.04,
        };
        assert!(!r.in_envelope(200.0, (9.0, 25.0)));
    }

    #[test]
    fn a_bad_space_names_its_field() {
        let mut s = Space {
            wind_fraction: [1.0, 0.5],
            ..Space::default()
        };
        let e = s.validate(9.0, 25.0).unwrap_err().to_string();
        assert!(e.contains("windFraction"), "{e}");
        s.wind_fraction = [0.0, 1.0];
        s.speed_mps = Some([5.0, 20.0]);
        let e = s.validate(9.0, 25.0).unwrap_err().to_string();
        assert!(e.contains("speedMps"), "{e}");
        s.speed_mps = None;
        s.road_share = 1.5;
        assert!(s
            .validate(9.0, 25.0)
            .unwrap_err()
            .to_string()
            .contains("roadShare"));
        s.road_share = 0.5;
        assert!(s.validate(9.0, 25.0).is_ok());
        // Bounded above too: a huge wind range, delay or a tiny step would exhaust the machine.
        let wide = Space {
            wind_fraction: [0.0, 1e10],
            ..Space::default()
        };
        let slow = Space {
            driver_delay_s: [0.0, 1e9],
            ..Space::default()
        };
        let tiny = Space {
            dt_s: 1e-12,
            ..Space::default()
        };
        for (t, field) in [
            (wide, "windFraction"),
            (slow, "driverDelayS"),
            (tiny, "dtS"),
        ] {
            let e = t.validate(9.0, 25.0).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }
}
