//! Campaign planning: which plants a Monte Carlo campaign runs (campaign.md, `[uncertainty]`,
//! `[sampling]`, `[spec]`, Determinism and shards).
//!
//! [`CampaignPlan::from_scenario`] validates the three tables once and compiles
//! `[uncertainty]` into direct writes on the typed parameters ([`setter`]); afterwards plant
//! k's sampled values are a pure function of (scenario, seed, k) — and of the number of
//! plants for `lhs` — and [`CampaignPlan::plant`] writes them into a copy of the scenario's
//! [`RunParams`] and checks them numerically; only a plant that fails a check goes through
//! the TOML loader, for its message ([`CampaignPlan::apply`], the reference path).
//!
//! [`Campaign`] is a loaded scenario with its plan and hash, what `run`, `merge`, `replay` and
//! `validate` start from.
//!
//! - [`distributions`]: inverse-CDF maps from u ∈ (0, 1) to values.
//! - [`sampling`]: unit points (`random`, `lhs`, `sobol`, `saltelli`).
//! - [`saltelli`]: the blocks of the Saltelli design and the `design`/`base` tags.
//! - [`analysis`]: the analyses beyond the summary (PRCC, Sobol' indices, exceedance
//!   curves, the scatter-plot matrix) and their report sections.
//! - [`sequential`]: `run --target-halfwidth` and `run --demonstrate` (stopping rules over
//!   prefix-stable chunks).
//! - [`uncertainty`]: `[uncertainty]` entries over the scenario's numeric keys.
//! - [`setter`]: those entries compiled into writes on [`RunParams`].
//! - [`spec`]: pass/fail thresholds.
//! - [`shard`]: plant ranges of shards.
//! - [`table`]: the rows of `plants.csv`.
//! - [`error`]: [`CampaignError`] and the I/O helpers every part shares.
//! - [`manifest`]: `manifest.json` of every command.
//! - [`engine`]: `run`: chunks, resume, then the aggregation.
//! - [`pipeline`]: the chunks as a bounded pipeline (prepare, integrate, write).
//! - [`chunkfile`]: a finished chunk's files (rows and binary numbers).
//! - [`throughput`]: a whole campaign timed by phase (`bench`'s host and campaign rows).
//! - [`merge`]: `merge`: shard outputs into the whole campaign's.
//! - [`aggregate`]: rows → `plants.csv`, `summary.json`, `histograms/`, `report.html`.
//! - [`rows`]: the aggregation's first stage (rows into `plants.csv`, `plants.parquet` and
//!   column files).
//! - [`parquetfile`]: `plants.parquet` (types, encodings, row groups).
//! - [`ranking`]: the Spearman sensitivities with one column in memory at a time.
//!
//! Inside the module, data flows one way: `engine` and `merge` call `aggregate`, which reads
//! `table` rows; all three report through `error`.

pub mod aggregate;
pub mod analysis;
pub mod chunkfile;
pub mod distributions;
pub mod engine;
pub mod error;
pub mod manifest;
pub mod merge;
pub mod parquetfile;
pub mod pipeline;
pub mod ranking;
pub mod rows;
pub mod saltelli;
pub mod sampling;
pub mod sequential;
pub mod setter;
pub mod shard;
pub mod spec;
pub mod table;
pub mod throughput;
pub mod uncertainty;

pub use distributions::Distribution;
pub use error::CampaignError;
pub use sampling::{Method, Sampler};
pub use spec::{Spec, Threshold};
pub use uncertainty::Param;

use crate::model::params::RunParams;
use crate::scenario::load::{kind, run_params, Scenario};
use crate::scenario::{load_file, overrides, ScenarioError};
use std::path::{Path, PathBuf};
use toml::Value;

/// A loaded, validated campaign.
pub struct Campaign {
    /// The scenario (after overrides).
    pub scenario: Scenario,
    /// Its sampling plan.
    pub plan: CampaignPlan,
    /// SHA-256 of the resolved scenario.
    pub hash: String,
    /// The scenario file's stem, for titles.
    pub name: String,
    /// The scenario path as given.
    pub path: PathBuf,
}

impl Campaign {
    /// Loads and validates a scenario file and its campaign tables.
    pub fn load(path: &Path, sets: &[String]) -> Result<Campaign, CampaignError> {
        let scenario = load_file(path, sets)?;
        Self::from_scenario(scenario, path)
    }

    /// Validates the campaign tables of a loaded scenario.
    pub fn from_scenario(scenario: Scenario, path: &Path) -> Result<Campaign, CampaignError> {
        let plan = CampaignPlan::from_scenario(&scenario)?;
        Ok(Campaign {
            hash: scenario_hash(&scenario.source)?,
            name: file_stem(path).unwrap_or_else(|| "scenario".into()),
            path: path.to_path_buf(),
            scenario,
            plan,
        })
    }

    /// Plant k's sampled values and parameters.
    pub fn plant(&self, k: usize) -> Result<(Vec<f64>, RunParams), CampaignError> {
        Ok(self.plan.plant(&self.scenario, k)?)
    }

    /// The resolved scenario as TOML, as written to `scenario.toml`.
    pub fn scenario_toml(&self) -> Result<String, CampaignError> {
        scenario_text(&self.scenario.source)
    }
}

/// A file's stem (`scenarios/paper-mc.toml` → `paper-mc`).
pub fn file_stem(path: &Path) -> Option<String> {
    path.file_stem().map(|s| s.to_string_lossy().to_string())
}

/// The resolved scenario (a TOML tree after overrides) as text.
pub fn scenario_text(source: &toml::Table) -> Result<String, CampaignError> {
    toml::to_string(source).map_err(error::encode_err("the resolved scenario as TOML"))
}

/// SHA-256 of the resolved scenario (after overrides), hex encoded.
pub fn scenario_hash(source: &toml::Table) -> Result<String, CampaignError> {
    use sha2::{Digest, Sha256};
    let text = scenario_text(source)?;
    Ok(Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// A validated campaign: the randomised parameters, the sampler and the spec.
#[derive(Clone, Debug)]
pub struct CampaignPlan {
    params: Vec<Param>,
    /// Offset of each parameter's first coordinate.
    offsets: Vec<usize>,
    sampler: Sampler,
    method: Method,
    plants: usize,
    seed: u64,
    spec: Spec,
    /// `[uncertainty]` compiled (`None` only if a key had no slot: then every plant takes
    /// the loader's path).
    setters: Option<setter::Setters>,
}

impl CampaignPlan {
    /// Validates `[uncertainty]`, `[sampling]` and `[spec]` of `s`.
    ///
    /// `[sampling]`: `plants` (required, integer > 0; `--plants N` is
    /// `--set sampling.plants=N`), `seed` (integer ≥ 0, default 0), `method`
    /// (`"random"` default, `"lhs"`, `"sobol"`, `"saltelli"`), and for `saltelli` the
    /// base size `base` = N instead of (or agreeing with) `plants` = N·(d + 2).
    pub fn from_scenario(s: &Scenario) -> Result<CampaignPlan, ScenarioError> {
        let (plants, base, seed, method) = parse_sampling(s.sampling.as_ref())?;
        let params = uncertainty::parse(s.uncertainty.as_ref(), &s.run)?;
        let mut offsets = Vec::with_capacity(params.len());
        let mut dims = 0;
        for p in &params {
            offsets.push(dims);
            dims += p.draws();
        }
        let plants = resolve_plants(plants, base, method, dims)?;
        let sampler = Sampler::new(method, seed, plants, dims)
            .map_err(|r| ScenarioError::new("sampling.method", r))?;
        let spec = Spec::parse(s.spec.as_ref())?;
        let setters = setter::Setters::compile(&params, &offsets, &s.run, &s.source);
        Ok(CampaignPlan {
            setters,
            params,
            offsets,
            sampler,
            method,
            plants,
            seed,
            spec,
        })
    }

    /// Number of plants N.
    pub fn plants(&self) -> usize {
        self.plants
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The sampling method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The randomised keys, in the order of `[uncertainty]`.
    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// Number of drawn scalars d (= number of columns).
    pub fn dims(&self) -> usize {
        self.sampler.dims()
    }

    /// The sampled-parameter column names, in order (`actual.mass_1`, …, `simulation.disturbance_scale`).
    pub fn columns(&self) -> Vec<String> {
        self.params
            .iter()
            .flat_map(|p| p.columns.iter().cloned())
            .collect()
    }

    /// Plant k's unit point u ∈ (0, 1)^d.
    ///
    /// # Panics
    /// If k ≥ plants.
    pub fn unit_point(&self, k: usize) -> Vec<f64> {
        self.sampler.point(k)
    }

    /// Plant k's sampled values, one per column, in the keys' units.
    ///
    /// # Panics
    /// If k ≥ plants.
    pub fn sample(&self, k: usize) -> Vec<f64> {
        let u = self.sampler.point(k);
        let mut out = Vec::with_capacity(u.len());
        for (p, &off) in self.params.iter().zip(&self.offsets) {
            for (i, d) in p.dists.iter().enumerate() {
                out.push(d.quantile(u[off + i]));
            }
        }
        out
    }

    /// Writes `values` (one per column, as from [`sample`](Self::sample) or a plants.csv row)
    /// into a copy of `source` (a scenario's TOML tree) and validates the result.
    pub fn apply(&self, source: &toml::Table, values: &[f64]) -> Result<RunParams, ScenarioError> {
        assert_eq!(values.len(), self.dims(), "one value per column");
        let mut tree = source.clone();
        for (p, &off) in self.params.iter().zip(&self.offsets) {
            overrides::apply(&mut tree, &p.path, p.value(&values[off..off + p.draws()]))?;
        }
        run_params(&tree)
    }

    /// Plant k: its sampled values and its validated run parameters. An invalid sampled
    /// plant (e.g. a normal draw below zero, or t_settle drawn past t_end) is an error
    /// naming the key, with the plant in the reason.
    ///
    /// # Panics
    /// If k ≥ plants.
    pub fn plant(&self, s: &Scenario, k: usize) -> Result<(Vec<f64>, RunParams), ScenarioError> {
        let values = self.sample(k);
        if let Some(setters) = &self.setters {
            let mut run = s.run.clone();
            if setters.apply(&mut run, &values) {
                return Ok((values, run));
            }
        }
        let run = self
            .apply(&s.source, &values)
            .map_err(|e| ScenarioError::new(e.key, format!("{} (sampled plant {k})", e.reason)))?;
        Ok((values, run))
    }

    /// The pass/fail thresholds.
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// The base size N of a `saltelli` design (plants / (d + 2)); `None` for other methods.
    pub fn saltelli_base(&self) -> Option<usize> {
        (self.method == Method::Saltelli).then(|| self.plants / saltelli::group(self.dims()))
    }

    /// Plant k's `design` tag and `base` index in a `saltelli` design (`None` for other
    /// methods): `("A", j)`, `("B", j)` or `("AB:<column>", j)`.
    pub fn design(&self, k: usize) -> Option<(String, usize)> {
        (self.method == Method::Saltelli).then(|| {
            let (j, block) = saltelli::locate(k, self.dims());
            let tag = match block {
                saltelli::Block::AB(i) => {
                    let (p, off) = self.column_owner(i);
                    format!("AB:{}", self.params[p].columns[i - off])
                }
                b => saltelli::tag(b, &[]),
            };
            (tag, j)
        })
    }

    /// The parameter that owns scalar column `i`, and the offset of its first column.
    fn column_owner(&self, i: usize) -> (usize, usize) {
        let p = self.offsets.partition_point(|&off| off <= i) - 1;
        (p, self.offsets[p])
    }
}

/// The number of plants from `plants` and, for `saltelli`, `base`.
fn resolve_plants(
    plants: Option<usize>,
    base: Option<usize>,
    method: Method,
    dims: usize,
) -> Result<usize, ScenarioError> {
    const REQUIRED: &str = "required: the number of plants ([sampling] plants = N, or --plants N)";
    if method != Method::Saltelli {
        if base.is_some() {
            return Err(ScenarioError::new(
                "sampling.base",
                "only for method = \"saltelli\" (the base size N of the design)",
            ));
        }
        return plants.ok_or_else(|| ScenarioError::new("sampling.plants", REQUIRED));
    }
    if dims == 0 {
        return Err(ScenarioError::new(
            "sampling.method",
            "saltelli needs sampled parameters ([uncertainty])",
        ));
    }
    let g = saltelli::group(dims);
    match (plants, base) {
        (None, None) => Err(ScenarioError::new(
            "sampling.base",
            format!("required for saltelli: the base size N (the design has N·(d + 2) = N·{g} plants)"),
        )),
        (None, Some(n)) => n
            .checked_mul(g)
            .ok_or_else(|| ScenarioError::new("sampling.base", "too large")),
        (Some(p), None) if p % g == 0 => Ok(p),
        (Some(p), None) => Err(ScenarioError::new(
            "sampling.plants",
            format!(
                "a saltelli design has N·(d + 2) plants, a multiple of {g} here ({} or {}); give the base size with sampling.base = N or `sensitivity --base N`",
                (p / g).max(1) * g,
                (p / g + 1) * g
            ),
        )),
        (Some(p), Some(n)) if Some(p) == n.checked_mul(g) => Ok(p),
        (Some(p), Some(n)) => Err(ScenarioError::new(
            "sampling.plants",
            format!("{p} plants disagree with base = {n} (the design has {n}·{g} plants)"),
        )),
    }
}

type Sampling = (Option<usize>, Option<usize>, u64, Method);

fn parse_sampling(t: Option<&toml::Table>) -> Result<Sampling, ScenarioError> {
    const KEYS: &str = "plants, seed, method, base";
    let get = |k: &str| t.and_then(|t| t.get(k));
    if let Some(t) = t {
        for k in t.keys() {
            if !["plants", "seed", "method", "base"].contains(&k.as_str()) {
                return Err(ScenarioError::new(
                    format!("sampling.{k}"),
                    format!("unknown key (expected one of: {KEYS})"),
                ));
            }
        }
    }
    let integer = |k: &str, v: &Value| -> Result<i64, ScenarioError> {
        match v {
            Value::Integer(i) => Ok(*i),
            // `1e6` is a float in TOML; accept it when it is a whole number.
            Value::Float(f) if f.fract() == 0.0 && f.abs() < 9.0e15 => Ok(*f as i64),
            other => Err(ScenarioError::new(
                format!("sampling.{k}"),
                format!("expected an integer, got {}", kind(other)),
            )),
        }
    };
    let count = |k: &str| -> Result<Option<usize>, ScenarioError> {
        let Some(v) = get(k) else { return Ok(None) };
        let n = integer(k, v)?;
        if n <= 0 {
            return Err(ScenarioError::new(
                format!("sampling.{k}"),
                format!("must be a positive integer (got {n})"),
            ));
        }
        usize::try_from(n)
            .map(Some)
            .map_err(|_| ScenarioError::new(format!("sampling.{k}"), "too large"))
    };
    let plants = count("plants")?;
    let base = count("base")?;
    let seed = match get("seed") {
        None => 0,
        Some(v) => {
            let s = integer("seed", v)?;
            u64::try_from(s).map_err(|_| {
                ScenarioError::new(
                    "sampling.seed",
                    format!("must be a non-negative integer (got {s})"),
                )
            })?
        }
    };
    let method = match get("method") {
        None => Method::Random,
        Some(Value::String(m)) => m
            .parse()
            .map_err(|r: String| ScenarioError::new("sampling.method", r))?,
        Some(other) => {
            return Err(ScenarioError::new(
                "sampling.method",
                format!("expected {}, got {}", Method::EXPECTED, kind(other)),
            ))
        }
    };
    Ok((plants, base, seed, method))
}

#[cfg(test)]
mod tests {
    use super::CampaignPlan;
    use crate::scenario::load::load_str;

    /// The compiled writes give exactly the loader's parameters, and refuse exactly the
    /// plants the loader refuses, over keys of every kind: per-joint and shared draws, a
    /// [nominal] key with and without its [actual] twin in the file, [actual] keys absent
    /// from the file, [simulation] keys that can break t_settle < t_end, a disturbance whose
    /// t_off can precede t_on, and a width-4 controller key.
    #[test]
    fn compiled_writes_equal_the_loader_plant_by_plant() {
        let sets: Vec<String> = [
            r#"uncertainty."nominal.mass"={dist="uniform",rel=0.2}"#,
            r#"uncertainty."nominal.length"={dist="uniform",low=0.3,high=0.5,shared=true}"#,
            r#"uncertainty."nominal.b"={dist="uniform",rel=0.2}"#,
            r#"uncertainty."actual.j"={dist="loguniform",low=0.02,high=0.04,shared=true}"#,
            r#"uncertainty."nominal.j"={dist="uniform",rel=0.3}"#,
            r#"uncertainty."controller.k"={dist="normal",mean=65.0,sd=2.0,shared=true}"#,
            r#"uncertainty."controller.sigma"={dist="uniform",low=0.0,high=0.02}"#,
            r#"uncertainty."simulation.t_settle"={dist="uniform",low=0.0,high=0.06}"#,
            r#"uncertainty."disturbance.1.t_off"={dist="uniform",low=2.0,high=3.0}"#,
            r#"uncertainty."disturbance.0.bias"={dist="truncnormal",mean=5.0,sd=2.0,low=0.0,high=9.0}"#,
            "simulation.t_end=0.05",
            "simulation.t_settle=0.02",
            "sampling.plants=3000",
            r#"sampling.method="random""#,
        ]
        .map(String::from)
        .to_vec();
        let text = include_str!("../../scenarios/paper-mc.toml");
        let s = load_str(text, "paper-mc", &sets).unwrap();
        let plan = CampaignPlan::from_scenario(&s).unwrap();
        let setters = plan.setters.clone().expect("every key compiles");
        let (mut refused, mut accepted) = (0, 0);
        for k in 0..plan.plants() {
            let values = plan.sample(k);
            let mut fast = s.run.clone();
            let fast_ok = setters.apply(&mut fast, &values);
            let slow = plan.apply(&s.source, &values);
            assert_eq!(fast_ok, slow.is_ok(), "plant {k}: {slow:?}");
            match slow {
                Ok(slow) => {
                    assert_eq!(fast, slow, "plant {k}");
                    accepted += 1;
                }
                Err(_) => refused += 1,
            }
            assert_eq!(plan.plant(&s, k).is_ok(), fast_ok, "plant {k}");
        }
        assert!(
            refused > 100 && accepted > 100,
            "{refused} refused, {accepted} accepted"
        );
    }
}
