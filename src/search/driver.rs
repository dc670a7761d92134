//! The worst-case search over the box of [`super::space`]: three phases, every batch of
//! points one call of [`Backend::run_chunk`], every simulated plant counted against the
//! budget N.
//!
//! 1. **Screen**: the warm-start points (if any), then scrambled Sobol points keyed by a hash
//!    of the seed (so not the plants of a campaign with the same seed; `random` points beyond
//!    128 dimensions): the largest power of two ≤ N/4.
//! 2. **IPOP-CMA-ES** ([`super::cmaes`]): the first run starts at the screen's worst point
//!    with σ = 0.3 box widths and population λ (`--population`, default max(4 + ⌊3 ln d⌋,
//!    ⌊N/32⌋)); each generation is one batch. A run that stops (its stop reason) is
//!    restarted from a fresh pseudo-random point with twice the population, while the budget
//!    left (less the local phase's N/8) holds a generation.
//! 3. **Local refinement**: a compass (coordinate pattern) search from the worst point: each
//!    poll evaluates x ± h·e_i for every coordinate (clipped into the cube) as one batch,
//!    moves to the worst of them if it is worse than x, else halves h; h starts at twice the
//!    last CMA-ES standard deviation (in [1e-3, 0.25]) and the search ends below 1e-4.
//!
//! The search ends early when it finds a diverged plant (nothing is worse), or, with
//! `stop_at_failure` (the `margin` command's inner searches), the first plant that fails the
//! spec. Everything is a function of (scenario, seed, budget, options) and the backend's
//! results, which do not depend on the thread count.

use super::cmaes::{default_population, CmaEs};
use super::objective::Objective;
use super::rng::Rng;
use super::space::SearchBox;
use crate::backend::{Backend, BackendError};
use crate::campaign::{Campaign, CampaignError, Method, Sampler};
use crate::scenario::ScenarioError;
use crate::sim::metrics::RunMetrics;
use rayon::prelude::*;

/// Initial CMA-ES step size (box widths).
pub const SIGMA0: f64 = 0.3;
/// Keys the screen's scramble apart from a campaign's of the same seed.
const SCREEN_TAG: u64 = 0x5c4e_e400;
/// The compass search ends when its step falls below this (box widths).
pub const STEP_MIN: f64 = 1e-4;

/// How to search.
#[derive(Clone, Debug)]
pub struct SearchOptions {
    /// Plants to simulate at most (N).
    pub budget: usize,
    /// Seed of the screen and of every random number.
    pub seed: u64,
    /// What to look for.
    pub objective: Objective,
    /// Tail Q cut from each unbounded side of the box.
    pub tail: f64,
    /// First CMA-ES population (default: see the module documentation).
    pub population: Option<usize>,
    /// End at the first plant that fails the spec.
    pub stop_at_failure: bool,
    /// Unit points evaluated first (a previous search's worst points).
    pub warm: Vec<Vec<f64>>,
    /// Show a progress bar (only on a terminal).
    pub progress: bool,
}

/// The three phases.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Space-filling screen.
    Screen,
    /// IPOP-CMA-ES.
    Cma,
    /// Compass search.
    Local,
}

impl Phase {
    /// Its name in `history.csv` and `worst.json`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Screen => "screen",
            Phase::Cma => "cma",
            Phase::Local => "local",
        }
    }
}

/// One simulated plant.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Its phase.
    pub phase: Phase,
    /// The batch it was simulated in (0-based, over the whole search).
    pub batch: usize,
    /// Its unit point.
    pub unit: Vec<f64>,
    /// Its values, one per column.
    pub values: Vec<f64>,
    /// Its metrics.
    pub metrics: RunMetrics,
    /// The objective's value.
    pub objective: f64,
    /// It fails the spec (None without a spec).
    pub pass: Option<bool>,
}

/// What one phase did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PhaseStats {
    /// The phase.
    pub phase: Phase,
    /// Plants it simulated.
    pub evaluations: usize,
    /// How it went, in words.
    pub note: String,
}

/// The result of a search.
#[derive(Clone, Debug)]
pub struct SearchResult {
    /// The box searched.
    pub space: SearchBox,
    /// Every simulated plant, in order.
    pub evaluations: Vec<Evaluation>,
    /// Index of the worst one (the first of equals).
    pub worst: usize,
    /// Index of the first plant that fails the spec.
    pub first_failure: Option<usize>,
    /// Why the search ended.
    pub stop: String,
    /// The phases.
    pub phases: Vec<PhaseStats>,
    /// Batches simulated.
    pub batches: usize,
    /// The first CMA-ES population.
    pub population: usize,
}

impl SearchResult {
    /// The worst evaluation.
    pub fn worst(&self) -> &Evaluation {
        &self.evaluations[self.worst]
    }
}

/// The default first population for `dims` coordinates and a budget of `budget` plants:
/// max(4 + ⌊3 ln d⌋, ⌊N/32⌋), so that large budgets make large batches (about 24
/// generations' worth of the CMA-ES phase).
pub fn population(dims: usize, budget: usize) -> usize {
    default_population(dims).max(budget / 32)
}

/// How the budget is split.
struct Plan {
    screen: usize,
    local: usize,
    lambda: usize,
}

impl Plan {
    fn new(opts: &SearchOptions, dims: usize) -> Result<Plan, CampaignError> {
        let n = opts.budget;
        let lambda = opts.population.unwrap_or_else(|| population(dims, n));
        if lambda < 2 {
            return Err(CampaignError::BadInput(
                "--population: must be at least 2".into(),
            ));
        }
        if n < lambda {
            return Err(CampaignError::BadInput(format!(
                "--budget {n}: below one generation of the search (population λ = {lambda} plants for {dims} uncertain values); raise --budget{}",
                if opts.population.is_some() { " or lower --population" } else { "" }
            )));
        }
        let pow2 = |x: usize| if x == 0 { 0 } else { 1usize << x.ilog2() };
        let screen = pow2(n / 4).max(1).max(opts.warm.len()).min(n);
        Ok(Plan {
            screen,
            local: n / 8,
            lambda,
        })
    }
}

/// Runs the search.
pub fn search(
    c: &Campaign,
    backend: &dyn Backend,
    opts: &SearchOptions,
) -> Result<SearchResult, CampaignError> {
    let space = SearchBox::new(&c.plan, opts.tail);
    if space.dims() == 0 {
        return Err(CampaignError::BadInput(format!(
            "{}: no [uncertainty]: there is no box to search",
            c.path.display()
        )));
    }
    let plan = Plan::new(opts, space.dims())?;
    let mut ev = Evaluator::new(c, backend, &space, opts);
    // Bad input is found before any simulation: the box's centre and two corners.
    for x in [0.5, 0.0, 1.0] {
        ev.params(&[vec![x; space.dims()]])?;
    }
    let mut phases = vec![screen(&mut ev, &plan)?];
    let (cma, last_sd) = cma(&mut ev, &plan)?;
    phases.push(cma);
    phases.push(local(&mut ev, last_sd)?);
    if let Some(b) = &ev.bar {
        b.finish_and_clear();
    }
    let worst = ev.best.expect("at least one evaluation");
    Ok(SearchResult {
        stop: ev.done.unwrap_or("budget spent").to_string(),
        worst,
        first_failure: ev.first_failure,
        batches: ev.batches,
        evaluations: ev.evals,
        phases,
        space,
        population: plan.lambda,
    })
}

/// Simulates batches of unit points and keeps the record.
struct Evaluator<'a> {
    c: &'a Campaign,
    backend: &'a dyn Backend,
    space: &'a SearchBox,
    opts: &'a SearchOptions,
    evals: Vec<Evaluation>,
    best: Option<usize>,
    first_failure: Option<usize>,
    batches: usize,
    bar: Option<indicatif::ProgressBar>,
    done: Option<&'static str>,
}

impl<'a> Evaluator<'a> {
    fn new(
        c: &'a Campaign,
        backend: &'a dyn Backend,
        space: &'a SearchBox,
        opts: &'a SearchOptions,
    ) -> Self {
        Evaluator {
            c,
            backend,
            space,
            opts,
            evals: Vec::with_capacity(opts.budget),
            best: None,
            first_failure: None,
            batches: 0,
            bar: progress_bar(opts.progress, opts.budget as u64),
            done: None,
        }
    }

    fn remaining(&self) -> usize {
        self.opts.budget - self.evals.len()
    }

    fn finished(&self) -> bool {
        self.done.is_some() || self.remaining() == 0
    }

    fn best_badness(&self) -> f64 {
        self.best.map_or(f64::NEG_INFINITY, |b| self.badness(b))
    }

    fn badness(&self, k: usize) -> f64 {
        self.opts.objective.badness(self.evals[k].objective)
    }

    fn best_unit(&self) -> Vec<f64> {
        self.best.map_or_else(
            || vec![0.5; self.space.dims()],
            |b| self.evals[b].unit.clone(),
        )
    }

    /// The values and run parameters of unit points (an invalid plant is bad input).
    fn params(
        &self,
        points: &[Vec<f64>],
    ) -> Result<(Vec<Vec<f64>>, Vec<crate::model::params::RunParams>), CampaignError> {
        let out: Vec<_> = points
            .par_iter()
            .map(|x| {
                let values = self.space.values(x);
                self.c
                    .plan
                    .apply(&self.c.scenario.source, &values)
                    .map(|p| (values, p))
                    .map_err(|e| {
                        ScenarioError::new(
                            e.key,
                            format!("{} (a point of the search box)", e.reason),
                        )
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok(out.into_iter().unzip())
    }

    /// Simulates `points` (at most the budget left) as one batch; their badness, in order.
    fn batch(&mut self, phase: Phase, points: &[Vec<f64>]) -> Result<Vec<f64>, CampaignError> {
        let take = points.len().min(self.remaining());
        if take == 0 || self.done.is_some() {
            return Ok(Vec::new());
        }
        let points = &points[..take];
        let (values, params) = self.params(points)?;
        let metrics = self.backend.run_chunk(&params)?;
        if metrics.len() != params.len() {
            return Err(BackendError::Gpu(format!(
                "backend returned {} results for {} plants",
                metrics.len(),
                params.len()
            ))
            .into());
        }
        let spec = self.c.plan.spec();
        let mut out = Vec::with_capacity(take);
        for ((x, v), m) in points.iter().zip(values).zip(metrics) {
            let objective = self.opts.objective.value(&m);
            let pass = (!spec.is_empty()).then(|| spec.passes(&m));
            self.evals.push(Evaluation {
                phase,
                batch: self.batches,
                unit: x.clone(),
                values: v,
                metrics: m,
                objective,
                pass,
            });
            let k = self.evals.len() - 1;
            let bad = self.badness(k);
            if self.best.is_none() || bad > self.best_badness() {
                self.best = Some(k);
            }
            if pass == Some(false) && self.first_failure.is_none() {
                self.first_failure = Some(k);
            }
            out.push(bad);
        }
        self.batches += 1;
        self.note_stop();
        if let Some(b) = &self.bar {
            b.inc(take as u64);
            let best = &self.evals[self.best.unwrap_or(0)];
            b.set_message(format!(
                "{}: worst {} = {}",
                phase.name(),
                self.opts.objective,
                crate::report::number::fmt_value(best.objective)
            ));
        }
        Ok(out)
    }

    fn note_stop(&mut self) {
        if self.best_badness() == f64::INFINITY {
            self.done = Some("found a diverged plant (nothing is worse)");
        } else if self.opts.stop_at_failure && self.first_failure.is_some() {
            self.done = Some("found a plant that fails the spec");
        }
    }
}

fn progress_bar(enabled: bool, total: u64) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40.cyan/blue} {pos}/{len} plants  {per_sec}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(b)
}

/// Phase 1: the warm points and a Sobol screen.
fn screen(ev: &mut Evaluator, plan: &Plan) -> Result<PhaseStats, CampaignError> {
    let d = ev.space.dims();
    let warm = ev.opts.warm.len().min(plan.screen);
    let n = plan.screen - warm;
    let method = if d <= crate::campaign::sampling::SOBOL_MAX_DIMS {
        Method::Sobol
    } else {
        Method::Random
    };
    let mut points: Vec<Vec<f64>> = ev.opts.warm[..warm].to_vec();
    if n > 0 {
        let key = crate::campaign::sampling::hash4(ev.opts.seed, SCREEN_TAG, 0, 0);
        let sampler = Sampler::new(method, key, n, d).map_err(CampaignError::BadInput)?;
        points.extend((0..n).map(|k| sampler.point(k)));
    }
    let before = ev.evals.len();
    ev.batch(Phase::Screen, &points)?;
    Ok(PhaseStats {
        phase: Phase::Screen,
        evaluations: ev.evals.len() - before,
        note: format!(
            "{warm} warm-start point{} and {n} scrambled {method} points (seed {})",
            if warm == 1 { "" } else { "s" },
            ev.opts.seed
        ),
    })
}

/// Phase 2: IPOP-CMA-ES. Also returns the last run's largest standard deviation.
fn cma(ev: &mut Evaluator, plan: &Plan) -> Result<(PhaseStats, f64), CampaignError> {
    let before = ev.evals.len();
    let d = ev.space.dims();
    let mut lambda = plan.lambda;
    let mut runs: Vec<String> = Vec::new();
    let mut last_sd = 0.05;
    let mut run = 0u64;
    while !ev.finished() && ev.remaining() >= lambda + plan.local {
        let mean = if run == 0 {
            ev.best_unit()
        } else {
            let mut r = Rng::new(ev.opts.seed, 1000 + run);
            (0..d).map(|_| r.uniform()).collect()
        };
        let mut es = CmaEs::new(mean, SIGMA0, lambda, Rng::new(ev.opts.seed, 1 + run));
        let mut generations = 0;
        let mut why = "budget";
        while !ev.finished() && ev.remaining() >= lambda + plan.local {
            let pts = es.ask();
            let bad = ev.batch(Phase::Cma, &pts)?;
            generations += 1;
            if bad.len() < pts.len() {
                why = "stopped";
                break;
            }
            let values: Vec<f64> = bad.iter().map(|b| -b).collect();
            es.tell(&pts, &values);
            if let Some(w) = es.stop() {
                why = w;
                break;
            }
        }
        if ev.done.is_some() {
            why = "stopped";
        }
        last_sd = es.max_sd();
        runs.push(format!(
            "λ = {lambda}: {generations} generations, ended by {why}"
        ));
        run += 1;
        lambda *= 2;
    }
    let note = if runs.is_empty() {
        "no generation (the budget left held none)".to_string()
    } else {
        format!(
            "{} run{}: {}",
            runs.len(),
            if runs.len() == 1 { "" } else { "s" },
            runs.join("; ")
        )
    };
    let stats = PhaseStats {
        phase: Phase::Cma,
        evaluations: ev.evals.len() - before,
        note,
    };
    Ok((stats, last_sd))
}

/// Phase 3: compass search from the worst point with the budget left.
fn local(ev: &mut Evaluator, last_sd: f64) -> Result<PhaseStats, CampaignError> {
    let before = ev.evals.len();
    let d = ev.space.dims();
    let mut h = (2.0 * last_sd).clamp(1e-3, 0.25);
    let h0 = h;
    let mut polls = 0;
    while !ev.finished() && h >= STEP_MIN {
        let x = ev.best_unit();
        let fx = ev.best_badness();
        let mut pts = Vec::with_capacity(2 * d);
        for i in 0..d {
            for s in [1.0, -1.0] {
                let mut y = x.clone();
                y[i] = (x[i] + s * h).clamp(0.0, 1.0);
                if y[i] != x[i] {
                    pts.push(y);
                }
            }
        }
        let bad = ev.batch(Phase::Local, &pts)?;
        polls += 1;
        if !bad.iter().any(|&b| b > fx) {
            h /= 2.0;
        }
    }
    if h < STEP_MIN && ev.done.is_none() {
        ev.done = Some("the local search converged (step below 1e-4 box widths)");
    }
    Ok(PhaseStats {
        phase: Phase::Local,
        evaluations: ev.evals.len() - before,
        note: format!("compass search: {polls} polls, step {h0:.3e} → {h:.3e} box widths"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Precision;
    use crate::model::params::RunParams;
    use crate::sim::run::RunOutput;

    /// A backend whose e_ult_1 is the sum of the plant's masses over their upper bounds (at
    /// most 3, at the box's corner) and whose spec fails above 2.9: no simulation.
    struct Analytic;

    impl Backend for Analytic {
        fn name(&self) -> &'static str {
            "analytic"
        }
        fn device(&self) -> String {
            "none".into()
        }
        fn precision(&self) -> Precision {
            Precision::F64
        }
        fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
            Ok(plants
                .iter()
                .map(|p| {
                    let m = p.actual.arm.mass;
                    let v = m[0] / 2.25 + m[1] / 2.1 + m[2] / 3.15;
                    RunMetrics {
                        e_max: [0.0; 3],
                        e_ult: [v, 0.0, 0.0],
                        e_rms: [0.0; 3],
                        u_max: [0.0; 3],
                        i_max: [0.0; 3],
                        g_hat_end: [0.0; 3],
                        diverged: false,
                        t_diverged: None,
                        steps: 1,
                    }
                })
                .collect())
        }
        fn simulate_traced(&self, _: &RunParams, _: usize) -> Result<RunOutput, BackendError> {
            Err(BackendError::Unsupported("no traces".into()))
        }
    }

    fn options(c: &Campaign, objective: &str, budget: usize, stop: bool) -> SearchOptions {
        SearchOptions {
            budget,
            seed: 4,
            objective: Objective::parse(objective, c.plan.spec()).unwrap(),
            tail: 1e-3,
            population: None,
            stop_at_failure: stop,
            warm: Vec::new(),
            progress: false,
        }
    }

    #[test]
    fn budget_phases_determinism_and_early_ends() {
        let sets = ["spec={ e_ult_1 = 2.9 }".to_string()];
        let c = Campaign::load(std::path::Path::new("scenarios/paper-mc.toml"), &sets).unwrap();
        let opts = options(&c, "e_ult_1", 600, false);
        let r = search(&c, &Analytic, &opts).unwrap();
        let n = r.evaluations.len();
        assert!(n <= 600, "{n} plants for a budget of 600");
        let by_phase: usize = r.phases.iter().map(|p| p.evaluations).sum();
        assert_eq!(
            by_phase, n,
            "the phases account for every plant: {:?}",
            r.phases
        );
        assert_eq!(
            r.phases[0].evaluations, 128,
            "screen: the largest power of two ≤ N/4"
        );
        let screen_best = r.evaluations[..128]
            .iter()
            .map(|e| e.objective)
            .fold(f64::NEG_INFINITY, f64::max);
        let w = r.worst().objective;
        assert!(
            w > screen_best,
            "the search improves on its screen: {w} vs {screen_best}"
        );
        assert!(w > 2.99, "the corner's value is 3, found {w}");
        assert!(r.first_failure.is_some(), "values above 2.9 fail the spec");
        let again = search(&c, &Analytic, &opts).unwrap();
        let objectives =
            |r: &SearchResult| -> Vec<f64> { r.evaluations.iter().map(|e| e.objective).collect() };
        assert_eq!(objectives(&r), objectives(&again), "same seed, same search");
        // The margin objective with stop_at_failure ends with the batch of the first failure.
        let stop = search(&c, &Analytic, &options(&c, "margin", 600, true)).unwrap();
        let first = stop.first_failure.expect("a failure");
        let batch = stop.evaluations[first].batch;
        assert!(
            stop.evaluations.iter().all(|e| e.batch <= batch),
            "simulated past the batch of the first failure"
        );
        assert!(stop.stop.contains("fails the spec"), "{}", stop.stop);
        let e = search(&c, &Analytic, &options(&c, "e_ult_1", 5, false)).unwrap_err();
        assert!(e.to_string().contains("below one generation"), "{e}");
    }
}
