//! dsas-client: the vehicle simulator that drives the paper's scenarios against the shared-steering
//! controller, locally (the PDC law in-process) or through the server's `Step` stream ([`remote`], over
//! [`connect`]); the run flow of `dsas run` and `dsas demo` ([`flow`]); fleets of simulators against one
//! server ([`fleet`]). With the default `demo` feature: the in-process demo (`demo`) and `dsas bench`
//! (`bench`). Every failure is a [`ClientError`], and the exit code of `dsas` comes from it.

#[cfg(feature = "demo")]
pub mod bench;
pub mod campaign;
pub mod connect;
#[cfg(feature = "demo")]
pub mod demo;
pub mod error;
pub mod fleet;
pub mod flow;
pub mod remote;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod stats;
pub mod synth;

pub use error::ClientError;
