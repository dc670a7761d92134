//! `[uncertainty]`: which scenario keys are randomised and how (campaign.md, Distributions).
//!
//! Each entry is keyed by a key path of the scenario (`"actual.mass"`, `"controller.k"`,
//! `"disturbance.0.bias"`) and is an inline table `{ dist = …, <fields>, shared = bool }`.
//! The scenario schema ([`crate::scenario::schema`]) knows every numeric key, its width (3
//! per joint, 4 for `controller.k`/`sigma`, 1 for scalars) and its admissible sign, so that
//! a distribution that can leave the admissible range is refused at load time, naming the
//! key. Errors are
//! keyed `uncertainty."P"` for the entry and `uncertainty."P".field` for one of its fields,
//! which is also how the key is written in TOML.
//!
//! Base values (for `rel`) are the scenario's resolved values (`Scenario.run`): an `actual`
//! key absent from the file has the nominal value.

use super::distributions::{norm_cdf, Distribution, TruncNormal};
use crate::model::params::RunParams;
use crate::scenario::load::kind;
use crate::scenario::schema::{self, NumericKey, Support};
use crate::scenario::ScenarioError;
use toml::Value;

/// One randomised key.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Its key path, as written in `[uncertainty]`.
    pub path: String,
    /// One draw for all entries.
    pub shared: bool,
    /// Entries of the key.
    pub width: usize,
    /// One distribution per draw (one draw if shared or scalar, else one per entry).
    pub dists: Vec<Distribution>,
    /// One column name per draw: `P` or `P_1` … `P_n`.
    pub columns: Vec<String>,
}

impl Param {
    /// Number of unit coordinates it consumes.
    pub fn draws(&self) -> usize {
        self.dists.len()
    }

    /// The TOML value to write at `path` for the drawn `values` (one per draw): a number
    /// for a scalar or shared draw (a scalar means "the same for every joint"), else an array.
    pub fn value(&self, values: &[f64]) -> Value {
        if values.len() == 1 {
            Value::Float(values[0])
        } else {
            Value::Array(values.iter().map(|v| Value::Float(*v)).collect())
        }
    }
}

/// The key of an entry.
pub fn entry_key(path: &str) -> String {
    format!("uncertainty.\"{path}\"")
}

fn field_key(path: &str, field: &str) -> String {
    format!("uncertainty.\"{path}\".{field}")
}

/// The `[uncertainty]` entries, in the order of the table (toml's `preserve_order`).
pub fn parse(table: Option<&toml::Table>, run: &RunParams) -> Result<Vec<Param>, ScenarioError> {
    table
        .into_iter()
        .flatten()
        .map(|(path, v)| parse_entry(path, v, run))
        .collect()
}

/// The distribution form before `rel` is resolved against its base.
enum Form {
    Uniform {
        low: f64,
        high: f64,
    },
    UniformRel {
        rel: f64,
    },
    Normal {
        mean: f64,
        sd: f64,
    },
    TruncNormal {
        mean: f64,
        sd: f64,
        low: f64,
        high: f64,
    },
    LogNormal {
        mu: f64,
        sigma: f64,
    },
    LogUniform {
        low: f64,
        high: f64,
    },
}

const DISTS: &str = "uniform, normal, truncnormal, lognormal, loguniform";

/// Validates one entry against the scenario schema.
pub fn parse_entry(path: &str, v: &Value, run: &RunParams) -> Result<Param, ScenarioError> {
    let key = entry_key(path);
    let info = schema::lookup(path, run).map_err(|r| ScenarioError::new(&key, r))?;
    let t = v.as_table().ok_or_else(|| {
        ScenarioError::new(
            &key,
            format!(
                "expected a table such as {{ dist = \"uniform\", rel = 0.1 }}, got {}",
                kind(v)
            ),
        )
    })?;
    let entry = Entry::new(path, t)?;
    let shared = match t.get("shared") {
        None => false,
        Some(Value::Boolean(b)) => *b,
        Some(other) => {
            return Err(ScenarioError::new(
                field_key(path, "shared"),
                format!("expected true or false, got {}", kind(other)),
            ))
        }
    };
    let form = entry.form()?;
    check_support(path, &form, info.support)?;
    param(path, &form, &info, shared)
}

/// The fields of one entry, with its distribution's name and the fields that name takes.
struct Entry<'a> {
    path: &'a str,
    t: &'a toml::Table,
    name: &'a str,
    fields: &'static [&'static str],
}

impl<'a> Entry<'a> {
    /// Reads `dist` and refuses fields the distribution does not take.
    fn new(path: &'a str, t: &'a toml::Table) -> Result<Entry<'a>, ScenarioError> {
        let name = match t.get("dist") {
            None => {
                return Err(ScenarioError::new(
                    field_key(path, "dist"),
                    format!("required: the distribution ({DISTS})"),
                ))
            }
            Some(Value::String(s)) => s.as_str(),
            Some(other) => {
                return Err(ScenarioError::new(
                    field_key(path, "dist"),
                    format!("expected a string ({DISTS}), got {}", kind(other)),
                ))
            }
        };
        let fields: &'static [&'static str] = match name {
            "uniform" => &["low", "high", "rel"],
            "normal" => &["mean", "sd"],
            "truncnormal" => &["mean", "sd", "low", "high"],
            "lognormal" => &["mu", "sigma"],
            "loguniform" => &["low", "high"],
            other => {
                return Err(ScenarioError::new(
                    field_key(path, "dist"),
                    format!("unknown distribution `{other}` (expected one of {DISTS})"),
                ))
            }
        };
        for k in t.keys() {
            if k != "dist" && k != "shared" && !fields.contains(&k.as_str()) {
                return Err(ScenarioError::new(
                    field_key(path, k),
                    format!(
                        "unknown field for a {name} distribution (expected {}, and optionally shared)",
                        fields.join(", ")
                    ),
                ));
            }
        }
        Ok(Entry {
            path,
            t,
            name,
            fields,
        })
    }

    /// An optional finite number.
    fn num(&self, f: &str) -> Result<Option<f64>, ScenarioError> {
        let Some(v) = self.t.get(f) else {
            return Ok(None);
        };
        let x = match v {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            other => {
                return Err(ScenarioError::new(
                    field_key(self.path, f),
                    format!("expected a number, got {}", kind(other)),
                ))
            }
        };
        if !x.is_finite() {
            return Err(ScenarioError::new(
                field_key(self.path, f),
                format!("must be finite (got {x})"),
            ));
        }
        Ok(Some(x))
    }

    /// A required finite number.
    fn req(&self, f: &str) -> Result<f64, ScenarioError> {
        self.num(f)?.ok_or_else(|| {
            ScenarioError::new(
                field_key(self.path, f),
                format!(
                    "required for a {} distribution (which takes {})",
                    self.name,
                    self.fields.join(", ")
                ),
            )
        })
    }

    fn ordered(&self, low: f64, high: f64) -> Result<(), ScenarioError> {
        if low < high {
            Ok(())
        } else {
            Err(ScenarioError::new(
                field_key(self.path, "low"),
                format!("low must be below high (low = {low}, high = {high})"),
            ))
        }
    }

    fn positive(&self, f: &str, x: f64) -> Result<(), ScenarioError> {
        if x > 0.0 {
            Ok(())
        } else {
            Err(ScenarioError::new(
                field_key(self.path, f),
                format!("must be positive (got {x})"),
            ))
        }
    }

    /// The distribution's parameters, each checked on its own.
    fn form(&self) -> Result<Form, ScenarioError> {
        Ok(match self.name {
            "uniform" => match (self.num("rel")?, self.num("low")?, self.num("high")?) {
                (Some(rel), None, None) => {
                    if rel < 0.0 {
                        return Err(ScenarioError::new(
                            field_key(self.path, "rel"),
                            format!("rel must be in [0, ∞) (got {rel})"),
                        ));
                    }
                    Form::UniformRel { rel }
                }
                (Some(_), _, _) => {
                    return Err(ScenarioError::new(
                        entry_key(self.path),
                        "give either rel or low and high, not both",
                    ))
                }
                (None, _, _) => {
                    let (low, high) = (self.req("low")?, self.req("high")?);
                    self.ordered(low, high)?;
                    Form::Uniform { low, high }
                }
            },
            "normal" => {
                let (mean, sd) = (self.req("mean")?, self.req("sd")?);
                self.positive("sd", sd)?;
                Form::Normal { mean, sd }
            }
            "truncnormal" => {
                let (mean, sd) = (self.req("mean")?, self.req("sd")?);
                self.positive("sd", sd)?;
                let low = self.num("low")?.unwrap_or(f64::NEG_INFINITY);
                let high = self.num("high")?.unwrap_or(f64::INFINITY);
                self.ordered(low, high)?;
                Form::TruncNormal {
                    mean,
                    sd,
                    low,
                    high,
                }
            }
            "lognormal" => {
                let (mu, sigma) = (self.req("mu")?, self.req("sigma")?);
                self.positive("sigma", sigma)?;
                Form::LogNormal { mu, sigma }
            }
            _ => {
                let (low, high) = (self.req("low")?, self.req("high")?);
                if low <= 0.0 {
                    return Err(ScenarioError::new(
                        field_key(self.path, "low"),
                        format!("a loguniform needs low > 0 (got {low})"),
                    ));
                }
                self.ordered(low, high)?;
                Form::LogUniform { low, high }
            }
        })
    }
}

/// The randomised key: one draw per entry, or one for all when `shared`.
fn param(path: &str, form: &Form, info: &NumericKey, shared: bool) -> Result<Param, ScenarioError> {
    let draws = if shared { 1 } else { info.width };
    let bases: Vec<f64> = if shared {
        if matches!(form, Form::UniformRel { .. })
            && info.values.iter().any(|b| *b != info.values[0])
        {
            return Err(ScenarioError::new(
                field_key(path, "shared"),
                format!(
                    "a shared rel draw needs one base value, but the scenario's entries differ ({:?}): give low and high, or drop shared",
                    info.values
                ),
            ));
        }
        vec![info.values[0]]
    } else {
        info.values.clone()
    };
    let dists = bases
        .into_iter()
        .map(|base| resolve(path, form, base))
        .collect::<Result<Vec<_>, _>>()?;
    let columns = if draws == 1 {
        vec![path.to_string()]
    } else {
        (1..=draws).map(|j| format!("{path}_{j}")).collect()
    };
    Ok(Param {
        path: path.to_string(),
        shared,
        width: info.width,
        dists,
        columns,
    })
}

/// Refuses a distribution that can leave the quantity's admissible range (never clamp).
fn check_support(path: &str, form: &Form, support: Support) -> Result<(), ScenarioError> {
    if support == Support::Any {
        return Ok(());
    }
    let pos = support == Support::Positive;
    let must = support.word();
    let below = |x: f64| if pos { x <= 0.0 } else { x < 0.0 };
    let reach = if pos { "zero or below" } else { "below zero" };
    match *form {
        Form::Uniform { low, .. } if below(low) => Err(ScenarioError::new(
            field_key(path, "low"),
            format!("low = {low} reaches {reach}, but {path} must be {must}"),
        )),
        Form::UniformRel { rel } if (pos && rel >= 1.0) || (!pos && rel > 1.0) => {
            Err(ScenarioError::new(
                field_key(path, "rel"),
                format!(
                    "rel = {rel} reaches {reach} (base·(1 − rel)), but {path} must be {must}: rel must be {} 1",
                    if pos { "below" } else { "at most" }
                ),
            ))
        }
        Form::Normal { mean, sd } if mean < 6.0 * sd => Err(ScenarioError::new(
            entry_key(path),
            format!(
                "a normal with mean {mean} and sd {sd} reaches {reach} with probability {:.1e}, but {path} must be {must}: use truncnormal with low {} 0 (or mean ≥ 6 sd)",
                norm_cdf(-mean / sd),
                if pos { ">" } else { "≥" }
            ),
        )),
        Form::TruncNormal { low, .. } if below(low) => Err(ScenarioError::new(
            field_key(path, "low"),
            if low.is_finite() {
                format!("low = {low} reaches {reach}, but {path} must be {must}")
            } else {
                format!("required: {path} must be {must}, so the truncation needs low {} 0", if pos { ">" } else { "≥" })
            },
        )),
        _ => Ok(()),
    }
}

/// The distribution of one draw whose base value is `base`.
fn resolve(path: &str, form: &Form, base: f64) -> Result<Distribution, ScenarioError> {
    Ok(match *form {
        Form::Uniform { low, high } => Distribution::Uniform { low, high },
        Form::UniformRel { rel } => {
            if base == 0.0 && rel > 0.0 {
                return Err(ScenarioError::new(
                    field_key(path, "rel"),
                    format!("rel needs a non-zero base value, but the scenario's {path} is 0: give low and high"),
                ));
            }
            let (a, b) = (base * (1.0 - rel), base * (1.0 + rel));
            Distribution::Uniform {
                low: a.min(b),
                high: a.max(b),
            }
        }
        Form::Normal { mean, sd } => Distribution::Normal { mean, sd },
        Form::TruncNormal {
            mean,
            sd,
            low,
            high,
        } => Distribution::TruncNormal(
            TruncNormal::new(mean, sd, low, high)
                .map_err(|r| ScenarioError::new(entry_key(path), r))?,
        ),
        Form::LogNormal { mu, sigma } => Distribution::LogNormal { mu, sigma },
        Form::LogUniform { low, high } => Distribution::LogUniform { low, high },
    })
}
