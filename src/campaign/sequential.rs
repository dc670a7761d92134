//! Sample size by precision: `run --target-halfwidth H` and `run --demonstrate P`.
//!
//! Both run a prefix-stable campaign (`random` or `sobol`: plant k does not depend on the
//! number of plants) chunk by chunk, in plant order, and decide after each chunk whether to
//! stop; so they stop only at chunk boundaries, and what they publish is, byte for byte in
//! `plants.csv` and `summary.json`, the output of `run --plants <final count>`.
//!
//! - `--target-halfwidth H`: stop as soon as the 95 % Wilson interval [lo, hi] of the pass
//!   rate has (hi − lo)/2 ≤ H, or at the cap (`--plants`, or `[sampling] plants`).
//! - `--demonstrate P`: a zero-failure demonstration that the failure probability is at
//!   most P (the pass probability at least 1 − P) at 95 % confidence: n = ⌈ln 0.05 /
//!   ln(1 − P)⌉ plants (299 for P = 0.01), so that a true failure probability above P would
//!   show no failure in n plants with probability (1 − P)ⁿ ≤ 0.05. It stops at the chunk
//!   holding the first failure, which it names. P is a failure probability: P > 0.5 is
//!   refused (`--demonstrate 0.99` would "demonstrate" a failure probability ≤ 0.99 with one
//!   plant; a 99 % pass probability is `--demonstrate 0.01`).
//!
//! Refused (bad input, before any work): a scenario without `[spec]` (there is no pass
//! rate), `lhs` (its strata depend on N, so a prefix is not a Latin hypercube),
//! `saltelli` (its plants are not independent), a shard (the size is decided as the run
//! goes), H outside (0, 0.5), P outside (0, 0.5].
//!
//! The chunk is `--chunk`, else a power of two: about a sixteenth of the plants the rule
//! can need (z²/(4H²) at a pass rate of ½; n for a demonstration), at most the engine's
//! default chunk. The backend runs as many chunks per call as it prefers; chunks computed
//! beyond the stopping point are discarded. `stopping.json` records the rule, the
//! outcome and the half-width after each chunk; `--resume` continues a killed run.
//!
//! Driven from outside the engine, through its public steps ([`engine::prepare_output`],
//! [`engine::validate_plants`], [`engine::record_progress`], [`engine::compute_chunks`],
//! [`engine::chunk_finished`], [`engine::chunk_rows`], [`engine::finish_with`]).

use super::engine::{self, Annex, ChunkCounts, RunOptions, RunPlan, RunReport};
use super::error::{encode_err, CampaignError};
use super::pipeline::Timing;
use super::sampling::Method;
use super::table::Row;
use super::Campaign;
use crate::backend::Backend;
use crate::report::output::OutDir;
use crate::stats::summary::{wilson_interval, Z_95};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::time::Instant;

/// The stopping record's file in the output.
pub const FILE: &str = "stopping.json";
/// Confidence of the intervals and of the demonstration.
pub const CONFIDENCE: f64 = 0.95;

/// A stopping rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// Stop when the 95 % Wilson half-width of the pass rate is at most this.
    HalfWidth(f64),
    /// Zero-failure demonstration of a failure probability of at most this (a pass
    /// probability of at least 1 − this), at 95 %.
    Demonstrate(f64),
}

/// n of a zero-failure demonstration of failure probability ≤ `p` at 95 % confidence:
/// ⌈ln 0.05 / ln(1 − p)⌉ (then (1 − p)ⁿ ≤ 0.05).
pub fn demonstration_plants(p: f64) -> usize {
    ((1.0 - CONFIDENCE).ln() / (-p).ln_1p()).ceil() as usize
}

/// (hi − lo)/2 of the 95 % Wilson interval of `passes` of `n`.
pub fn halfwidth(passes: usize, n: usize) -> f64 {
    let (lo, hi) = wilson_interval(passes as u64, n as u64, CONFIDENCE);
    (hi - lo) / 2.0
}

/// Checks a rule's value (bad input otherwise).
pub fn check_value(rule: Rule) -> Result<(), CampaignError> {
    match rule {
        Rule::HalfWidth(h) if !(h > 0.0 && h < 0.5) => Err(CampaignError::BadInput(format!(
            "--target-halfwidth {h}: must be in (0, 0.5) (a half-width of the pass rate's 95 % interval, e.g. 0.01)"
        ))),
        Rule::Demonstrate(p) if !(p > 0.0 && p <= 0.5) => Err(CampaignError::BadInput(format!(
            "--demonstrate {p}: must be in (0, 0.5]: the failure probability to bound (0.01 demonstrates a pass probability ≥ 0.99 with 299 plants)"
        ))),
        _ => Ok(()),
    }
}

/// Refuses a campaign a rule makes no sense for (module docs), before any work.
pub fn check_campaign(c: &Campaign, opts: &RunOptions, rule: Rule) -> Result<(), CampaignError> {
    let flag = match rule {
        Rule::HalfWidth(_) => "--target-halfwidth",
        Rule::Demonstrate(_) => "--demonstrate",
    };
    let refuse = |why: &str| Err(CampaignError::BadInput(format!("{flag}: {why}")));
    check_value(rule)?;
    if c.plan.spec().is_empty() {
        return refuse("the scenario has no [spec], so there is no pass rate to stop on");
    }
    match c.plan.method() {
        Method::Lhs => return refuse("lhs strata depend on the number of plants, so a prefix of an lhs campaign is no Latin hypercube; use method = \"sobol\" or \"random\""),
        Method::Saltelli => return refuse("the plants of a Saltelli design are not independent (and its size is N·(d + 2)); use method = \"sobol\" or \"random\", or `sensitivity --base N`"),
        Method::Random | Method::Sobol => {}
    }
    if opts.shard.count > 1 {
        return refuse("a sequential run decides its size as it goes and cannot be split into shards; run it whole (or shard a fixed-size run)");
    }
    Ok(())
}

/// The pass rate after one chunk.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Plants so far.
    pub plants: usize,
    /// Passes so far.
    pub passes: usize,
    /// 95 % Wilson half-width.
    pub halfwidth: f64,
}

/// The first failing plant of a demonstration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Its index.
    pub plant: usize,
    /// Why it fails, in words.
    pub why: String,
}

/// `stopping.json`: the rule, the outcome and the path to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stopping {
    /// `target-halfwidth` or `demonstrate`.
    pub rule: String,
    /// H, for `target-halfwidth`.
    pub target_halfwidth: Option<f64>,
    /// P, for `demonstrate`.
    pub demonstrate: Option<f64>,
    /// Confidence of the interval (and of the demonstration).
    pub confidence: f64,
    /// The most plants the run could take (`--plants`; n for a demonstration).
    pub cap: usize,
    /// Plants per chunk (the rule is checked after each).
    pub chunk: usize,
    /// Plants in the output.
    pub plants: usize,
    /// Passes among them.
    pub passes: usize,
    /// Their 95 % Wilson interval.
    pub interval95: [f64; 2],
    /// Its half-width.
    pub halfwidth: f64,
    /// Why it stopped: `target reached`, `cap reached`, `demonstrated`, `first failure`.
    pub stopped: String,
    /// The target was met (half-width ≤ H; no failure in n plants).
    pub target_met: bool,
    /// The first failure of a demonstration.
    pub first_failure: Option<Failure>,
    /// The pass rate after each chunk.
    pub history: Vec<Step>,
}

impl Stopping {
    /// The outcome in one sentence (printed, and noted in the report).
    pub fn sentence(&self) -> String {
        let pr = format!(
            "{} of {} plants pass, 95 % interval [{:.4}, {:.4}] (half-width {:.4})",
            self.passes, self.plants, self.interval95[0], self.interval95[1], self.halfwidth
        );
        match (self.target_halfwidth, self.demonstrate, &self.first_failure) {
            (Some(h), _, _) if self.target_met => format!(
                "Sequential run: stopped at {} plants, when the half-width reached {:.4} ≤ {h} (chunks of {}; cap {}): {pr}.",
                self.plants, self.halfwidth, self.chunk, self.cap
            ),
            (Some(h), _, _) => format!(
                "Sequential run: the cap of {} plants was reached before the half-width reached {h}: {pr}; raise --plants for the target.",
                self.cap
            ),
            (_, Some(p), Some(f)) => format!(
                "Demonstration of a failure probability ≤ {p} at 95 % (n = {}) failed: plant {} fails ({}); stopped after {} plants: {pr}.",
                self.cap, f.plant, f.why, self.plants
            ),
            (_, Some(p), None) => format!(
                "Demonstrated: no failure in {} plants, so the failure probability is ≤ {p} (the pass probability ≥ {}) at 95 % confidence ((1 − {p})^{} ≤ 0.05).",
                self.plants, 1.0 - p, self.plants
            ),
            _ => pr,
        }
    }
}

/// What a sequential run reports.
#[derive(Debug)]
pub struct SequentialReport {
    /// The engine's report of the published output.
    pub run: RunReport,
    /// The stopping record.
    pub stopping: Stopping,
}

/// The default chunk for `rule` over at most `cap` plants (module docs).
pub fn default_chunk(rule: Rule, c: &Campaign, cap: usize) -> usize {
    let need = match rule {
        Rule::HalfWidth(h) => (Z_95 * Z_95 / (4.0 * h * h)).ceil() as usize,
        Rule::Demonstrate(_) => cap,
    };
    let max = engine::default_chunk(c.scenario.run.simulation.n_steps(), cap);
    let want = (need / 16).max(1);
    (1usize << want.ilog2()).min(max).max(1)
}

/// What the rule says after a chunk: `Some((stopped, target_met))` to stop.
fn decide(rule: Rule, n: usize, passes: usize, cap: usize) -> Option<(&'static str, bool)> {
    match rule {
        Rule::HalfWidth(h) if halfwidth(passes, n) <= h => Some(("target reached", true)),
        Rule::HalfWidth(_) if n >= cap => Some(("cap reached", false)),
        Rule::Demonstrate(_) if passes < n => Some(("first failure", false)),
        Rule::Demonstrate(_) if n >= cap => Some(("demonstrated", true)),
        _ => None,
    }
}

/// Why a plant fails, in words: its divergence, or the thresholds it violates.
fn why_fails(c: &Campaign, row: &Row) -> String {
    if row.diverged {
        return format!(
            "diverged at t = {} s",
            row.t_diverged.map_or("?".into(), |t| format!("{t}"))
        );
    }
    let mut v = Vec::new();
    for t in c.plan.spec().thresholds() {
        for col in t.columns() {
            let x = row.metrics[col.index()];
            if x.is_nan() || x > t.limit {
                let u = t.metric.unit();
                v.push(format!("{col} = {x} {u} > {} {u}", t.limit));
            }
        }
    }
    v.join(", ")
}

/// Runs `c` (its plant count is the cap) under `rule`, then publishes the output of the
/// final count, built by `resized(n)` exactly as `run --plants n` builds its campaign.
pub fn run(
    c: &Campaign,
    resized: &dyn Fn(usize) -> Result<Campaign, CampaignError>,
    backend: &dyn Backend,
    opts: &RunOptions,
    rule: Rule,
) -> Result<SequentialReport, CampaignError> {
    let start = Instant::now();
    check_campaign(c, opts, rule)?;
    let cap = c.plan.plants();
    let chunk = opts.chunk.unwrap_or_else(|| default_chunk(rule, c, cap));
    let opts = RunOptions {
        chunk: Some(chunk),
        ..opts.clone()
    };
    let mut plan = RunPlan::new(c, backend, &opts);
    plan.per_call = backend.preferred_chunk().div_ceil(chunk).max(1);
    let mut out = OutDir::open(&opts.out, &[&c.path])?;
    if engine::prepare_output(c, &plan, &opts, &mut out)?.is_some() {
        return Err(CampaignError::BadInput(format!(
            "{}: already holds the finished result of this sequential run",
            opts.out.display()
        )));
    }
    engine::validate_plants(c, plan.range.clone(), opts.progress)?;
    let work = engine::record_progress(&plan, &mut out)?;
    let (stopping, counts) = chunk_loop(c, backend, &plan, &work, rule, cap)?;
    let last = if stopping.plants == cap {
        None
    } else {
        Some(resized(stopping.plants)?)
    };
    let c_final = last.as_ref().unwrap_or(c);
    let plan_final = RunPlan::new(c_final, backend, &opts);
    let text = serde_json::to_vec_pretty(&stopping).map_err(encode_err(FILE))?;
    let annex = Annex {
        files: vec![(FILE.to_string(), [text, b"\n".to_vec()].concat())],
        notes: vec![stopping.sentence()],
    };
    let run = engine::finish_with(
        c_final,
        backend,
        &plan_final,
        &opts,
        &mut out,
        counts,
        start,
        &annex,
    )?;
    Ok(SequentialReport { run, stopping })
}

/// The chunks in order, [`RunPlan::per_call`] per backend call (finished ones reused),
/// until the rule stops.
fn chunk_loop(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    work: &std::path::Path,
    rule: Rule,
    cap: usize,
) -> Result<(Stopping, ChunkCounts), CampaignError> {
    let all: Vec<Range<usize>> = engine::chunks(plan.range.clone(), plan.chunk);
    let mut counts = ChunkCounts {
        computed: 0,
        resumed: 0,
        timing: Timing::default(),
    };
    let (mut n, mut passes, mut history, mut failure) = (0, 0, Vec::new(), None);
    let mut outcome = None;
    'calls: for batch in all.chunks(plan.per_call) {
        let mut todo = Vec::new();
        for r in batch {
            if !engine::chunk_finished(plan, work, r)? {
                todo.push(r.clone());
            }
        }
        let t = engine::compute_chunks(c, backend, plan, work, &todo, false)?;
        add_timing(&mut counts.timing, &t);
        counts.computed += todo.len();
        counts.resumed += batch.len() - todo.len();
        for r in batch {
            for row in engine::chunk_rows(c, work, r)? {
                n += 1;
                if row.pass == Some(true) {
                    passes += 1;
                } else if failure.is_none() {
                    failure = Some(Failure {
                        plant: row.plant,
                        why: why_fails(c, &row),
                    });
                }
            }
            history.push(Step {
                plants: n,
                passes,
                halfwidth: halfwidth(passes, n),
            });
            progress_line(n, passes);
            if let Some(o) = decide(rule, n, passes, cap) {
                outcome = Some(o);
                break 'calls;
            }
        }
    }
    let (stopped, target_met) = outcome.unwrap_or(("cap reached", false));
    let (lo, hi) = wilson_interval(passes as u64, n as u64, CONFIDENCE);
    let (h, p) = match rule {
        Rule::HalfWidth(h) => (Some(h), None),
        Rule::Demonstrate(p) => (None, Some(p)),
    };
    let stopping = Stopping {
        rule: if h.is_some() {
            "target-halfwidth"
        } else {
            "demonstrate"
        }
        .into(),
        target_halfwidth: h,
        demonstrate: p,
        confidence: CONFIDENCE,
        cap,
        chunk: plan.chunk,
        plants: n,
        passes,
        interval95: [lo, hi],
        halfwidth: (hi - lo) / 2.0,
        stopped: stopped.into(),
        target_met,
        first_failure: failure.filter(|_| p.is_some()),
        history,
    };
    Ok((stopping, counts))
}

/// Adds one call's stage times to the run's.
fn add_timing(total: &mut Timing, t: &Timing) {
    total.prepare += t.prepare;
    total.integrate += t.integrate;
    total.write += t.write;
    total.wall += t.wall;
}

/// The running pass rate on a terminal (one line, rewritten).
fn progress_line(n: usize, passes: usize) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprint!(
            "\r{n} plants, {passes} pass, 95 % half-width {:.4}   ",
            halfwidth(passes, n)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demonstration_sizes() {
        // (1 − p)^n ≤ 0.05 < (1 − p)^(n − 1).
        for (p, n) in [(0.1, 29), (0.05, 59), (0.01, 299), (0.001, 2995), (0.5, 5)] {
            assert_eq!(demonstration_plants(p), n, "P = {p}");
            let q: f64 = 1.0 - p;
            assert!(
                q.powi(n as i32) <= 0.05 && q.powi(n as i32 - 1) > 0.05,
                "P = {p}"
            );
        }
    }

    #[test]
    fn rules_stop_where_they_should() {
        // 0 of 64: Wilson hi = 3.84/(64 + 3.84) = 0.0566, half-width 0.0283.
        assert!(halfwidth(0, 64) < 0.03 && halfwidth(0, 32) > 0.03);
        assert_eq!(
            decide(Rule::HalfWidth(0.03), 64, 0, 1024),
            Some(("target reached", true))
        );
        assert_eq!(decide(Rule::HalfWidth(0.03), 64, 32, 1024), None);
        assert_eq!(
            decide(Rule::HalfWidth(0.03), 1024, 512, 1024),
            Some(("cap reached", false))
        );
        assert_eq!(
            decide(Rule::Demonstrate(0.01), 16, 15, 299),
            Some(("first failure", false))
        );
        assert_eq!(
            decide(Rule::Demonstrate(0.01), 299, 299, 299),
            Some(("demonstrated", true))
        );
        assert_eq!(decide(Rule::Demonstrate(0.01), 32, 32, 299), None);
        assert!(check_value(Rule::HalfWidth(0.0)).is_err());
        assert!(check_value(Rule::HalfWidth(0.5)).is_err());
        assert!(
            check_value(Rule::Demonstrate(0.99)).is_err(),
            "a pass probability"
        );
        assert!(check_value(Rule::Demonstrate(0.0)).is_err());
        assert!(check_value(Rule::Demonstrate(0.5)).is_ok());
        assert!(check_value(Rule::Demonstrate(f64::NAN)).is_err());
        assert!(check_value(Rule::HalfWidth(0.01)).is_ok());
    }
}
