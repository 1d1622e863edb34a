//! The FMU's variables: one table, from which both the value-reference dispatch of the model and
//! `modelDescription.xml` ([`crate::description::model_description`]) come.

/// The FMI 3.0 type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `Float64`.
    Float64,
    /// `Int32`.
    Int32,
    /// `Boolean`.
    Boolean,
    /// `String`.
    String,
}

/// `causality` of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// The independent variable, time.
    Independent,
    /// Set before initialisation, fixed afterwards.
    Parameter,
    /// Set by the master before each `doStep`.
    Input,
    /// Computed by `doStep`.
    Output,
}

/// One model variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Var {
    /// Value reference.
    pub vr: u32,
    /// Name (a valid structured name).
    pub name: &'static str,
    /// FMI type.
    pub kind: Kind,
    /// Causality.
    pub causality: Causality,
    /// Start value (its XML text), for inputs and parameters.
    pub start: Option<&'static str>,
    /// Unit (declared in the unit definitions).
    pub unit: Option<&'static str>,
    /// Description.
    pub description: &'static str,
}

const fn var(
    vr: u32,
    name: &'static str,
    kind: Kind,
    causality: Causality,
    start: Option<&'static str>,
    unit: Option<&'static str>,
    description: &'static str,
) -> Var {
    Var {
        vr,
        name,
        kind,
        causality,
        start,
        unit,
        description,
    }
}

use Causality::{Independent, Input, Output, Parameter};
use Kind::{Boolean, Float64, Int32};

/// Value references, by name.
pub mod vr {
    /// `time`.
    pub const TIME: u32 = 0;
    /// First of the six state inputs `[v_y, r, psi_l, y_l, delta, delta_dot]` (1..=6).
    pub const STATE: u32 = 1;
    /// `v_x`.
    pub const V_X: u32 = 7;
    /// `driver_torque`.
    pub const DRIVER_TORQUE: u32 = 8;
    /// `driver_state`.
    pub const DRIVER_STATE: u32 = 9;
    /// `curvature`.
    pub const CURVATURE: u32 = 10;
    /// `assist_torque`.
    pub const ASSIST_TORQUE: u32 = 20;
    /// `u`.
    pub const U: u32 = 21;
    /// `u_sat`.
    pub const U_SAT: u32 = 22;
    /// `mu`.
    pub const MU: u32 = 23;
    /// `theta_d`.
    pub const THETA_D: u32 = 24;
    /// `fault_code`.
    pub const FAULT_CODE: u32 = 25;
    /// `outages`.
    pub const OUTAGES: u32 = 26;
    /// `server_url`.
    pub const SERVER_URL: u32 = 40;
    /// `token`.
    pub const TOKEN: u32 = 41;
    /// `gain_set_id`.
    pub const GAIN_SET_ID: u32 = 42;
    /// `problem_json`.
    pub const PROBLEM_JSON: u32 = 43;
    /// `step_timeout`.
    pub const STEP_TIMEOUT: u32 = 44;
    /// `connect_timeout`.
    pub const CONNECT_TIMEOUT: u32 = 45;
    /// `local`.
    pub const LOCAL: u32 = 46;
    /// `gain_set_file`.
    pub const GAIN_SET_FILE: u32 = 47;
}

/// Every variable, in value-reference order.
pub const VARS: &[Var] = &[
    var(
        vr::TIME,
        "time",
        Float64,
        Independent,
        None,
        Some("s"),
        "Simulation time",
    ),
    var(
        1,
        "v_y",
        Float64,
        Input,
        Some("0"),
        Some("m/s"),
        "Lateral speed",
    ),
    var(2, "r", Float64, Input, Some("0"), Some("rad/s"), "Yaw rate"),
    var(
        3,
        "psi_l",
        Float64,
        Input,
        Some("0"),
        Some("rad"),
        "Heading error at the look-ahead point",
    ),
    var(
        4,
        "y_l",
        Float64,
        Input,
        Some("0"),
        Some("m"),
        "Lateral offset at the look-ahead point",
    ),
    var(
        5,
        "delta",
        Float64,
        Input,
        Some("0"),
        Some("rad"),
        "Road-wheel angle",
    ),
    var(
        6,
        "delta_dot",
        Float64,
        Input,
        Some("0"),
        Some("rad/s"),
        "Road-wheel angle rate",
    ),
    var(
        vr::V_X,
        "v_x",
        Float64,
        Input,
        Some("15"),
        Some("m/s"),
        "Longitudinal speed (within the gain set's premise range)",
    ),
    var(
        vr::DRIVER_TORQUE,
        "driver_torque",
        Float64,
        Input,
        Some("0"),
        Some("N.m"),
        "Measured driver torque T_d",
    ),
    var(
        vr::DRIVER_STATE,
        "driver_state",
        Float64,
        Input,
        Some("1"),
        None,
        "Driver-state monitor output DS in [0, 1]",
    ),
    var(
        vr::CURVATURE,
        "curvature",
        Float64,
        Input,
        Some("0"),
        Some("1/m"),
        "Road curvature over the look-ahead window (> 0 left; 0 straight)",
    ),
    var(
        vr::ASSIST_TORQUE,
        "assist_torque",
        Float64,
        Output,
        None,
        Some("N.m"),
        "Assistance torque T_c = mu sat(u) (0 on a fault or an outage)",
    ),
    var(
        vr::U,
        "u",
        Float64,
        Output,
        None,
        Some("N.m"),
        "Fictive torque u of (15)",
    ),
    var(
        vr::U_SAT,
        "u_sat",
        Float64,
        Output,
        None,
        Some("N.m"),
        "sat(u)",
    ),
    var(
        vr::MU,
        "mu",
        Float64,
        Output,
        None,
        None,
        "Authority mu(theta_d) of (9)",
    ),
    var(
        vr::THETA_D,
        "theta_d",
        Float64,
        Output,
        None,
        None,
        "Driver activity theta_d of (11)",
    ),
    var(
        vr::FAULT_CODE,
        "fault_code",
        Int32,
        Output,
        None,
        None,
        "dsas.v1.FaultCode of the last step (0 none, 8 outage: no reply in time)",
    ),
    var(
        vr::OUTAGES,
        "outages",
        Int32,
        Output,
        None,
        None,
        "Steps without a reply in time so far",
    ),
    var(
        vr::SERVER_URL,
        "server_url",
        Kind::String,
        Parameter,
        Some("http://127.0.0.1:50051"),
        None,
        "dsas server (http://HOST:PORT)",
    ),
    var(
        vr::TOKEN,
        "token",
        Kind::String,
        Parameter,
        Some(""),
        None,
        "Bearer token (empty: none)",
    ),
    var(
        vr::GAIN_SET_ID,
        "gain_set_id",
        Kind::String,
        Parameter,
        Some(""),
        None,
        "Gain-set id on the server (empty: synthesise problem_json)",
    ),
    var(
        vr::PROBLEM_JSON,
        "problem_json",
        Kind::String,
        Parameter,
        Some("{}"),
        None,
        "Problem JSON to synthesise when gain_set_id is empty ({} is the paper's)",
    ),
    var(
        vr::STEP_TIMEOUT,
        "step_timeout",
        Float64,
        Parameter,
        Some("0.05"),
        Some("s"),
        "A Step reply later than this is an outage: zero torque and a warning",
    ),
    var(
        vr::CONNECT_TIMEOUT,
        "connect_timeout",
        Float64,
        Parameter,
        Some("2"),
        Some("s"),
        "Connecting and opening the Step stream",
    ),
    var(
        vr::LOCAL,
        "local",
        Boolean,
        Parameter,
        Some("false"),
        None,
        "Evaluate the law in the FMU from gain_set_file instead of the server",
    ),
    var(
        vr::GAIN_SET_FILE,
        "gain_set_file",
        Kind::String,
        Parameter,
        Some(""),
        None,
        "Gain-set JSON (dsas synth --json) for the local mode",
    ),
];

/// The variable of value reference `vr`.
pub fn by_vr(vr: u32) -> Option<&'static Var> {
    VARS.iter().find(|v| v.vr == vr)
}
