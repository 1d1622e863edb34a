//! `dsas bench`: measurements against a dsas server.
//!
//! - `dsas bench step` ([`step`]): lockstep Step round trips on N streams against the server and, in
//!   the same run and with the same client code, against a bare tonic echo of the same messages
//!   ([`echo`], its own process) as the floor; aggregate steps/s; `GetGainSet` latency.
//! - `dsas bench echo-server` (hidden): that echo.
//!
//! Both start child processes through the test kit ([`procs`]), so the module is part of the `demo`
//! feature.

use crate::error::ClientError;

pub mod echo;
pub mod procs;
pub mod step;

pub use echo::EchoServerArgs;
pub use step::{StepArgs, StepReport};

/// The subcommands of `dsas bench`.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum BenchCommand {
    /// Lockstep Step round trips against a server, with a bare tonic echo of the same messages
    /// measured in the same run as the floor; aggregate steps/s; GetGainSet latency.
    Step(StepArgs),
    /// The echo floor of `bench step` (spawned by it).
    #[command(hide = true)]
    EchoServer(EchoServerArgs),
}

/// Run a `dsas bench` subcommand on its own multi-threaded runtime (on a thread of its own, so that
/// it works whether or not the caller is inside a runtime).
pub fn run(cmd: BenchCommand) -> Result<(), ClientError> {
    std::thread::Builder::new()
        .name("dsas-bench".into())
        .spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()
                .map_err(|e| ClientError::Internal(format!("cannot start the runtime: {e}")))?;
            rt.block_on(async move {
                match cmd {
                    BenchCommand::Step(a) => step::run(a).await,
                    BenchCommand::EchoServer(a) => echo::run(a).await,
                }
            })
        })
        .map_err(|e| ClientError::Internal(format!("cannot start the benchmark thread: {e}")))?
        .join()
        .map_err(|_| ClientError::Internal("the benchmark thread panicked".into()))?
}
