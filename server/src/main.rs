//! `dsas-server`: serve the gain service, or `dsas-server healthcheck --addr ...`.

use std::process::ExitCode;
use std::time::Duration;

use std::io::IsTerminal;

use clap::Parser;
use dsas_server::{Cli, Command, LogFormat};
use tracing_subscriber::EnvFilter;

/// Logs on stderr: `RUST_LOG` (default `info`); text with colour only on a terminal, or JSON lines.
fn init_logs(format: LogFormat) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => logs.with_ansi(std::io::stderr().is_terminal()).init(),
        LogFormat::Json => logs
            .json()
            .with_current_span(true)
            .with_span_list(false)
            .init(),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("dsas-server: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let code = match cli.command {
        Some(Command::Healthcheck(args)) => {
            match runtime.block_on(dsas_server::healthcheck(&args)) {
                Ok(status) => {
                    println!("{status:?}");
                    if status == tonic_health::ServingStatus::Serving {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::FAILURE
                    }
                }
                Err(e) => {
                    eprintln!("dsas-server healthcheck: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        None => {
            // Logs go to stderr; stdout carries only the "listening on" lines.
            init_logs(cli.config.log_format);
            match runtime.block_on(dsas_server::run(cli.config)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    tracing::error!(error = %e, "dsas-server failed");
                    eprintln!("dsas-server: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    };
    // A synthesis still running on the blocking pool is abandoned (it was never acknowledged).
    runtime.shutdown_timeout(Duration::from_secs(1));
    code
}
