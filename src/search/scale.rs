//! An `[uncertainty]` table with every spread scaled by k ≥ 0 about its nominal (the
//! `margin` command). k = 1 is the declared uncertainty; the scaled boxes are nested (a
//! larger k contains every plant of a smaller one), so a failure at k is a failure at every
//! larger k.
//!
//! | distribution | nominal | spread scaled by k |
//! |---|---|---|
//! | uniform, `rel` | the scenario's value (base) | rel → k·rel: base·U(1 − k·rel, 1 + k·rel) |
//! | uniform, `low`/`high` | the centre c = (low + high)/2 | the half-width w: U(c − k·w, c + k·w) |
//! | normal | mean | sd → k·sd |
//! | truncnormal | mean | sd → k·sd, and each finite bound b → mean + k·(b − mean) |
//! | lognormal | e^mu (the median) | sigma → k·sigma |
//! | loguniform | the geometric centre g = √(low·high) | in log space: g·e^{±k·ln(high/low)/2} |
//!
//! A scaled distribution must still respect its key's admissible sign (campaign.md: never
//! clamp silently). For a **non-negative** key a uniform's or truncnormal's lower bound that
//! would go below zero is held at zero (reported in [`Scaled::held_at_zero`]: the spread then
//! grows on the upper side only). For a **positive** key that cannot be done (zero is not
//! admissible), so k is limited instead: [`k_limit`] gives the first k at which some entry
//! would reach zero (rel·k = 1, c − k·w = 0, a normal's mean = 6·k·sd, …), and the margin
//! search stays below it.

use crate::model::params::RunParams;
use crate::scenario::schema::{self, Support};
use crate::scenario::ScenarioError;
use toml::Value;

/// The scaled table.
#[derive(Clone, Debug, PartialEq)]
pub struct Scaled {
    /// `[uncertainty]` at k.
    pub table: toml::Table,
    /// Entries whose lower bound was held at zero (non-negative keys).
    pub held_at_zero: Vec<String>,
}

/// The first k at which the scaled table stops being admissible.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Limit {
    /// That k.
    pub k: f64,
    /// k itself is still admissible (a non-negative key reaching zero, a normal reaching
    /// mean = 6 sd); otherwise only k below it.
    pub inclusive: bool,
    /// The entry that sets it.
    pub entry: String,
}

fn num(t: &toml::Table, f: &str) -> Option<f64> {
    match t.get(f)? {
        Value::Float(x) => Some(*x),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn support(path: &str, run: &RunParams) -> Result<Support, ScenarioError> {
    schema::lookup(path, run)
        .map(|k| k.support)
        .map_err(|r| ScenarioError::new(format!("uncertainty.\"{path}\""), r))
}

/// The entry's fields at k (one entry of a validated `[uncertainty]`); whether a bound was
/// held at zero.
fn scale_entry(t: &toml::Table, k: f64, support: Support) -> (toml::Table, bool) {
    let mut out = t.clone();
    let mut held = false;
    let set = |out: &mut toml::Table, f: &str, v: f64| {
        out.insert(f.to_string(), Value::Float(v));
    };
    let floor = |v: f64, held: &mut bool| {
        if support == Support::NonNegative && v < 0.0 {
            *held = true;
            0.0
        } else {
            v
        }
    };
    let dist = t.get("dist").and_then(Value::as_str).unwrap_or("");
    match dist {
        "uniform" if t.contains_key("rel") => {
            set(&mut out, "rel", k * num(t, "rel").unwrap_or(0.0));
        }
        "uniform" => {
            let (lo, hi) = (num(t, "low").unwrap_or(0.0), num(t, "high").unwrap_or(0.0));
            let (c, w) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            set(&mut out, "low", floor(c - k * w, &mut held));
            set(&mut out, "high", c + k * w);
        }
        "normal" => set(&mut out, "sd", k * num(t, "sd").unwrap_or(0.0)),
        "truncnormal" => {
            let mean = num(t, "mean").unwrap_or(0.0);
            set(&mut out, "sd", k * num(t, "sd").unwrap_or(0.0));
            if let Some(lo) = num(t, "low") {
                set(&mut out, "low", floor(mean + k * (lo - mean), &mut held));
            }
            if let Some(hi) = num(t, "high") {
                set(&mut out, "high", mean + k * (hi - mean));
            }
        }
        "lognormal" => set(&mut out, "sigma", k * num(t, "sigma").unwrap_or(0.0)),
        "loguniform" => {
            let (lo, hi) = (num(t, "low").unwrap_or(1.0), num(t, "high").unwrap_or(1.0));
            let (g, r) = ((lo * hi).sqrt(), 0.5 * (hi / lo).ln());
            set(&mut out, "low", g * (-k * r).exp());
            set(&mut out, "high", g * (k * r).exp());
        }
        _ => {}
    }
    (out, held)
}

/// `[uncertainty]` (validated against `run`, the scenario's resolved values) at scale `k`.
pub fn scale(table: &toml::Table, k: f64, run: &RunParams) -> Result<Scaled, ScenarioError> {
    let mut out = toml::Table::new();
    let mut held_at_zero = Vec::new();
    for (path, v) in table {
        let Some(t) = v.as_table() else {
            out.insert(path.clone(), v.clone());
            continue;
        };
        let (t, held) = scale_entry(t, k, support(path, run)?);
        if held {
            held_at_zero.push(path.clone());
        }
        out.insert(path.clone(), Value::Table(t));
    }
    Ok(Scaled {
        table: out,
        held_at_zero,
    })
}

/// The limit one entry sets on k (see the module documentation).
fn entry_limit(t: &toml::Table, support: Support) -> Option<(f64, bool)> {
    if support == Support::Any {
        return None;
    }
    let pos = support == Support::Positive;
    let dist = t.get("dist").and_then(Value::as_str).unwrap_or("");
    match dist {
        "uniform" if t.contains_key("rel") => {
            let rel = num(t, "rel")?;
            (rel > 0.0).then(|| (1.0 / rel, !pos))
        }
        "uniform" if pos => {
            let (lo, hi) = (num(t, "low")?, num(t, "high")?);
            let (c, w) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            (w > 0.0).then(|| (c / w, false))
        }
        "normal" => Some((num(t, "mean")? / (6.0 * num(t, "sd")?), true)),
        "truncnormal" if pos => {
            let (mean, lo) = (num(t, "mean")?, num(t, "low")?);
            (lo < mean).then(|| (mean / (mean - lo), false))
        }
        _ => None,
    }
}

/// The smallest limit over the entries, if any.
pub fn k_limit(table: &toml::Table, run: &RunParams) -> Result<Option<Limit>, ScenarioError> {
    let mut best: Option<Limit> = None;
    for (path, v) in table {
        let Some(t) = v.as_table() else { continue };
        if let Some((k, inclusive)) = entry_limit(t, support(path, run)?) {
            if best.as_ref().is_none_or(|b| k < b.k) {
                best = Some(Limit {
                    k,
                    inclusive,
                    entry: path.clone(),
                });
            }
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::CampaignPlan;

    fn paper_mc() -> crate::scenario::Scenario {
        crate::scenario::load_file(std::path::Path::new("scenarios/paper-mc.toml"), &[]).unwrap()
    }

    #[test]
    fn scaling_is_about_the_nominal_and_respects_signs() {
        let s = paper_mc();
        let table = s.uncertainty.clone().unwrap();
        let lim = k_limit(&table, &s.run).unwrap().unwrap();
        assert_eq!(
            (lim.k, lim.inclusive, lim.entry.as_str()),
            (2.0, false, "actual.mass"),
            "masses ±50 % reach zero at k = 2"
        );
        for k in [0.5, 1.0, 1.5] {
            let sc = scale(&table, k, &s.run).unwrap();
            let mut scn = s.clone();
            scn.uncertainty = Some(sc.table.clone());
            let plan = CampaignPlan::from_scenario(&scn).unwrap();
            let cols = plan.columns();
            let dists: Vec<_> = plan.params().iter().flat_map(|p| p.dists.clone()).collect();
            let get = |name: &str| dists[cols.iter().position(|c| c == name).unwrap()].clone();
            let m = get("actual.mass_1");
            let expect = crate::campaign::Distribution::Uniform {
                low: 1.5 * (1.0 - 0.5 * k),
                high: 1.5 * (1.0 + 0.5 * k),
            };
            assert_eq!(m, expect, "k = {k}: mass of joint 1");
            let d = get("simulation.disturbance_scale");
            let expect = crate::campaign::Distribution::Uniform {
                low: (1.0 - k).max(0.0),
                high: 1.0 + k,
            };
            assert_eq!(
                d, expect,
                "k = {k}: the disturbance scale about its centre 1"
            );
            assert_eq!(
                sc.held_at_zero
                    .contains(&"simulation.disturbance_scale".to_string()),
                k > 1.0,
                "k = {k}: held at zero only beyond k = 1"
            );
        }
        let t: toml::Table = r#"
            "actual.km" = { dist = "normal", mean = 100.0, sd = 5.0 }
            "actual.r" = { dist = "lognormal", mu = 0.5, sigma = 0.2 }
            "actual.h" = { dist = "loguniform", low = 9.0, high = 16.0 }
        "#
        .parse()
        .unwrap();
        let sc = scale(&t, 2.0, &s.run).unwrap().table;
        let f = |k: &str, f: &str| num(sc[k].as_table().unwrap(), f).unwrap();
        assert_eq!(f("actual.km", "sd"), 10.0);
        assert_eq!(f("actual.r", "sigma"), 0.4);
        assert!((f("actual.h", "low") - 12.0 * 0.75f64.powi(2)).abs() < 1e-12);
        assert!((f("actual.h", "high") - 12.0 / 0.75f64.powi(2)).abs() < 1e-12);
        let lim = k_limit(&t, &s.run).unwrap().unwrap();
        assert_eq!(
            (lim.k, lim.inclusive),
            (100.0 / 30.0, true),
            "mean = 6 sd at k = 10/3"
        );
    }
}
