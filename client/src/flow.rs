//! The run flow of `dsas run` and `dsas demo`: scenario after scenario, its gain set from the control
//! source, a controller (the PDC law in-process, or the server's `Step` stream), the simulation, the
//! files and the human report.

use std::path::PathBuf;
use std::time::Instant;

use dsas_control::retarget::same_theorem;
use dsas_control::GainSet;

use crate::error::{ClientError, Context};
use crate::remote::{Paced, Remote, RemoteConfig};
use crate::report::Summary;
use crate::run::{describe, run_scenario, spinner, Output, RunResult};
use crate::scenario::Scenario;
use crate::sim::{Controller, LocalController};
use crate::synth;

/// Where the control comes from.
#[derive(Debug, Clone)]
pub enum ControlSource {
    /// In-process: each scenario's gain set from the cache directory, or synthesised into it.
    Local {
        /// The gain-set cache directory.
        cache: PathBuf,
    },
    /// A server: `Synthesize` for each scenario's problem, then every sample through `Step`.
    Remote(RemoteConfig),
}

/// What to run the scenarios with.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The control source.
    pub source: ControlSource,
    /// A gain set to use instead of each scenario's own: retargeted to each scenario's driver activity
    /// (refused if anything else differs); against a server it names the problem to `Synthesize`.
    pub gain_set: Option<GainSet>,
    /// Where the files go.
    pub output: Output,
    /// Pace the simulation at this multiple of wall-clock time.
    pub realtime: Option<f64>,
    /// No progress, notes or human report.
    pub quiet: bool,
}

/// Where a scenario's gain set came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Provenance {
    /// Given (`--gain-set`), as is or retargeted.
    Given,
    /// The local cache or a local synthesis (the words of [`synth::obtain`]).
    Local(&'static str),
    /// The server: from its store (`cached`) or synthesised there.
    Server {
        /// The server had it stored already.
        cached: bool,
    },
}

impl std::fmt::Display for Provenance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Provenance::Given => "given",
            Provenance::Local(from) => from,
            Provenance::Server { cached: true } => "from the server's store",
            Provenance::Server { cached: false } => "synthesised by the server",
        })
    }
}

/// One scenario's outcome.
#[derive(Debug, Clone)]
pub struct ScenarioOutcome {
    /// The run's summary.
    pub summary: Summary,
    /// The gain set it ran with.
    pub gain_set_id: String,
    /// Where that came from.
    pub provenance: Provenance,
}

/// Run `scenarios` in order under `plan`; stops at the first failure.
pub fn run_all(plan: &Plan, scenarios: &[Scenario]) -> Result<Vec<ScenarioOutcome>, ClientError> {
    let mut out = Vec::with_capacity(scenarios.len());
    for scn in scenarios {
        out.push(run_one(plan, scn)?);
    }
    Ok(out)
}

fn run_one(plan: &Plan, scn: &Scenario) -> Result<ScenarioOutcome, ClientError> {
    let given = plan
        .gain_set
        .as_ref()
        .map(|g| fit(g, scn, plan.quiet))
        .transpose()?;
    let t = Instant::now();
    let (r, g, provenance) = match &plan.source {
        ControlSource::Local { cache } => {
            let (g, provenance) = match given {
                Some(g) => (g, Provenance::Given),
                None => {
                    let pb = spinner(plan.quiet, "gain set: cache or synthesis (Theorem 1)");
                    let res = synth::obtain(&scn.problem, Some(cache));
                    pb.finish_and_clear();
                    let (g, from) = res.context(format!("gain set for {}", scn.name))?;
                    (g, Provenance::Local(from))
                }
            };
            report_gain_set(plan, scn, &g, &provenance, t);
            let mut ctl = LocalController::new(&g);
            (run_paced(plan, scn, &g, &mut ctl)?, g, provenance)
        }
        ControlSource::Remote(cfg) => {
            // The server computes the control, so it must hold the gain set: ask it for the problem's
            // (its store, or a synthesis there); a given gain set names the problem.
            let problem = given.as_ref().map_or(&scn.problem, |g| &g.problem);
            let mut remote = Remote::new(cfg.clone())?;
            let pb = spinner(
                plan.quiet,
                &format!(
                    "{}: Synthesize (the server's store or a synthesis there)",
                    scn.name
                ),
            );
            let res = remote.synthesize(problem);
            pb.finish_and_clear();
            let (g, cached) = res.context(format!("Synthesize for {}", scn.name))?;
            let provenance = Provenance::Server { cached };
            report_gain_set(plan, scn, &g, &provenance, t);
            let mut ctl = remote.controller(&g);
            (run_paced(plan, scn, &g, &mut ctl)?, g, provenance)
        }
    };
    if !plan.quiet {
        print!(
            "{}",
            describe(&r.summary, Some(&plan.output.dir.join(&scn.name)))
        );
    }
    Ok(ScenarioOutcome {
        summary: r.summary,
        gain_set_id: g.id,
        provenance,
    })
}

/// The given gain set for `scn`: as is, or retargeted to its driver activity (a note when it solves
/// another Theorem 1 problem than the scenario's).
fn fit(g: &GainSet, scn: &Scenario, quiet: bool) -> Result<GainSet, ClientError> {
    if g.problem == scn.problem {
        return Ok(g.clone());
    }
    let r = synth::retarget_activity(g, &scn.problem.driver)
        .context(format!("--gain-set does not fit scenario {}", scn.name))?;
    if !quiet && !same_theorem(&r.problem, &scn.problem) {
        eprintln!(
            "dsas: note: --gain-set solves another problem than scenario {}'s default; using it as given",
            scn.name
        );
    }
    Ok(r)
}

fn report_gain_set(plan: &Plan, scn: &Scenario, g: &GainSet, from: &Provenance, t: Instant) {
    if !plan.quiet {
        eprintln!(
            "gain set {} for {}: {from} in {:.1} s",
            &g.id[..16.min(g.id.len())],
            scn.name,
            t.elapsed().as_secs_f64()
        );
    }
}

fn run_paced(
    plan: &Plan,
    scn: &Scenario,
    g: &GainSet,
    ctl: &mut dyn Controller,
) -> Result<RunResult, ClientError> {
    match plan.realtime {
        Some(f) => {
            let mut p = Paced::new(ctl, f);
            run_scenario(scn, g, &mut p, Some(&plan.output), plan.quiet)
        }
        None => run_scenario(scn, g, ctl, Some(&plan.output), plan.quiet),
    }
}
