//! Uncertainty sampling: distribution moments, LHS strata, Sobol balance, determinism,
//! sampled values landing in the scenario, and load-time errors naming the key.

use edfj_mc::campaign::distributions::{norm_cdf, norm_pdf, TruncNormal};
use edfj_mc::campaign::{CampaignPlan, Distribution, Method, Sampler};
use edfj_mc::scenario::{load_file, load_str, Scenario};
use std::path::Path;

fn paper(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_file(Path::new("scenarios/paper.toml"), &sets).unwrap()
}

/// The paper scenario with `extra` TOML appended (tables `[uncertainty]`, `[sampling]`, …).
fn paper_with(extra: &str) -> Result<Scenario, edfj_mc::scenario::ScenarioError> {
    let text = std::fs::read_to_string("scenarios/paper.toml").unwrap();
    load_str(&format!("{text}\n{extra}"), "test", &[])
}

fn plan(extra: &str) -> Result<CampaignPlan, edfj_mc::scenario::ScenarioError> {
    CampaignPlan::from_scenario(&paper_with(extra)?)
}

/// Sample mean, variance and the standard errors of both.
fn moments(x: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let m2 = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let m4 = x.iter().map(|v| (v - mean).powi(4)).sum::<f64>() / n;
    let var = m2 * n / (n - 1.0);
    (mean, var, (var / n).sqrt(), ((m4 - m2 * m2) / n).sqrt())
}

#[test]
fn distribution_moments_match_closed_forms() {
    const N: usize = 100_000;
    /// Allowed deviation, in standard errors.
    const Z: f64 = 5.0;
    let sampler = Sampler::new(Method::Random, 7, N, 1).unwrap();
    let u: Vec<f64> = (0..N).map(|k| sampler.coord(k, 0)).collect();
    let tn = |m, s, a, b| Distribution::TruncNormal(TruncNormal::new(m, s, a, b).unwrap());
    let cases = [
        Distribution::Uniform {
            low: 0.5,
            high: 1.5,
        },
        Distribution::Normal {
            mean: 100.0,
            sd: 5.0,
        },
        tn(1.0, 0.5, 0.2, 1.3),
        tn(0.0, 1.0, 2.0, f64::INFINITY),
        tn(0.0, 1.0, -1.0, 8.0),
        Distribution::LogNormal {
            mu: 0.5,
            sigma: 0.2,
        },
        Distribution::LogUniform {
            low: 9.0,
            high: 11.0,
        },
    ];
    for d in &cases {
        let x: Vec<f64> = u.iter().map(|&u| d.quantile(u)).collect();
        let (mean, var, se_mean, se_var) = moments(&x);
        let (want_mean, want_var) = (d.mean(), d.variance());
        assert!(
            (mean - want_mean).abs() <= Z * se_mean,
            "{d}: sample mean {mean:.6} vs closed form {want_mean:.6} (|Δ| > {Z} × SE {se_mean:.2e})"
        );
        assert!(
            (var - want_var).abs() <= Z * se_var,
            "{d}: sample variance {var:.6e} vs closed form {want_var:.6e} (|Δ| > {Z} × SE {se_var:.2e})"
        );
    }
}

#[test]
fn truncnormal_closed_form_is_independent() {
    // The standard normal truncated to [0, ∞): mean √(2/π), variance 1 − 2/π.
    let d = Distribution::TruncNormal(TruncNormal::new(0.0, 1.0, 0.0, f64::INFINITY).unwrap());
    let pi = std::f64::consts::PI;
    const TOL: f64 = 1e-12;
    assert!(
        (d.mean() - (2.0 / pi).sqrt()).abs() < TOL,
        "half-normal mean {} vs {}",
        d.mean(),
        (2.0 / pi).sqrt()
    );
    assert!(
        (d.variance() - (1.0 - 2.0 / pi)).abs() < TOL,
        "half-normal variance {} vs {}",
        d.variance(),
        1.0 - 2.0 / pi
    );
    // Median of the half-normal: Φ⁻¹(3/4).
    let med = d.quantile(0.5);
    assert!(
        (norm_cdf(med) - 0.75).abs() < TOL,
        "half-normal median {med}: Φ = {}",
        norm_cdf(med)
    );
    assert!(norm_pdf(0.0) > 0.39);
}

#[test]
fn lhs_has_one_point_per_stratum_in_every_dimension() {
    for n in [1usize, 7, 64, 1000, 4099] {
        let dims = 5;
        let s = Sampler::new(Method::Lhs, 11, n, dims).unwrap();
        for d in 0..dims {
            let mut count = vec![0u32; n];
            for k in 0..n {
                let u = s.coord(k, d);
                assert!(u > 0.0 && u < 1.0, "n = {n}, plant {k}, dim {d}: u = {u}");
                count[(u * n as f64) as usize] += 1;
            }
            let bad: Vec<usize> = (0..n).filter(|&i| count[i] != 1).collect();
            assert!(
                bad.is_empty(),
                "n = {n}, dim {d}: strata without exactly one point: {:?}",
                &bad[..bad.len().min(10)]
            );
        }
    }
}

#[test]
fn sobol_is_balanced_at_powers_of_two() {
    const DIMS: usize = 40;
    for m in [4u32, 8, 10] {
        let n = 1usize << m;
        let s = Sampler::new(Method::Sobol, 3, n, DIMS).unwrap();
        let pts: Vec<Vec<f64>> = (0..n).map(|k| s.point(k)).collect();
        for d in 0..DIMS {
            for j in 1..=m {
                let cells = 1usize << j;
                let mut count = vec![0usize; cells];
                for p in &pts {
                    count[(p[d] * cells as f64) as usize] += 1;
                }
                let want = n >> j;
                assert!(
                    count.iter().all(|&c| c == want),
                    "N = 2^{m}, dim {d}, intervals of 2^-{j}: counts {:?}, want {want} each",
                    &count[..count.len().min(16)]
                );
            }
        }
        // Pairs of dimensions: quadrants (boxes 2^-1 × 2^-1) hold N/4 points each. For
        // Sobol this holds for the pairs whose 2-D projection has t ≤ m − 2, which Joe–Kuo's
        // direction numbers give for all pairs of the first 40 dimensions once N ≥ 2^8 (not at
        // small N: dimensions 1 and 6 share their leading bit for the first 16 points).
        if m >= 8 {
            let mut unbalanced = Vec::new();
            let mut pairs = 0;
            for d1 in 0..DIMS {
                for d2 in (d1 + 1)..DIMS {
                    pairs += 1;
                    let mut count = [0usize; 4];
                    for p in &pts {
                        count[(p[d1] * 2.0) as usize * 2 + (p[d2] * 2.0) as usize] += 1;
                    }
                    if count.iter().any(|&c| c != n / 4) {
                        unbalanced.push((d1, d2, count));
                    }
                }
            }
            assert!(
                unbalanced.is_empty(),
                "N = 2^{m}: {} of {pairs} dimension pairs unbalanced: {:?}",
                unbalanced.len(),
                &unbalanced[..unbalanced.len().min(10)]
            );
            eprintln!(
                "N = 2^{m}: {} of {pairs} pairs not quadrant-balanced",
                unbalanced.len()
            );
        }
        // The first two dimensions form a (0, m, 2)-net: every elementary box of volume 2^-m.
        for a in 0..=m {
            let b = m - a;
            let (ca, cb) = (1usize << a, 1usize << b);
            let mut count = vec![0usize; ca * cb];
            for p in &pts {
                count[(p[0] * ca as f64) as usize * cb + (p[1] * cb as f64) as usize] += 1;
            }
            assert!(
                count.iter().all(|&c| c == 1),
                "N = 2^{m}: dims (0, 1) box 2^-{a} × 2^-{b} not one point each"
            );
        }
    }
}

#[test]
fn random_and_sobol_prefixes_do_not_depend_on_n() {
    for method in ["random", "sobol"] {
        let unc = "[uncertainty]\n\"actual.mass\" = { dist = \"uniform\", rel = 0.5 }\n\"actual.l\" = { dist = \"uniform\", low = 0.03, high = 0.07 }\n\"simulation.disturbance_scale\" = { dist = \"uniform\", low = 0.0, high = 2.0 }\n";
        let small = plan(&format!(
            "{unc}[sampling]\nplants = 100\nseed = 5\nmethod = \"{method}\"\n"
        ))
        .unwrap();
        let big = plan(&format!(
            "{unc}[sampling]\nplants = 200\nseed = 5\nmethod = \"{method}\"\n"
        ))
        .unwrap();
        for k in 0..100 {
            assert_eq!(small.sample(k), big.sample(k), "{method}: plant {k}");
        }
        let other_seed = plan(&format!(
            "{unc}[sampling]\nplants = 100\nseed = 6\nmethod = \"{method}\"\n"
        ))
        .unwrap();
        assert_ne!(
            small.sample(0),
            other_seed.sample(0),
            "{method}: the seed matters"
        );
    }
}

#[test]
fn sampled_values_land_in_the_scenario() {
    let s = paper_with(
        "[uncertainty]\n\
         \"actual.mass\" = { dist = \"uniform\", rel = 0.5 }\n\
         \"actual.h\" = { dist = \"loguniform\", low = 9.0, high = 11.0, shared = true }\n\
         \"controller.k\" = { dist = \"uniform\", rel = 0.1 }\n\
         \"disturbance.1.amplitude\" = { dist = \"normal\", mean = 2.0, sd = 0.5 }\n\
         \"actual.j\" = { dist = \"truncnormal\", mean = 0.03, sd = 0.01, low = 0.01, high = 0.05 }\n\
         \"simulation.disturbance_scale\" = { dist = \"uniform\", low = 0.0, high = 2.0 }\n\
         [sampling]\nplants = 50\nmethod = \"lhs\"\nseed = 9\n",
    )
    .unwrap();
    let p = CampaignPlan::from_scenario(&s).unwrap();
    let cols = p.columns();
    let want_cols = [
        "actual.mass_1",
        "actual.mass_2",
        "actual.mass_3",
        "actual.h",
        "controller.k_1",
        "controller.k_2",
        "controller.k_3",
        "controller.k_4",
        "disturbance.1.amplitude_1",
        "disturbance.1.amplitude_2",
        "disturbance.1.amplitude_3",
        "actual.j_1",
        "actual.j_2",
        "actual.j_3",
        "simulation.disturbance_scale",
    ];
    assert_eq!(cols, want_cols, "columns in the order written");
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap();
    for k in [0, 17, 49] {
        let (v, run) = p.plant(&s, k).unwrap();
        assert_eq!(v.len(), cols.len());
        assert_eq!(v[col("actual.mass_2")], run.actual.arm.mass[1], "plant {k}");
        assert_eq!(
            run.actual.drive.h,
            [v[col("actual.h")]; 3],
            "plant {k}: shared h"
        );
        assert_eq!(v[col("controller.k_4")], run.controller.k[3], "plant {k}");
        assert_eq!(
            v[col("disturbance.1.amplitude_3")],
            run.disturbances[1].amplitude[2],
            "plant {k}"
        );
        assert_eq!(v[col("actual.j_1")], run.actual.drive.j[0], "plant {k}");
        assert_eq!(
            v[col("simulation.disturbance_scale")],
            run.simulation.disturbance_scale,
            "plant {k}"
        );
        // Ranges: rel 0.5 of the paper's actual masses [1.5, 1.4, 2.1].
        let m2 = v[col("actual.mass_2")];
        assert!((0.7..=2.1).contains(&m2), "plant {k}: mass_2 = {m2}");
        // Untouched keys keep the scenario's values.
        assert_eq!(run.actual.drive.km, s.run.actual.drive.km, "plant {k}");
        assert_eq!(run.nominal, s.run.nominal, "plant {k}");
    }
}

#[test]
fn rel_base_of_an_absent_actual_key_is_the_nominal_value() {
    // paper.toml has no actual.length: the base is nominal.length [0.5, 0.4, 0.3].
    let p = plan("[uncertainty]\n\"actual.length\" = { dist = \"uniform\", rel = 0.1 }\n[sampling]\nplants = 200\n").unwrap();
    let base = [0.5, 0.4, 0.3];
    for k in 0..200 {
        let v = p.sample(k);
        for j in 0..3 {
            assert!(
                v[j] >= base[j] * 0.9 && v[j] <= base[j] * 1.1,
                "plant {k}, joint {}: {} outside base {} ± 10 %",
                j + 1,
                v[j],
                base[j]
            );
        }
    }
}

#[test]
fn plants_and_seed_come_from_set_overrides() {
    let s = paper(&[
        "sampling.plants=12",
        "sampling.seed=99",
        "sampling.method=sobol",
    ]);
    let p = CampaignPlan::from_scenario(&s).unwrap();
    assert_eq!((p.plants(), p.seed(), p.method()), (12, 99, Method::Sobol));
    assert!(p.columns().is_empty());
    assert!(p.spec().is_empty());
    let (v, run) = p.plant(&s, 3).unwrap();
    assert!(v.is_empty());
    assert_eq!(run, s.run, "no uncertainty: every plant is the scenario");
}

#[test]
fn bad_inputs_name_the_key() {
    let cases: &[(&str, &str)] = &[
        // Distribution parameters.
        ("\"actual.l\" = { dist = \"uniform\", low = 0.07, high = 0.03 }", "uncertainty.\"actual.l\".low"),
        ("\"actual.l\" = { dist = \"uniform\", low = 0.05, high = 0.05 }", "uncertainty.\"actual.l\".low"),
        ("\"actual.km\" = { dist = \"normal\", mean = 100.0, sd = 0.0 }", "uncertainty.\"actual.km\".sd"),
        ("\"actual.km\" = { dist = \"normal\", mean = 100.0, sd = -1.0 }", "uncertainty.\"actual.km\".sd"),
        ("\"actual.r\" = { dist = \"lognormal\", mu = 0.5, sigma = 0.0 }", "uncertainty.\"actual.r\".sigma"),
        ("\"actual.r\" = { dist = \"gamma\", k = 2.0 }", "uncertainty.\"actual.r\".dist"),
        ("\"actual.r\" = { low = 1.0, high = 2.0 }", "uncertainty.\"actual.r\".dist"),
        ("\"actual.r\" = { dist = \"uniform\", low = 1.0, high = 2.0, sd = 1.0 }", "uncertainty.\"actual.r\".sd"),
        ("\"actual.r\" = { dist = \"uniform\", low = 1.0 }", "uncertainty.\"actual.r\".high"),
        ("\"actual.r\" = { dist = \"normal\", mean = \"big\", sd = 1.0 }", "uncertainty.\"actual.r\".mean"),
        ("\"actual.r\" = { dist = \"uniform\", rel = -0.1 }", "uncertainty.\"actual.r\".rel"),
        ("\"actual.r\" = { dist = \"uniform\", rel = 0.1, low = 1.0 }", "uncertainty.\"actual.r\""),
        ("\"actual.r\" = { dist = \"uniform\", rel = 0.1, shared = 1 }", "uncertainty.\"actual.r\".shared"),
        ("\"actual.r\" = 0.1", "uncertainty.\"actual.r\""),
        // Positive quantities.
        ("\"actual.mass\" = { dist = \"uniform\", low = 0.0, high = 2.0 }", "uncertainty.\"actual.mass\".low"),
        ("\"actual.mass\" = { dist = \"uniform\", rel = 1.0 }", "uncertainty.\"actual.mass\".rel"),
        ("\"nominal.inertia\" = { dist = \"normal\", mean = 0.03, sd = 0.01 }", "uncertainty.\"nominal.inertia\""),
        ("\"actual.h\" = { dist = \"truncnormal\", mean = 10.0, sd = 1.0, low = 0.0, high = 20.0 }", "uncertainty.\"actual.h\".low"),
        ("\"actual.h\" = { dist = \"truncnormal\", mean = 10.0, sd = 1.0, high = 20.0 }", "uncertainty.\"actual.h\".low"),
        ("\"actual.ke\" = { dist = \"loguniform\", low = 0.0, high = 20.0 }", "uncertainty.\"actual.ke\".low"),
        ("\"actual.length\" = { dist = \"uniform\", low = -1.0, high = 1.0 }", "uncertainty.\"actual.length\".low"),
        ("\"nominal.b\" = { dist = \"uniform\", rel = 1.5 }", "uncertainty.\"nominal.b\".rel"),
        ("\"actual.j\" = { dist = \"normal\", mean = 0.03, sd = 0.006 }", "uncertainty.\"actual.j\""),
        // Key paths.
        ("\"actual.colour\" = { dist = \"uniform\", rel = 0.1 }", "uncertainty.\"actual.colour\""),
        ("\"nominal.l\" = { dist = \"uniform\", rel = 0.1 }", "uncertainty.\"nominal.l\""),
        ("\"disturbance.5.bias\" = { dist = \"uniform\", low = 0.0, high = 1.0 }", "uncertainty.\"disturbance.5.bias\""),
        ("\"disturbance.x.bias\" = { dist = \"uniform\", low = 0.0, high = 1.0 }", "uncertainty.\"disturbance.x.bias\""),
        ("\"disturbance.0.target\" = { dist = \"uniform\", low = 0.0, high = 1.0 }", "uncertainty.\"disturbance.0.target\""),
        ("\"weather.wind\" = { dist = \"uniform\", low = 0.0, high = 1.0 }", "uncertainty.\"weather.wind\""),
        // rel of a zero base value (paper disturbance 0 has no amplitude).
        ("\"disturbance.0.amplitude\" = { dist = \"uniform\", rel = 0.1 }", "uncertainty.\"disturbance.0.amplitude\".rel"),
        // Shared rel over differing bases.
        ("\"actual.mass\" = { dist = \"uniform\", rel = 0.1, shared = true }", "uncertainty.\"actual.mass\".shared"),
    ];
    for (entry, key) in cases {
        let e = plan(&format!(
            "[uncertainty]\n{entry}\n[sampling]\nplants = 10\n"
        ))
        .expect_err(entry);
        assert_eq!(&e.key, key, "{entry}: got error `{e}`");
        assert!(!e.reason.is_empty());
    }
    // The normal refusal suggests truncnormal.
    let e = plan("[uncertainty]\n\"actual.j\" = { dist = \"normal\", mean = 0.03, sd = 0.01 }\n[sampling]\nplants = 1\n").unwrap_err();
    assert!(e.reason.contains("truncnormal"), "{e}");

    let sampling: &[(&str, &str)] = &[
        ("[sampling]\nplants = 0", "sampling.plants"),
        ("[sampling]\nplants = -3", "sampling.plants"),
        ("[sampling]\nplants = 2.5", "sampling.plants"),
        ("[sampling]\nseed = 1", "sampling.plants"),
        ("[sampling]\nplants = 1\nseed = -1", "sampling.seed"),
        (
            "[sampling]\nplants = 1\nmethod = \"halton\"",
            "sampling.method",
        ),
        ("[sampling]\nplants = 1\nthreads = 4", "sampling.threads"),
        ("[sampling]\nplants = 1\n[spec]\ne_foo = 0.1", "spec.e_foo"),
        ("[sampling]\nplants = 1\n[spec]\ne_ult = 0.0", "spec.e_ult"),
        (
            "[sampling]\nplants = 1\n[spec]\ne_ult_7 = 0.1",
            "spec.e_ult_7",
        ),
    ];
    for (text, key) in sampling {
        let e = plan(text).expect_err(text);
        assert_eq!(&e.key, key, "{text}: got error `{e}`");
    }
    // Sobol's dimension limit (128 draws).
    let mut many = String::from("[uncertainty]\n");
    for k in ["mass", "length", "inertia", "km", "j", "b", "h", "r", "ke"] {
        many += &format!("\"actual.{k}\" = {{ dist = \"uniform\", rel = 0.1 }}\n");
        many += &format!("\"nominal.{k}\" = {{ dist = \"uniform\", rel = 0.1 }}\n");
    }
    for k in ["gamma1", "gamma2", "gamma3", "gamma4", "lambda", "tau", "k"] {
        many += &format!("\"controller.{k}\" = {{ dist = \"uniform\", rel = 0.1 }}\n");
    }
    // 18 × 3 + 6 × 3 + 4 = 76 draws: fine.
    assert_eq!(
        plan(&format!(
            "{many}[sampling]\nplants = 4\nmethod = \"sobol\"\n"
        ))
        .unwrap()
        .dims(),
        76
    );
    let s = Sampler::new(Method::Sobol, 0, 4, 129).unwrap_err();
    assert!(s.contains("128"), "{s}");
    assert!(Sampler::new(Method::Sobol, 0, 4, 128).is_ok());
    assert!(Sampler::new(Method::Random, 0, 4, 1000).is_ok());
}

#[test]
fn an_invalid_sampled_plant_is_an_error_naming_key_and_plant() {
    // t_settle drawn past t_end (6 s): allowed at load (its support is non-negative), caught per plant.
    let s = paper_with("[uncertainty]\n\"simulation.t_settle\" = { dist = \"uniform\", low = 5.0, high = 7.0 }\n[sampling]\nplants = 64\n").unwrap();
    let p = CampaignPlan::from_scenario(&s).unwrap();
    let mut failed = 0;
    for k in 0..64 {
        match p.plant(&s, k) {
            Ok((v, run)) => assert!(v[0] < 6.0 && run.simulation.t_settle == v[0]),
            Err(e) => {
                assert_eq!(e.key, "simulation.t_settle");
                assert!(e.reason.contains(&format!("plant {k}")), "{e}");
                failed += 1;
            }
        }
    }
    assert!(
        failed > 10 && failed < 54,
        "{failed} of 64 plants past t_end"
    );
}
