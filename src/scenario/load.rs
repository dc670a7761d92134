//! Loading and validating a scenario. Every value is checked before any work starts; an
//! error names the key path and the reason (campaign.md: unknown keys are errors).

use super::error::ScenarioError;
use super::overrides;
use crate::model::params::*;
use std::path::Path;
use toml::Value;

/// A validated scenario: the run parameters plus the campaign tables, which the campaign
/// module validates in turn.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The single-plant parameters (the scenario's actual values).
    pub run: RunParams,
    /// `[uncertainty]`, if present.
    pub uncertainty: Option<toml::Table>,
    /// `[sampling]`, if present.
    pub sampling: Option<toml::Table>,
    /// `[spec]`, if present.
    pub spec: Option<toml::Table>,
    /// The TOML tree after overrides: what was validated, and the base for sampled plants.
    pub source: toml::Table,
}

const SECTIONS: &[&str] = &[
    "simulation",
    "nominal",
    "actual",
    "controller",
    "reference",
    "disturbance",
    "uncertainty",
    "sampling",
    "spec",
];

/// Reads, overrides (`key=value` strings as given to `--set`) and validates a scenario file.
pub fn load_file(path: &Path, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::new(path.display().to_string(), format!("cannot read: {e}")))?;
    load_str(&text, &path.display().to_string(), sets)
}

/// As [`load_file`], from text; `origin` names the source in syntax errors.
pub fn load_str(text: &str, origin: &str, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let mut root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        ScenarioError::new(origin, format!("malformed TOML: {}", e.message()))
    })?;
    for s in sets {
        let (k, v) = overrides::parse_set(s)?;
        overrides::apply(&mut root, &k, v)?;
    }
    from_table(root)
}

/// Validates a TOML tree.
pub fn from_table(root: toml::Table) -> Result<Scenario, ScenarioError> {
    for k in root.keys() {
        if !SECTIONS.contains(&k.as_str()) {
            return Err(ScenarioError::new(
                k.clone(),
                format!("unknown section (expected one of: {})", SECTIONS.join(", ")),
            ));
        }
    }
    let run = run_params(&root)?;
    let table = |name: &str| -> Result<Option<toml::Table>, ScenarioError> {
        match root.get(name) {
            None => Ok(None),
            Some(Value::Table(t)) => Ok(Some(t.clone())),
            Some(v) => Err(ScenarioError::new(
                name,
                format!("expected a table, got {}", kind(v)),
            )),
        }
    };
    Ok(Scenario {
        run,
        uncertainty: table("uncertainty")?,
        sampling: table("sampling")?,
        spec: table("spec")?,
        source: root,
    })
}

/// Parses and validates only the run parameters of a tree (used per sampled plant).
pub fn run_params(root: &toml::Table) -> Result<RunParams, ScenarioError> {
    let mut sim = Section::get(root, "simulation")?;
    let simulation = SimParams {
        t_end: sim.req_num("t_end")?,
        dt: sim.req_num("dt")?,
        t_settle: sim.num("t_settle")?.unwrap_or(0.0),
        disturbance_scale: sim.num("disturbance_scale")?.unwrap_or(1.0),
    };
    sim.finish()?;
    positive("simulation.t_end", &[simulation.t_end])?;
    positive("simulation.dt", &[simulation.dt])?;
    non_negative("simulation.t_settle", &[simulation.t_settle])?;
    non_negative(
        "simulation.disturbance_scale",
        &[simulation.disturbance_scale],
    )?;
    if simulation.dt > simulation.t_end {
        return Err(ScenarioError::new(
            "simulation.dt",
            format!(
                "must not exceed t_end ({} s > {} s)",
                simulation.dt, simulation.t_end
            ),
        ));
    }
    if simulation.t_settle >= simulation.t_end {
        return Err(ScenarioError::new(
            "simulation.t_settle",
            format!(
                "must be below t_end ({} s ≥ {} s): the ultimate window would be empty",
                simulation.t_settle, simulation.t_end
            ),
        ));
    }
    if simulation.n_steps() > (1 << 24) {
        return Err(ScenarioError::new(
            "simulation.dt",
            format!("{} steps exceed the limit of 2^24", simulation.n_steps()),
        ));
    }

    let mut nom = Section::get(root, "nominal")?;
    let nominal = NominalParams {
        arm: ArmParams {
            mass: nom.req_vec("mass")?,
            length: nom.req_vec("length")?,
            inertia: nom.req_vec("inertia")?,
            gravity: nom.num("gravity")?.unwrap_or(9.81),
            friction: nom.vec("friction")?.unwrap_or([0.0; 3]),
        },
        drive: DriveParams {
            km: nom.req_vec("km")?,
            j: nom.req_vec("j")?,
            b: nom.req_vec("b")?,
            h: nom.req_vec("h")?,
            r: nom.req_vec("r")?,
            ke: nom.req_vec("ke")?,
        },
    };
    nom.finish()?;
    check_arm("nominal", &nominal.arm)?;
    check_drive("nominal", &nominal.drive)?;

    let mut act = Section::get(root, "actual")?;
    let (na, nd) = (&nominal.arm, &nominal.drive);
    let actual = ActualParams {
        arm: ArmParams {
            mass: act.vec("mass")?.unwrap_or(na.mass),
            length: act.vec("length")?.unwrap_or(na.length),
            inertia: act.vec("inertia")?.unwrap_or(na.inertia),
            gravity: act.num("gravity")?.unwrap_or(na.gravity),
            friction: act.vec("friction")?.unwrap_or(na.friction),
        },
        drive: DriveParams {
            km: act.vec("km")?.unwrap_or(nd.km),
            j: act.vec("j")?.unwrap_or(nd.j),
            b: act.vec("b")?.unwrap_or(nd.b),
            h: act.vec("h")?.unwrap_or(nd.h),
            r: act.vec("r")?.unwrap_or(nd.r),
            ke: act.vec("ke")?.unwrap_or(nd.ke),
        },
        l: act.vec("l")?.ok_or_else(|| {
            ScenarioError::new(
                "actual.l",
                "required: the motor inductance L̄ (H) has no nominal value",
            )
        })?,
    };
    act.finish()?;
    check_arm("actual", &actual.arm)?;
    check_drive("actual", &actual.drive)?;
    positive("actual.l", &actual.l)?;

    let mut c = Section::get(root, "controller")?;
    let controller = ControllerParams {
        k: c.req_vec::<4>("k")?,
        lambda: c.req_vec("lambda")?,
        gamma: [
            c.req_vec("gamma1")?,
            c.req_vec("gamma2")?,
            c.req_vec("gamma3")?,
            c.req_vec("gamma4")?,
        ],
        sigma: c.req_vec::<4>("sigma")?,
        tau: c.req_vec::<3>("tau")?,
        g_hat0: c.vec("g_hat0")?.unwrap_or([0.0; 3]),
    };
    c.finish()?;
    positive("controller.k", &controller.k)?;
    positive("controller.lambda", &controller.lambda)?;
    for (n, g) in controller.gamma.iter().enumerate() {
        non_negative(&format!("controller.gamma{}", n + 1), g)?;
    }
    non_negative("controller.sigma", &controller.sigma)?;
    positive("controller.tau", &controller.tau)?;
    finite("controller.g_hat0", &controller.g_hat0)?;

    let mut r = Section::get(root, "reference")?;
    let reference = ReferenceParams {
        amplitude: r.req_vec("amplitude")?,
        omega: r.req_vec("omega")?,
        phase: r.vec("phase")?.unwrap_or([0.0; 3]),
    };
    r.finish()?;
    finite("reference.amplitude", &reference.amplitude)?;
    finite("reference.omega", &reference.omega)?;
    finite("reference.phase", &reference.phase)?;

    let mut disturbances = Vec::new();
    match root.get("disturbance") {
        None => {}
        Some(Value::Array(items)) => {
            for (k, item) in items.iter().enumerate() {
                let path = format!("disturbance.{k}");
                let t = item.as_table().ok_or_else(|| {
                    ScenarioError::new(&path, format!("expected a table, got {}", kind(item)))
                })?;
                let mut d = Section::new(path.clone(), Some(t));
                let dist = Disturbance {
                    t_on: d.req_num("t_on")?,
                    t_off: d.req_num("t_off")?,
                    bias: d.vec("bias")?.unwrap_or([0.0; 3]),
                    amplitude: d.vec("amplitude")?.unwrap_or([0.0; 3]),
                    omega: d.vec("omega")?.unwrap_or([0.0; 3]),
                    phase: d.vec("phase")?.unwrap_or([0.0; 3]),
                    target: d.targets("target")?,
                };
                d.finish()?;
                finite(&format!("{path}.t_on"), &[dist.t_on])?;
                finite(&format!("{path}.t_off"), &[dist.t_off])?;
                if dist.t_off <= dist.t_on {
                    return Err(ScenarioError::new(
                        format!("{path}.t_off"),
                        format!("must be after t_on ({} s ≤ {} s)", dist.t_off, dist.t_on),
                    ));
                }
                for (key, v) in [
                    ("bias", &dist.bias),
                    ("amplitude", &dist.amplitude),
                    ("omega", &dist.omega),
                    ("phase", &dist.phase),
                ] {
                    finite(&format!("{path}.{key}"), v)?;
                }
                disturbances.push(dist);
            }
        }
        Some(v) => {
            return Err(ScenarioError::new(
                "disturbance",
                format!(
                    "expected an array of tables ([[disturbance]]), got {}",
                    kind(v)
                ),
            ))
        }
    }

    Ok(RunParams {
        simulation,
        nominal,
        actual,
        controller,
        reference,
        disturbances,
    })
}

fn check_arm(sec: &str, a: &ArmParams) -> Result<(), ScenarioError> {
    positive(&format!("{sec}.mass"), &a.mass)?;
    positive(&format!("{sec}.length"), &a.length)?;
    positive(&format!("{sec}.inertia"), &a.inertia)?;
    non_negative(&format!("{sec}.gravity"), &[a.gravity])?;
    non_negative(&format!("{sec}.friction"), &a.friction)
}

fn check_drive(sec: &str, d: &DriveParams) -> Result<(), ScenarioError> {
    for (k, v) in [
        ("km", &d.km),
        ("j", &d.j),
        ("b", &d.b),
        ("h", &d.h),
        ("r", &d.r),
        ("ke", &d.ke),
    ] {
        positive(&format!("{sec}.{k}"), v)?;
    }
    Ok(())
}

fn describe(v: &[f64]) -> String {
    if v.len() == 1 {
        format!("{}", v[0])
    } else {
        format!("{v:?}")
    }
}

fn positive(key: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be positive (got {})", describe(v)),
        ))
    }
}

fn non_negative(key: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be non-negative (got {})", describe(v)),
        ))
    }
}

fn finite(key: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be finite (got {})", describe(v)),
        ))
    }
}

/// The TOML type name of a value, for messages.
pub fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a datetime",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// A number from a TOML value (integers are accepted where floats are expected).
pub fn as_number(key: &str, v: &Value) -> Result<f64, ScenarioError> {
    match v {
        Value::Float(f) => Ok(*f),
        Value::Integer(i) => Ok(*i as f64),
        other => Err(ScenarioError::new(
            key,
            format!("expected a number, got {}", kind(other)),
        )),
    }
}

/// One table of the scenario, read key by key; [`Section::finish`] rejects what was not read.
pub struct Section<'a> {
    path: String,
    table: Option<&'a toml::Table>,
    read: Vec<&'static str>,
}

impl<'a> Section<'a> {
    fn new(path: String, table: Option<&'a toml::Table>) -> Self {
        Self {
            path,
            table,
            read: Vec::new(),
        }
    }

    /// The top-level table `name` (absent is allowed; required keys then fail).
    pub fn get(root: &'a toml::Table, name: &str) -> Result<Self, ScenarioError> {
        match root.get(name) {
            None => Ok(Self::new(name.to_string(), None)),
            Some(Value::Table(t)) => Ok(Self::new(name.to_string(), Some(t))),
            Some(v) => Err(ScenarioError::new(
                name,
                format!("expected a table, got {}", kind(v)),
            )),
        }
    }

    fn key(&self, k: &str) -> String {
        format!("{}.{k}", self.path)
    }

    fn raw(&mut self, k: &'static str) -> Option<&'a Value> {
        self.read.push(k);
        self.table.and_then(|t| t.get(k))
    }

    /// An optional number.
    pub fn num(&mut self, k: &'static str) -> Result<Option<f64>, ScenarioError> {
        let key = self.key(k);
        self.raw(k).map(|v| as_number(&key, v)).transpose()
    }

    /// A required number.
    pub fn req_num(&mut self, k: &'static str) -> Result<f64, ScenarioError> {
        self.num(k)?
            .ok_or_else(|| ScenarioError::new(self.key(k), "required key is missing"))
    }

    /// An optional vector of N numbers; a scalar means "the same for every entry".
    pub fn vec<const N: usize>(
        &mut self,
        k: &'static str,
    ) -> Result<Option<[f64; N]>, ScenarioError> {
        let key = self.key(k);
        let Some(v) = self.raw(k) else {
            return Ok(None);
        };
        match v {
            Value::Array(a) => {
                if a.len() != N {
                    return Err(ScenarioError::new(
                        key,
                        format!("expected {N} values (or one scalar), got {}", a.len()),
                    ));
                }
                let mut out = [0.0; N];
                for (i, x) in a.iter().enumerate() {
                    out[i] = as_number(&format!("{key}[{i}]"), x)?;
                }
                Ok(Some(out))
            }
            other => Ok(Some([as_number(&key, other)?; N])),
        }
    }

    /// A required vector of N numbers.
    pub fn req_vec<const N: usize>(&mut self, k: &'static str) -> Result<[f64; N], ScenarioError> {
        self.vec(k)?
            .ok_or_else(|| ScenarioError::new(self.key(k), "required key is missing"))
    }

    /// `target`: "all", or any of "r", "a", "e" (a string or an array of strings).
    fn targets(&mut self, k: &'static str) -> Result<Targets, ScenarioError> {
        let key = self.key(k);
        let names: Vec<String> = match self.raw(k) {
            None => {
                return Ok(Targets {
                    r: true,
                    a: true,
                    e: true,
                })
            }
            Some(Value::String(s)) => vec![s.clone()],
            Some(Value::Array(a)) => a
                .iter()
                .map(|v| {
                    v.as_str().map(str::to_string).ok_or_else(|| {
                        ScenarioError::new(&key, format!("expected strings, got {}", kind(v)))
                    })
                })
                .collect::<Result<_, _>>()?,
            Some(v) => {
                return Err(ScenarioError::new(
                    key,
                    format!(
                        "expected \"all\" or a list of \"r\", \"a\", \"e\", got {}",
                        kind(v)
                    ),
                ))
            }
        };
        let mut t = Targets {
            r: false,
            a: false,
            e: false,
        };
        for n in names {
            match n.as_str() {
                "all" => {
                    t = Targets {
                        r: true,
                        a: true,
                        e: true,
                    }
                }
                "r" => t.r = true,
                "a" => t.a = true,
                "e" => t.e = true,
                other => {
                    return Err(ScenarioError::new(
                        key,
                        format!(
                            "unknown target `{other}` (expected \"all\", \"r\", \"a\" or \"e\")"
                        ),
                    ))
                }
            }
        }
        Ok(t)
    }

    /// Rejects keys that were not read.
    pub fn finish(self) -> Result<(), ScenarioError> {
        if let Some(t) = self.table {
            for k in t.keys() {
                if !self.read.contains(&k.as_str()) {
                    return Err(ScenarioError::new(
                        self.key(k),
                        format!("unknown key (expected one of: {})", self.read.join(", ")),
                    ));
                }
            }
        }
        Ok(())
    }
}
