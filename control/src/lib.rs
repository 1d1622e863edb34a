//! dsas-control: the mathematics of the shared lateral controller of Nguyen, Sentouh, Popieul and
//! Soualmi, "Shared lateral control with on-line adaptation of the automation degree for driver
//! steering assist system: a weighting design approach". Pure and synchronous: no I/O, no async.
//!
//! | module | paper |
//! | --- | --- |
//! | [`params`] | Table 1, design data (23)-(24) |
//! | [`vehicle`] | (1)-(3) |
//! | [`driver`] | (4)-(6), sign corrected |
//! | [`closed_loop`] | (7): the driver in the loop |
//! | [`cornering`] | (1c) road curvature, the cornering equilibrium (E1), feedforward (E2), curve channels (E3) |
//! | [`activity`] | (11) |
//! | [`weighting`] | (9) |
//! | [`polytope`] | (12)-(13), (23) |
//! | [`theorem1`] | (17)-(22) |
//! | [`verify`] | independent check of (17)-(21), (16), frozen-loop stability |
//! | [`synthesis`] | `tau_1` search, wind capacity, the gain set |
//! | [`law`] | (8), (8c), (15), `sat` |
//! | [`safety`] | the safety stage before and after the law: admissible inputs, faults, ramps |
//! | [`retarget`] | the law-only parameters of (11) |

#![warn(missing_docs)]

pub mod activity;
pub mod canonical;
pub mod closed_loop;
pub mod cornering;
pub mod driver;
pub mod error;
pub mod gainset;
pub mod id;
pub mod law;
pub mod lmi;
pub mod params;
pub mod polytope;
pub mod retarget;
pub mod safety;
pub mod svec;
pub mod synthesis;
pub mod theorem1;
pub mod validate;
pub mod vehicle;
pub mod verify;
pub mod weighting;

pub use error::ControlError;
pub use gainset::GainSet;
pub use id::GainSetId;
pub use law::{LawInput, LawOutput, PdcLaw};
pub use params::Problem;
pub use safety::{Fault, FaultCode, SafetyStage, Sample, TorqueRamp};
pub use synthesis::{synthesize, ALGORITHM_VERSION};
