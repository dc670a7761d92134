//! `worst` and `margin` through the binary (issue 11's acceptance): the search beats sampling
//! at equal cost, finds a planted rare failure, its worst plant replays exactly, the margin
//! brackets k within 5 % with scaled scenarios that behave as claimed, results do not depend
//! on the thread count, and bad input exits 2 before any work.
//!
//! Horizons are short (a few hundred steps at most, 2500 for the margin), so the whole file
//! costs about a minute of CPU time.

mod common;

use common::{bin, gpu_required, read_csv, skip_without_gpu};
use std::path::{Path, PathBuf};
use std::process::Output;

fn run(args: &[&str]) -> Output {
    let o = bin().args(args).output().unwrap();
    if o.status.code() != Some(0) {
        eprintln!(
            "edfj-mc {args:?}\nstdout: {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    o
}

fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "edfj-mc {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Column `name` of a CSV file, as numbers (blank → NaN).
fn column(path: &Path, name: &str) -> Vec<f64> {
    let (header, rows) = read_csv(path);
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("{}: no column {name}", path.display()));
    rows.iter()
        .map(|r| r[i].parse().unwrap_or(f64::NAN))
        .collect()
}

const SHORT: [&str; 6] = [
    "--set",
    "simulation.t_end=0.1",
    "--set",
    "simulation.t_settle=0.05",
    "--backend",
    "cpu",
];

#[test]
fn search_beats_sampling_at_equal_cost() {
    let dir = tempfile::tempdir().unwrap();
    let mut report = Vec::new();
    for seed in 1..=5u64 {
        let seed_s = seed.to_string();
        let w = dir.path().join(format!("worst-{seed}"));
        let c = dir.path().join(format!("run-{seed}"));
        let mut a = vec!["worst", "scenarios/paper-mc.toml", "--out", s(&w)];
        a.extend([
            "--objective",
            "e_ult_3",
            "--budget",
            "1024",
            "--seed",
            &seed_s,
        ]);
        a.extend(SHORT);
        ok(&a);
        let mut a = vec!["run", "scenarios/paper-mc.toml", "--out", s(&c)];
        a.extend(["--plants", "1024", "--seed", &seed_s]);
        a.extend(SHORT);
        ok(&a);
        let found = json(&w.join("worst.json"))["worst"]["objective"]
            .as_f64()
            .unwrap();
        let used = json(&w.join("worst.json"))["evaluations"].as_u64().unwrap();
        let sampled = column(&c.join("plants.csv"), "e_ult_3")
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            used <= 1024,
            "seed {seed}: the search used {used} plants of 1024"
        );
        assert!(
            found >= sampled,
            "seed {seed}: the search's worst e_ult_3 {found} is below the 1024-plant campaign's maximum {sampled}"
        );
        // The evaluations are real: the reported worst is the largest value in evaluations.csv.
        let evals = column(&w.join("evaluations.csv"), "e_ult_3");
        let best = evals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(best, found, "seed {seed}: worst.json vs evaluations.csv");
        report.push(format!(
            "seed {seed}: search {found:.5}, sampling {sampled:.5}"
        ));
    }
    eprintln!(
        "worst e_ult_3, search vs a 1024-plant campaign:\n  {}",
        report.join("\n  ")
    );
}

/// Runs `worst` on the planted-failure scenario; the evaluation of its first failure.
fn rare_search(out: &Path, seed: u64, threads: &str) -> Option<u64> {
    let seed = seed.to_string();
    ok(&[
        "worst",
        "scenarios/rare-corner.toml",
        "--out",
        s(out),
        "--budget",
        "1500",
        "--seed",
        &seed,
        "--backend",
        "cpu",
        "--threads",
        threads,
    ]);
    json(&out.join("worst.json"))["first_failure"].as_u64()
}

#[test]
fn finds_a_planted_rare_failure_that_sampling_misses() {
    let dir = tempfile::tempdir().unwrap();
    let hits: Vec<Option<u64>> = (1..=10)
        .map(|seed| rare_search(&dir.path().join(format!("w{seed}")), seed, "0"))
        .collect();
    let found = hits.iter().filter(|h| h.is_some()).count();
    // 10 × 1500 random plants (the scenario's own method): the first 15 000 of one stream,
    // cut into ten independent blocks.
    let c = dir.path().join("random");
    ok(&[
        "run",
        "scenarios/rare-corner.toml",
        "--out",
        s(&c),
        "--plants",
        "15000",
        "--backend",
        "cpu",
    ]);
    let (header, rows) = read_csv(&c.join("plants.csv"));
    let pass = header.iter().position(|h| h == "pass").unwrap();
    let fails: Vec<usize> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r[pass] == "false")
        .map(|(k, _)| k)
        .collect();
    let blocks = (0..10)
        .filter(|b| fails.iter().any(|k| k / 1500 == *b))
        .count();
    eprintln!(
        "planted failure: the search found one in {found} of 10 seeds (first at {hits:?}); 1500 random plants in {blocks} of 10 blocks ({} failures in 15000)",
        fails.len()
    );
    assert!(
        found >= 9,
        "the search found a failure in only {found} of 10 seeds: {hits:?}"
    );
    assert!(
        blocks <= 8,
        "1500 random plants found a failure in {blocks} of 10 blocks: the corner is not rare"
    );
    assert!(
        fails.len() <= 15,
        "{} failures in 15000 random plants: probability above 1e-3",
        fails.len()
    );
}

#[test]
fn the_worst_plant_replays_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("w");
    ok(&[
        "worst",
        "scenarios/rare-corner.toml",
        "--out",
        s(&w),
        "--budget",
        "400",
        "--backend",
        "cpu",
    ]);
    let wj = json(&w.join("worst.json"));
    let k = wj["worst"]["evaluation"].as_u64().unwrap().to_string();
    assert_eq!(
        wj["worst"]["pass"], false,
        "the planted corner is found at 400 plants: {wj}"
    );
    let r = dir.path().join("replay");
    ok(&["replay", s(&w), "--plant", &k, "--out", s(&r)]);
    let m = json(&r.join("manifest.json"));
    assert_eq!(m["metrics_equal_stored"], true, "replay manifest: {m}");
    assert_eq!(m["max_relative_difference"], 0.0, "replay manifest: {m}");
    let metrics = json(&r.join("metrics.json"));
    let stored = &wj["worst"]["metrics"];
    for pair in stored.as_array().unwrap() {
        let (name, v) = (pair[0].as_str().unwrap(), pair[1].as_f64().unwrap());
        let (metric, j) = name.rsplit_once('_').unwrap();
        let j: usize = j.parse().unwrap();
        let now = metrics[metric][j - 1].as_f64().unwrap();
        assert_eq!(now, v, "{name}: replayed {now}, worst.json {v}");
    }
    assert!(r.join("trajectory.csv").exists() && r.join("fig1_tracking.png").exists());
    // The page and the figure are there.
    let html = std::fs::read_to_string(w.join("report.html")).unwrap();
    assert!(html.contains("Worst plant") && html.contains("data:image/png;base64,"));
}

#[test]
fn a_diverged_plant_ends_the_search() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("w");
    // Ξ̂a adaptation gains above ≈ 0.3 destabilise the loop within milliseconds.
    let mut a = vec![
        "worst",
        "scenarios/paper-mc.toml",
        "--out",
        s(&w),
        "--budget",
        "2048",
    ];
    a.extend(["--set", "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }"]);
    a.extend(SHORT);
    ok(&a);
    let wj = json(&w.join("worst.json"));
    assert_eq!(wj["worst"]["diverged"], true, "{}", wj["worst"]);
    assert!(
        wj["worst"]["objective"].is_null(),
        "margin −∞ is written as null"
    );
    let used = wj["evaluations"].as_u64().unwrap();
    assert!(
        used < 2048,
        "the search went on after a diverged plant: {used} plants"
    );
    assert!(
        wj["stop"].as_str().unwrap().contains("diverged"),
        "{}",
        wj["stop"]
    );
}

#[test]
fn margin_of_the_default_campaign() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m");
    // 1.25 s covers the first disturbance window (1 < t < 1.5), which drives e_ult; dt = 5e-4
    // changes the metrics by < 1e-4 relative.
    let short = [
        "--set",
        "simulation.t_end=1.25",
        "--set",
        "simulation.dt=5e-4",
        "--backend",
        "cpu",
    ];
    let mut a = vec![
        "margin",
        "scenarios/paper-mc.toml",
        "--out",
        s(&m),
        "--budget",
        "256",
    ];
    a.extend(short);
    ok(&a);
    let mj = json(&m.join("margin.json"));
    let kp = mj["k_pass"].as_f64().expect("a k_pass");
    let kf = mj["k_fail"].as_f64().expect("a k_fail");
    eprintln!(
        "margin of paper-mc (T = 1.25 s): [{kp}, {kf}], {} plants",
        mj["evaluations"]
    );
    assert!(
        kp < kf && kf / kp <= 1.05,
        "bracket [{kp}, {kf}]: ratio {}",
        kf / kp
    );
    // The k_pass scenario is an ordinary scenario: 1024 plants of it all pass.
    let run_out = dir.path().join("run");
    let p = m.join("scenario-k_pass.toml");
    let o = ok(&[
        "run",
        s(&p),
        "--out",
        s(&run_out),
        "--plants",
        "1024",
        "--backend",
        "cpu",
    ]);
    let (header, rows) = read_csv(&run_out.join("plants.csv"));
    let pass = header.iter().position(|h| h == "pass").unwrap();
    let fails = rows.iter().filter(|r| r[pass] != "true").count();
    assert_eq!(rows.len(), 1024);
    assert_eq!(
        fails,
        0,
        "plants of scenario-k_pass.toml fail: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    // The worst plant at k_fail fails when replayed.
    let kdir: PathBuf = m.join("k_fail");
    let wj = json(&kdir.join("worst.json"));
    assert_eq!(
        mj["worst_at_k_fail"]["evaluation"],
        wj["worst"]["evaluation"]
    );
    let k = wj["worst"]["evaluation"].as_u64().unwrap().to_string();
    let r = dir.path().join("replay");
    ok(&["replay", s(&kdir), "--plant", &k, "--out", s(&r)]);
    let rm = json(&r.join("manifest.json"));
    assert_eq!(rm["metrics_equal_stored"], true, "{rm}");
    let metrics = json(&r.join("metrics.json"));
    let e_ult = metrics["e_ult"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .fold(0.0, f64::max);
    let i_max = metrics["i_max"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(
        e_ult > 0.35 || i_max > 300.0 || metrics["diverged"] == true,
        "the replayed worst plant at k_fail passes the spec (e_ult ≤ 0.35, i_max ≤ 300): {metrics}"
    );
    // And the k_fail scenario loads as an ordinary scenario too.
    let f = m.join("scenario-k_fail.toml");
    assert!(f.exists(), "{} missing", f.display());
}

#[test]
fn threads_do_not_change_results() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    rare_search(&one, 3, "1");
    rare_search(&two, 3, "2");
    for f in [
        "worst.json",
        "evaluations.csv",
        "history.csv",
        "scenario.toml",
    ] {
        let (a, b) = (
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(two.join(f)).unwrap(),
        );
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    let margin = |out: &Path, threads: &str| {
        ok(&[
            "margin",
            "scenarios/rare-corner.toml",
            "--out",
            s(out),
            "--budget",
            "200",
            "--tol",
            "0.2",
            "--backend",
            "cpu",
            "--threads",
            threads,
        ]);
    };
    let (m1, m2) = (dir.path().join("m1"), dir.path().join("m2"));
    margin(&m1, "1");
    margin(&m2, "2");
    for f in [
        "margin.json",
        "levels.csv",
        "scenario-k_pass.toml",
        "k_fail/evaluations.csv",
    ] {
        let (a, b) = (
            std::fs::read(m1.join(f)).unwrap(),
            std::fs::read(m2.join(f)).unwrap(),
        );
        assert!(a == b, "margin: {f} differs between 1 and 2 threads");
    }
}

#[test]
fn bad_input_exits_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let no_spec = dir.path().join("no-spec.toml");
    let text = std::fs::read_to_string("scenarios/paper-mc.toml").unwrap();
    std::fs::write(&no_spec, &text[..text.find("[spec]").unwrap()]).unwrap();
    let out = dir.path().join("out");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["worst", "scenarios/paper.toml"], "no [uncertainty]"),
        (vec!["margin", "scenarios/paper.toml"], "no [uncertainty]"),
        (vec!["worst", s(&no_spec)], "no [spec]"),
        (vec!["margin", s(&no_spec)], "no [spec]"),
        (
            vec!["worst", "scenarios/paper-mc.toml", "--objective", "e_foo_2"],
            "unknown objective",
        ),
        (
            vec!["worst", "scenarios/paper-mc.toml", "--budget", "5"],
            "below one generation",
        ),
        (
            vec!["margin", "scenarios/paper-mc.toml", "--budget", "5"],
            "below one generation",
        ),
        (
            vec!["worst", "scenarios/paper-mc.toml", "--tail", "0.7"],
            "--tail",
        ),
    ];
    for (mut args, needle) in cases {
        args.extend(["--out", s(&out), "--backend", "cpu"]);
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: exit {:?}, {err}",
            o.status.code()
        );
        assert!(
            err.contains(needle),
            "{args:?}: expected `{needle}` in: {err}"
        );
        assert!(!out.exists(), "{args:?}: wrote {}", out.display());
    }
    // The margin objective is the default and needs a spec; a metric objective does not.
    let ok_out = dir.path().join("metric");
    ok(&[
        "worst",
        s(&no_spec),
        "--objective",
        "e_ult",
        "--budget",
        "64",
        "--out",
        s(&ok_out),
        "--set",
        "simulation.t_end=0.01",
        "--set",
        "simulation.t_settle=0.005",
        "--backend",
        "cpu",
    ]);
    assert!(ok_out.join("worst.json").exists());
}

fn have_adapter() -> bool {
    match edfj_mc::backend::gpu::GpuBackend::new(None) {
        Ok(_) => true,
        Err(e) if !gpu_required() => {
            skip_without_gpu(&e);
            false
        }
        Err(e) => panic!("EDFJ_REQUIRE_GPU is set but the GPU backend cannot start: {e}"),
    }
}

#[test]
fn worst_on_the_gpu_replays_exactly_there() {
    if !have_adapter() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("w");
    ok(&[
        "worst",
        "scenarios/rare-corner.toml",
        "--out",
        s(&w),
        "--budget",
        "200",
        "--backend",
        "gpu",
    ]);
    let wj = json(&w.join("worst.json"));
    assert_eq!(wj["worst"]["pass"], false, "{}", wj["worst"]);
    let k = wj["worst"]["evaluation"].as_u64().unwrap().to_string();
    let r = dir.path().join("replay");
    ok(&["replay", s(&w), "--plant", &k, "--out", s(&r)]);
    let m = json(&r.join("manifest.json"));
    assert_eq!(m["backend"], "gpu", "replayed on the search's backend: {m}");
    assert_eq!(m["metrics_equal_stored"], true, "{m}");
}

#[test]
fn margin_without_a_failure_stops_at_the_admissible_limit() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m");
    // A current bound no plant reaches: the masses' ±50 % limit k below 2.
    ok(&[
        "margin",
        "scenarios/rare-corner.toml",
        "--out",
        s(&m),
        "--budget",
        "64",
        "--set",
        "spec.i_max_1=100.0",
        "--backend",
        "cpu",
    ]);
    let mj = json(&m.join("margin.json"));
    assert!(mj["k_fail"].is_null(), "no failure expected: {mj}");
    let kp = mj["k_pass"].as_f64().unwrap();
    assert!(kp > 1.99 && kp < 2.0, "k_pass {kp}: just below the limit 2");
    assert_eq!(mj["limit"]["entry"], "actual.mass", "{}", mj["limit"]);
    assert!(m.join("scenario-k_pass.toml").exists());
    assert!(!m.join("scenario-k_fail.toml").exists() && !m.join("k_fail").exists());
    let levels: Vec<f64> = mj["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["k"].as_f64().unwrap())
        .collect();
    assert_eq!(levels.len(), 2, "k = 1 then the limit: {levels:?}");
    assert!(
        mj["verdict"].as_str().unwrap().contains("admissible limit"),
        "{}",
        mj["verdict"]
    );
}
