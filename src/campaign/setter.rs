//! `[uncertainty]` compiled once into direct writes on the typed parameters: plant k's
//! [`RunParams`] are the scenario's with the sampled values written into their slots, then
//! checked numerically (each written entry against its key's sign, and the checks that
//! relate keys: dt, t_settle and the step count against t_end; t_off after t_on). No TOML
//! tree is cloned and no string is built per plant; when a check fails,
//! [`super::CampaignPlan::plant`] runs the loader on the plant's TOML tree for the message
//! (the loader is the reference: both give the same parameters, see the tests).
//!
//! What the loader does with a written key is mirrored exactly: a shared (or scalar) draw is
//! one value for every entry; a `[nominal]` arm or drive key that `[actual]` does not give
//! (and `[uncertainty]` does not randomise) also sets the `[actual]` entries, which equal
//! the nominal ones.

use super::uncertainty::Param;
use crate::model::params::RunParams;
use crate::scenario::load::{disturbance_consistent, simulation_consistent};
use crate::scenario::schema::{self, Slot, Support};

/// One parameter's writes.
#[derive(Clone, Copy)]
struct Write {
    slot: Slot,
    support: Support,
    /// Offset of its first value among the plant's sampled values.
    offset: usize,
    /// Values drawn (1 for a shared or scalar draw).
    draws: usize,
    /// Also write the `[actual]` twin of a `[nominal]` key.
    twin: Option<Slot>,
    /// Which consistency check the written key takes part in.
    check: Check,
}

#[derive(Clone, Copy, PartialEq)]
enum Check {
    None,
    Simulation,
    Disturbance(usize),
}

/// The compiled `[uncertainty]`.
#[derive(Clone)]
pub struct Setters {
    writes: Vec<Write>,
}

impl std::fmt::Debug for Setters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Setters({} keys)", self.writes.len())
    }
}

impl Setters {
    /// Compiles `params` (validated against `run`, the scenario's parameters; `source` is
    /// its TOML tree). `None` if a key path has no slot (never for validated parameters).
    pub fn compile(
        params: &[Param],
        offsets: &[usize],
        run: &RunParams,
        source: &toml::Table,
    ) -> Option<Setters> {
        let randomised = |path: &str| params.iter().any(|p| p.path == path);
        let in_actual = |key: &str| {
            source
                .get("actual")
                .and_then(|a| a.as_table())
                .is_some_and(|t| t.contains_key(key))
        };
        let mut writes = Vec::with_capacity(params.len());
        for (p, &offset) in params.iter().zip(offsets) {
            let (slot, support) = schema::slot(&p.path, run.disturbances.len())?;
            let twin = p.path.strip_prefix("nominal.").and_then(|key| {
                let actual = format!("actual.{key}");
                (!in_actual(key) && !randomised(&actual))
                    .then(|| slot.actual_twin())
                    .flatten()
            });
            let check = match slot {
                Slot::Simulation(_) => Check::Simulation,
                Slot::Disturbance(i, _) => Check::Disturbance(i),
                _ => Check::None,
            };
            writes.push(Write {
                slot,
                support,
                offset,
                draws: p.draws(),
                twin,
                check,
            });
        }
        Some(Setters { writes })
    }

    /// Writes `values` (one per column) into `run` and checks the result: `false` when the
    /// loader would refuse it.
    pub fn apply(&self, run: &mut RunParams, values: &[f64]) -> bool {
        let mut ok = true;
        let (mut sim, mut dist) = (false, false);
        for w in &self.writes {
            let v = &values[w.offset..w.offset + w.draws];
            for slot in std::iter::once(w.slot).chain(w.twin) {
                let e = slot.entries(run);
                if v.len() == 1 {
                    e.fill(v[0]);
                } else {
                    e.copy_from_slice(v);
                }
            }
            ok &= v.iter().all(|x| w.support.admits(*x));
            sim |= w.check == Check::Simulation;
            dist |= matches!(w.check, Check::Disturbance(_));
        }
        if sim {
            ok &= simulation_consistent(&run.simulation);
        }
        if dist {
            for w in &self.writes {
                if let Check::Disturbance(i) = w.check {
                    ok &= disturbance_consistent(&run.disturbances[i]);
                }
            }
        }
        ok
    }
}
