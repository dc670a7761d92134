//! `edfj-mc run`: a Monte Carlo campaign (or one shard of it).

use super::select_backend;
use crate::campaign::engine::{self, RunOptions};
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

/// Runs the command.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let mut sets = a.scenario.sets.clone();
    if let Some(n) = a.plants {
        sets.push(format!("sampling.plants={n}"));
    }
    if let Some(s) = a.seed {
        sets.push(format!("sampling.seed={s}"));
    }
    if a.chunk == Some(0) {
        return Err(CliError::BadInput("--chunk: must be at least 1".into()));
    }
    if a.force && a.resume {
        return Err(CliError::BadInput(
            "--force and --resume exclude each other".into(),
        ));
    }
    let (shard, source) = resolve_shard(a.shard.as_deref())?;
    let campaign = Campaign::load(&a.scenario.scenario, &sets)?;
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
    let report = engine::run(
        &campaign,
        backend.as_ref(),
        &RunOptions {
            out: a.out.clone(),
            shard,
            force: a.force,
            resume: a.resume,
            chunk: a.chunk,
            progress: true,
        },
    )?;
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
    Ok(())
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
