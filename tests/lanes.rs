//! The lane path against the scalar reference path, plant by plant, for every lane width and
//! instruction set this processor has: every metric and the final state within [`REL`]
//! relative (the lane arithmetic fuses multiply-adds, `Real::madd`, and regroups the
//! adaptation laws; the `f64` reference does neither; a diverging plant's within
//! [`REL_DIVERGED`]),
//! `diverged`, `t_diverged` and the step count
//! identical; and bit-identical to one plant alone in the lanes' arithmetic
//! (`simulate_lane_arithmetic`, what `replay` of a lane-path campaign runs), so that a
//! plant's bits depend neither on its lane, pack or width nor on the path that replays it.

mod common;
use common::{campaign_plants, run_bits, scenario};
use edfj_mc::model::params::RunParams;
use edfj_mc::sim::lanes::{simulate_lane_arithmetic, simulate_lanes, Isa, LaneConfig, Precision};
use edfj_mc::sim::run::{simulate, RunOutput};
use std::path::Path;

/// Every configuration this processor can run.
fn configs() -> Vec<LaneConfig> {
    let mut v = Vec::new();
    for lanes in [4, 8] {
        for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
            if let Some(c) = LaneConfig::with_isa(lanes, isa) {
                v.push(c);
            }
        }
    }
    v
}

/// Largest relative difference allowed between the lane and the scalar path, on every
/// metric and every entry of the final state of a plant that does not diverge (the issue's
/// acceptance bound; its scenarios, the paper's, the adaptive one and the randomised
/// campaign plants, have no diverging plant).
const REL: f64 = 1e-9;
/// The same for a plant that diverges: its metrics and final state come from a trajectory
/// that grows without bound up to the step where the divergence test fails, which amplifies
/// the different roundings of the two paths (the lanes fuse multiply-adds). `diverged`,
/// `t_diverged` and the step count stay equal.
const REL_DIVERGED: f64 = 1e-6;
/// Absolute floor of the comparison, for values that are zero up to rounding (adapted
/// weights that stay near 0).
const ABS: f64 = 1e-15;

/// How many of [`values`] are metrics (six per-joint metrics × 3 joints).
const N_METRICS: usize = 18;

/// The reported numbers, named: metrics, then the final state.
fn values(o: &RunOutput) -> Vec<(String, f64)> {
    let m = &o.metrics;
    let mut v = Vec::new();
    for (name, a) in [
        ("e_max", m.e_max),
        ("e_ult", m.e_ult),
        ("e_rms", m.e_rms),
        ("u_max", m.u_max),
        ("i_max", m.i_max),
        ("g_hat_end", m.g_hat_end),
    ] {
        v.extend(
            a.iter()
                .enumerate()
                .map(|(i, x)| (format!("{name}[{i}]"), *x)),
        );
    }
    v.extend(
        o.final_state
            .iter()
            .enumerate()
            .map(|(i, x)| (format!("x[{i}]"), *x)),
    );
    v
}

/// Whether `a` and `b` agree within `rel` relative (both NaN counts as agreement).
fn close(a: f64, b: f64, rel: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= rel * a.abs().max(b.abs()) + ABS
}

/// The lane path agrees with the scalar path within [`REL`], with identical divergence and
/// step counts, and every lane configuration gives the bits of one plant alone in the lanes'
/// arithmetic; returns the scalar runs.
fn assert_agree(what: &str, plants: &[RunParams]) -> Vec<RunOutput> {
    let scalar: Vec<RunOutput> = plants.iter().map(|p| simulate::<f64>(p, None)).collect();
    let alone: Vec<RunOutput> = plants
        .iter()
        .map(|p| simulate_lane_arithmetic(p, Precision::F64, None))
        .collect();
    let mut worst = 0.0f64;
    let mut worst_diverged = 0.0f64;
    for cfg in configs() {
        let lanes = simulate_lanes(plants, cfg);
        for (k, (a, b)) in scalar.iter().zip(&lanes).enumerate() {
            let (ma, mb) = (&a.metrics, &b.metrics);
            assert!(
                (ma.diverged, ma.t_diverged, ma.steps) == (mb.diverged, mb.t_diverged, mb.steps),
                "{what}, plant {k}, {cfg:?}: divergence or step count differs\nscalar {ma:?}\nlanes  {mb:?}"
            );
            assert_eq!(
                a.final_state.len(),
                b.final_state.len(),
                "{what}, plant {k}"
            );
            for (i, ((name, x), (_, y))) in values(a).into_iter().zip(values(b)).enumerate() {
                // A diverged plant's numbers come from a trajectory that grows without
                // bound, which amplifies the two paths' different roundings: their own bound.
                let rel = if ma.diverged { REL_DIVERGED } else { REL };
                let d = if x == y {
                    0.0
                } else {
                    (x - y).abs() / x.abs().max(y.abs())
                };
                if ma.diverged {
                    worst_diverged = worst_diverged.max(d);
                }
                assert!(
                    close(x, y, rel),
                    "{what}, plant {k}, {cfg:?}: {name} scalar {x:e}, lanes {y:e} (relative tolerance {rel:e})"
                );
                // The largest relative difference on a metric of a converged plant (what
                // the acceptance bound is about).
                if i < N_METRICS && !ma.diverged {
                    worst = worst.max(d);
                }
            }
        }
        for (k, (a, b)) in alone.iter().zip(&lanes).enumerate() {
            assert!(
                run_bits(a) == run_bits(b),
                "{what}, plant {k}, {cfg:?}: lane path differs from the plant alone in the lanes' arithmetic\nalone {:?}\nlanes {:?}",
                a.metrics,
                b.metrics
            );
        }
    }
    eprintln!(
        "{what}: largest relative difference, lanes vs scalar: {worst:e} on a metric of a \
         plant that did not diverge, {worst_diverged:e} on a number of a diverged one"
    );
    scalar
}

#[test]
fn paper_and_adaptive_runs_agree() {
    let paper = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    let adaptive = scenario("scenarios/adaptive.toml", &["simulation.t_end=1.0"]);
    // One plant alone (the other lanes parked), and the two mixed with different dt and T.
    assert_agree("paper", std::slice::from_ref(&paper));
    assert_agree("paper and adaptive", &[paper.clone(), adaptive, paper]);
}

#[test]
fn randomised_campaign_plants_agree() {
    let plants = campaign_plants(
        "scenarios/paper-mc.toml",
        256,
        &["simulation.t_end=0.05", "simulation.t_settle=0.02"],
    );
    assert_agree("paper-mc", &plants);
}

#[test]
fn diverging_plants_agree() {
    // Plants of which a part diverge (`common::DIVERGING`), lanes refilled at different times.
    let out = assert_agree("diverging", &common::diverging_plants());
    common::assert_mixed_divergence(&out);
}

/// Two `plants.csv` files with the same rows and columns, whose numeric fields agree within
/// [`REL`] (the lane path vs the scalar path) and whose other fields (`diverged`, `pass`, an
/// empty `t_diverged`) are equal; `t_diverged` is equal exactly.
fn assert_csv_agree(lanes: &[u8], scalar: &[u8]) {
    let (a, b) = (
        String::from_utf8_lossy(lanes),
        String::from_utf8_lossy(scalar),
    );
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(la.len(), lb.len(), "plants.csv row count, lanes vs scalar");
    assert_eq!(la[0], lb[0], "plants.csv header, lanes vs scalar");
    let header: Vec<&str> = la[0].split(',').collect();
    for (row, (ra, rb)) in la.iter().zip(&lb).enumerate().skip(1) {
        for ((name, x), y) in header.iter().zip(ra.split(',')).zip(rb.split(',')) {
            let agree = match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(u), Ok(v)) if *name != "t_diverged" => close(u, v, REL),
                _ => x == y,
            };
            assert!(
                agree,
                "plants.csv row {row}, {name}: lanes {x}, scalar {y} (relative tolerance {REL:e})"
            );
        }
    }
}

/// [`common::run_small_campaign`] with `extra` flags, which must succeed: its `plants.csv`.
fn run_campaign(out: &Path, extra: &[&str]) -> Vec<u8> {
    let o = common::run_small_campaign(out, extra);
    assert!(
        o.status.success(),
        "edfj-mc run {extra:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(out.join("plants.csv")).unwrap()
}

#[test]
fn lane_path_campaign_is_invariant_and_agrees_with_the_scalar_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    // The default CPU path is the lane path; --cpu-lanes 1 the scalar reference.
    let one = run_campaign(&d("one"), &["--threads", "1", "--chunk", "5"]);
    let two = run_campaign(&d("two"), &["--threads", "2", "--chunk", "13"]);
    assert!(
        one == two,
        "lane path: 1 thread/chunk 5 vs 2 threads/chunk 13"
    );
    let scalar = run_campaign(&d("scalar"), &["--cpu-lanes", "1"]);
    assert_csv_agree(&one, &scalar);
    let four = run_campaign(&d("four"), &["--cpu-lanes", "4", "--threads", "2"]);
    assert!(one == four, "8 (or default) lanes vs 4 lanes");

    let shards: Vec<_> = (0..3).map(|s| d(&format!("shard{s}"))).collect();
    for (s, p) in shards.iter().enumerate() {
        run_campaign(p, &["--shard", &format!("{s}/3"), "--chunk", "3"]);
    }
    let merged = d("merged");
    let mut args = vec!["merge".to_string()];
    args.extend(shards.iter().map(|p| p.display().to_string()));
    args.extend(["--out".into(), merged.display().to_string()]);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args(&args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "merge: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let merged = std::fs::read(merged.join("plants.csv")).unwrap();
    assert!(one == merged, "lane path: 3 shards merged vs one run");
}
