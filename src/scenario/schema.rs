//! The numeric keys of a scenario, declared once: each key's name, width (1 for a scalar,
//! 3 per joint, 4 for `controller.k` and `sigma`), admissible sign, value when absent, unit,
//! and where its value lives in [`RunParams`]. [`super::load`] reads and checks scenario
//! files with these tables; [`crate::campaign::uncertainty`] randomises exactly these keys,
//! refuses distributions outside their sign, and takes base values through the same getters;
//! the report labels sampled parameters with their units.
//!
//! Key paths are `section.key` (`actual.mass`) and `disturbance.N.key` for the N-th
//! `[[disturbance]]` table. `[actual]` has the keys of `[nominal]` (an absent one equals the
//! nominal value) plus `l`.

use crate::model::params::*;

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

impl Support {
    /// `x` is admissible (and finite).
    pub fn admits(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Support::Positive => x > 0.0,
                Support::NonNegative => x >= 0.0,
                Support::Any => true,
            }
    }

    /// What an admissible value is, in words: `positive`, `non-negative` or `finite`.
    pub fn word(self) -> &'static str {
        match self {
            Support::Positive => "positive",
            Support::NonNegative => "non-negative",
            Support::Any => "finite",
        }
    }
}

/// What a key is when the file does not give it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Missing {
    /// It must be given.
    Required,
    /// It must be given; the reason says why and what it is.
    RequiredBecause(&'static str),
    /// Every entry takes this value.
    Default(f64),
}

/// One numeric key of a table whose values live in a `T`.
pub struct Key<T> {
    /// The key's name in its table (`mass`).
    pub name: &'static str,
    /// Entries: 1 (a scalar), 3 (one per joint) or 4.
    pub width: usize,
    /// Admissible sign.
    pub support: Support,
    /// What it is when absent (in `[nominal]` terms; an absent `[actual]` arm or drive key
    /// equals the nominal value).
    pub missing: Missing,
    /// Unit of its values (empty when dimensionless).
    pub unit: &'static str,
    /// Its entries in a `T`.
    pub get: fn(&T) -> &[f64],
    /// Its entries in a `T`, for writing.
    pub get_mut: fn(&mut T) -> &mut [f64],
}

/// A field of a parameter struct viewed as entries.
trait Entries {
    fn entries(&self) -> &[f64];
    fn entries_mut(&mut self) -> &mut [f64];
}

impl Entries for f64 {
    fn entries(&self) -> &[f64] {
        std::slice::from_ref(self)
    }
    fn entries_mut(&mut self) -> &mut [f64] {
        std::slice::from_mut(self)
    }
}

impl<const N: usize> Entries for [f64; N] {
    fn entries(&self) -> &[f64] {
        self
    }
    fn entries_mut(&mut self) -> &mut [f64] {
        self
    }
}

/// `key!(T, "name", field path, width, Support, Missing, "unit")`.
macro_rules! key {
    ($t:ty, $name:literal, $($field:tt).+ $([$i:literal])?, $width:literal, $support:ident, $missing:expr, $unit:literal) => {
        Key::<$t> {
            name: $name,
            width: $width,
            support: Support::$support,
            missing: $missing,
            unit: $unit,
            get: |v: &$t| v.$($field).+ $([$i])?.entries(),
            get_mut: |v: &mut $t| v.$($field).+ $([$i])?.entries_mut(),
        }
    };
}

use Missing::{Default, Required, RequiredBecause};

/// `[simulation]`.
pub static SIMULATION: [Key<SimParams>; 4] = [
    key!(SimParams, "t_end", t_end, 1, Positive, Required, "s"),
    key!(SimParams, "dt", dt, 1, Positive, Required, "s"),
    key!(
        SimParams,
        "t_settle",
        t_settle,
        1,
        NonNegative,
        Default(0.0),
        "s"
    ),
    key!(
        SimParams,
        "disturbance_scale",
        disturbance_scale,
        1,
        NonNegative,
        Default(1.0),
        ""
    ),
];

/// The arm keys of `[nominal]` and `[actual]`.
pub static ARM: [Key<ArmParams>; 5] = [
    key!(ArmParams, "mass", mass, 3, Positive, Required, "kg"),
    key!(ArmParams, "length", length, 3, Positive, Required, "m"),
    key!(ArmParams, "inertia", inertia, 3, Positive, Required, "kg m²"),
    key!(
        ArmParams,
        "gravity",
        gravity,
        1,
        NonNegative,
        Default(9.81),
        "m/s²"
    ),
    key!(
        ArmParams,
        "friction",
        friction,
        3,
        NonNegative,
        Default(0.0),
        "N m s/rad"
    ),
];

/// The drive keys of `[nominal]` and `[actual]`.
pub static DRIVE: [Key<DriveParams>; 6] = [
    key!(DriveParams, "km", km, 3, Positive, Required, "N m/rad"),
    key!(DriveParams, "j", j, 3, Positive, Required, "kg m²"),
    key!(DriveParams, "b", b, 3, Positive, Required, "N m s/rad"),
    key!(DriveParams, "h", h, 3, Positive, Required, "N m/A"),
    key!(DriveParams, "r", r, 3, Positive, Required, "Ω"),
    key!(DriveParams, "ke", ke, 3, Positive, Required, "V s/rad"),
];

/// The keys only `[actual]` has.
pub static ACTUAL_ONLY: [Key<ActualParams>; 1] = [key!(
    ActualParams,
    "l",
    l,
    3,
    Positive,
    RequiredBecause("required: the motor inductance L̄ (H) has no nominal value"),
    "H"
)];

/// `[controller]`.
pub static CONTROLLER: [Key<ControllerParams>; 9] = [
    key!(ControllerParams, "k", k, 4, Positive, Required, "1/s"),
    key!(
        ControllerParams,
        "lambda",
        lambda,
        3,
        Positive,
        Required,
        "1/s"
    ),
    key!(
        ControllerParams,
        "gamma1",
        gamma[0],
        3,
        NonNegative,
        Required,
        ""
    ),
    key!(
        ControllerParams,
        "gamma2",
        gamma[1],
        3,
        NonNegative,
        Required,
        ""
    ),
    key!(
        ControllerParams,
        "gamma3",
        gamma[2],
        3,
        NonNegative,
        Required,
        ""
    ),
    key!(
        ControllerParams,
        "gamma4",
        gamma[3],
        3,
        NonNegative,
        Required,
        ""
    ),
    key!(
        ControllerParams,
        "sigma",
        sigma,
        4,
        NonNegative,
        Required,
        ""
    ),
    key!(ControllerParams, "tau", tau, 3, Positive, Required, "s"),
    key!(
        ControllerParams,
        "g_hat0",
        g_hat0,
        3,
        Any,
        Default(0.0),
        "H"
    ),
];

/// `[reference]`.
pub static REFERENCE: [Key<ReferenceParams>; 3] = [
    key!(
        ReferenceParams,
        "amplitude",
        amplitude,
        3,
        Any,
        Required,
        "rad"
    ),
    key!(ReferenceParams, "omega", omega, 3, Any, Required, "rad/s"),
    key!(ReferenceParams, "phase", phase, 3, Any, Default(0.0), "rad"),
];

/// Each `[[disturbance]]` table (besides `target`, which is not numeric).
pub static DISTURBANCE: [Key<Disturbance>; 6] = [
    key!(Disturbance, "t_on", t_on, 1, Any, Required, "s"),
    key!(Disturbance, "t_off", t_off, 1, Any, Required, "s"),
    key!(Disturbance, "bias", bias, 3, Any, Default(0.0), "N m or V"),
    key!(
        Disturbance,
        "amplitude",
        amplitude,
        3,
        Any,
        Default(0.0),
        "N m or V"
    ),
    key!(Disturbance, "omega", omega, 3, Any, Default(0.0), "rad/s"),
    key!(Disturbance, "phase", phase, 3, Any, Default(0.0), "rad"),
];

/// What a key path names: the key and where its entries are.
#[derive(Clone, Debug, PartialEq)]
pub struct NumericKey {
    /// Entries (1 for a scalar).
    pub width: usize,
    /// Admissible sign.
    pub support: Support,
    /// Unit of its values.
    pub unit: &'static str,
    /// Its value in the run parameters the path was resolved against.
    pub values: Vec<f64>,
}

/// The names of a table's keys, `, ` separated.
fn names<T>(keys: &[Key<T>]) -> String {
    keys.iter().map(|k| k.name).collect::<Vec<_>>().join(", ")
}

fn numeric<T>(k: &Key<T>, v: &T) -> NumericKey {
    NumericKey {
        width: k.width,
        support: k.support,
        unit: k.unit,
        values: (k.get)(v).to_vec(),
    }
}

fn find<'a, T>(keys: &'a [Key<T>], name: &str) -> Option<&'a Key<T>> {
    keys.iter().find(|k| k.name == name)
}

/// Resolves a key path against `run`: the key and its value. `Err` says why the path names
/// no numeric key (an unknown section or key, listing the known ones, or a disturbance that
/// does not exist).
pub fn lookup(path: &str, run: &RunParams) -> Result<NumericKey, String> {
    let unknown = |section: &str, keys: String| {
        format!("unknown key path `{path}` ({section} has the numeric keys {keys})")
    };
    let segs: Vec<&str> = path.split('.').collect();
    match segs.as_slice() {
        ["simulation", f] => find(&SIMULATION, f)
            .map(|k| numeric(k, &run.simulation))
            .ok_or_else(|| unknown("[simulation]", names(&SIMULATION))),
        [sec @ ("nominal" | "actual"), f] => {
            let (arm, drive) = if *sec == "nominal" {
                (&run.nominal.arm, &run.nominal.drive)
            } else {
                (&run.actual.arm, &run.actual.drive)
            };
            let only = if *sec == "actual" {
                &ACTUAL_ONLY[..]
            } else {
                &[]
            };
            find(&ARM, f)
                .map(|k| numeric(k, arm))
                .or_else(|| find(&DRIVE, f).map(|k| numeric(k, drive)))
                .or_else(|| find(only, f).map(|k| numeric(k, &run.actual)))
                .ok_or_else(|| {
                    let mut keys = format!("{}, {}", names(&ARM), names(&DRIVE));
                    if !only.is_empty() {
                        keys = format!("{keys}, {}", names(only));
                    }
                    unknown(&format!("[{sec}]"), keys)
                })
        }
        ["controller", f] => find(&CONTROLLER, f)
            .map(|k| numeric(k, &run.controller))
            .ok_or_else(|| unknown("[controller]", names(&CONTROLLER))),
        ["reference", f] => find(&REFERENCE, f)
            .map(|k| numeric(k, &run.reference))
            .ok_or_else(|| unknown("[reference]", names(&REFERENCE))),
        ["disturbance", idx, f] => {
            let n = run.disturbances.len();
            let i: usize = idx.parse().map_err(|_| {
                format!(
                    "unknown key path `{path}`: `{idx}` is not a disturbance index (0 to {})",
                    n.saturating_sub(1)
                )
            })?;
            let d = run.disturbances.get(i).ok_or_else(|| {
                format!(
                    "disturbance {i} does not exist (the scenario has {n} [[disturbance]] table{})",
                    if n == 1 { "" } else { "s" }
                )
            })?;
            find(&DISTURBANCE, f)
                .map(|k| numeric(k, d))
                .ok_or_else(|| unknown("[[disturbance]]", names(&DISTURBANCE)))
        }
        _ => Err(format!(
            "unknown key path `{path}` (numeric keys are simulation.*, nominal.*, actual.*, \
             controller.*, reference.*, disturbance.N.*)"
        )),
    }
}

/// Where the entries of a numeric key path live in [`RunParams`], for writing sampled values
/// straight into the typed parameters (`[uncertainty]` compiled once, see
/// `campaign::setter`).
#[derive(Clone, Copy)]
pub enum Slot {
    /// A `[simulation]` key.
    Simulation(fn(&mut SimParams) -> &mut [f64]),
    /// An arm key of `[nominal]` or `[actual]` (`actual`: which).
    Arm(bool, fn(&mut ArmParams) -> &mut [f64]),
    /// A drive key of `[nominal]` or `[actual]` (`actual`: which).
    Drive(bool, fn(&mut DriveParams) -> &mut [f64]),
    /// `actual.l`.
    ActualOnly(fn(&mut ActualParams) -> &mut [f64]),
    /// A `[controller]` key.
    Controller(fn(&mut ControllerParams) -> &mut [f64]),
    /// A `[reference]` key.
    Reference(fn(&mut ReferenceParams) -> &mut [f64]),
    /// A key of the N-th `[[disturbance]]`.
    Disturbance(usize, fn(&mut Disturbance) -> &mut [f64]),
}

impl Slot {
    /// The entries it names in `run`.
    pub fn entries<'a>(&self, run: &'a mut RunParams) -> &'a mut [f64] {
        match *self {
            Slot::Simulation(f) => f(&mut run.simulation),
            Slot::Arm(false, f) => f(&mut run.nominal.arm),
            Slot::Arm(true, f) => f(&mut run.actual.arm),
            Slot::Drive(false, f) => f(&mut run.nominal.drive),
            Slot::Drive(true, f) => f(&mut run.actual.drive),
            Slot::ActualOnly(f) => f(&mut run.actual),
            Slot::Controller(f) => f(&mut run.controller),
            Slot::Reference(f) => f(&mut run.reference),
            Slot::Disturbance(i, f) => f(&mut run.disturbances[i]),
        }
    }

    /// The same key of `[actual]`, for a `[nominal]` arm or drive key (an `[actual]` key
    /// absent from the file equals the nominal one).
    pub fn actual_twin(&self) -> Option<Slot> {
        match *self {
            Slot::Arm(false, f) => Some(Slot::Arm(true, f)),
            Slot::Drive(false, f) => Some(Slot::Drive(true, f)),
            _ => None,
        }
    }
}

/// The slot and admissible sign of a numeric key path (`disturbance.N.*` only for an N below
/// `disturbances`), as [`lookup`] resolves it.
pub fn slot(path: &str, disturbances: usize) -> Option<(Slot, Support)> {
    let segs: Vec<&str> = path.split('.').collect();
    match segs.as_slice() {
        ["simulation", f] => find(&SIMULATION, f).map(|k| (Slot::Simulation(k.get_mut), k.support)),
        [sec @ ("nominal" | "actual"), f] => {
            let actual = *sec == "actual";
            find(&ARM, f)
                .map(|k| (Slot::Arm(actual, k.get_mut), k.support))
                .or_else(|| find(&DRIVE, f).map(|k| (Slot::Drive(actual, k.get_mut), k.support)))
                .or_else(|| {
                    find(&ACTUAL_ONLY, f)
                        .filter(|_| actual)
                        .map(|k| (Slot::ActualOnly(k.get_mut), k.support))
                })
        }
        ["controller", f] => find(&CONTROLLER, f).map(|k| (Slot::Controller(k.get_mut), k.support)),
        ["reference", f] => find(&REFERENCE, f).map(|k| (Slot::Reference(k.get_mut), k.support)),
        ["disturbance", idx, f] => {
            let i: usize = idx.parse().ok().filter(|i| *i < disturbances)?;
            find(&DISTURBANCE, f).map(|k| (Slot::Disturbance(i, k.get_mut), k.support))
        }
        _ => None,
    }
}

/// The unit of a key path (`actual.mass` → `kg`), if it names a numeric key.
pub fn unit_of(path: &str) -> Option<&'static str> {
    let segs: Vec<&str> = path.split('.').collect();
    match segs.as_slice() {
        ["simulation", f] => find(&SIMULATION, f).map(|k| k.unit),
        [sec @ ("nominal" | "actual"), f] => find(&ARM, f)
            .map(|k| k.unit)
            .or_else(|| find(&DRIVE, f).map(|k| k.unit))
            .or_else(|| {
                find(&ACTUAL_ONLY, f)
                    .filter(|_| *sec == "actual")
                    .map(|k| k.unit)
            }),
        ["controller", f] => find(&CONTROLLER, f).map(|k| k.unit),
        ["reference", f] => find(&REFERENCE, f).map(|k| k.unit),
        ["disturbance", idx, f] if idx.parse::<usize>().is_ok() => {
            find(&DISTURBANCE, f).map(|k| k.unit)
        }
        _ => None,
    }
}

/// The unit of a sampled-parameter column: a key path, or a key path with a `_j` entry
/// suffix (`actual.mass_2`); empty when unknown.
pub fn column_unit(column: &str) -> &'static str {
    unit_of(column)
        .or_else(|| {
            let (path, entry) = column.rsplit_once('_')?;
            entry.parse::<usize>().ok()?;
            unit_of(path)
        })
        .unwrap_or("")
}
