//! `edfj-mc margin`: the largest scale k of the declared uncertainty ([`super::scale`]) at
//! which the worst-case search finds no plant that fails the spec.
//!
//! Each level k is one search ([`super::driver`], objective `margin`) of the scaled box that
//! ends at its first failing plant (a failure is decided; a pass costs the whole budget).
//! The first level is k = 1 (or the admissible limit if that is lower); then k doubles
//! after a pass (up to the limit, or [`K_MAX`]) or halves after a failure (down to
//! [`K_MIN`]) until the two verdicts bracket the margin; then the bracket is bisected
//! geometrically (k = √(k_pass·k_fail)) until k_fail/k_pass ≤ 1 + tol. Each level starts
//! with the worst points of the last failing and the last passing level (as unit points)
//! before its own screen. Last, a full search (no early end) at k_fail gives the worst plant
//! there, written as an ordinary `worst` output.
//!
//! The boxes are nested, so a failure found at k_fail proves every k ≥ k_fail fails; the
//! pass at k_pass is the evidence of one search of `budget` plants.

use super::driver::{search, SearchOptions, SearchResult};
use super::objective::Objective;
use super::scale::{self, Limit};
use crate::backend::Backend;
use crate::campaign::{Campaign, CampaignError};
use crate::scenario::load::from_table;
use std::path::Path;

/// The largest k tried when no entry limits it.
pub const K_MAX: f64 = 1024.0;
/// The smallest k tried after failures.
pub const K_MIN: f64 = 1.0 / 1024.0;

/// How to search for the margin.
#[derive(Clone, Debug)]
pub struct MarginOptions {
    /// Plants per level's search.
    pub budget: usize,
    /// The searches' seed.
    pub seed: u64,
    /// Tail Q cut from unbounded sides.
    pub tail: f64,
    /// Stop when k_fail/k_pass ≤ 1 + tol.
    pub tol: f64,
    /// First CMA-ES population of each search.
    pub population: Option<usize>,
    /// Print one line per level and show progress bars.
    pub progress: bool,
}

/// One level of the bisection.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Level {
    /// The scale.
    pub k: f64,
    /// A failing plant was found.
    pub failed: bool,
    /// Plants simulated.
    pub evaluations: usize,
    /// The worst margin found (null: a diverged plant).
    pub worst_margin: f64,
    /// Why its search ended.
    pub stop: String,
}

/// A scaled campaign.
pub struct ScaledCampaign {
    /// The campaign at k.
    pub campaign: Campaign,
    /// Entries held at zero.
    pub held_at_zero: Vec<String>,
}

/// The full search at k_fail.
pub struct FailSearch {
    /// The campaign at k_fail.
    pub scaled: ScaledCampaign,
    /// The search's options.
    pub options: SearchOptions,
    /// Its result.
    pub result: SearchResult,
}

/// The result.
pub struct MarginResult {
    /// The largest k with no failure found.
    pub k_pass: Option<f64>,
    /// The smallest k with a failure found.
    pub k_fail: Option<f64>,
    /// The admissible limit on k.
    pub limit: Option<Limit>,
    /// Every level, in order.
    pub levels: Vec<Level>,
    /// The campaign at k_pass.
    pub pass: Option<ScaledCampaign>,
    /// The campaign at k_fail and its full search.
    pub fail: Option<FailSearch>,
    /// Plants simulated in all.
    pub evaluations: usize,
}

/// The campaign `c` with its uncertainty scaled by `k`, named after `path`.
pub fn scaled(c: &Campaign, k: f64, path: &Path) -> Result<ScaledCampaign, CampaignError> {
    let table = c.scenario.uncertainty.clone().unwrap_or_default();
    let s = scale::scale(&table, k, &c.scenario.run)?;
    let mut source = c.scenario.source.clone();
    source.insert("uncertainty".into(), toml::Value::Table(s.table));
    let campaign = Campaign::from_scenario(from_table(source)?, path)?;
    Ok(ScaledCampaign {
        campaign,
        held_at_zero: s.held_at_zero,
    })
}

/// The bisection's state.
struct Bisection<'a> {
    c: &'a Campaign,
    backend: &'a dyn Backend,
    opts: &'a MarginOptions,
    levels: Vec<Level>,
    evaluations: usize,
    /// (k, worst unit point) of the last failing and passing levels.
    last_fail: Option<(f64, Vec<f64>)>,
    last_pass: Option<(f64, Vec<f64>)>,
}

impl Bisection<'_> {
    fn search_options(&self, stop_at_failure: bool, warm: Vec<Vec<f64>>) -> SearchOptions {
        SearchOptions {
            budget: self.opts.budget,
            seed: self.opts.seed,
            objective: Objective::Margin(self.c.plan.spec().clone()),
            tail: self.opts.tail,
            population: self.opts.population,
            stop_at_failure,
            warm,
            progress: self.opts.progress,
        }
    }

    fn warm(&self) -> Vec<Vec<f64>> {
        [&self.last_fail, &self.last_pass]
            .into_iter()
            .flatten()
            .map(|(_, u)| u.clone())
            .collect()
    }

    /// Searches level k; true if it failed.
    fn level(&mut self, k: f64) -> Result<bool, CampaignError> {
        let sc = scaled(self.c, k, &self.c.path)?;
        let r = search(
            &sc.campaign,
            self.backend,
            &self.search_options(true, self.warm()),
        )?;
        let failed = r.first_failure.is_some();
        let w = r.worst();
        self.evaluations += r.evaluations.len();
        if self.opts.progress {
            eprintln!(
                "k = {k:.6}: {} after {} plants (worst margin {})",
                if failed { "FAILS" } else { "passes" },
                r.evaluations.len(),
                w.objective
            );
        }
        self.levels.push(Level {
            k,
            failed,
            evaluations: r.evaluations.len(),
            worst_margin: w.objective,
            stop: r.stop.clone(),
        });
        let point = Some((k, w.unit.clone()));
        if failed {
            self.last_fail = point;
        } else {
            self.last_pass = point;
        }
        Ok(failed)
    }
}

/// Finds the margin of campaign `c`; `out` names the scaled scenarios.
pub fn margin(
    c: &Campaign,
    backend: &dyn Backend,
    opts: &MarginOptions,
    out: &Path,
) -> Result<MarginResult, CampaignError> {
    if c.plan.dims() == 0 {
        return Err(CampaignError::BadInput(format!(
            "{}: no [uncertainty]: there is no spread to scale",
            c.path.display()
        )));
    }
    if c.plan.spec().is_empty() {
        return Err(CampaignError::BadInput(format!(
            "{}: no [spec]: the margin is measured against the spec's thresholds",
            c.path.display()
        )));
    }
    if !(opts.tol > 0.0 && opts.tol.is_finite()) {
        return Err(CampaignError::BadInput(format!(
            "--tol {}: must be positive",
            opts.tol
        )));
    }
    let table = c.scenario.uncertainty.clone().unwrap_or_default();
    let limit = scale::k_limit(&table, &c.scenario.run)?;
    let cap = match &limit {
        Some(l) if l.inclusive => l.k.min(K_MAX),
        Some(l) => (l.k * (1.0 - 1e-6)).min(K_MAX),
        None => K_MAX,
    };
    // Bad input (scaled scenarios that do not load, too small a budget) before any work.
    search_check(c, opts, cap)?;
    let mut b = Bisection {
        c,
        backend,
        opts,
        levels: Vec::new(),
        evaluations: 0,
        last_fail: None,
        last_pass: None,
    };
    bracket(&mut b, cap)?;
    let (k_pass, k_fail) = (
        b.last_pass.as_ref().map(|p| p.0),
        b.last_fail.as_ref().map(|f| f.0),
    );
    let pass = k_pass
        .map(|k| scaled(c, k, &out.join("scenario-k_pass.toml")))
        .transpose()?;
    let fail = match &b.last_fail {
        Some((k, u)) => {
            let sc = scaled(c, *k, &out.join("scenario-k_fail.toml"))?;
            let options = b.search_options(false, vec![u.clone()]);
            let result = search(&sc.campaign, backend, &options)?;
            b.evaluations += result.evaluations.len();
            Some(FailSearch {
                scaled: sc,
                options,
                result,
            })
        }
        None => None,
    };
    Ok(MarginResult {
        k_pass,
        k_fail,
        limit,
        levels: b.levels,
        pass,
        fail,
        evaluations: b.evaluations,
    })
}

/// The scaled scenarios at the ends of the range load, and the budget holds a generation.
fn search_check(c: &Campaign, opts: &MarginOptions, cap: f64) -> Result<(), CampaignError> {
    for k in [K_MIN, 1.0f64.min(cap), cap] {
        scaled(c, k, &c.path)?;
    }
    let d = c.plan.dims();
    let lambda = opts
        .population
        .unwrap_or_else(|| super::driver::population(d, opts.budget));
    if opts.budget < lambda {
        return Err(CampaignError::BadInput(format!(
            "--budget {}: below one generation of the search (population λ = {lambda} plants for {d} uncertain values)",
            opts.budget
        )));
    }
    Ok(())
}

/// Doubles or halves k from 1 until a pass and a failure bracket the margin, then bisects.
fn bracket(b: &mut Bisection, cap: f64) -> Result<(), CampaignError> {
    let mut k = 1.0f64.min(cap);
    if b.level(k)? {
        while k > K_MIN {
            k = (k / 2.0).max(K_MIN);
            if !b.level(k)? {
                break;
            }
        }
    } else {
        while k < cap {
            k = (2.0 * k).min(cap);
            if b.level(k)? {
                break;
            }
        }
    }
    while let (Some((p, _)), Some((f, _))) = (&b.last_pass, &b.last_fail) {
        let (p, f) = (*p, *f);
        if f / p <= 1.0 + b.opts.tol {
            break;
        }
        b.level((p * f).sqrt())?;
    }
    Ok(())
}
