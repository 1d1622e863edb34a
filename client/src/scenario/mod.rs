//! The paper's tests as simulator configurations, and lane keeping on any road file.
//!
//! Each scenario fixes the road, the speed, the driver (kind, engagement, own target), the driver-state
//! profile `DS(t)`, the wind and the phases its summary reports. The numbers that the paper does not give
//! (driver torque levels, DS during each phase, road geometry of Test 2) were tuned so that the phases land
//! where the paper says; `README.md` lists them with the measured outcome.

use std::path::PathBuf;

use dsas_control::params::VehicleParams;
use dsas_control::Problem;
use serde::Serialize;

use crate::error::ClientError;
use crate::sim::driver::HumanDriverParams;
use crate::sim::engine::DEFAULT_DT_S;
use crate::sim::speed::{RoadSpeed, SpeedProfile};
use crate::sim::vehicle::{LaneLayout, PlantExtras};
use crate::sim::{DriverKind, Interp, Profile, Road, RoadOptions, Segment, SimConfig};

/// The scenarios `dsas run` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// Test 1: straight road, 15 m/s, lateral wind step of 1200 N from 70 s to 76 s.
    WindGust,
    /// Test 2: curved road, four phases of driver involvement (2-18, 18-35, 35-40, 40-55 s).
    AssistanceLevels,
    /// Test 3: straight road, a lane change the controller does not know about; DS = 0 then DS = 1.
    LaneChange,
    /// The simulated driver and the controller on a road file (`--road`).
    LaneKeeping,
}

impl ScenarioKind {
    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::WindGust => "wind-gust",
            ScenarioKind::AssistanceLevels => "assistance-levels",
            ScenarioKind::LaneChange => "lane-change",
            ScenarioKind::LaneKeeping => "lane-keeping",
        }
    }

    /// The three tests of the paper, in order.
    pub const PAPER: [ScenarioKind; 3] = [
        ScenarioKind::WindGust,
        ScenarioKind::AssistanceLevels,
        ScenarioKind::LaneChange,
    ];
}

/// A reported time window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    pub name: String,
    pub description: String,
    pub t_start: f64,
    pub t_end: f64,
}

fn phase(name: &str, description: &str, t_start: f64, t_end: f64) -> Phase {
    Phase {
        name: name.into(),
        description: description.into(),
        t_start,
        t_end,
    }
}

/// Overrides from the command line.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub road_file: Option<PathBuf>,
    /// How to read an OpenDRIVE road file: the driven lane and the road (default: the first driving lane
    /// on the right of the file's only road).
    pub road_options: RoadOptions,
    pub dt_s: Option<f64>,
    pub duration_s: Option<f64>,
    /// Wind force of the gust (wind-gust only), N.
    pub wind_n: Option<f64>,
    /// Speed (constant-speed scenarios) or the speed cap (lane keeping), m/s.
    pub speed_mps: Option<f64>,
    /// Use the linear driver (6) the synthesis assumed instead of the human model.
    pub linear_driver: bool,
    /// Driver engagement for lane keeping (0 hands off, 1 ordinary).
    pub engagement: Option<f64>,
    /// Lateral-acceleration bound of the lane-keeping speed profile, m/s^2.
    pub lateral_accel_mps2: Option<f64>,
    /// Driver-torque normalisation `T_d,max` of (11), N m (default: the scenario's, see [`scenario_problem`]).
    pub max_driver_torque_nm: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Scenario {
    pub kind: ScenarioKind,
    pub name: String,
    pub title: String,
    pub description: String,
    pub config: SimConfig,
    #[serde(skip)]
    pub road: Road,
    pub phases: Vec<Phase>,
    pub notes: Vec<String>,
    /// The problem whose gain set the scenario runs with.
    pub problem: Problem,
}

/// Normalisation `T_d,max` of the driver torque in (11) for the lane change, N m. The paper gives none; the
/// default problem's 5 N m makes Test 3 impossible: with it, any driver torque that could beat the
/// saturated assistance (`mu(theta_d) 15 N m`) gives `theta_d` near 1 and so `mu` near 1. Only the law's
/// driver activity depends on `T_d,max`, not Theorem 1 (see `synth::retarget_activity`).
pub const LANE_CHANGE_MAX_DRIVER_TORQUE_NM: f64 = 18.0;
/// Arm torque of the simulated driver in the lane change, N m.
pub const LANE_CHANGE_DRIVER_TORQUE_LIMIT_NM: f64 = 8.0;
/// Lane keeping: the driver's engagement and the speed profile's lateral-acceleration bound.
pub const LANE_KEEPING_ENGAGEMENT: f64 = 1.0;
pub const LANE_KEEPING_LATERAL_ACCEL_MPS2: f64 = 1.0;
/// Lane keeping: the lateral acceleration `a_max` the gain set's curve design covers (the feedforward
/// budget, `kappa_max(v_x) = a_max / v_x^2`), m/s^2: the speed profile's 1 m/s^2 and a margin for the
/// speed regulator's lag into a bend and for the look-ahead mean running ahead of the profile.
pub const LANE_KEEPING_DESIGN_LATERAL_ACCEL_MPS2: f64 = 1.25;
/// Lane width: the lane change target, m.
pub const LANE_WIDTH_M: f64 = 3.5;

/// The problem whose gain set `kind` runs with: the default problem, and for the lane change its
/// `T_d,max`.
pub fn scenario_problem(kind: ScenarioKind) -> Problem {
    let mut p = Problem::default();
    if kind == ScenarioKind::LaneChange {
        p.driver.max_torque_nm = LANE_CHANGE_MAX_DRIVER_TORQUE_NM;
    }
    if kind == ScenarioKind::LaneKeeping {
        p.design.lateral_accel_max_mps2 = LANE_KEEPING_DESIGN_LATERAL_ACCEL_MPS2;
    }
    p
}

pub(crate) fn straight(length: f64) -> Result<Road, ClientError> {
    Road::from_segments(
        "straight",
        (0.0, 0.0, 0.0),
        &[Segment::Straight { length }],
        0.5,
    )
}

pub(crate) fn base_config(duration: f64, speed: f64, driver: DriverKind) -> SimConfig {
    SimConfig {
        dt_s: DEFAULT_DT_S,
        duration_s: duration,
        vehicle: VehicleParams::default(),
        plant: PlantExtras::default(),
        driver,
        engagement: Profile::constant(1.0),
        target_offset: Profile::constant(0.0),
        driver_state: Profile::constant(1.0),
        wind_n: Profile::constant(0.0),
        speed: SpeedProfile::constant(speed),
        start_s: 0.0,
        start_offset_m: 0.0,
        start_heading_rad: 0.0,
        start_speed_mps: speed,
        lanes: None,
    }
}

fn driver_kind(opts: &Options, problem: &Problem, human: HumanDriverParams) -> DriverKind {
    if opts.linear_driver {
        DriverKind::Linear(problem.driver)
    } else {
        DriverKind::Human(human)
    }
}

/// Build a scenario.
pub fn build(kind: ScenarioKind, opts: &Options) -> Result<Scenario, ClientError> {
    let mut problem = scenario_problem(kind);
    if let Some(t) = opts.max_driver_torque_nm {
        if !(t > 0.0 && t.is_finite()) {
            return Err(ClientError::usage(format!(
                "--driver-max-torque {t}: must be positive"
            )));
        }
        problem.driver.max_torque_nm = t;
    }
    let mut scn = match kind {
        ScenarioKind::WindGust => wind_gust(opts, &problem)?,
        ScenarioKind::AssistanceLevels => assistance_levels(opts, &problem)?,
        ScenarioKind::LaneChange => lane_change(opts, &problem)?,
        ScenarioKind::LaneKeeping => lane_keeping(opts, &problem)?,
    };
    if let Some(dt) = opts.dt_s {
        if !(dt > 0.0 && dt <= 0.01) {
            return Err(ClientError::usage(format!(
                "--dt {dt}: the step must be in (0, 0.01] s"
            )));
        }
        scn.config.dt_s = dt;
    }
    if let Some(d) = opts.duration_s {
        if d.is_nan() || d <= 0.0 {
            return Err(ClientError::usage(format!(
                "--duration {d}: must be positive"
            )));
        }
        scn.config.duration_s = d;
    }
    if opts.linear_driver {
        scn.notes.push(
            "driver: the linear model (6) of the synthesis (K_d1, K_d2 of the gain set's problem), \
             not the human model"
                .into(),
        );
    }
    Ok(scn)
}

fn wind_gust(opts: &Options, problem: &Problem) -> Result<Scenario, ClientError> {
    let v = opts.speed_mps.unwrap_or(15.0);
    let f = opts.wind_n.unwrap_or(1200.0);
    let mut cfg = base_config(
        90.0,
        v,
        driver_kind(opts, problem, HumanDriverParams::default()),
    );
    cfg.wind_n = Profile::steps(0.0, &[(70.0, f), (76.0, 0.0)]);
    Ok(Scenario {
        kind: ScenarioKind::WindGust,
        name: "wind-gust".into(),
        title: format!("Test 1: lateral wind step of {f:.0} N, 70-76 s, v_x = {v:.0} m/s"),
        description: "Straight road; an ordinary, attentive driver (DS = 1) and the controller share \
                      the wheel; a lateral wind force step acts at l_w ahead of the centre of gravity."
            .into(),
        road: straight(v * 90.0 + 500.0)?,
        config: cfg,
        phases: vec![
            phase("before", "no wind", 60.0, 70.0),
            phase("gust", "wind step", 70.0, 76.0),
            phase("after", "recovery", 76.0, 90.0),
        ],
        notes: vec![],
        problem: problem.clone(),
    })
}

fn assistance_levels(opts: &Options, problem: &Problem) -> Result<Scenario, ClientError> {
    let v = opts.speed_mps.unwrap_or(15.0);
    // A left arc (phase 1), a long right arc (phase 2), a left arc (phases 3-4), joined by clothoids;
    // gentle enough (R >= 250 m at 15 m/s) that the automation alone keeps (24).
    let (k1, k2, k3) = (0.002, -0.003, 0.004);
    let segs = [
        Segment::Straight { length: 30.0 },
        Segment::Clothoid {
            length: 30.0,
            curvature_start: 0.0,
            curvature_end: k1,
        },
        Segment::Arc {
            length: 140.0,
            curvature: k1,
        },
        Segment::Clothoid {
            length: 30.0,
            curvature_start: k1,
            curvature_end: 0.0,
        },
        Segment::Clothoid {
            length: 30.0,
            curvature_start: 0.0,
            curvature_end: k2,
        },
        Segment::Arc {
            length: 260.0,
            curvature: k2,
        },
        Segment::Clothoid {
            length: 30.0,
            curvature_start: k2,
            curvature_end: 0.0,
        },
        Segment::Clothoid {
            length: 30.0,
            curvature_start: 0.0,
            curvature_end: k3,
        },
        Segment::Arc {
            length: 120.0,
            curvature: k3,
        },
        Segment::Clothoid {
            length: 40.0,
            curvature_start: k3,
            curvature_end: 0.0,
        },
        Segment::Straight { length: 200.0 },
    ];
    let road = Road::from_segments("test-2 curves", (0.0, 0.0, 0.0), &segs, 0.5)?;
    let mut cfg = base_config(
        55.0,
        v,
        driver_kind(opts, problem, HumanDriverParams::default()),
    );
    // Engagement: hands off; a light, sharing grip; a firm, highly involved one; nearly hands off.
    cfg.engagement = Profile::steps(0.0, &[(18.0, 0.2), (35.0, 1.5), (40.0, 0.1)]);
    // DS: in phase 2 tuned so that theta_d sits near 0.34 (mu(0.34) = 0.28); drowsy in phase 4.
    cfg.driver_state = Profile::steps(1.0, &[(18.0, 0.48), (35.0, 1.0), (40.0, 0.3)]);
    Ok(Scenario {
        kind: ScenarioKind::AssistanceLevels,
        name: "assistance-levels".into(),
        title: format!("Test 2: driving with different assistance levels, v_x = {v:.0} m/s"),
        description: "Curved road; phase 1 hands off (automation alone), phase 2 driver and automation \
                      share, phase 3 the driver is highly involved (overload zone), phase 4 the driver \
                      steers lightly and is drowsy (underload zone)."
            .into(),
        road,
        config: cfg,
        phases: vec![
            phase("phase 1", "hands off: the DSAS drives alone", 2.0, 18.0),
            phase("phase 2", "driver and DSAS share", 18.0, 35.0),
            phase("phase 3", "driver highly involved", 35.0, 40.0),
            phase("phase 4", "driver underload", 40.0, 55.0),
        ],
        notes: vec![],
        problem: problem.clone(),
    })
}

fn lane_change(opts: &Options, problem: &Problem) -> Result<Scenario, ClientError> {
    let v = opts.speed_mps.unwrap_or(15.0);
    // The driver's arms deliver at most 8 N m here, less than u_max = 15 N m, so that at mu = 1 the DSAS
    // can hold them; the driver plans a slow lane change, 60 s to 72 s, to the centre of the left lane.
    let human = HumanDriverParams {
        torque_limit_nm: LANE_CHANGE_DRIVER_TORQUE_LIMIT_NM,
        ..Default::default()
    };
    let mut cfg = base_config(80.0, v, driver_kind(opts, problem, human));
    cfg.target_offset = Profile::new(Interp::Smooth, vec![(60.0, 0.0), (72.0, LANE_WIDTH_M)]);
    // A two-lane road: the lane camera measures relative to the lane the car is in, so once the car is
    // across the marking the DSAS keeps the new lane (the cause of the old hunting: it kept pulling the car
    // back to the old lane's centre while the driver held the new one).
    cfg.lanes = Some(LaneLayout {
        width_m: LANE_WIDTH_M,
        left: 1,
        right: 0,
    });
    cfg.driver_state = Profile::steps(1.0, &[(60.0, 0.0), (65.0, 1.0)]);
    Ok(Scenario {
        kind: ScenarioKind::LaneChange,
        name: "lane-change".into(),
        title: format!("Test 3: saturation and control resumption by the driver, v_x = {v:.0} m/s"),
        description: "Straight road; from 60 s the driver steers for the left lane (3.5 m), a target the \
                      controller does not know; 60-65 s the monitor reports a distracted driver (DS = 0), \
                      from 65 s an attentive one (DS = 1)."
            .into(),
        road: straight(v * 80.0 + 500.0)?,
        config: cfg,
        phases: vec![
            phase("lane keeping", "before the manoeuvre", 50.0, 60.0),
            phase("distracted", "DS = 0: the DSAS resists", 60.0, 65.0),
            phase("attentive", "DS = 1: the driver changes lanes", 65.0, 75.0),
            phase("new lane", "after the manoeuvre", 75.0, 80.0),
        ],
        notes: vec![
            "(24) bounds the offset from the lane the DSAS keeps: a lane change leaves it by design".into(),
            format!(
                "driver-activity normalisation T_d,max = {} N m for this test (the default problem's is 5 N m)",
                problem.driver.max_torque_nm
            ),
        ],
        problem: problem.clone(),
    })
}

fn lane_keeping(opts: &Options, problem: &Problem) -> Result<Scenario, ClientError> {
    let path = opts
        .road_file
        .as_ref()
        .ok_or_else(|| ClientError::usage("lane-keeping needs --road FILE (.csv or .xodr)"))?;
    let road = Road::from_file_with(path, &opts.road_options)?;
    let d = &problem.design;
    let v_cap = opts
        .speed_mps
        .unwrap_or(20.0)
        .clamp(d.speed_min_mps, d.speed_max_mps);
    let a_lat = opts
        .lateral_accel_mps2
        .unwrap_or(LANE_KEEPING_LATERAL_ACCEL_MPS2);
    if a_lat.is_nan() || a_lat <= 0.0 {
        return Err(ClientError::usage(format!(
            "--lateral-accel {a_lat}: must be positive"
        )));
    }
    // Keep 1 m/s above the premise range's floor (the regulator undershoots a little when braking into a
    // hairpin): the law zeroes T_c outside the range.
    let speed = RoadSpeed::new(&road, d.speed_min_mps + 1.0, v_cap, a_lat, 1.5, 1.0);
    // Duration: time to drive the road at the profile speed, less a margin for the look-ahead.
    let mut t = 0.0;
    let mut s = road.start_s();
    while s < road.end_s() - 30.0 {
        t += 1.0 / speed.at(s);
        s += 1.0;
    }
    let v0 = speed.at(road.start_s());
    let mut cfg = base_config(
        t.max(1.0),
        v0,
        driver_kind(opts, problem, HumanDriverParams::default()),
    );
    cfg.start_s = road.start_s();
    cfg.speed = SpeedProfile::Road(speed);
    cfg.engagement = Profile::constant(opts.engagement.unwrap_or(LANE_KEEPING_ENGAGEMENT));
    let name = road.name().to_string();
    Ok(Scenario {
        kind: ScenarioKind::LaneKeeping,
        name: "lane-keeping".into(),
        title: format!("Lane keeping on {name}"),
        description: format!(
            "An ordinary attentive driver (DS = 1) and the controller follow {name} ({:.0} m); speed \
             capped at {v_cap:.0} m/s and by a {a_lat} m/s^2 lateral acceleration, \
             never below the gain set's {:.0} m/s.",
            road.length(),
            d.speed_min_mps
        ),
        road,
        phases: vec![phase("road", "the whole road", 0.0, t)],
        config: cfg,
        notes: vec![],
        problem: problem.clone(),
    })
}
