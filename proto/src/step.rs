//! The `Step` messages and the safety stage's sample and the law's output (`dsas_control::safety`,
//! `dsas_control::law`).

use dsas_control::safety::{field_name, Fault, FaultCode, Sample};
use dsas_control::{LawInput, LawOutput};

use crate::v1 as pb;

impl From<&pb::VehicleState> for [Option<f64>; 6] {
    /// The law's state order `[v_y, r, psi_l, y_l, delta, delta_dot]`, absent entries `None`.
    fn from(s: &pb::VehicleState) -> Self {
        [s.v_y, s.r, s.psi_l, s.y_l, s.delta, s.delta_dot]
    }
}

impl From<&[f64; 6]> for pb::VehicleState {
    /// From the law's state order `[v_y, r, psi_l, y_l, delta, delta_dot]`, every entry present.
    fn from(s: &[f64; 6]) -> Self {
        pb::VehicleState {
            v_y: Some(s[0]),
            r: Some(s[1]),
            psi_l: Some(s[2]),
            y_l: Some(s[3]),
            delta: Some(s[4]),
            delta_dot: Some(s[5]),
        }
    }
}

impl pb::StepRequest {
    /// Sample `seq` at time `t` (`gain_set_id` empty but on a stream's first message), every measurement
    /// present.
    pub fn from_law_input(gain_set_id: String, seq: u64, t: f64, input: &LawInput) -> Self {
        pb::StepRequest {
            gain_set_id,
            seq,
            t,
            state: Some((&input.state).into()),
            v_x: Some(input.v_x),
            driver_torque: Some(input.driver_torque),
            driver_state: Some(input.driver_state),
            curvature: Some(input.curvature),
        }
    }

    /// The sample as the safety stage sees it: what is absent stays absent (an absent `state` is six
    /// absent entries).
    pub fn sample(&self) -> Sample {
        Sample {
            state: self.state.as_ref().map(Into::into).unwrap_or([None; 6]),
            v_x: self.v_x,
            driver_torque: self.driver_torque,
            driver_state: self.driver_state,
            curvature: self.curvature,
        }
    }
}

impl pb::StepResponse {
    /// The reply to sample `seq`: the safety stage's output `out` (the law's, or a fault with its ramp).
    pub fn from_law(seq: u64, out: &LawOutput) -> Self {
        pb::StepResponse {
            seq,
            assist_torque: out.assist_torque,
            u: out.u,
            u_sat: out.u_sat,
            saturated: out.saturated,
            mu: out.mu,
            theta_d: out.theta_d,
            memberships: out.memberships.to_vec(),
            lyapunov: out.lyapunov,
            in_invariant_set: out.in_invariant_set,
            fault: out.fault.map(|f| f.message()).unwrap_or_default(),
            fault_code: out
                .fault
                .map_or(pb::FaultCode::None, |f| fault_code(f.code))
                .into(),
            fault_field: out.fault.map(|f| f.field).unwrap_or_default().to_owned(),
            ramping: out.ramping,
            feedforward: out.feedforward,
            beyond_curvature_bound: out.beyond_curvature_bound,
        }
    }

    /// [`Self::from_law`] written over `self`, keeping its allocations (the memberships' and the
    /// strings'): every field is set, so the result is the same message (test
    /// `a_reused_response_is_the_fresh_one`). The Step path keeps `from_law`: building the message
    /// afresh measured 86 ns a message against 101 ns through this (`cargo bench -p dsas-server --bench
    /// batch`).
    pub fn set_from_law(&mut self, seq: u64, out: &LawOutput) {
        self.seq = seq;
        self.assist_torque = out.assist_torque;
        self.u = out.u;
        self.u_sat = out.u_sat;
        self.saturated = out.saturated;
        self.mu = out.mu;
        self.theta_d = out.theta_d;
        self.memberships.clear();
        self.memberships.extend_from_slice(&out.memberships);
        self.lyapunov = out.lyapunov;
        self.in_invariant_set = out.in_invariant_set;
        self.fault.clear();
        self.fault_field.clear();
        match out.fault {
            Some(f) => {
                // `Fault::message`, written into the reused buffer (no allocation).
                self.fault.push_str(f.field);
                self.fault.push_str(": ");
                self.fault.push_str(f.code.describe());
                self.fault_code = fault_code(f.code).into();
                self.fault_field.push_str(f.field);
            }
            None => self.fault_code = pb::FaultCode::None.into(),
        }
        self.ramping = out.ramping;
        self.feedforward = out.feedforward;
        self.beyond_curvature_bound = out.beyond_curvature_bound;
    }

    /// The fault of this reply, if any.
    pub fn law_fault(&self) -> Result<Option<Fault>, StepDecodeError> {
        if self.fault_code == pb::FaultCode::None as i32 {
            return Ok(None);
        }
        // The proto's numbers are the control's (`every_fault_code_round_trips`).
        let code = FaultCode::from_number(self.fault_code)
            .ok_or(StepDecodeError::FaultCode(self.fault_code))?;
        let field = field_name(&self.fault_field)
            .ok_or_else(|| StepDecodeError::FaultField(self.fault_field.clone()))?;
        Ok(Some(Fault::new(code, field)))
    }
}

/// The proto's code of a fault code.
pub fn fault_code(c: FaultCode) -> pb::FaultCode {
    match c {
        FaultCode::NonFiniteInput => pb::FaultCode::NonFiniteInput,
        FaultCode::ImplausibleInput => pb::FaultCode::ImplausibleInput,
        FaultCode::MissingInput => pb::FaultCode::MissingInput,
        FaultCode::SpeedOutsidePremise => pb::FaultCode::SpeedOutsidePremise,
        FaultCode::NonFiniteOutput => pb::FaultCode::NonFiniteOutput,
        FaultCode::StaleSample => pb::FaultCode::StaleSample,
        FaultCode::GainSetMismatch => pb::FaultCode::GainSetMismatch,
        FaultCode::Outage => pb::FaultCode::Outage,
    }
}

/// Why a `StepResponse` is not a law output.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StepDecodeError {
    /// Not one membership per rule.
    #[error("{0} memberships, expected 8")]
    Memberships(usize),
    /// A fault code this client does not know.
    #[error("unknown fault code {0}")]
    FaultCode(i32),
    /// A fault field this client does not know.
    #[error("unknown fault field {0:?}")]
    FaultField(String),
}

impl TryFrom<&pb::StepResponse> for LawOutput {
    type Error = StepDecodeError;

    fn try_from(r: &pb::StepResponse) -> Result<Self, StepDecodeError> {
        let memberships: [f64; 8] = r
            .memberships
            .as_slice()
            .try_into()
            .map_err(|_| StepDecodeError::Memberships(r.memberships.len()))?;
        Ok(LawOutput {
            assist_torque: r.assist_torque,
            u: r.u,
            u_sat: r.u_sat,
            saturated: r.saturated,
            mu: r.mu,
            theta_d: r.theta_d,
            memberships,
            lyapunov: r.lyapunov,
            in_invariant_set: r.in_invariant_set,
            fault: r.law_fault()?,
            ramping: r.ramping,
            feedforward: r.feedforward,
            beyond_curvature_bound: r.beyond_curvature_bound,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn output(fault: Option<Fault>) -> LawOutput {
        LawOutput {
            assist_torque: 1.5,
            u: -2.0,
            u_sat: -2.0,
            saturated: false,
            mu: 0.75,
            theta_d: 0.25,
            memberships: [0.125; 8],
            lyapunov: 0.5,
            in_invariant_set: true,
            fault,
            ramping: fault.is_some(),
            ..Default::default()
        }
    }

    #[test]
    fn request_carries_the_sample_both_ways() {
        let input = LawInput {
            state: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            v_x: 15.0,
            driver_torque: -0.5,
            driver_state: 0.25,
            curvature: 0.0,
        };
        let r = pb::StepRequest::from_law_input("ab".into(), 7, 0.007, &input);
        assert_eq!((r.gain_set_id.as_str(), r.seq, r.t), ("ab", 7, 0.007));
        assert_eq!(r.state.as_ref().unwrap().y_l, Some(0.4));
        assert_eq!(r.sample(), Sample::from(&input));
        assert_eq!(r.sample().admit(), Ok(input));
        let none = pb::StepRequest {
            state: None,
            driver_state: None,
            ..r
        };
        let s = none.sample();
        assert_eq!((s.state, s.driver_state), ([None; 6], None));
    }

    /// Written over a used message (the other outcome: a fault over a good answer and back),
    /// `set_from_law` gives exactly the message `from_law` builds.
    #[test]
    fn a_reused_response_is_the_fresh_one() {
        let good = LawOutput {
            assist_torque: 1.5,
            u: 2.0,
            u_sat: 2.0,
            mu: 0.7,
            theta_d: 0.1,
            memberships: [0.125; 8],
            lyapunov: 0.3,
            in_invariant_set: true,
            feedforward: 0.2,
            ..Default::default()
        };
        let bad = LawOutput {
            assist_torque: 1.45,
            ramping: true,
            fault: Some(Fault::new(FaultCode::MissingInput, "driver_state")),
            ..Default::default()
        };
        let mut r = pb::StepResponse::from_law(1, &good);
        for (seq, out) in [(2, &bad), (3, &good), (4, &bad)] {
            r.set_from_law(seq, out);
            assert_eq!(r, pb::StepResponse::from_law(seq, out));
        }
    }

    #[test]
    fn every_fault_code_round_trips() {
        for c in FaultCode::ALL {
            let p = fault_code(c);
            assert_eq!(p as i32, c as i32, "the proto's numbers are the control's");
            assert_eq!(FaultCode::from_number(p as i32), Some(c));
        }
    }

    #[test]
    fn response_round_trips_with_its_fault() {
        let out = output(None);
        let r = pb::StepResponse::from_law(3, &out);
        assert_eq!((r.seq, r.assist_torque, r.fault.as_str()), (3, 1.5, ""));
        assert_eq!(r.fault_code(), pb::FaultCode::None);
        assert_eq!(LawOutput::try_from(&r), Ok(out));

        let f = Fault::new(FaultCode::SpeedOutsidePremise, "v_x");
        let out = output(Some(f));
        let r = pb::StepResponse::from_law(4, &out);
        assert_eq!(r.fault, "v_x: outside the premise range of the gain set");
        assert_eq!(
            (r.fault_code(), r.fault_field.as_str(), r.ramping),
            (pb::FaultCode::SpeedOutsidePremise, "v_x", true)
        );
        assert_eq!(LawOutput::try_from(&r), Ok(out));

        let unknown = pb::StepResponse {
            fault_code: 99,
            ..r.clone()
        };
        assert_eq!(
            LawOutput::try_from(&unknown),
            Err(StepDecodeError::FaultCode(99))
        );
        let bad_field = pb::StepResponse {
            fault_field: "wheel".into(),
            ..r
        };
        assert_eq!(
            LawOutput::try_from(&bad_field),
            Err(StepDecodeError::FaultField("wheel".into()))
        );
        let short = pb::StepResponse {
            memberships: vec![0.5; 2],
            ..pb::StepResponse::from_law(6, &output(None))
        };
        assert_eq!(
            LawOutput::try_from(&short),
            Err(StepDecodeError::Memberships(2))
        );
    }
}
