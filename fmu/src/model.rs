//! The FMU's instance in safe Rust: its variables, initialisation (connect and resolve the gain set, or
//! load it from a file) and `doStep` (one law evaluation). The C API of [`crate::ffi`] only forwards here.

use std::time::Duration;

use dsas_client::remote::{Remote, RemoteConfig};
use dsas_client::sim::controller::{Controller, LocalController};
use dsas_control::safety::DEFAULT_RAMP_RATE;
use dsas_control::{GainSet, LawInput, LawOutput, Problem, TorqueRamp};

use crate::vars::{self, vr, Causality, Kind};

/// What an FMI call reports besides its status (the message is logged through the master's callback).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FmuError {
    /// A value reference that is not of this type, or not settable now.
    #[error("{0}")]
    Variable(String),
    /// A parameter is unusable (no gain set, a bad URL, a file that does not parse).
    #[error("{field}: {message}")]
    Parameter {
        /// The parameter's name.
        field: &'static str,
        /// Why.
        message: String,
    },
    /// Initialisation failed (the server refused or was not reached).
    #[error("{0}")]
    Init(String),
    /// A call out of order (e.g. `doStep` before initialisation).
    #[error("{0}")]
    State(String),
}

fn param(field: &'static str, message: impl Into<String>) -> FmuError {
    FmuError::Parameter {
        field,
        message: message.into(),
    }
}

/// `dsas.v1.FaultCode` values of the `fault_code` output: `dsas_control::FaultCode`'s numbers
/// (`NONE` = 0 when all is well).
pub mod fault_code {
    use dsas_control::FaultCode;
    /// No fault.
    pub const NONE: i32 = 0;
    /// The client's own: no reply in time.
    pub const OUTAGE: i32 = FaultCode::Outage as i32;
}

/// The parameters (fixed after initialisation).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// `server_url`.
    pub server_url: String,
    /// `token`.
    pub token: String,
    /// `gain_set_id`.
    pub gain_set_id: String,
    /// `problem_json`.
    pub problem_json: String,
    /// `step_timeout`, s.
    pub step_timeout: f64,
    /// `connect_timeout`, s.
    pub connect_timeout: f64,
    /// `local`.
    pub local: bool,
    /// `gain_set_file`.
    pub gain_set_file: String,
}

impl Default for Params {
    /// The start values of `modelDescription.xml`.
    fn default() -> Self {
        let s = |vr| {
            vars::by_vr(vr)
                .and_then(|v| v.start)
                .unwrap_or_default()
                .to_string()
        };
        let f = |vr| s(vr).parse().unwrap_or(0.0);
        Self {
            server_url: s(vr::SERVER_URL),
            token: s(vr::TOKEN),
            gain_set_id: s(vr::GAIN_SET_ID),
            problem_json: s(vr::PROBLEM_JSON),
            step_timeout: f(vr::STEP_TIMEOUT),
            connect_timeout: f(vr::CONNECT_TIMEOUT),
            local: s(vr::LOCAL) == "true",
            gain_set_file: s(vr::GAIN_SET_FILE),
        }
    }
}

/// The outputs of the last `doStep`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// `assist_torque`, N m.
    pub assist_torque: f64,
    /// `u`, N m.
    pub u: f64,
    /// `u_sat`, N m.
    pub u_sat: f64,
    /// `mu`.
    pub mu: f64,
    /// `theta_d`.
    pub theta_d: f64,
    /// `fault_code`.
    pub fault_code: i32,
    /// `outages`.
    pub outages: i32,
}

/// What one `doStep` did, for its FMI status.
#[derive(Debug, Clone, PartialEq)]
pub enum StepReport {
    /// The law answered (perhaps with a fault: see `fault_code`).
    Ok,
    /// No reply in time: zero torque; the FMU returns `fmi3Warning` with this message.
    Outage(String),
}

/// One FMU instance.
pub struct Instance {
    /// Parameters.
    pub params: Params,
    /// Inputs `[v_y, r, psi_l, y_l, delta, delta_dot, v_x, driver_torque, driver_state, curvature]`.
    pub inputs: [f64; 10],
    /// Outputs.
    pub outputs: Outputs,
    controller: Option<Box<dyn Controller>>,
    seq: u64,
    /// The last doStep's communication point, and the ramp of the torque on an outage.
    last_t: Option<f64>,
    outage_ramp: TorqueRamp,
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("params", &self.params)
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .field("initialized", &self.controller.is_some())
            .field("seq", &self.seq)
            .finish()
    }
}

impl Default for Instance {
    fn default() -> Self {
        Self::new()
    }
}

fn input_index(vr: u32) -> Option<usize> {
    (vr::STATE..=vr::CURVATURE)
        .contains(&vr)
        .then(|| (vr - vr::STATE) as usize)
}

fn start_inputs() -> [f64; 10] {
    std::array::from_fn(|i| {
        vars::by_vr(vr::STATE + i as u32)
            .and_then(|v| v.start)
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.0)
    })
}

fn timeout(field: &'static str, s: f64) -> Result<Duration, FmuError> {
    if s.is_finite() && s > 0.0 && s <= 3600.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(param(field, format!("must be in (0, 3600] s (got {s})")))
    }
}

impl Instance {
    /// An instance with the start values.
    pub fn new() -> Self {
        Self {
            params: Params::default(),
            inputs: start_inputs(),
            outputs: Outputs::default(),
            controller: None,
            seq: 0,
            last_t: None,
            outage_ramp: TorqueRamp::new(DEFAULT_RAMP_RATE),
        }
    }

    /// Whether initialisation is over (the controller is ready).
    pub fn initialized(&self) -> bool {
        self.controller.is_some()
    }

    fn check(vr: u32, kind: Kind) -> Result<&'static vars::Var, FmuError> {
        let v = vars::by_vr(vr)
            .ok_or_else(|| FmuError::Variable(format!("no variable with value reference {vr}")))?;
        if v.kind != kind {
            return Err(FmuError::Variable(format!(
                "{} (value reference {vr}) is a {:?}, not a {kind:?}",
                v.name, v.kind
            )));
        }
        Ok(v)
    }

    fn settable(&self, v: &vars::Var) -> Result<(), FmuError> {
        match v.causality {
            Causality::Input => Ok(()),
            Causality::Parameter if !self.initialized() => Ok(()),
            Causality::Parameter => Err(FmuError::Variable(format!(
                "{} is a fixed parameter: set it before initialisation",
                v.name
            ))),
            _ => Err(FmuError::Variable(format!("{} cannot be set", v.name))),
        }
    }

    /// `fmi3GetFloat64` of one variable; `time` is the time of the last communication point.
    pub fn get_f64(&self, vr: u32, time: f64) -> Result<f64, FmuError> {
        Self::check(vr, Kind::Float64)?;
        let o = &self.outputs;
        Ok(match vr {
            vr::TIME => time,
            vr::ASSIST_TORQUE => o.assist_torque,
            vr::U => o.u,
            vr::U_SAT => o.u_sat,
            vr::MU => o.mu,
            vr::THETA_D => o.theta_d,
            vr::STEP_TIMEOUT => self.params.step_timeout,
            vr::CONNECT_TIMEOUT => self.params.connect_timeout,
            _ => input_index(vr).map(|i| self.inputs[i]).unwrap_or(f64::NAN),
        })
    }

    /// `fmi3SetFloat64` of one variable.
    pub fn set_f64(&mut self, vr: u32, value: f64) -> Result<(), FmuError> {
        let v = Self::check(vr, Kind::Float64)?;
        self.settable(v)?;
        match vr {
            vr::STEP_TIMEOUT => self.params.step_timeout = value,
            vr::CONNECT_TIMEOUT => self.params.connect_timeout = value,
            _ => {
                if let Some(i) = input_index(vr) {
                    self.inputs[i] = value;
                }
            }
        }
        Ok(())
    }

    /// `fmi3GetInt32` of one variable.
    pub fn get_i32(&self, vr: u32) -> Result<i32, FmuError> {
        Self::check(vr, Kind::Int32)?;
        Ok(match vr {
            vr::FAULT_CODE => self.outputs.fault_code,
            _ => self.outputs.outages,
        })
    }

    /// `fmi3GetBoolean` of one variable.
    pub fn get_bool(&self, vr: u32) -> Result<bool, FmuError> {
        Self::check(vr, Kind::Boolean)?;
        Ok(self.params.local)
    }

    /// `fmi3SetBoolean` of one variable.
    pub fn set_bool(&mut self, vr: u32, value: bool) -> Result<(), FmuError> {
        let v = Self::check(vr, Kind::Boolean)?;
        self.settable(v)?;
        self.params.local = value;
        Ok(())
    }

    /// `fmi3GetString` of one variable.
    pub fn get_string(&self, vr: u32) -> Result<&str, FmuError> {
        Self::check(vr, Kind::String)?;
        let p = &self.params;
        Ok(match vr {
            vr::SERVER_URL => &p.server_url,
            vr::TOKEN => &p.token,
            vr::GAIN_SET_ID => &p.gain_set_id,
            vr::PROBLEM_JSON => &p.problem_json,
            _ => &p.gain_set_file,
        })
    }

    /// `fmi3SetString` of one variable.
    pub fn set_string(&mut self, vr: u32, value: &str) -> Result<(), FmuError> {
        let v = Self::check(vr, Kind::String)?;
        self.settable(v)?;
        let p = &mut self.params;
        let slot = match vr {
            vr::SERVER_URL => &mut p.server_url,
            vr::TOKEN => &mut p.token,
            vr::GAIN_SET_ID => &mut p.gain_set_id,
            vr::PROBLEM_JSON => &mut p.problem_json,
            _ => &mut p.gain_set_file,
        };
        *slot = value.to_string();
        Ok(())
    }

    /// `fmi3ExitInitializationMode`: the local law from `gain_set_file`, or a connection to
    /// `server_url` and the gain set `gain_set_id` (or the synthesis of `problem_json`).
    pub fn initialize(&mut self) -> Result<(), FmuError> {
        let p = &self.params;
        let controller: Box<dyn Controller> = if p.local {
            if p.gain_set_file.is_empty() {
                return Err(param(
                    "gain_set_file",
                    "the local mode needs a gain-set JSON file",
                ));
            }
            let text = std::fs::read_to_string(&p.gain_set_file)
                .map_err(|e| param("gain_set_file", format!("{}: {e}", p.gain_set_file)))?;
            let g: GainSet = serde_json::from_str(&text)
                .map_err(|e| param("gain_set_file", format!("not a gain set: {e}")))?;
            Box::new(LocalController::new(&g))
        } else {
            let mut cfg = RemoteConfig::new(p.server_url.clone());
            cfg.auth_token = (!p.token.is_empty()).then(|| p.token.clone());
            cfg.step_timeout = timeout("step_timeout", p.step_timeout)?;
            cfg.connect_timeout = timeout("connect_timeout", p.connect_timeout)?;
            let mut remote = Remote::new(cfg).map_err(|e| param("server_url", e.to_string()))?;
            let g = if p.gain_set_id.is_empty() {
                let problem: Problem = serde_json::from_str(&p.problem_json)
                    .map_err(|e| param("problem_json", format!("not a problem: {e}")))?;
                remote
                    .synthesize(&problem)
                    .map_err(|e| FmuError::Init(format!("Synthesize: {e}")))?
                    .0
            } else {
                remote
                    .get_gain_set(p.gain_set_id.trim())
                    .map_err(|e| FmuError::Init(format!("GetGainSet {}: {e}", p.gain_set_id)))?
            };
            Box::new(remote.controller(&g))
        };
        self.controller = Some(controller);
        self.seq = 0;
        self.last_t = None;
        self.outage_ramp = TorqueRamp::new(DEFAULT_RAMP_RATE);
        Ok(())
    }

    /// `fmi3DoStep` from communication point `t`: one evaluation of the law on the current inputs; the
    /// outputs hold over the step (zero-order hold, as a sampled controller applies them).
    pub fn do_step(&mut self, t: f64) -> Result<StepReport, FmuError> {
        let c = self
            .controller
            .as_mut()
            .ok_or_else(|| FmuError::State("doStep before initialisation".into()))?;
        let i = &self.inputs;
        let input = LawInput {
            state: [i[0], i[1], i[2], i[3], i[4], i[5]],
            v_x: i[6],
            driver_torque: i[7],
            driver_state: i[8],
            curvature: i[9],
        };
        let seq = self.seq;
        self.seq += 1;
        let outages = self.outputs.outages;
        // The step since the last doStep, for the outage ramp (the safety stage ramps its own faults).
        let dt = self.last_t.map_or(0.0, |t0| (t - t0).clamp(0.0, 0.1));
        self.last_t = Some(t);
        match c.step(seq, t, &input) {
            Ok(out) => {
                let (torque, _) = self.outage_ramp.follow(out.assist_torque, dt);
                self.outputs = outputs_of(&out, torque, outages);
                Ok(StepReport::Ok)
            }
            Err(e) => {
                // No reply in time: the torque ramps to zero as the safety stage's does on a fault.
                self.outputs = Outputs {
                    assist_torque: self.outage_ramp.fall(dt),
                    fault_code: fault_code::OUTAGE,
                    outages: outages.saturating_add(1),
                    ..Default::default()
                };
                Ok(StepReport::Outage(e.0))
            }
        }
    }
}

/// The outputs of the stage's answer `out`, with the torque `torque` (the stage's, which ramps on its
/// faults, through the outage ramp).
fn outputs_of(out: &LawOutput, torque: f64, outages: i32) -> Outputs {
    let fault = out.fault.map_or(fault_code::NONE, |f| f.code as i32);
    Outputs {
        assist_torque: torque,
        u: out.u,
        u_sat: out.u_sat,
        mu: out.mu,
        theta_d: out.theta_d,
        fault_code: fault,
        outages,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn start_values_and_the_variable_checks() {
        let mut m = Instance::new();
        assert_eq!(m.params.server_url, "http://127.0.0.1:50051");
        assert_eq!((m.params.step_timeout, m.params.local), (0.05, false));
        assert_eq!(m.get_f64(vr::V_X, 0.0), Ok(15.0));
        assert_eq!(m.get_f64(vr::DRIVER_STATE, 0.0), Ok(1.0));
        m.set_f64(vr::STATE + 3, 0.25).unwrap();
        assert_eq!(m.inputs[3], 0.25);
        assert!(m.set_f64(vr::ASSIST_TORQUE, 1.0).is_err(), "an output");
        assert!(m.set_f64(vr::FAULT_CODE, 1.0).is_err(), "not a Float64");
        assert!(m.get_f64(999, 0.0).is_err());
        m.set_string(vr::GAIN_SET_ID, "ab").unwrap();
        assert_eq!(m.get_string(vr::GAIN_SET_ID), Ok("ab"));
        assert!(matches!(m.do_step(0.0), Err(FmuError::State(_))));
    }

    #[test]
    fn local_mode_needs_a_readable_gain_set() {
        let mut m = Instance::new();
        m.set_bool(vr::LOCAL, true).unwrap();
        assert!(matches!(
            m.initialize(),
            Err(FmuError::Parameter {
                field: "gain_set_file",
                ..
            })
        ));
        m.set_string(vr::GAIN_SET_FILE, "/nonexistent/g.json")
            .unwrap();
        assert!(m.initialize().is_err());
    }

    #[test]
    fn local_mode_evaluates_the_law_and_parameters_freeze() {
        let g = GainSet {
            id: "ab".repeat(32),
            problem: Problem::default(),
            gains: dsas_control::gainset::Matrix::from_fn(
                8,
                6,
                |_, j| if j == 3 { -10.0 } else { 0.0 },
            ),
            lyapunov_p: dsas_control::gainset::Matrix::from_fn(6, 6, |i, j| {
                if i == j {
                    1.0
                } else {
                    0.0
                }
            }),
            ..Default::default()
        };
        let dir = tempfile_dir();
        let path = dir.join("g.json");
        std::fs::write(&path, serde_json::to_string(&g).unwrap()).unwrap();
        let mut m = Instance::new();
        m.set_bool(vr::LOCAL, true).unwrap();
        m.set_string(vr::GAIN_SET_FILE, path.to_str().unwrap())
            .unwrap();
        m.initialize().unwrap();
        assert!(m.set_bool(vr::LOCAL, false).is_err(), "fixed after init");
        m.set_f64(vr::STATE + 3, 0.5).unwrap();
        assert_eq!(m.do_step(0.0), Ok(StepReport::Ok));
        let want = LocalController::new(&g)
            .step(
                0,
                0.0,
                &LawInput {
                    state: [0.0, 0.0, 0.0, 0.5, 0.0, 0.0],
                    v_x: 15.0,
                    driver_torque: 0.0,
                    driver_state: 1.0,
                    curvature: 0.0,
                },
            )
            .unwrap();
        assert_eq!(m.outputs.assist_torque, want.assist_torque);
        assert!((m.outputs.u - -5.0).abs() < 1e-12 && m.outputs.fault_code == 0);
        // 30 m/s: plausible, outside the premise range. The safety stage's fault, and its ramp: the torque
        // moves towards 0 by 50 N m/s x 1 ms.
        m.set_f64(vr::V_X, 30.0).unwrap();
        let before = m.outputs.assist_torque;
        m.do_step(0.001).unwrap();
        assert_eq!(
            m.outputs.fault_code,
            dsas_control::FaultCode::SpeedOutsidePremise as i32
        );
        assert!(
            (m.outputs.assist_torque.abs() - (before.abs() - 0.05)).abs() < 1e-12,
            "{before} -> {}",
            m.outputs.assist_torque
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    fn tempfile_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("dsas-fmu-test-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_unreachable_server_fails_initialisation_with_the_reason() {
        let mut m = Instance::new();
        m.set_string(vr::SERVER_URL, "http://127.0.0.1:1").unwrap();
        m.set_f64(vr::CONNECT_TIMEOUT, 0.2).unwrap();
        m.set_string(vr::GAIN_SET_ID, &"ab".repeat(32)).unwrap();
        let e = m.initialize().unwrap_err();
        assert!(matches!(e, FmuError::Init(_)), "{e}");
        m.set_f64(vr::STEP_TIMEOUT, -1.0).unwrap();
        assert!(matches!(
            m.initialize(),
            Err(FmuError::Parameter {
                field: "step_timeout",
                ..
            })
        ));
        m.set_string(vr::SERVER_URL, "nope").unwrap();
        m.set_f64(vr::STEP_TIMEOUT, 0.05).unwrap();
        assert!(matches!(
            m.initialize(),
            Err(FmuError::Parameter {
                field: "server_url",
                ..
            })
        ));
    }
}
