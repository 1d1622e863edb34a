//! The `Step` messages and the law's input and output (`dsas_control::law`).

use dsas_control::law::Fault;
use dsas_control::{LawInput, LawOutput};

use crate::v1 as pb;

impl From<&pb::VehicleState> for [f64; 6] {
    /// The law's state order `[v_y, r, psi_l, y_l, delta, delta_dot]`.
    fn from(s: &pb::VehicleState) -> Self {
        [s.v_y, s.r, s.psi_l, s.y_l, s.delta, s.delta_dot]
    }
}

impl From<&[f64; 6]> for pb::VehicleState {
    /// From the law's state order `[v_y, r, psi_l, y_l, delta, delta_dot]`.
    fn from(s: &[f64; 6]) -> Self {
        pb::VehicleState {
            v_y: s[0],
            r: s[1],
            psi_l: s[2],
            y_l: s[3],
            delta: s[4],
            delta_dot: s[5],
        }
    }
}

impl pb::StepRequest {
    /// Sample `seq` at time `t` (`gain_set_id` empty but on a stream's first message).
    pub fn from_law_input(gain_set_id: String, seq: u64, t: f64, input: &LawInput) -> Self {
        pb::StepRequest {
            gain_set_id,
            seq,
            t,
            state: Some((&input.state).into()),
            v_x: input.v_x,
            driver_torque: input.driver_torque,
            driver_state: input.driver_state,
        }
    }

    /// The law's input, or `None` when the message carries no state.
    pub fn law_input(&self) -> Option<LawInput> {
        let state = self.state.as_ref()?;
        Some(LawInput {
            state: state.into(),
            v_x: self.v_x,
            driver_torque: self.driver_torque,
            driver_state: self.driver_state,
        })
    }
}

impl pb::StepResponse {
    /// The reply to sample `seq`: the law's output `out` with `fault`, the server's own if it has one,
    /// else the law's. On a fault the assistance torque is 0.
    pub fn from_law(seq: u64, out: &LawOutput, server_fault: Option<&str>) -> Self {
        let fault = server_fault.or(out.fault.map(Fault::as_str));
        pb::StepResponse {
            seq,
            assist_torque: if fault.is_some() {
                0.0
            } else {
                out.assist_torque
            },
            u: out.u,
            u_sat: out.u_sat,
            saturated: out.saturated,
            mu: out.mu,
            theta_d: out.theta_d,
            memberships: out.memberships.to_vec(),
            lyapunov: out.lyapunov,
            in_invariant_set: out.in_invariant_set,
            fault: fault.map(str::to_owned).unwrap_or_default(),
        }
    }
}

/// Why a `StepResponse` is not a law output.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StepDecodeError {
    /// Not one membership per rule.
    #[error("{0} memberships, expected 8")]
    Memberships(usize),
    /// A fault that is not one of the law's (the server's own, e.g. `state: missing`).
    #[error("server fault: {0}")]
    ServerFault(String),
}

impl TryFrom<&pb::StepResponse> for LawOutput {
    type Error = StepDecodeError;

    fn try_from(r: &pb::StepResponse) -> Result<Self, StepDecodeError> {
        let memberships: [f64; 8] = r
            .memberships
            .as_slice()
            .try_into()
            .map_err(|_| StepDecodeError::Memberships(r.memberships.len()))?;
        let fault = match r.fault.as_str() {
            "" => None,
            code => Some(
                Fault::from_code(code).ok_or_else(|| StepDecodeError::ServerFault(code.into()))?,
            ),
        };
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
            fault,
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
        }
    }

    #[test]
    fn request_carries_the_law_input_both_ways() {
        let input = LawInput {
            state: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            v_x: 15.0,
            driver_torque: -0.5,
            driver_state: 0.25,
        };
        let r = pb::StepRequest::from_law_input("ab".into(), 7, 0.007, &input);
        assert_eq!((r.gain_set_id.as_str(), r.seq, r.t), ("ab", 7, 0.007));
        assert_eq!(r.state.as_ref().unwrap().y_l, 4.0);
        assert_eq!(r.law_input(), Some(input));
        let none = pb::StepRequest { state: None, ..r };
        assert_eq!(none.law_input(), None);
    }

    #[test]
    fn response_round_trips_and_a_fault_zeroes_the_torque() {
        let out = output(None);
        let r = pb::StepResponse::from_law(3, &out, None);
        assert_eq!((r.seq, r.assist_torque, r.fault.as_str()), (3, 1.5, ""));
        assert_eq!(LawOutput::try_from(&r), Ok(out));

        let out = output(Some(Fault::SpeedOutOfRange));
        let r = pb::StepResponse::from_law(4, &out, None);
        assert_eq!(r.assist_torque, 0.0);
        assert_eq!(r.fault, Fault::SpeedOutOfRange.as_str());
        assert_eq!(
            LawOutput::try_from(&r).unwrap().fault,
            Some(Fault::SpeedOutOfRange)
        );

        // The server's own fault wins, and is not a law fault on the way back.
        let r = pb::StepResponse::from_law(5, &output(None), Some("state: missing"));
        assert_eq!((r.assist_torque, r.fault.as_str()), (0.0, "state: missing"));
        assert_eq!(
            LawOutput::try_from(&r),
            Err(StepDecodeError::ServerFault("state: missing".into()))
        );
        let short = pb::StepResponse {
            memberships: vec![0.5; 2],
            ..pb::StepResponse::from_law(6, &output(None), None)
        };
        assert_eq!(
            LawOutput::try_from(&short),
            Err(StepDecodeError::Memberships(2))
        );
    }
}
