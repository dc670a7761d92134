//! Campaigns end to end through the binary: determinism across threads and shards, merge
//! checks, kill and resume, replay, statistics recomputed from plants.csv, divergence, and
//! bad input.

mod common;

use common::{bin, read_csv as parse_csv};
use std::path::{Path, PathBuf};
use std::process::Output;

const SMALL: &[&str] = &[
    "--set",
    "simulation.t_end=0.1",
    "--set",
    "simulation.t_settle=0.05",
    "--backend",
    "cpu",
];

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

/// A small campaign (24 plants unless `extra` says `--plants`, short horizon) on the CPU.
fn campaign(out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        out.to_str().unwrap(),
    ];
    if !extra.contains(&"--plants") {
        a.extend(["--plants", "24"]);
    }
    a.extend_from_slice(SMALL);
    a.extend_from_slice(extra);
    run(&a)
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn assert_same_outputs(a: &Path, b: &Path, what: &str) {
    for f in ["plants.csv", "plants.parquet", "summary.json"] {
        assert!(
            read(&a.join(f)) == read(&b.join(f)),
            "{what}: {f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn threads_and_shards_do_not_change_results() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    assert!(campaign(&one, &["--threads", "1", "--chunk", "5"])
        .status
        .success());
    assert!(campaign(&two, &["--threads", "2"]).status.success());
    assert_same_outputs(&one, &two, "1 vs 2 threads");

    let shards: Vec<PathBuf> = (0..3)
        .map(|s| dir.path().join(format!("shard{s}")))
        .collect();
    for (s, d) in shards.iter().enumerate() {
        assert!(campaign(d, &["--shard", &format!("{s}/3")])
            .status
            .success());
    }
    let merged = dir.path().join("merged");
    let mut args = vec!["merge".to_string()];
    args.extend(shards.iter().rev().map(|p| p.display().to_string()));
    args.extend(["--out".into(), merged.display().to_string()]);
    let o = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success());
    assert_same_outputs(&one, &merged, "sharded+merged vs unsharded");

    // Merge refuses a missing shard, a duplicate, and a shard of another scenario.
    let check_refused = |inputs: &[&Path], needle: &str| {
        let out = dir.path().join("refused");
        let mut a = vec!["merge".to_string()];
        a.extend(inputs.iter().map(|p| p.display().to_string()));
        a.extend(["--out".into(), out.display().to_string()]);
        let o = bin().args(&a).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(2),
            "merge {inputs:?} should fail: {err}"
        );
        assert!(
            err.contains(needle),
            "merge {inputs:?}: expected `{needle}` in: {err}"
        );
        assert!(!out.exists(), "a refused merge wrote output");
    };
    check_refused(&[&shards[0], &shards[2]], "missing");
    check_refused(&[&shards[0], &shards[1], &shards[1], &shards[2]], "twice");
    let other = dir.path().join("other");
    assert!(campaign(&other, &["--shard", "1/3", "--seed", "99"])
        .status
        .success());
    check_refused(&[&shards[0], &other, &shards[2]], "different scenarios");
}

/// numpy's default (type 7) quantile, written independently of the library.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

#[test]
fn divergence_statistics_histograms_report_and_replay() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("div");
    // Ξ̂a adaptation gains above ≈ 0.3 destabilise the loop within milliseconds.
    let o = campaign(
        &out,
        &["--set", "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }", "--plants", "32"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = parse_csv(&out.join("plants.csv"));
    assert_eq!(rows.len(), 32);
    let col = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("no column {n}: {header:?}"))
    };
    let diverged: Vec<bool> = rows.iter().map(|r| r[col("diverged")] == "true").collect();
    let n_div = diverged.iter().filter(|d| **d).count();
    assert!(
        n_div > 0 && n_div < 32,
        "expected some but not all plants to diverge, got {n_div}"
    );
    for (r, d) in rows.iter().zip(&diverged) {
        let t = &r[col("t_diverged")];
        assert_eq!(
            !t.is_empty(),
            *d,
            "t_diverged must be set exactly for diverged plants"
        );
        if *d {
            assert!(
                r[col("e_ult_1")].is_empty(),
                "a diverged plant's metrics are left blank"
            );
            assert_eq!(r[col("pass")], "false", "a diverged plant fails the spec");
        }
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["diverged"], n_div);
    assert_eq!(summary["plants"], 32);
    // Statistics equal a direct computation from plants.csv.
    for m in summary["metrics"].as_array().unwrap() {
        let name = m["name"].as_str().unwrap();
        let mut v: Vec<f64> = rows
            .iter()
            .filter(|r| !r[col(name)].is_empty())
            .map(|r| r[col(name)].parse().unwrap())
            .collect();
        assert_eq!(
            m["count"].as_u64().unwrap() as usize,
            v.len(),
            "{name} count"
        );
        assert_eq!(
            v.len(),
            32 - n_div,
            "{name}: diverged plants must be excluded"
        );
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        v.sort_by(f64::total_cmp);
        const TOL: f64 = 1e-12;
        let close = |key: &str, want: f64| {
            let got = m[key].as_f64().unwrap();
            assert!(
                (got - want).abs() <= TOL * want.abs().max(1e-300),
                "{name}.{key}: summary {got:e} vs direct {want:e}"
            );
        };
        close("mean", mean);
        close("min", v[0]);
        close("max", *v.last().unwrap());
        close("p50", quantile(&v, 0.5));
        close("p95", quantile(&v, 0.95));
        close("p99", quantile(&v, 0.99));
        if std > 0.0 {
            let got = m["std"].as_f64().unwrap();
            assert!(
                (got - std).abs() <= 1e-9 * std,
                "{name}.std: summary {got:e} vs direct {std:e}"
            );
        }
        // The histogram holds every non-diverged plant.
        let (_, hist) = parse_csv(&out.join(format!("histograms/{name}.csv")));
        let total: u64 = hist.iter().map(|r| r[2].parse::<u64>().unwrap()).sum();
        assert_eq!(total as usize, 32 - n_div, "{name}: histogram counts");
        assert!(out.join(format!("histograms/{name}.png")).exists());
    }
    let passes = rows.iter().filter(|r| r[col("pass")] == "true").count();
    assert_eq!(summary["spec"]["passes"], passes);
    let report = String::from_utf8_lossy(&read(&out.join("report.html"))).to_string();
    assert!(report.contains("Diverged") || report.contains("diverged"));

    // Replay a converged and a diverged plant: metrics equal the stored ones.
    for want_div in [false, true] {
        let k = diverged.iter().position(|d| *d == want_div).unwrap();
        let rep = dir.path().join(format!("replay{k}"));
        let o = run(&[
            "replay",
            out.to_str().unwrap(),
            "--plant",
            &k.to_string(),
            "--out",
            rep.to_str().unwrap(),
        ]);
        assert!(o.status.success());
        let m: serde_json::Value =
            serde_json::from_slice(&read(&rep.join("metrics.json"))).unwrap();
        assert_eq!(m["diverged"], want_div, "plant {k}");
        if !want_div {
            for (j, metric) in ["e_max", "e_ult", "e_rms", "u_max", "i_max"]
                .iter()
                .enumerate()
            {
                for joint in 0..3 {
                    let stored: f64 = rows[k][col(&format!("{metric}_{}", joint + 1))]
                        .parse()
                        .unwrap();
                    let got = m[metric][joint].as_f64().unwrap();
                    assert_eq!(
                        got, stored,
                        "replay of plant {k}: {metric}[{joint}] (metric #{j})"
                    );
                }
            }
        } else {
            let stored: f64 = rows[k][col("t_diverged")].parse().unwrap();
            assert_eq!(
                m["t_diverged"].as_f64().unwrap(),
                stored,
                "replay of plant {k}: t_diverged"
            );
        }
        assert!(rep.join("trajectory.csv").exists() && rep.join("fig1_tracking.png").exists());
    }
}

#[test]
fn killed_run_resumes_without_recomputing_finished_chunks() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("ref");
    let long = [
        "--set",
        "simulation.t_end=0.4",
        "--chunk",
        "2",
        "--threads",
        "1",
    ];
    assert!(campaign(&reference, &long).status.success());

    let out = dir.path().join("killed");
    let mut a = vec![
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        out.to_str().unwrap(),
        "--plants",
        "24",
    ];
    a.extend_from_slice(SMALL);
    a.extend_from_slice(&long);
    let mut child = bin()
        .args(&a)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // The finished chunks live in the work directory beside the output.
    let partial = dir.path().join(".killed.partial");
    let start = std::time::Instant::now();
    let done = |p: &Path| {
        std::fs::read_dir(p)
            .map(|d| {
                d.filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .ends_with(".csv")
                })
                .count()
            })
            .unwrap_or(0)
    };
    while done(&partial) < 3 {
        assert!(
            start.elapsed().as_secs() < 120,
            "no chunk finished in 2 minutes"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "run finished before it could be killed"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let finished = done(&partial);
    assert!(
        (3..12).contains(&finished),
        "{finished} chunks finished before the kill"
    );
    assert!(
        !out.join("plants.csv").exists(),
        "a killed run must not leave results"
    );

    // Without --resume the interrupted run is protected.
    let o = campaign(&out, &long);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));

    let o = campaign(&out, &[&long[..], &["--resume"]].concat());
    assert!(o.status.success());
    assert_same_outputs(&reference, &out, "killed+resumed vs uninterrupted");
    let manifest: serde_json::Value =
        serde_json::from_slice(&read(&out.join("manifest.json"))).unwrap();
    assert_eq!(
        manifest["chunks_resumed"].as_u64().unwrap() as usize,
        finished,
        "finished chunks must be reused"
    );
    assert_eq!(
        manifest["chunks_computed"].as_u64().unwrap() as usize,
        12 - finished,
        "only the missing chunks are computed"
    );
    assert!(!partial.exists(), "the partial run is cleaned up");
}

#[test]
fn bad_campaign_input_exits_2_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str], &str)] = &[
        (
            "low > high",
            &[
                "--set",
                "uncertainty.\"actual.l\"={ dist = \"uniform\", low = 0.07, high = 0.03 }",
            ],
            "uncertainty.\"actual.l\"",
        ),
        (
            "sd <= 0",
            &[
                "--set",
                "uncertainty.\"actual.km\"={ dist = \"normal\", mean = 100.0, sd = 0.0 }",
            ],
            "uncertainty.\"actual.km\"",
        ),
        (
            "can reach zero",
            &[
                "--set",
                "uncertainty.\"actual.r\"={ dist = \"uniform\", rel = 1.2 }",
            ],
            "uncertainty.\"actual.r\"",
        ),
        (
            "normal near zero",
            &[
                "--set",
                "uncertainty.\"actual.r\"={ dist = \"normal\", mean = 1.0, sd = 0.5 }",
            ],
            "truncnormal",
        ),
        (
            "unknown key path",
            &[
                "--set",
                "uncertainty.\"actual.mas\"={ dist = \"uniform\", rel = 0.1 }",
            ],
            "actual.mas",
        ),
        (
            "unknown distribution",
            &[
                "--set",
                "uncertainty.\"actual.l\"={ dist = \"gamma\", low = 0.03, high = 0.07 }",
            ],
            "gamma",
        ),
        ("zero plants", &["--plants", "0"], "sampling.plants"),
        ("shard s >= S", &["--shard", "3/3"], "--shard"),
    ];
    for (what, extra, needle) in cases {
        let out = dir.path().join("out");
        let o = campaign(&out, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains(needle),
            "{what}: stderr should name `{needle}`: {err}"
        );
        assert!(!out.exists(), "{what}: output written");
    }
    // An output directory that already holds results.
    let out = dir.path().join("done");
    assert!(campaign(&out, &["--plants", "2"]).status.success());
    let before = read(&out.join("plants.csv"));
    let o = campaign(&out, &["--plants", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(read(&out.join("plants.csv")), before);
    assert!(campaign(&out, &["--plants", "3", "--force"])
        .status
        .success());
    assert_ne!(read(&out.join("plants.csv")), before);
}

#[test]
fn slurm_array_variables_select_the_shard() {
    let dir = tempfile::tempdir().unwrap();
    let by_flag = dir.path().join("flag");
    let by_env = dir.path().join("env");
    assert!(campaign(&by_flag, &["--shard", "1/3"]).status.success());
    let mut a = vec![
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        by_env.to_str().unwrap(),
        "--plants",
        "24",
    ];
    a.extend_from_slice(SMALL);
    let o = bin()
        .args(&a)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_outputs(
        &by_flag,
        &by_env,
        "--shard 1/3 vs SLURM_ARRAY_TASK_ID=1 of 3",
    );
    let m: serde_json::Value =
        serde_json::from_slice(&read(&by_env.join("manifest.json"))).unwrap();
    assert_eq!(
        (m["first_plant"].as_u64(), m["end_plant"].as_u64()),
        (Some(8), Some(16))
    );
    // A task id outside the count is bad input.
    let fresh = dir.path().join("fresh");
    let mut a = vec![
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        fresh.to_str().unwrap(),
        "--plants",
        "24",
    ];
    a.extend_from_slice(SMALL);
    let o = bin()
        .args(&a)
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("SLURM_ARRAY_TASK_ID"));
    assert!(!fresh.exists());
}
