//! `edfj-mc margin`: the largest scale k of every `[uncertainty]` spread at which the
//! worst-case search finds no failing plant, bracketed as [k_pass, k_fail], with the scaled
//! scenarios and the worst plant at k_fail.

use super::select_backend;
use super::worst::{check_search_args, load_for_search};
use crate::cli::args::MarginArgs;
use crate::cli::error::{io_err, CliError};
use crate::report::output::OutDir;
use crate::search::margin::{margin, MarginOptions};
use crate::search::margin_out::{verdict, write_outputs};
use std::time::Instant;

/// Runs the command.
pub fn run(a: MarginArgs) -> Result<(), CliError> {
    check_search_args(&a.search, a.budget)?;
    let campaign = load_for_search(&a.scenario)?;
    if campaign.plan.spec().is_empty() {
        return Err(CliError::BadInput(format!(
            "{}: no [spec]: the margin is measured against the spec's thresholds",
            a.scenario.scenario.display()
        )));
    }
    // The output's lock is held from here to the publish (docs/guarantees.md).
    let mut outdir = OutDir::open(&a.out, &[&a.scenario.scenario])?;
    outdir.prepare(a.search.force)?;
    let backend = select_backend(&a.backend)?;
    let opts = MarginOptions {
        budget: a.budget,
        seed: a.search.seed.unwrap_or(campaign.plan.seed()),
        tail: a.search.tail,
        tol: a.tol,
        population: a.search.population,
        progress: true,
    };
    eprintln!(
        "robustness margin of {}: {} uncertain values, {} plants per search, seed {}, on {} {} ({})",
        campaign.name,
        campaign.plan.dims(),
        opts.budget,
        opts.seed,
        backend.name(),
        backend.precision().name(),
        backend.device()
    );
    let start = Instant::now();
    let r = margin(&campaign, backend.as_ref(), &opts, &a.out)?;
    let wall = start.elapsed().as_secs_f64();
    let stage = outdir.stage().map_err(io_err(outdir.work()))?;
    write_outputs(
        &stage.path("."),
        &campaign,
        backend.as_ref(),
        &opts,
        &r,
        wall,
    )?;
    let dir = outdir.publish(stage).map_err(io_err(&a.out))?;
    let show = |k: Option<f64>| k.map_or("none".to_string(), |k| format!("{k}"));
    println!(
        "{} levels, {} plants in {wall:.1} s",
        r.levels.len(),
        r.evaluations
    );
    println!("  k_pass = {}, k_fail = {}", show(r.k_pass), show(r.k_fail));
    println!("  {}", verdict(&r));
    println!("wrote {}", dir.display());
    Ok(())
}
