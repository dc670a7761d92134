//! `edfj-mc run`: a Monte Carlo campaign (or one shard of it).

use super::select_backend;
use crate::campaign::engine::{self, RunOptions};
use crate::campaign::sequential::{self, Rule};
use crate::campaign::shard::{self, Shard, ShardSource};
use crate::campaign::Campaign;
use crate::cli::args::RunArgs;
use crate::cli::error::CliError;

/// The shard from `--shard`, else from Slurm's array variables, else from a Kubernetes
/// indexed Job's (see [`shard::resolve`]), else the whole campaign.
pub fn resolve_shard(flag: Option<&str>) -> Result<(Shard, ShardSource), CliError> {
    // A variable that is set but not Unicode reads as its lossy text (and so fails to parse)
    // rather than as unset.
    let env = |k: &str| std::env::var_os(k).map(|v| v.to_string_lossy().into_owned());
    shard::resolve(flag, env).map_err(CliError::BadInput)
}

/// The `--set` list of `a` for a campaign of `plants` plants (`--plants` when `None`), in
/// the order `run --plants N --seed S` gives it (the resolved scenario, and so its hash,
/// depends on that order).
fn campaign_sets(a: &RunArgs, plants: Option<usize>) -> Vec<String> {
    let mut sets = a.scenario.sets.clone();
    if let Some(n) = plants.or(a.plants) {
        sets.push(format!("sampling.plants={n}"));
    }
    if let Some(s) = a.seed {
        sets.push(format!("sampling.seed={s}"));
    }
    sets
}

/// The stopping rule of `--target-halfwidth` or `--demonstrate`, checked.
fn rule(a: &RunArgs) -> Result<Option<Rule>, CliError> {
    let rule = match (a.target_halfwidth, a.demonstrate) {
        (Some(h), _) => Some(Rule::HalfWidth(h)),
        (None, Some(p)) => Some(Rule::Demonstrate(p)),
        (None, None) => None,
    };
    if let Some(r) = rule {
        sequential::check_value(r)?;
    }
    Ok(rule)
}

/// Runs the command.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    if a.chunk == Some(0) {
        return Err(CliError::BadInput("--chunk: must be at least 1".into()));
    }
    if a.force && a.resume {
        return Err(CliError::BadInput(
            "--force and --resume exclude each other".into(),
        ));
    }
    let rule = rule(&a)?;
    let (shard, source) = resolve_shard(a.shard.as_deref())?;
    let plants = match rule {
        Some(Rule::Demonstrate(p)) => Some(sequential::demonstration_plants(p)),
        _ => None,
    };
    let campaign = Campaign::load(&a.scenario.scenario, &campaign_sets(&a, plants))?;
    let opts = RunOptions {
        out: a.out.clone(),
        shard,
        force: a.force,
        resume: a.resume,
        chunk: a.chunk,
        progress: true,
    };
    if let Some(r) = rule {
        // Refuse before the backend starts (and before the output is touched).
        sequential::check_campaign(&campaign, &opts, r)?;
    }
    let backend = select_backend(&a.backend)?;
    let n = campaign.plan.plants();
    let range = shard.range(n);
    eprintln!(
        "campaign {}: {} plants ({} of {n}, shard {shard}{}), {} sampling, seed {}, on {} {} ({})",
        campaign.name,
        range.len(),
        if range.len() == n {
            "all".to_string()
        } else {
            format!("plants {}..{}", range.start, range.end)
        },
        match source {
            ShardSource::Slurm | ShardSource::Kubernetes => format!(" from {}", source.describe()),
            ShardSource::Flag | ShardSource::Whole => String::new(),
        },
        campaign.plan.method().as_str(),
        campaign.plan.seed(),
        backend.name(),
        backend.precision().name(),
        backend.device()
    );
    if let Some(r) = rule {
        return run_sequential(&a, &campaign, backend.as_ref(), &opts, r);
    }
    let report = engine::run(&campaign, backend.as_ref(), &opts)?;
    print_report(&report);
    Ok(())
}

fn print_report(report: &engine::RunReport) {
    if report.already_complete {
        println!("{}: already complete, nothing to do", report.out.display());
    } else {
        println!(
            "{} plants in {:.1} s ({} chunks computed, {} resumed)",
            report.plants.len(),
            report.wall_s,
            report.chunks_computed,
            report.chunks_resumed
        );
        let t = &report.timing;
        println!(
            "  time: validation {:.2} s; chunks {:.2} s (busy: prepare {:.2} s, integrate {:.2} s, write {:.2} s, overlapped); aggregation and publishing {:.2} s",
            t.validate.as_secs_f64(),
            t.wall.as_secs_f64(),
            t.prepare.as_secs_f64(),
            t.integrate.as_secs_f64(),
            t.write.as_secs_f64(),
            report.aggregate_s
        );
    }
    print_headline(&report.aggregated);
    println!("wrote {}", report.out.display());
}

/// `--target-halfwidth` / `--demonstrate`: the sequential run; a failed demonstration is a
/// failed check (exit 1) once its output is written.
fn run_sequential(
    a: &RunArgs,
    campaign: &Campaign,
    backend: &dyn crate::backend::Backend,
    opts: &RunOptions,
    r: Rule,
) -> Result<(), CliError> {
    let resized = |n: usize| Campaign::load(&a.scenario.scenario, &campaign_sets(a, Some(n)));
    let rep = sequential::run(campaign, &resized, backend, opts, r)?;
    eprintln!();
    print_report(&rep.run);
    println!("  {}", rep.stopping.sentence());
    match (&rep.stopping.first_failure, r) {
        (Some(f), Rule::Demonstrate(p)) => Err(CliError::Failed(format!(
            "not demonstrated: plant {} fails ({}), so a failure probability ≤ {p} is not shown at 95 % (output written to {})",
            f.plant,
            f.why,
            rep.run.out.display()
        ))),
        _ => Ok(()),
    }
}

/// Prints the pass rate and divergence count.
pub fn print_headline(a: &crate::report::summary::Headline) {
    println!("  diverged: {} of {}", a.diverged, a.plants);
    if a.plants == 0 {
        println!("  no plants in this output (an empty shard): no pass rate");
        return;
    }
    if let Some(s) = &a.spec {
        let keys: Vec<String> = s
            .thresholds
            .iter()
            .map(|t| format!("{} ≤ {} {}", t.key, t.limit, t.unit))
            .collect();
        println!(
            "  pass rate against [{}]: {:.2} % ({} of {}), 95 % interval [{:.2} %, {:.2} %]",
            keys.join(", "),
            100.0 * s.pass_rate,
            s.passes,
            s.evaluated,
            100.0 * s.interval95[0],
            100.0 * s.interval95[1]
        );
    }
}
