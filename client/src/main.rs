//! `dsas`: synthesise gain sets and drive the paper's scenarios with the vehicle simulator. The flags
//! are in [`cli`]; each command hands them to the library; the exit code comes from the error
//! ([`ClientError::exit_code`], listed in `client/README.md`).

mod cli;

use std::io::Write as _;
use std::process::ExitCode;

use clap::Parser;

use dsas_client::error::{Context, EXIT_USAGE};
use dsas_client::flow::{run_all, ControlSource, Plan};
use dsas_client::remote::Remote;
use dsas_client::report::Summary;
use dsas_client::run::{spinner, Output};
use dsas_client::scenario;
use dsas_client::{fleet, synth, ClientError};
use dsas_control::params::VehicleParams;
use dsas_control::Problem;

use crate::cli::{kinds_of, CampaignArgs, Cli, Command, FleetArgs, KeyArgs, RunArgs, SynthArgs};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // --help and --version are not errors.
            let code = if e.use_stderr() { EXIT_USAGE } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let res = match cli.command {
        Command::Synth(a) => cmd_synth(a),
        Command::Key(a) => cmd_key(a),
        Command::Run(a) => cmd_run(a),
        Command::Fleet(a) => cmd_fleet(a),
        Command::Campaign(a) => cmd_campaign(a),
        #[cfg(feature = "demo")]
        Command::Demo(a) => cmd_demo(a),
        #[cfg(feature = "demo")]
        Command::Bench { command } => dsas_client::bench::run(command),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dsas: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// `dsas campaign`: the campaign (or one run of it, `--replay`) and its report.
fn cmd_campaign(a: CampaignArgs) -> Result<(), ClientError> {
    use dsas_client::campaign::{self, CampaignOptions, CampaignSource, Space};
    let mut space: Space = match &a.space {
        Some(p) => synth::read_json(p, "campaign space")?,
        None => Space::default(),
    };
    if let Some(d) = a.duration {
        space.duration_s = d;
    }
    let source = match &a.source.server {
        Some(url) => CampaignSource::Server {
            remote: a.remote.config(url)?,
            batch_size: a.batch_size,
        },
        None => CampaignSource::Local {
            cache: a.cache.clone().unwrap_or_else(|| a.out.join("gain-sets")),
        },
    };
    let o = CampaignOptions {
        runs: a.runs,
        seed: a.seed,
        space,
        roads_dir: a.roads.clone(),
        road_options: a.road_args.options(),
        problem: a
            .problem
            .as_ref()
            .map(|p| synth::read_json(p, "problem"))
            .transpose()?,
        source,
        out: a.out.clone(),
        plots: !a.no_plots,
        quiet: a.quiet || a.json,
    };
    if let Some(run) = a.replay {
        let r = campaign::replay(&o, run)?;
        if a.json {
            let text = serde_json::to_string_pretty(&r.summary)
                .map_err(|e| ClientError::Internal(format!("summary as JSON: {e}")))?;
            println!("{text}");
        } else if !a.quiet {
            print!(
                "{}",
                dsas_client::run::describe(&r.summary, Some(&o.out.join(&r.summary.scenario)))
            );
        }
        return Ok(());
    }
    let s = campaign::run_campaign(&o)?;
    if a.json {
        let text = serde_json::to_string_pretty(&s)
            .map_err(|e| ClientError::Internal(format!("summary as JSON: {e}")))?;
        println!("{text}");
    } else if !a.quiet {
        print!("{}", campaign::describe(&s));
    }
    campaign::violations(&s)
}

/// `dsas key`: the routing key on the first line, the gain-set id on the second.
fn cmd_key(a: KeyArgs) -> Result<(), ClientError> {
    let problem: Problem = match &a.problem {
        Some(p) => synth::read_json(p, "problem")?,
        None => Problem::default(),
    };
    dsas_control::validate::validate(&problem)?;
    let text = format!(
        "{}\n{}\n",
        dsas_proto::routing_key(&problem).to_hex(),
        synth::gain_set_id(&problem)
    );
    // One write; a reader that stops after the key (`| head -1`) is not an error.
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(ClientError::Internal(
            format!("cannot write to stdout: {e}"),
        )),
        _ => Ok(()),
    }
}

fn cmd_synth(a: SynthArgs) -> Result<(), ClientError> {
    let problem: Problem = match (&a.problem, &a.vehicle) {
        (Some(p), _) => synth::read_json(p, "problem")?,
        (None, Some(v)) => Problem {
            vehicle: synth::read_json::<VehicleParams>(v, "vehicle parameters")?,
            ..Default::default()
        },
        (None, None) => Problem::default(),
    };
    let g = match &a.source.server {
        Some(url) => {
            let mut r = Remote::new(a.remote.config(url)?)?;
            let pb = spinner(
                a.json,
                "Synthesize (the server's store or a synthesis there)",
            );
            let res = r.synthesize(&problem);
            pb.finish_and_clear();
            let (g, cached) = res?;
            if !a.json {
                eprintln!(
                    "{}: {}",
                    r.url(),
                    if cached {
                        "from the server's store"
                    } else {
                        "synthesised by the server"
                    }
                );
            }
            g
        }
        None => {
            let pb = spinner(a.json, "synthesising (Theorem 1, Clarabel)");
            let res = synth::synthesize_with_id(&problem);
            pb.finish_and_clear();
            res?
        }
    };
    let text = serde_json::to_string_pretty(&g)
        .map_err(|e| ClientError::Internal(format!("gain set as JSON: {e}")))?;
    if let Some(p) = &a.out {
        std::fs::write(p, &text).map_err(|e| ClientError::io("write", p, e))?;
    }
    if a.json {
        println!("{text}");
    } else {
        print!("{}", synth::describe(&g));
    }
    Ok(())
}

fn print_summaries_json(summaries: &[Summary]) -> Result<(), ClientError> {
    let v = if summaries.len() == 1 {
        serde_json::to_string_pretty(&summaries[0])
    } else {
        serde_json::to_string_pretty(&summaries)
    };
    println!(
        "{}",
        v.map_err(|e| ClientError::Internal(format!("summaries as JSON: {e}")))?
    );
    Ok(())
}

fn cmd_run(a: RunArgs) -> Result<(), ClientError> {
    let opts = a.scenario_args.options()?;
    // Build every scenario first, so that a bad option fails before any long computation.
    let scns = kinds_of(&a.scenarios)
        .into_iter()
        .map(|k| scenario::build(k, &opts))
        .collect::<Result<Vec<_>, _>>()?;
    let source = match &a.source.server {
        Some(url) => ControlSource::Remote(a.remote.config(url)?),
        None => ControlSource::Local {
            cache: a.cache.clone().unwrap_or_else(|| a.out.join("gain-sets")),
        },
    };
    let gain_set = a
        .gain_set
        .as_ref()
        .map(|p| synth::load_gain_set(p))
        .transpose()
        .context("--gain-set")?;
    let plan = Plan {
        source,
        gain_set,
        output: Output {
            dir: a.out.clone(),
            trace_every: a.output.trace_every,
            plots: !a.output.no_plots,
        },
        realtime: a.scenario_args.realtime,
        quiet: a.output.quiet || a.output.json,
    };
    let outcomes = run_all(&plan, &scns)?;
    if a.output.json {
        let summaries: Vec<Summary> = outcomes.into_iter().map(|o| o.summary).collect();
        print_summaries_json(&summaries)?;
    }
    Ok(())
}

fn cmd_fleet(a: FleetArgs) -> Result<(), ClientError> {
    let opts = fleet::FleetOptions {
        remote: a.remote.config(&a.server)?,
        clients: a.clients,
        scenario: match kinds_of(&[a.scenario]).as_slice() {
            [k] => *k,
            _ => {
                return Err(ClientError::usage(
                    "--scenario: one scenario (paper is three; run three fleets)",
                ))
            }
        },
        scenario_options: a.scenario_args.options()?,
        vehicles: a.vehicles,
        realtime: a.scenario_args.realtime,
        out: a.out.clone(),
        metrics_url: a.metrics.clone(),
        batch: a.batch,
    };
    let pb = spinner(
        a.quiet || a.json,
        &format!("{} simulators against {}", a.clients, a.server),
    );
    let res = fleet::run_fleet(&opts);
    pb.finish_and_clear();
    let r = res?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&r)
                .map_err(|e| ClientError::Internal(format!("report as JSON: {e}")))?
        );
    } else if !a.quiet {
        print!("{}", fleet::describe(&r));
    }
    if r.failed_clients > 0 {
        return Err(ClientError::ClientsFailed {
            failed: r.failed_clients,
            total: r.clients,
        });
    }
    Ok(())
}

#[cfg(feature = "demo")]
fn cmd_demo(a: cli::DemoArgs) -> Result<(), ClientError> {
    use dsas_client::demo::{run_demo, DemoOptions};
    use dsas_client::scenario::ScenarioKind;
    let scenarios = if a.scenarios.is_empty() {
        ScenarioKind::PAPER.to_vec()
    } else {
        kinds_of(&a.scenarios)
    };
    let opts = DemoOptions {
        out: a.out.clone(),
        store: a.store.clone(),
        scenarios,
        scenario_options: a.scenario_args.options()?,
        plots: !a.output.no_plots,
        trace_every: a.output.trace_every.max(1),
        realtime: a.scenario_args.realtime,
        quiet: a.output.quiet || a.output.json,
    };
    let r = run_demo(&opts)?;
    if a.output.json {
        print_summaries_json(&r.summaries)?;
    } else if !a.output.quiet {
        println!(
            "dsas demo: {} scenarios through dsas-server's Step stream at {}; plots, traces and summaries in {}/",
            r.summaries.len(),
            r.server,
            a.out.display()
        );
    }
    Ok(())
}
