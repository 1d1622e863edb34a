//! Where the assistance torque comes from. The simulator owns the clock and calls the controller once per
//! step with the sequence number and time; a local controller evaluates the PDC law in-process, a remote one
//! ([`crate::remote::RemoteController`]) sends the same sample over the server's `Step` stream. The local law
//! is exactly what the server's `Step` computes, so a local run is the reference for a remote one.

use dsas_control::safety::{Sample, DEFAULT_RAMP_RATE};
use dsas_control::{GainSet, LawInput, LawOutput, PdcLaw, SafetyStage};

/// The control source is unavailable for this sample (e.g. the server went away). The simulator then
/// ramps `T_c` to 0 at the safety stage's default rate (the driver alone once it is there) and records the outage.
#[derive(Debug, Clone, PartialEq)]
pub struct Unavailable(pub String);

pub trait Controller {
    /// `local` or the server address, for reports.
    fn describe(&self) -> String;
    /// The law's output for sample `seq` at time `t`.
    fn step(&mut self, seq: u64, t: f64, input: &LawInput) -> Result<LawOutput, Unavailable>;
    /// How many times the control source was re-established after a loss (0 for in-process sources).
    fn reconnects(&self) -> u64 {
        0
    }
}

/// The PDC law of one gain set behind the same safety stage as the server's Step (at its default ramp
/// rate), evaluated in-process.
#[derive(Debug, Clone)]
pub struct LocalController {
    stage: SafetyStage,
}

impl LocalController {
    pub fn new(g: &GainSet) -> Self {
        Self {
            stage: SafetyStage::new(PdcLaw::from_gain_set(g), DEFAULT_RAMP_RATE),
        }
    }

    /// The stage's output for a sample as it would arrive on the wire (measurements may be absent).
    pub fn step_sample(
        &mut self,
        seq: u64,
        t: f64,
        sample: &Sample,
    ) -> Result<LawOutput, Unavailable> {
        Ok(self.stage.step(seq, t, sample))
    }
}

impl Controller for LocalController {
    fn describe(&self) -> String {
        "local".into()
    }

    #[inline]
    fn step(&mut self, seq: u64, t: f64, input: &LawInput) -> Result<LawOutput, Unavailable> {
        Ok(self.stage.step(seq, t, &Sample::from(input)))
    }
}

/// No assistance at all (the driver alone), for comparisons.
#[derive(Debug, Clone, Default)]
pub struct NoAssistance;

impl Controller for NoAssistance {
    fn describe(&self) -> String {
        "none".into()
    }

    fn step(&mut self, _seq: u64, _t: f64, _input: &LawInput) -> Result<LawOutput, Unavailable> {
        Ok(LawOutput {
            in_invariant_set: true,
            ..Default::default()
        })
    }
}

impl<C: Controller + ?Sized> Controller for &mut C {
    fn describe(&self) -> String {
        (**self).describe()
    }

    fn step(&mut self, seq: u64, t: f64, input: &LawInput) -> Result<LawOutput, Unavailable> {
        (**self).step(seq, t, input)
    }

    fn reconnects(&self) -> u64 {
        (**self).reconnects()
    }
}
