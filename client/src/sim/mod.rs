//! The vehicle simulator: plant, road, simulated driver, driver-state profile, wind, speed regulation and
//! the fixed-step loop that calls a [`controller::Controller`] once per step.

pub mod controller;
pub mod driver;
pub mod engine;
pub mod fastmath;
pub mod profile;
pub mod road;
pub mod speed;
pub mod tyre;
pub mod vehicle;

pub use controller::{Controller, LocalController, NoAssistance, Unavailable};
pub use engine::{run, DriverKind, RunStats, Sample, SimConfig, Vehicle};
pub use profile::{Interp, Profile};
pub use road::{LaneChoice, Road, RoadOptions, Segment};
