//! dsas-fmu: `dsas-assist.fmu`, the shared-steering assistance as an FMI 3.0 co-simulation FMU.
//!
//! Inputs: the state `[v_y, r, psi_l, y_l, delta, delta_dot]`, `v_x`, the driver torque, the driver
//! state, the road curvature. Outputs: the assistance torque, `u`, `sat(u)`, `mu`, `theta_d`, the fault
//! code (`dsas.v1.FaultCode` as an `Int32`) and the outage count. Parameters: the server URL, the token,
//! the gain-set id (or a problem JSON to synthesise), the step and connect timeouts, and the `local` mode
//! with a gain-set file. Each `fmi3DoStep` evaluates the law once: one round trip on the server's `Step`
//! stream (through `dsas_client::remote`, the Rust client's fail-safe: a late reply is zero torque,
//! `fault_code` 8 and `fmi3Warning`), or one in-process evaluation in the local mode.
//!
//! | module | |
//! | --- | --- |
//! | [`vars`] | the variable table (value references, types, start values) |
//! | [`description`] | `modelDescription.xml` from the table |
//! | [`model`] | the instance in safe Rust: get/set, initialisation, `doStep` |
//! | [`ffi`] | the FMI 3.0 C functions (the only `unsafe` of the crate, item by item) |
//!
//! `make fmu` builds the FMU (`target/fmu/dsas-assist.fmu`): this crate's `cdylib` as
//! `binaries/x86_64-linux/dsas_assist.so` and the committed `fmu/modelDescription.xml`.

#![warn(missing_docs)]

pub mod description;
pub mod ffi;
pub mod model;
pub mod vars;
