//! `edfj-mc sensitivity SCENARIO --out DIR --base N`: `run` with `[sampling] method =
//! "saltelli"` and N·(d + 2) plants (d sampled scalars, from the scenario), which adds
//! `sobol.json` and the Sobol' section of the report to the run's outputs. The same as
//! `run SCENARIO --set sampling.method=saltelli --plants <N·(d + 2)>`.

use crate::campaign::saltelli;
use crate::campaign::Campaign;
use crate::cli::args::{RunArgs, ScenarioArgs, SensitivityArgs};
use crate::cli::error::CliError;

/// Runs the command.
pub fn run(a: SensitivityArgs) -> Result<(), CliError> {
    if a.base == 0 {
        return Err(CliError::BadInput("--base: must be at least 1".into()));
    }
    // d does not depend on the method: the scenario as written tells it.
    let probe = Campaign::load(&a.scenario.scenario, &a.scenario.sets)?;
    let d = probe.plan.dims();
    if d == 0 {
        return Err(CliError::BadInput(format!(
            "{}: no [uncertainty], so there is nothing to apportion the variance to",
            a.scenario.scenario.display()
        )));
    }
    let plants = a.base.checked_mul(saltelli::group(d)).ok_or_else(|| {
        CliError::BadInput(format!("--base {}: too large for {d} parameters", a.base))
    })?;
    let mut sets = a.scenario.sets.clone();
    sets.push("sampling.method=\"saltelli\"".into());
    eprintln!(
        "sensitivity: Saltelli design of N = {} base points over d = {d} sampled scalars: {plants} plants",
        a.base
    );
    super::run::run(RunArgs {
        scenario: ScenarioArgs {
            scenario: a.scenario.scenario,
            sets,
        },
        out: a.out,
        plants: Some(plants),
        seed: a.seed,
        shard: a.shard,
        force: a.force,
        resume: a.resume,
        chunk: a.chunk,
        target_halfwidth: None,
        demonstrate: None,
        backend: a.backend,
    })
}
