//! dsas-client: the vehicle simulator that drives the paper's scenarios against the shared-steering
//! controller, locally (the PDC law in-process) or through the server's `Step` stream ([`remote`]); fleets of
//! simulators against one server ([`fleet`]) and the in-process demo ([`demo`]).

pub mod bench;
pub mod demo;
pub mod fleet;
pub mod remote;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod stats;
pub mod synth;
