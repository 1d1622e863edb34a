//! The safety stage around the law (8): what may reach the steering column.
//!
//! Every sample passes, in this order: presence of every measured input ([`Sample`]: proto3 `optional`
//! fields, so an absent measurement is never read as 0), finiteness, physical plausibility
//! ([`PLAUSIBLE`]), a strictly increasing `seq` and `t` within the stream, the premise range of `v_x`;
//! then the law, and finiteness of every output (`theta_d`, `mu`, memberships, `u`, `sat(u)`, `T_c`,
//! `x' P x`). A sample that fails any check gets a [`Fault`] (a machine-readable [`FaultCode`] and the
//! field) and no law output; its torque ramps from the last one answered to zero at
//! [`SafetyStage::ramp_rate`] (the response says `ramping` while it does). After a fault the law's torque
//! is approached at the same rate, so neither a fault nor its end steps the torque. Whatever arrives, the
//! answer is finite and within `+-u_max`.

use crate::law::{LawInput, LawOutput, PdcLaw};

/// Why the safety stage withheld the law's torque. Values are the proto's `FaultCode` numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i32)]
pub enum FaultCode {
    /// An input is NaN or infinite.
    NonFiniteInput = 1,
    /// An input is finite but outside what a car produces ([`PLAUSIBLE`]).
    ImplausibleInput = 2,
    /// A measured input is absent.
    MissingInput = 3,
    /// `v_x` is outside the gain set's premise range `[v_min, v_max]` (Theorem 1 does not cover it).
    SpeedOutsidePremise = 4,
    /// The law produced a NaN or infinite value.
    NonFiniteOutput = 5,
    /// `seq` or `t` did not increase: the sample is stale or repeated.
    StaleSample = 6,
    /// The sample names another gain set than its stream's.
    GainSetMismatch = 7,
    /// The control source did not answer in time (the client's own: a server never sends it).
    Outage = 8,
}

impl FaultCode {
    /// Every code, in number order.
    pub const ALL: [FaultCode; 8] = [
        FaultCode::NonFiniteInput,
        FaultCode::ImplausibleInput,
        FaultCode::MissingInput,
        FaultCode::SpeedOutsidePremise,
        FaultCode::NonFiniteOutput,
        FaultCode::StaleSample,
        FaultCode::GainSetMismatch,
        FaultCode::Outage,
    ];

    /// The code of proto number `n` (0 is "no fault": `None`).
    pub fn from_number(n: i32) -> Option<FaultCode> {
        FaultCode::ALL.into_iter().find(|c| *c as i32 == n)
    }

    /// The code's stable name (snake case of the proto's, e.g. `non_finite_input`), for traces and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            FaultCode::NonFiniteInput => "non_finite_input",
            FaultCode::ImplausibleInput => "implausible_input",
            FaultCode::MissingInput => "missing_input",
            FaultCode::SpeedOutsidePremise => "speed_outside_premise",
            FaultCode::NonFiniteOutput => "non_finite_output",
            FaultCode::StaleSample => "stale_sample",
            FaultCode::GainSetMismatch => "gain_set_mismatch",
            FaultCode::Outage => "outage",
        }
    }

    /// A short description, the second half of [`Fault::message`].
    pub fn describe(self) -> &'static str {
        match self {
            FaultCode::NonFiniteInput => "non-finite value",
            FaultCode::ImplausibleInput => "outside its plausible range",
            FaultCode::MissingInput => "missing",
            FaultCode::SpeedOutsidePremise => "outside the premise range of the gain set",
            FaultCode::NonFiniteOutput => "the law's output is not finite",
            FaultCode::StaleSample => "did not increase (stale or repeated sample)",
            FaultCode::GainSetMismatch => {
                "differs from the stream's gain set (open a new stream to switch)"
            }
            FaultCode::Outage => "no answer from the control source",
        }
    }
}

/// The names of the fields a fault can name (proto field paths of `StepRequest` / `StepResponse`).
pub const FAULT_FIELDS: [&str; 14] = [
    "state.v_y",
    "state.r",
    "state.psi_l",
    "state.y_l",
    "state.delta",
    "state.delta_dot",
    "v_x",
    "driver_torque",
    "driver_state",
    "curvature",
    "t",
    "seq",
    "gain_set_id",
    "output",
];

/// The static name of field `name`, if it is one of [`FAULT_FIELDS`] (for decoding a response).
pub fn field_name(name: &str) -> Option<&'static str> {
    FAULT_FIELDS.into_iter().find(|f| *f == name)
}

/// A withheld sample: what is wrong and with which field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fault {
    /// What is wrong.
    pub code: FaultCode,
    /// The field, one of [`FAULT_FIELDS`] (`output` for a non-finite law output).
    pub field: &'static str,
}

impl Fault {
    /// A fault of `code` on `field`.
    pub const fn new(code: FaultCode, field: &'static str) -> Self {
        Fault { code, field }
    }

    /// The human text: `"<field>: <description>"`.
    pub fn message(&self) -> String {
        format!("{}: {}", self.field, self.code.describe())
    }
}

/// The plausible range of one input: anything a car on a road produces, with a wide margin. Outside it a
/// sample is [`FaultCode::ImplausibleInput`] (a sensor or encoding error, not a driving situation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plausible {
    /// The field, one of [`FAULT_FIELDS`].
    pub field: &'static str,
    /// Smallest plausible value.
    pub min: f64,
    /// Largest plausible value.
    pub max: f64,
    /// Unit, for documentation.
    pub unit: &'static str,
}

/// The plausible ranges, one place for every measured input (the proto documents the same numbers; a test
/// keeps them in step). State entries in the law's order, then `v_x`, `T_d`, `DS` and the curvature.
pub const PLAUSIBLE: [Plausible; 10] = [
    Plausible {
        field: "state.v_y",
        min: -15.0,
        max: 15.0,
        unit: "m/s",
    },
    Plausible {
        field: "state.r",
        min: -3.0,
        max: 3.0,
        unit: "rad/s",
    },
    Plausible {
        field: "state.psi_l",
        min: -std::f64::consts::FRAC_PI_2,
        max: std::f64::consts::FRAC_PI_2,
        unit: "rad",
    },
    Plausible {
        field: "state.y_l",
        min: -20.0,
        max: 20.0,
        unit: "m",
    },
    Plausible {
        field: "state.delta",
        min: -0.8,
        max: 0.8,
        unit: "rad",
    },
    Plausible {
        field: "state.delta_dot",
        min: -10.0,
        max: 10.0,
        unit: "rad/s",
    },
    Plausible {
        field: "v_x",
        min: 0.0,
        max: 90.0,
        unit: "m/s",
    },
    Plausible {
        field: "driver_torque",
        min: -50.0,
        max: 50.0,
        unit: "N m",
    },
    Plausible {
        field: "driver_state",
        min: 0.0,
        max: 1.0,
        unit: "1",
    },
    Plausible {
        field: "curvature",
        min: -0.2,
        max: 0.2,
        unit: "1/m",
    },
];

/// One sample as it arrives: every measurement may be absent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// `[v_y, r, psi_l, y_l, delta, delta_dot]`.
    pub state: [Option<f64>; 6],
    /// Longitudinal speed, m/s.
    pub v_x: Option<f64>,
    /// Measured driver torque `T_d`, N m.
    pub driver_torque: Option<f64>,
    /// Driver-state monitor output `DS`, in `[0, 1]`.
    pub driver_state: Option<f64>,
    /// Road curvature, 1/m (> 0 to the left). Absent: a straight road, by definition, not a default.
    pub curvature: Option<f64>,
}

impl From<&LawInput> for Sample {
    /// Every measurement present (the simulator measures them all).
    fn from(i: &LawInput) -> Self {
        Sample {
            state: i.state.map(Some),
            v_x: Some(i.v_x),
            driver_torque: Some(i.driver_torque),
            driver_state: Some(i.driver_state),
            curvature: Some(i.curvature),
        }
    }
}

/// `value` of `field` present, finite and plausible (`range` = its [`PLAUSIBLE`] entry).
#[inline]
fn admit(value: Option<f64>, range: &Plausible) -> Result<f64, Fault> {
    let x = value.ok_or(Fault::new(FaultCode::MissingInput, range.field))?;
    if !x.is_finite() {
        return Err(Fault::new(FaultCode::NonFiniteInput, range.field));
    }
    if !(range.min..=range.max).contains(&x) {
        return Err(Fault::new(FaultCode::ImplausibleInput, range.field));
    }
    Ok(x)
}

impl Sample {
    /// The law's input, or the first fault in field order (presence, finiteness and plausibility only:
    /// the premise range of `v_x` and the sequence are the stage's).
    pub fn admit(&self) -> Result<LawInput, Fault> {
        let mut state = [0.0; 6];
        for (i, x) in state.iter_mut().enumerate() {
            *x = admit(self.state[i], &PLAUSIBLE[i])?;
        }
        let v_x = admit(self.v_x, &PLAUSIBLE[6])?;
        let driver_torque = admit(self.driver_torque, &PLAUSIBLE[7])?;
        let driver_state = admit(self.driver_state, &PLAUSIBLE[8])?;
        // An absent curvature is a straight road by definition (the proto documents it), not a default
        // that hides a missing measurement.
        let curvature = match self.curvature {
            Some(k) => admit(Some(k), &PLAUSIBLE[9])?,
            None => 0.0,
        };
        Ok(LawInput {
            state,
            v_x,
            driver_torque,
            driver_state,
            curvature,
        })
    }
}

/// Default torque rate of the ramp to zero (and back), N m/s: the full 15 N m in 0.3 s.
pub const DEFAULT_RAMP_RATE: f64 = 50.0;

/// The longest time step one sample advances a ramp, s: a sample whose `t` cannot be used (non-finite or
/// not increasing) advances it by this much, so a stream of stale samples still reaches zero.
pub const MAX_RAMP_STEP_S: f64 = 0.1;

/// A torque rate limiter that engages on a fault or an outage: [`TorqueRamp::fall`] moves the torque
/// towards zero by at most `rate * dt`; [`TorqueRamp::follow`] then approaches the law's torque at the same
/// rate until it meets it, and passes it through unchanged (bit for bit) after that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueRamp {
    rate: f64,
    torque: f64,
    engaged: bool,
}

impl TorqueRamp {
    /// A ramp of `rate` N m/s (finite and > 0; else [`DEFAULT_RAMP_RATE`]) from a zero torque.
    pub fn new(rate: f64) -> Self {
        let rate = if rate.is_finite() && rate > 0.0 {
            rate
        } else {
            DEFAULT_RAMP_RATE
        };
        TorqueRamp {
            rate,
            torque: 0.0,
            engaged: false,
        }
    }

    /// The rate, N m/s.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// One step of `dt` s towards zero (a fault or an outage); the ramp stays engaged for the return.
    pub fn fall(&mut self, dt: f64) -> f64 {
        let step = self.rate * dt;
        self.torque = if self.torque.abs() <= step {
            0.0
        } else {
            self.torque - step.copysign(self.torque)
        };
        self.engaged = true;
        self.torque
    }

    /// The torque to apply for the law's `target` after `dt` s, and whether the rate limits it.
    pub fn follow(&mut self, target: f64, dt: f64) -> (f64, bool) {
        if self.engaged {
            let step = self.rate * dt;
            if (target - self.torque).abs() > step {
                self.torque += step.copysign(target - self.torque);
                return (self.torque, true);
            }
            self.engaged = false;
        }
        self.torque = target;
        (target, false)
    }
}

/// The safety stage of one stream (one vehicle): the law, the last accepted `seq` and `t`, and the ramp
/// of the torque last answered.
#[derive(Debug, Clone)]
pub struct SafetyStage {
    law: PdcLaw,
    last: Option<(u64, f64)>,
    ramp: TorqueRamp,
}

impl SafetyStage {
    /// The stage of `law`, ramping at `ramp_rate` N m/s (finite and > 0; else [`DEFAULT_RAMP_RATE`]).
    pub fn new(law: PdcLaw, ramp_rate: f64) -> Self {
        SafetyStage {
            law,
            last: None,
            ramp: TorqueRamp::new(ramp_rate),
        }
    }

    /// The law behind the stage.
    pub fn law(&self) -> &PdcLaw {
        &self.law
    }

    /// The torque rate of the ramps, N m/s.
    pub fn ramp_rate(&self) -> f64 {
        self.ramp.rate()
    }

    /// The ramp's time step for a sample at `t`: the client time since the last accepted sample, at most
    /// [`MAX_RAMP_STEP_S`]; [`MAX_RAMP_STEP_S`] when `t` cannot be used; 0 before any sample.
    fn ramp_dt(&self, t: f64) -> f64 {
        match self.last {
            Some((_, t0)) if t.is_finite() && t > t0 => (t - t0).min(MAX_RAMP_STEP_S),
            Some(_) => MAX_RAMP_STEP_S,
            None => 0.0,
        }
    }

    /// Withhold sample (`seq`, `t`) for `fault` (checked here or by the caller, e.g. a gain-set mismatch):
    /// the torque moves towards zero by at most the ramp's step.
    pub fn reject(&mut self, seq: u64, t: f64, fault: Fault) -> LawOutput {
        let torque = self.ramp.fall(self.ramp_dt(t));
        self.accept_time(seq, t);
        LawOutput {
            assist_torque: torque,
            ramping: torque != 0.0,
            fault: Some(fault),
            ..Default::default()
        }
    }

    /// Remember (`seq`, `t`) as the last accepted sample when both increased.
    fn accept_time(&mut self, seq: u64, t: f64) {
        let newer = match self.last {
            None => t.is_finite(),
            Some((s0, t0)) => seq > s0 && t.is_finite() && t > t0,
        };
        if newer {
            self.last = Some((seq, t));
        }
    }

    /// The stream's sample (`seq`, `t`): the law's output, or a fault with the ramped torque.
    pub fn step(&mut self, seq: u64, t: f64, sample: &Sample) -> LawOutput {
        let input = match self.admit(seq, t, sample) {
            Ok(i) => i,
            Err(f) => return self.reject(seq, t, f),
        };
        let mut out = self.law.evaluate(&input);
        if !finite_output(&out) {
            return self.reject(seq, t, Fault::new(FaultCode::NonFiniteOutput, "output"));
        }
        (out.assist_torque, out.ramping) = self.ramp.follow(out.assist_torque, self.ramp_dt(t));
        self.accept_time(seq, t);
        out
    }

    /// Every check before the law, in order.
    fn admit(&self, seq: u64, t: f64, sample: &Sample) -> Result<LawInput, Fault> {
        if !t.is_finite() {
            return Err(Fault::new(FaultCode::NonFiniteInput, "t"));
        }
        let input = sample.admit()?;
        if let Some((s0, t0)) = self.last {
            if seq <= s0 {
                return Err(Fault::new(FaultCode::StaleSample, "seq"));
            }
            if t <= t0 {
                return Err(Fault::new(FaultCode::StaleSample, "t"));
            }
        }
        if !self.law.covers_speed(input.v_x) {
            return Err(Fault::new(FaultCode::SpeedOutsidePremise, "v_x"));
        }
        Ok(input)
    }
}

/// Every output of the law finite: `theta_d`, `mu`, the memberships, `u`, `sat(u)`, `T_ff`, `T_c`,
/// `e' P e`.
#[inline]
fn finite_output(o: &LawOutput) -> bool {
    o.theta_d.is_finite()
        && o.feedforward.is_finite()
        && o.mu.is_finite()
        && o.memberships.iter().all(|e| e.is_finite())
        && o.u.is_finite()
        && o.u_sat.is_finite()
        && o.assist_torque.is_finite()
        && o.lyapunov.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gainset::{GainSet, Matrix};
    use crate::params::Problem;
    use proptest::prelude::*;

    fn gain_set(gain: f64) -> GainSet {
        GainSet {
            id: "ab".repeat(32),
            problem: Problem::default(),
            gains: Matrix::from_fn(8, 6, |i, j| gain * (1.0 + i as f64) * (j as f64 - 2.5)),
            lyapunov_p: Matrix::from_fn(6, 6, |i, j| if i == j { 1.0 } else { 0.1 }),
            ..Default::default()
        }
    }

    /// A stage whose law has a feedforward budget of `budget` N m (a curve design) when > 0.
    fn stage_with(gain: f64, budget: f64) -> SafetyStage {
        let mut g = gain_set(gain);
        if budget > 0.0 {
            g.problem.design.lateral_accel_max_mps2 = 1.25;
            g.lateral_accel_max_mps2 = 1.25;
            g.feedforward_budget_nm = budget;
        }
        SafetyStage::new(PdcLaw::from_gain_set(&g), DEFAULT_RAMP_RATE)
    }

    fn stage(gain: f64) -> SafetyStage {
        SafetyStage::new(PdcLaw::from_gain_set(&gain_set(gain)), DEFAULT_RAMP_RATE)
    }

    fn good() -> Sample {
        Sample {
            state: [
                Some(0.1),
                Some(0.01),
                Some(0.02),
                Some(0.3),
                Some(0.001),
                Some(0.0),
            ],
            v_x: Some(20.0),
            driver_torque: Some(0.5),
            driver_state: Some(1.0),
            curvature: None,
        }
    }

    #[test]
    fn field_names_and_codes_are_distinct_and_parse_back() {
        for f in FAULT_FIELDS {
            assert_eq!(field_name(f), Some(f));
        }
        assert_eq!(field_name("state.x"), None);
        for c in FaultCode::ALL {
            assert_eq!(FaultCode::from_number(c as i32), Some(c));
        }
        assert_eq!(FaultCode::from_number(0), None);
        for (i, p) in PLAUSIBLE.iter().enumerate() {
            assert_eq!(p.field, FAULT_FIELDS[i], "PLAUSIBLE in field order");
            assert!(p.min < p.max);
        }
    }

    /// The reproductions of issue 11, items 1-3: each gives a fault and zero torque.
    #[test]
    fn the_reported_inputs_are_faults() {
        let mut s = good();
        s.state[0] = Some(f64::MAX);
        s.state[4] = Some(-f64::MAX);
        let out = stage(1.0).step(0, 0.0, &s);
        assert_eq!(
            out.fault,
            Some(Fault::new(FaultCode::ImplausibleInput, "state.v_y"))
        );
        assert_eq!(out.assist_torque, 0.0);
        let mut s = good();
        s.driver_torque = Some(1e200);
        s.driver_state = Some(0.0);
        let out = stage(1.0).step(0, 0.0, &s);
        assert_eq!(out.fault.unwrap().field, "driver_torque");
        assert_eq!(out.assist_torque, 0.0);
        let mut s = good();
        s.driver_state = None;
        let out = stage(1.0).step(0, 0.0, &s);
        assert_eq!(
            out.fault,
            Some(Fault::new(FaultCode::MissingInput, "driver_state"))
        );
        let mut s = good();
        s.state[2] = Some(f64::NAN);
        assert_eq!(
            stage(1.0).step(0, 0.0, &s).fault,
            Some(Fault::new(FaultCode::NonFiniteInput, "state.psi_l"))
        );
        let mut s = good();
        s.curvature = Some(f64::INFINITY);
        assert_eq!(
            stage(1.0).step(0, 0.0, &s).fault,
            Some(Fault::new(FaultCode::NonFiniteInput, "curvature"))
        );
        let mut s = good();
        s.v_x = Some(30.0);
        assert_eq!(
            stage(1.0).step(0, 0.0, &s).fault,
            Some(Fault::new(FaultCode::SpeedOutsidePremise, "v_x"))
        );
    }

    #[test]
    fn an_overflowing_law_is_a_non_finite_output_fault() {
        let out = stage(1e308).step(0, 0.0, &good());
        assert_eq!(
            out.fault,
            Some(Fault::new(FaultCode::NonFiniteOutput, "output"))
        );
        assert_eq!(out.assist_torque, 0.0);
    }

    #[test]
    fn seq_and_t_must_increase() {
        let mut st = stage(1.0);
        assert_eq!(st.step(5, 1.0, &good()).fault, None);
        let f = |o: LawOutput| o.fault.map(|f| (f.code, f.field));
        assert_eq!(
            f(st.step(5, 1.001, &good())),
            Some((FaultCode::StaleSample, "seq"))
        );
        assert_eq!(
            f(st.step(6, 1.0, &good())),
            Some((FaultCode::StaleSample, "t"))
        );
        assert_eq!(
            f(st.step(7, f64::NAN, &good())),
            Some((FaultCode::NonFiniteInput, "t"))
        );
        assert_eq!(f(st.step(8, 1.002, &good())), None);
    }

    /// Issue 11 item 5: a fault ramps the torque down at the rate, and its end ramps it back up.
    #[test]
    fn faults_ramp_down_and_recovery_ramps_up() {
        let mut st = stage(20.0);
        let dt = 1e-3;
        let full = st.step(0, 0.0, &good());
        assert!(full.fault.is_none() && !full.ramping);
        let t_full = full.assist_torque;
        assert!(t_full.abs() > 5.0, "{t_full}");
        let mut bad = good();
        bad.v_x = Some(5.0);
        let mut prev = t_full;
        let mut k = 1;
        loop {
            let o = st.step(k, k as f64 * dt, &bad);
            assert_eq!(o.fault.unwrap().code, FaultCode::SpeedOutsidePremise);
            let change = (prev - o.assist_torque).abs();
            assert!(change <= DEFAULT_RAMP_RATE * dt + 1e-12, "{change}");
            assert!(o.assist_torque.abs() <= prev.abs());
            prev = o.assist_torque;
            k += 1;
            if o.assist_torque == 0.0 {
                assert!(!o.ramping);
                break;
            }
            assert!(o.ramping);
        }
        let expected = (t_full.abs() / (DEFAULT_RAMP_RATE * dt)).ceil() as u64;
        assert_eq!(k - 1, expected, "steps to zero");
        // Back to good samples: the torque climbs at the rate until it meets the law's.
        let mut ramped = 0;
        loop {
            let o = st.step(k, k as f64 * dt, &good());
            assert!(o.fault.is_none());
            assert!((o.assist_torque - prev).abs() <= DEFAULT_RAMP_RATE * dt + 1e-12);
            prev = o.assist_torque;
            k += 1;
            if !o.ramping {
                assert_eq!(o.assist_torque, t_full, "the law's torque again");
                break;
            }
            ramped += 1;
        }
        assert!(ramped > 0);
    }

    #[test]
    fn the_ramp_passes_the_law_through_until_it_engages() {
        let mut r = TorqueRamp::new(10.0);
        assert_eq!(r.follow(7.25, 0.01), (7.25, false));
        assert_eq!(r.fall(0.1), 6.25);
        assert_eq!(r.follow(-1.0, 0.1), (5.25, true));
        for _ in 0..6 {
            assert!(r.follow(-1.0, 0.1).1, "still limited");
        }
        assert_eq!(r.follow(-1.0, 0.1), (-1.0, false));
        assert_eq!(r.follow(9.0, 1e-3), (9.0, false), "released: no limit");
        assert_eq!(TorqueRamp::new(f64::NAN).rate(), DEFAULT_RAMP_RATE);
    }

    #[test]
    fn stale_samples_still_reach_zero() {
        let mut st = stage(20.0);
        let t_full = st.step(0, 0.0, &good()).assist_torque;
        let n = (t_full.abs() / (DEFAULT_RAMP_RATE * MAX_RAMP_STEP_S)).ceil() as usize;
        let mut last = t_full;
        for _ in 0..n {
            last = st.step(0, 0.0, &good()).assist_torque;
        }
        assert_eq!(last, 0.0);
    }

    #[test]
    fn a_good_stream_is_the_law_bit_for_bit() {
        let law = PdcLaw::from_gain_set(&gain_set(3.0));
        let mut st = SafetyStage::new(law.clone(), DEFAULT_RAMP_RATE);
        for k in 0..200u64 {
            let mut s = good();
            s.state[3] = Some(-1.0 + k as f64 * 0.01);
            s.v_x = Some(9.0 + k as f64 * 0.08);
            let a = st.step(k, k as f64 * 1e-3, &s);
            let b = law.evaluate(&s.admit().unwrap());
            assert_eq!(a.assist_torque.to_bits(), b.assist_torque.to_bits());
            assert_eq!(a, b);
        }
    }

    fn value() -> impl Strategy<Value = Option<f64>> {
        prop_oneof![
            3 => (-2.0f64..2.0).prop_map(Some),
            1 => (-100.0f64..100.0).prop_map(Some),
            1 => any::<f64>().prop_map(Some),
            1 => prop_oneof![
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(f64::NEG_INFINITY),
                Just(f64::MAX),
                Just(-f64::MAX),
                Just(1e200),
                Just(0.0),
                Just(-0.0),
            ]
            .prop_map(Some),
            1 => Just(None),
        ]
    }

    fn sample() -> impl Strategy<Value = Sample> {
        (
            proptest::array::uniform6(value()),
            prop_oneof![3 => (8.0f64..26.0).prop_map(Some), 1 => value()],
            value(),
            prop_oneof![3 => (0.0f64..=1.0).prop_map(Some), 1 => value()],
            prop_oneof![2 => Just(None), 2 => (-0.05f64..0.05).prop_map(Some), 1 => value()],
        )
            .prop_map(
                |(state, v_x, driver_torque, driver_state, curvature)| Sample {
                    state,
                    v_x,
                    driver_torque,
                    driver_state,
                    curvature,
                },
            )
    }

    /// Whether `s` at (`seq`, `t`) after (`last`) is admissible, written from the documented rules, not
    /// from the stage's code.
    fn admissible(s: &Sample, seq: u64, t: f64, last: Option<(u64, f64)>) -> bool {
        let ok = |v: Option<f64>, i: usize| {
            v.is_some_and(|x| x.is_finite() && x >= PLAUSIBLE[i].min && x <= PLAUSIBLE[i].max)
        };
        (0..6).all(|i| ok(s.state[i], i))
            && ok(s.v_x, 6)
            && ok(s.driver_torque, 7)
            && ok(s.driver_state, 8)
            && s.curvature.is_none_or(|k| ok(Some(k), 9))
            && t.is_finite()
            && last.is_none_or(|(s0, t0)| seq > s0 && t > t0)
            && s.v_x.is_some_and(|v| (9.0..=25.0).contains(&v))
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: std::env::var("DSAS_PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(100_000),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Issue 11's property: never a panic; `T_c` finite with `|T_c| <= u_max`; a fault exactly when the
        /// sample is not admissible, and then the torque on its ramp towards zero (zero from a zero
        /// torque). Two samples per case so the sequence rules and the ramp are exercised.
        #[test]
        fn the_stage_answers_every_sample_safely(
            a in sample(), b in sample(),
            seq_b in 0u64..3, dt in prop_oneof![Just(0.0), Just(-1e-3), Just(1e-3), Just(f64::NAN), 0.0f64..0.2],
            gain in prop_oneof![Just(1.0), Just(40.0), Just(1e306)],
            budget in prop_oneof![Just(0.0), Just(9.1)],
        ) {
            // With a budget the law adds the curvature feedforward (8c): the bound holds the same.
            let mut st = stage_with(gain, budget);
            let u_max = Problem::default().design.u_max_nm;
            let (seq_a, t_a) = (1u64, 1.0);
            let oa = st.step(seq_a, t_a, &a);
            prop_assert!(oa.assist_torque.is_finite() && oa.assist_torque.abs() <= u_max);
            let adm_a = admissible(&a, seq_a, t_a, None);
            // A non-finite output is a fault of an admissible input: only with the absurd gain.
            if gain < 1e300 {
                prop_assert_eq!(oa.fault.is_none(), adm_a, "{:?}", oa.fault);
            }
            if oa.fault.is_some() {
                prop_assert_eq!(oa.assist_torque, 0.0);
            }
            let last = if t_a.is_finite() { Some((seq_a, t_a)) } else { None };
            let t_b = t_a + dt;
            let ob = st.step(seq_b, t_b, &b);
            prop_assert!(ob.assist_torque.is_finite() && ob.assist_torque.abs() <= u_max);
            if gain < 1e300 {
                prop_assert_eq!(ob.fault.is_none(), admissible(&b, seq_b, t_b, last), "{:?}", ob.fault);
            }
            if ob.fault.is_some() {
                let step = DEFAULT_RAMP_RATE * MAX_RAMP_STEP_S;
                prop_assert!(ob.assist_torque.abs() <= (oa.assist_torque.abs() - 0.0).max(0.0));
                prop_assert!((oa.assist_torque - ob.assist_torque).abs() <= step + 1e-12);
            }
        }
    }
}
