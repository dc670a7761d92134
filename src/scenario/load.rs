//! Loading and validating a scenario. Every value is checked before any work starts; an
//! error names the key path and the reason (campaign.md: unknown keys are errors).

use super::error::ScenarioError;
use super::overrides;
use super::schema::{self, Key, Missing, Support};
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
///
/// Each table is read key by key in the order of its [`schema`] declaration (unknown keys
/// are then refused), and its values are checked against their admissible signs in the
/// same order, before the checks that relate keys to one another.
pub fn run_params(root: &toml::Table) -> Result<RunParams, ScenarioError> {
    let simulation = simulation(root)?;
    let nominal = nominal(root)?;
    let actual = actual(root, &nominal)?;
    let controller = controller(root)?;
    let reference = reference(root)?;
    let disturbances = disturbances(root)?;
    Ok(RunParams {
        simulation,
        nominal,
        actual,
        controller,
        reference,
        disturbances,
    })
}

/// Reads `keys` of `sec` into `into`. An absent key is an error or takes its default, as the
/// schema says, unless `keep_absent` (`[actual]`: an absent key keeps the nominal value).
fn read_keys<T>(
    sec: &mut Section,
    keys: &[Key<T>],
    into: &mut T,
    keep_absent: bool,
) -> Result<(), ScenarioError> {
    for k in keys {
        let given = if k.width == 1 {
            sec.num(k.name)?.map(|x| vec![x])
        } else {
            sec.vec(k.name, k.width)?
        };
        let entries = (k.get_mut)(into);
        match (given, k.missing) {
            (Some(v), _) => entries.copy_from_slice(&v),
            (None, _) if keep_absent => {}
            (None, Missing::Default(x)) => entries.fill(x),
            (None, Missing::Required) => {
                return Err(ScenarioError::new(
                    sec.key(k.name),
                    "required key is missing",
                ))
            }
            (None, Missing::RequiredBecause(why)) => {
                return Err(ScenarioError::new(sec.key(k.name), why))
            }
        }
    }
    Ok(())
}

/// Checks every value of `keys` in `v` against its admissible sign; keys are `path.name`.
fn check_keys<T>(path: &str, keys: &[Key<T>], v: &T) -> Result<(), ScenarioError> {
    for k in keys {
        check(&format!("{path}.{}", k.name), k.support, (k.get)(v))?;
    }
    Ok(())
}

fn simulation(root: &toml::Table) -> Result<SimParams, ScenarioError> {
    let mut sec = Section::get(root, "simulation")?;
    let mut s = SimParams {
        t_end: 0.0,
        dt: 0.0,
        t_settle: 0.0,
        disturbance_scale: 0.0,
    };
    read_keys(&mut sec, &schema::SIMULATION, &mut s, false)?;
    sec.finish()?;
    check_keys("simulation", &schema::SIMULATION, &s)?;
    if s.dt > s.t_end {
        return Err(ScenarioError::new(
            "simulation.dt",
            format!("must not exceed t_end ({} s > {} s)", s.dt, s.t_end),
        ));
    }
    if s.t_settle >= s.t_end {
        return Err(ScenarioError::new(
            "simulation.t_settle",
            format!(
                "must be below t_end ({} s ≥ {} s): the ultimate window would be empty",
                s.t_settle, s.t_end
            ),
        ));
    }
    if s.n_steps() > (1 << 24) {
        // t_end/dt itself: n_steps saturates for a tiny dt.
        return Err(ScenarioError::new(
            "simulation.dt",
            format!(
                "t_end/dt = {:.3e} steps exceed the limit of 2^24 = 16777216",
                s.t_end / s.dt
            ),
        ));
    }
    Ok(s)
}

/// The checks of [`simulation`] that relate its keys, as a predicate (for values written
/// straight into the parameters; the loader gives the message when it fails).
pub fn simulation_consistent(s: &SimParams) -> bool {
    s.dt <= s.t_end && s.t_settle < s.t_end && s.n_steps() <= (1 << 24)
}

/// The check of [`disturbances`] that relates a disturbance's keys, as a predicate.
pub fn disturbance_consistent(d: &Disturbance) -> bool {
    d.t_off > d.t_on
}

fn nominal(root: &toml::Table) -> Result<NominalParams, ScenarioError> {
    let mut sec = Section::get(root, "nominal")?;
    let mut n = NominalParams {
        arm: ArmParams {
            mass: [0.0; 3],
            length: [0.0; 3],
            inertia: [0.0; 3],
            gravity: 0.0,
            friction: [0.0; 3],
        },
        drive: DriveParams {
            km: [0.0; 3],
            j: [0.0; 3],
            b: [0.0; 3],
            h: [0.0; 3],
            r: [0.0; 3],
            ke: [0.0; 3],
        },
    };
    read_keys(&mut sec, &schema::ARM, &mut n.arm, false)?;
    read_keys(&mut sec, &schema::DRIVE, &mut n.drive, false)?;
    sec.finish()?;
    check_keys("nominal", &schema::ARM, &n.arm)?;
    check_keys("nominal", &schema::DRIVE, &n.drive)?;
    Ok(n)
}

fn actual(root: &toml::Table, nominal: &NominalParams) -> Result<ActualParams, ScenarioError> {
    let mut sec = Section::get(root, "actual")?;
    let mut a = ActualParams {
        arm: nominal.arm.clone(),
        drive: nominal.drive.clone(),
        l: [0.0; 3],
    };
    read_keys(&mut sec, &schema::ARM, &mut a.arm, true)?;
    read_keys(&mut sec, &schema::DRIVE, &mut a.drive, true)?;
    read_keys(&mut sec, &schema::ACTUAL_ONLY, &mut a, false)?;
    sec.finish()?;
    check_keys("actual", &schema::ARM, &a.arm)?;
    check_keys("actual", &schema::DRIVE, &a.drive)?;
    check_keys("actual", &schema::ACTUAL_ONLY, &a)?;
    Ok(a)
}

fn controller(root: &toml::Table) -> Result<ControllerParams, ScenarioError> {
    let mut sec = Section::get(root, "controller")?;
    let mut c = ControllerParams {
        k: [0.0; 4],
        lambda: [0.0; 3],
        gamma: [[0.0; 3]; 4],
        sigma: [0.0; 4],
        tau: [0.0; 3],
        g_hat0: [0.0; 3],
    };
    read_keys(&mut sec, &schema::CONTROLLER, &mut c, false)?;
    sec.finish()?;
    check_keys("controller", &schema::CONTROLLER, &c)?;
    Ok(c)
}

fn reference(root: &toml::Table) -> Result<ReferenceParams, ScenarioError> {
    let mut sec = Section::get(root, "reference")?;
    let mut r = ReferenceParams {
        amplitude: [0.0; 3],
        omega: [0.0; 3],
        phase: [0.0; 3],
    };
    read_keys(&mut sec, &schema::REFERENCE, &mut r, false)?;
    sec.finish()?;
    check_keys("reference", &schema::REFERENCE, &r)?;
    Ok(r)
}

fn disturbances(root: &toml::Table) -> Result<Vec<Disturbance>, ScenarioError> {
    let items = match root.get("disturbance") {
        None => return Ok(Vec::new()),
        Some(Value::Array(items)) => items,
        Some(v) => {
            return Err(ScenarioError::new(
                "disturbance",
                format!(
                    "expected an array of tables ([[disturbance]]), got {}",
                    kind(v)
                ),
            ))
        }
    };
    let mut out = Vec::with_capacity(items.len());
    for (k, item) in items.iter().enumerate() {
        let path = format!("disturbance.{k}");
        let t = item.as_table().ok_or_else(|| {
            ScenarioError::new(&path, format!("expected a table, got {}", kind(item)))
        })?;
        let mut sec = Section::new(path.clone(), Some(t));
        let mut d = Disturbance {
            t_on: 0.0,
            t_off: 0.0,
            bias: [0.0; 3],
            amplitude: [0.0; 3],
            omega: [0.0; 3],
            phase: [0.0; 3],
            target: ALL_TARGETS,
        };
        read_keys(&mut sec, &schema::DISTURBANCE, &mut d, false)?;
        d.target = sec.targets("target")?;
        sec.finish()?;
        check_keys(&path, &schema::DISTURBANCE, &d)?;
        if d.t_off <= d.t_on {
            return Err(ScenarioError::new(
                format!("{path}.t_off"),
                format!("must be after t_on ({} s ≤ {} s)", d.t_off, d.t_on),
            ));
        }
        out.push(d);
    }
    Ok(out)
}

/// A disturbance applied to T_r, T_a and T_e alike.
const ALL_TARGETS: Targets = Targets {
    r: true,
    a: true,
    e: true,
};

fn describe(v: &[f64]) -> String {
    if v.len() == 1 {
        format!("{}", v[0])
    } else {
        format!("{v:?}")
    }
}

/// Checks that every entry of `v` is admissible under `support`.
fn check(key: &str, support: Support, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| support.admits(*x)) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be {} (got {})", support.word(), describe(v)),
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

    /// The path of key `k` of this table.
    pub fn key(&self, k: &str) -> String {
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

    /// An optional vector of `n` numbers; a scalar means "the same for every entry".
    pub fn vec(&mut self, k: &'static str, n: usize) -> Result<Option<Vec<f64>>, ScenarioError> {
        let key = self.key(k);
        let Some(v) = self.raw(k) else {
            return Ok(None);
        };
        match v {
            Value::Array(a) => {
                if a.len() != n {
                    return Err(ScenarioError::new(
                        key,
                        format!("expected {n} values (or one scalar), got {}", a.len()),
                    ));
                }
                a.iter()
                    .enumerate()
                    .map(|(i, x)| as_number(&format!("{key}[{i}]"), x))
                    .collect::<Result<_, _>>()
                    .map(Some)
            }
            other => Ok(Some(vec![as_number(&key, other)?; n])),
        }
    }

    /// `target`: "all", or any of "r", "a", "e" (a string or an array of strings).
    fn targets(&mut self, k: &'static str) -> Result<Targets, ScenarioError> {
        let key = self.key(k);
        let names: Vec<String> = match self.raw(k) {
            None => return Ok(ALL_TARGETS),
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
                "all" => t = ALL_TARGETS,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::schema::*;

    fn widths_match<T>(keys: &[Key<T>], v: &mut T) {
        for k in keys {
            assert_eq!((k.get)(v).len(), k.width, "{}", k.name);
            assert_eq!((k.get_mut)(v).len(), k.width, "{}", k.name);
        }
    }

    #[test]
    fn schema_widths_are_the_fields_widths() {
        let paper = include_str!("../../scenarios/paper.toml");
        let mut run = load_str(paper, "paper", &[]).unwrap().run;
        widths_match(&SIMULATION, &mut run.simulation);
        widths_match(&ARM, &mut run.nominal.arm);
        widths_match(&DRIVE, &mut run.nominal.drive);
        widths_match(&ACTUAL_ONLY, &mut run.actual);
        widths_match(&CONTROLLER, &mut run.controller);
        widths_match(&REFERENCE, &mut run.reference);
        widths_match(&DISTURBANCE, &mut run.disturbances[0]);
        let m = lookup("actual.mass", &run).unwrap();
        assert_eq!((m.width, m.values), (3, run.actual.arm.mass.to_vec()));
        assert!(lookup("nominal.l", &run).unwrap_err().contains("[nominal]"));
        assert_eq!(column_unit("actual.mass_2"), "kg");
        assert_eq!(column_unit("disturbance.0.bias"), "N m or V");
        assert_eq!(column_unit("controller.gamma1"), "");
        assert_eq!(column_unit("simulation.disturbance_scale"), "");
        assert_eq!(column_unit("controller.tau_3"), "s");
    }
}
