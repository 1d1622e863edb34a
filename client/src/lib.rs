//! dsas-client: the vehicle simulator that drives the paper's scenarios against the shared-steering
//! controller, locally (the PDC law in-process) or, later, through the server's `Step` stream.

pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod synth;
