//! `[uncertainty]`: which scenario keys are randomised and how (campaign.md, Distributions).
//!
//! Each entry is keyed by a key path of the scenario (`"actual.mass"`, `"controller.k"`,
//! `"disturbance.0.bias"`) and is an inline table `{ dist = …, <fields>, shared = bool }`.
//! The registry below knows every numeric key, its width (3 per joint, 4 for
//! `controller.k`/`sigma`, 1 for scalars) and its admissible sign, so that a distribution
//! that can leave the admissible range is refused at load time, naming the key. Errors are
//! keyed `uncertainty."P"` for the entry and `uncertainty."P".field` for one of its fields,
//! which is also how the key is written in TOML.
//!
//! Base values (for `rel`) are the scenario's resolved values (`Scenario.run`): an `actual`
//! key absent from the file has the nominal value.

use super::distributions::{norm_cdf, Distribution, TruncNormal};
use crate::model::params::RunParams;
use crate::scenario::load::kind;
use crate::scenario::ScenarioError;
use toml::Value;

/// The admissible sign of a quantity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support {
    /// Strictly positive (mass, length, inertia, L, R, J, B, Km, H, Ke, gains, time steps).
    Positive,
    /// Zero or above (gravity, friction, adaptation gains, leakages, disturbance scale).
    NonNegative,
    /// Any finite value (reference, disturbance shape, ĝ(0)).
    Any,
}

/// What the registry knows of a key path.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyInfo {
    /// Entries of the key (1 for a scalar).
    pub width: usize,
    /// Admissible sign.
    pub support: Support,
    /// The scenario's resolved value of each entry.
    pub base: Vec<f64>,
}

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

const SECTIONS: &str =
    "simulation.*, nominal.*, actual.*, controller.*, reference.*, disturbance.N.*";

/// Looks up a key path in the registry, with the scenario's values as base.
pub fn lookup(path: &str, run: &RunParams) -> Result<KeyInfo, ScenarioError> {
    use Support::*;
    let err = |reason: String| ScenarioError::new(entry_key(path), reason);
    let unknown = |section: &str, keys: &str| {
        err(format!(
            "unknown key path `{path}` ({section} has the numeric keys {keys})"
        ))
    };
    let v3 = |v: &[f64; 3], s: Support| KeyInfo {
        width: 3,
        support: s,
        base: v.to_vec(),
    };
    let v1 = |v: f64, s: Support| KeyInfo {
        width: 1,
        support: s,
        base: vec![v],
    };
    let segs: Vec<&str> = path.split('.').collect();
    match segs.as_slice() {
        ["simulation", f] => {
            let s = &run.simulation;
            Ok(match *f {
                "t_end" => v1(s.t_end, Positive),
                "dt" => v1(s.dt, Positive),
                "t_settle" => v1(s.t_settle, NonNegative),
                "disturbance_scale" => v1(s.disturbance_scale, NonNegative),
                _ => {
                    return Err(unknown(
                        "[simulation]",
                        "t_end, dt, t_settle, disturbance_scale",
                    ))
                }
            })
        }
        [sec @ ("nominal" | "actual"), f] => {
            let (arm, drive) = if *sec == "nominal" {
                (&run.nominal.arm, &run.nominal.drive)
            } else {
                (&run.actual.arm, &run.actual.drive)
            };
            Ok(match *f {
                "mass" => v3(&arm.mass, Positive),
                "length" => v3(&arm.length, Positive),
                "inertia" => v3(&arm.inertia, Positive),
                "gravity" => v1(arm.gravity, NonNegative),
                "friction" => v3(&arm.friction, NonNegative),
                "km" => v3(&drive.km, Positive),
                "j" => v3(&drive.j, Positive),
                "b" => v3(&drive.b, Positive),
                "h" => v3(&drive.h, Positive),
                "r" => v3(&drive.r, Positive),
                "ke" => v3(&drive.ke, Positive),
                "l" if *sec == "actual" => v3(&run.actual.l, Positive),
                _ => {
                    return Err(unknown(
                        &format!("[{sec}]"),
                        if *sec == "actual" {
                            "mass, length, inertia, gravity, friction, km, j, b, h, r, ke, l"
                        } else {
                            "mass, length, inertia, gravity, friction, km, j, b, h, r, ke"
                        },
                    ))
                }
            })
        }
        ["controller", f] => {
            let c = &run.controller;
            Ok(match *f {
                "k" => KeyInfo {
                    width: 4,
                    support: Positive,
                    base: c.k.to_vec(),
                },
                "lambda" => v3(&c.lambda, Positive),
                "gamma1" => v3(&c.gamma[0], NonNegative),
                "gamma2" => v3(&c.gamma[1], NonNegative),
                "gamma3" => v3(&c.gamma[2], NonNegative),
                "gamma4" => v3(&c.gamma[3], NonNegative),
                "sigma" => KeyInfo {
                    width: 4,
                    support: NonNegative,
                    base: c.sigma.to_vec(),
                },
                "tau" => v3(&c.tau, Positive),
                "g_hat0" => v3(&c.g_hat0, Any),
                _ => {
                    return Err(unknown(
                        "[controller]",
                        "k, lambda, gamma1, gamma2, gamma3, gamma4, sigma, tau, g_hat0",
                    ))
                }
            })
        }
        ["reference", f] => {
            let r = &run.reference;
            Ok(match *f {
                "amplitude" => v3(&r.amplitude, Any),
                "omega" => v3(&r.omega, Any),
                "phase" => v3(&r.phase, Any),
                _ => return Err(unknown("[reference]", "amplitude, omega, phase")),
            })
        }
        ["disturbance", idx, f] => {
            let n = run.disturbances.len();
            let i: usize = idx.parse().map_err(|_| {
                err(format!(
                    "unknown key path `{path}`: `{idx}` is not a disturbance index (0 to {})",
                    n.saturating_sub(1)
                ))
            })?;
            let d = run.disturbances.get(i).ok_or_else(|| {
                err(format!(
                    "disturbance {i} does not exist (the scenario has {n} [[disturbance]] table{})",
                    if n == 1 { "" } else { "s" }
                ))
            })?;
            Ok(match *f {
                "t_on" => v1(d.t_on, Any),
                "t_off" => v1(d.t_off, Any),
                "bias" => v3(&d.bias, Any),
                "amplitude" => v3(&d.amplitude, Any),
                "omega" => v3(&d.omega, Any),
                "phase" => v3(&d.phase, Any),
                _ => {
                    return Err(unknown(
                        "[[disturbance]]",
                        "t_on, t_off, bias, amplitude, omega, phase",
                    ))
                }
            })
        }
        _ => Err(err(format!(
            "unknown key path `{path}` (numeric keys are {SECTIONS})"
        ))),
    }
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

/// Validates one entry against the registry.
pub fn parse_entry(path: &str, v: &Value, run: &RunParams) -> Result<Param, ScenarioError> {
    let key = entry_key(path);
    let info = lookup(path, run)?;
    let t = v.as_table().ok_or_else(|| {
        ScenarioError::new(
            &key,
            format!(
                "expected a table such as {{ dist = \"uniform\", rel = 0.1 }}, got {}",
                kind(v)
            ),
        )
    })?;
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
    let fields: &[&str] = match name {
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
    let num = |f: &str| -> Result<Option<f64>, ScenarioError> {
        let Some(v) = t.get(f) else {
            return Ok(None);
        };
        let x = match v {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            other => {
                return Err(ScenarioError::new(
                    field_key(path, f),
                    format!("expected a number, got {}", kind(other)),
                ))
            }
        };
        if !x.is_finite() {
            return Err(ScenarioError::new(
                field_key(path, f),
                format!("must be finite (got {x})"),
            ));
        }
        Ok(Some(x))
    };
    let req = |f: &str| -> Result<f64, ScenarioError> {
        num(f)?.ok_or_else(|| {
            ScenarioError::new(
                field_key(path, f),
                format!(
                    "required for a {name} distribution (which takes {})",
                    fields.join(", ")
                ),
            )
        })
    };
    let ordered = |low: f64, high: f64| -> Result<(), ScenarioError> {
        if low < high {
            Ok(())
        } else {
            Err(ScenarioError::new(
                field_key(path, "low"),
                format!("low must be below high (low = {low}, high = {high})"),
            ))
        }
    };
    let positive = |f: &str, x: f64| -> Result<(), ScenarioError> {
        if x > 0.0 {
            Ok(())
        } else {
            Err(ScenarioError::new(
                field_key(path, f),
                format!("must be positive (got {x})"),
            ))
        }
    };

    let form = match name {
        "uniform" => match (num("rel")?, num("low")?, num("high")?) {
            (Some(rel), None, None) => {
                if rel < 0.0 {
                    return Err(ScenarioError::new(
                        field_key(path, "rel"),
                        format!("rel must be in [0, ∞) (got {rel})"),
                    ));
                }
                Form::UniformRel { rel }
            }
            (Some(_), _, _) => {
                return Err(ScenarioError::new(
                    &key,
                    "give either rel or low and high, not both",
                ))
            }
            (None, _, _) => {
                let (low, high) = (req("low")?, req("high")?);
                ordered(low, high)?;
                Form::Uniform { low, high }
            }
        },
        "normal" => {
            let (mean, sd) = (req("mean")?, req("sd")?);
            positive("sd", sd)?;
            Form::Normal { mean, sd }
        }
        "truncnormal" => {
            let (mean, sd) = (req("mean")?, req("sd")?);
            positive("sd", sd)?;
            let low = num("low")?.unwrap_or(f64::NEG_INFINITY);
            let high = num("high")?.unwrap_or(f64::INFINITY);
            ordered(low, high)?;
            Form::TruncNormal {
                mean,
                sd,
                low,
                high,
            }
        }
        "lognormal" => {
            let (mu, sigma) = (req("mu")?, req("sigma")?);
            positive("sigma", sigma)?;
            Form::LogNormal { mu, sigma }
        }
        _ => {
            let (low, high) = (req("low")?, req("high")?);
            if low <= 0.0 {
                return Err(ScenarioError::new(
                    field_key(path, "low"),
                    format!("a loguniform needs low > 0 (got {low})"),
                ));
            }
            ordered(low, high)?;
            Form::LogUniform { low, high }
        }
    };

    check_support(path, &form, info.support)?;

    // One draw per entry, or one for all.
    let draws = if shared { 1 } else { info.width };
    let bases: Vec<f64> = if shared {
        if matches!(form, Form::UniformRel { .. }) && info.base.iter().any(|b| *b != info.base[0]) {
            return Err(ScenarioError::new(
                field_key(path, "shared"),
                format!(
                    "a shared rel draw needs one base value, but the scenario's entries differ ({:?}): give low and high, or drop shared",
                    info.base
                ),
            ));
        }
        vec![info.base[0]]
    } else {
        info.base.clone()
    };
    let mut dists = Vec::with_capacity(draws);
    for base in bases {
        dists.push(resolve(path, &form, base)?);
    }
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

fn sign_word(s: Support) -> &'static str {
    match s {
        Support::Positive => "positive",
        _ => "non-negative",
    }
}

/// Refuses a distribution that can leave the quantity's admissible range (never clamp).
fn check_support(path: &str, form: &Form, support: Support) -> Result<(), ScenarioError> {
    if support == Support::Any {
        return Ok(());
    }
    let pos = support == Support::Positive;
    let must = sign_word(support);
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
