//! `edfj-mc worst`: search the `[uncertainty]` box for the plant that breaks the spec worst
//! (or maximises a metric), and write `worst.json`, `evaluations.csv`, `history.csv`, the
//! convergence figure and `report.html`.

use super::select_backend;
use crate::campaign::Campaign;
use crate::cli::args::{ScenarioArgs, SearchArgs, WorstArgs};
use crate::cli::error::{io_err, CliError};
use crate::report::output::OutDir;
use crate::search::driver::{search, SearchOptions};
use crate::search::objective::Objective;
use crate::search::output::{write_outputs, Context};
use std::time::Instant;

/// Loads a scenario for a search: `[sampling] plants` is not needed (the search chooses its
/// plants), so a scenario without it gets `sampling.plants = 1`.
pub fn load_for_search(s: &ScenarioArgs) -> Result<Campaign, CliError> {
    let scn = crate::scenario::load_file(&s.scenario, &s.sets)?;
    let mut sets = s.sets.clone();
    if !scn
        .sampling
        .as_ref()
        .is_some_and(|t| t.contains_key("plants"))
    {
        sets.push("sampling.plants=1".into());
    }
    let c = Campaign::load(&s.scenario, &sets)?;
    if c.plan.dims() == 0 {
        return Err(CliError::BadInput(format!(
            "{}: no [uncertainty]: there is no box to search",
            s.scenario.display()
        )));
    }
    Ok(c)
}

/// Checks the flags every search takes.
pub fn check_search_args(a: &SearchArgs, budget: usize) -> Result<(), CliError> {
    if !(a.tail > 0.0 && a.tail < 0.5) {
        return Err(CliError::BadInput(format!(
            "--tail {}: must be in (0, 0.5)",
            a.tail
        )));
    }
    if budget == 0 {
        return Err(CliError::BadInput("--budget: must be at least 1".into()));
    }
    Ok(())
}

/// Runs the command.
pub fn run(a: WorstArgs) -> Result<(), CliError> {
    check_search_args(&a.search, a.budget)?;
    let campaign = load_for_search(&a.scenario)?;
    let objective =
        Objective::parse(&a.objective, campaign.plan.spec()).map_err(CliError::BadInput)?;
    // The output's lock is held from here to the publish (docs/guarantees.md).
    let mut outdir = OutDir::open(&a.out, &[&a.scenario.scenario])?;
    outdir.prepare(a.search.force)?;
    let backend = select_backend(&a.backend)?;
    let opts = SearchOptions {
        budget: a.budget,
        seed: a.search.seed.unwrap_or(campaign.plan.seed()),
        objective,
        tail: a.search.tail,
        population: a.search.population,
        stop_at_failure: false,
        warm: Vec::new(),
        progress: true,
    };
    eprintln!(
        "worst-case search of {}: {} uncertain values, objective {} ({}), budget {} plants, seed {}, on {} {} ({})",
        campaign.name,
        campaign.plan.dims(),
        opts.objective,
        opts.objective.direction(),
        opts.budget,
        opts.seed,
        backend.name(),
        backend.precision().name(),
        backend.device()
    );
    let start = Instant::now();
    let r = search(&campaign, backend.as_ref(), &opts)?;
    let cx = Context {
        campaign: &campaign,
        backend: backend.as_ref(),
        opts: &opts,
        wall_s: start.elapsed().as_secs_f64(),
    };
    let stage = outdir.stage().map_err(io_err(outdir.work()))?;
    write_outputs(&stage.path("."), &cx, &r)?;
    let dir = outdir.publish(stage).map_err(io_err(&a.out))?;
    let w = r.worst();
    println!(
        "{} plants in {:.1} s ({} batches); the search ended: {}",
        r.evaluations.len(),
        cx.wall_s,
        r.batches,
        r.stop
    );
    println!(
        "  worst {} = {} at plant {} ({} phase){}",
        opts.objective,
        w.objective,
        r.worst,
        w.phase.name(),
        match w.pass {
            Some(false) => ", FAILS the spec",
            Some(true) => ", within the spec",
            None => "",
        }
    );
    match r.first_failure {
        Some(k) => println!("  first failing plant: {k} (a proof that the box admits a failure)"),
        None if !campaign.plan.spec().is_empty() => println!(
            "  no failing plant in {} (evidence, not proof)",
            r.evaluations.len()
        ),
        None => {}
    }
    println!("wrote {}", dir.display());
    Ok(())
}
