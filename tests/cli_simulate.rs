//! The `simulate` command end to end: outputs, figures, and bad input (exit 2, key named,
//! nothing written).

mod common;

use common::{bin, read_csv_f64 as read_csv};
use std::path::{Path, PathBuf};

fn paper_text() -> String {
    std::fs::read_to_string("scenarios/paper.toml").unwrap()
}

/// Writes `text` as a scenario in `dir` and runs `simulate` on it.
fn simulate_text(dir: &Path, text: &str) -> (i32, String, PathBuf) {
    let scn = dir.join("s.toml");
    std::fs::write(&scn, text).unwrap();
    let out = dir.join("out");
    let o = bin()
        .args([
            "simulate",
            scn.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "cpu",
        ])
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).to_string(),
        out,
    )
}

#[test]
fn bad_scenarios_exit_2_name_the_key_and_write_nothing() {
    let paper = paper_text();
    let cases: Vec<(&str, String, &str, &str)> = vec![
        (
            "unknown key",
            paper.replace("[actual]", "[actual]\nmasss = 1.0"),
            "actual.masss",
            "unknown key",
        ),
        (
            "unknown section",
            format!("{paper}\n[bogus]\nx = 1\n"),
            "bogus",
            "unknown section",
        ),
        (
            "non-positive mass",
            paper.replace("mass = [1.5, 1.4, 2.1]", "mass = [1.5, -1.4, 2.1]"),
            "actual.mass",
            "positive",
        ),
        (
            "zero inductance",
            paper.replace("l = 0.048", "l = 0.0"),
            "actual.l",
            "positive",
        ),
        (
            "non-positive dt",
            paper.replace("dt = 2.0e-4", "dt = -1e-4"),
            "simulation.dt",
            "positive",
        ),
        (
            "wrong vector length",
            paper.replace("lambda = [8.0, 10.0, 15.0]", "lambda = [8.0, 10.0]"),
            "controller.lambda",
            "expected 3 values",
        ),
        (
            "non-number",
            paper.replace("km = 100.0", "km = \"stiff\""),
            "nominal.km",
            "expected a number",
        ),
        (
            "t_settle after t_end",
            paper.replace("t_settle = 0.5", "t_settle = 7.0"),
            "simulation.t_settle",
            "below t_end",
        ),
        (
            "malformed TOML",
            paper.replace("[actual]", "[actual"),
            "s.toml",
            "malformed TOML",
        ),
        (
            "missing inductance",
            paper.replace("l = 0.048", ""),
            "actual.l",
            "required",
        ),
    ];
    for (what, text, key, reason) in cases {
        let dir = tempfile::tempdir().unwrap();
        let (code, stderr, out) = simulate_text(dir.path(), &text);
        // t_settle = 7 with t_end overridden to 0.05 still fails on t_settle.
        assert_eq!(code, 2, "{what}: exit code {code}, stderr: {stderr}");
        assert!(
            stderr.contains(key),
            "{what}: stderr does not name `{key}`: {stderr}"
        );
        assert!(
            stderr.contains(reason),
            "{what}: stderr does not say `{reason}`: {stderr}"
        );
        assert!(!out.exists(), "{what}: output directory was created");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            leftovers.len(),
            1,
            "{what}: files left behind: {leftovers:?}"
        );
    }
}

#[test]
fn bad_set_override_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .args([
            "simulate",
            "scenarios/paper.toml",
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "cpu",
        ])
        .args(["--set", "actual.inductance=0.05"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {stderr}");
    assert!(stderr.contains("actual.inductance"), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn existing_results_are_not_clobbered_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = |extra: &[&str]| {
        bin()
            .args([
                "simulate",
                "scenarios/paper.toml",
                "--out",
                out.to_str().unwrap(),
                "--backend",
                "cpu",
            ])
            .args([
                "--set",
                "simulation.t_end=0.02",
                "--set",
                "simulation.t_settle=0.01",
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    assert_eq!(run(&[]).status.code(), Some(0));
    let before = std::fs::read(out.join("metrics.json")).unwrap();
    let o = run(&["--set", "controller.k=60"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(
        std::fs::read(out.join("metrics.json")).unwrap(),
        before,
        "results were overwritten"
    );
    let o = run(&["--set", "controller.k=60", "--force"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_ne!(std::fs::read(out.join("metrics.json")).unwrap(), before);
}

#[test]
fn adaptive_simulate_writes_evolving_networks_and_the_library_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("adaptive");
    let o = bin()
        .args([
            "simulate",
            "scenarios/adaptive.toml",
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "cpu",
            "--trace-every",
            "10",
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in [
        "trajectory.csv",
        "metrics.json",
        "manifest.json",
        "fig1_tracking.png",
        "fig2_networks.png",
        "fig3_weights.png",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{f} missing or empty");
    }
    let (header, rows) = read_csv(&out.join("trajectory.csv"));
    assert_eq!(header.len(), 40, "trajectory.csv columns: {header:?}");
    assert_eq!(rows.len(), 1001, "1 s at dt 1e-4, every 10th sample");
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    for name in [
        "wr_norm1", "wa_norm2", "we_norm3", "xi_r1", "xi_a2", "xi_e3", "g_hat1",
    ] {
        let c = col(name);
        let first = rows[0][c];
        let max_change = rows
            .iter()
            .map(|r| (r[c] - first).abs())
            .fold(0.0, f64::max);
        // Weight norms start at √N (d = 1); they must move by a visible amount.
        assert!(
            max_change > 1e-3,
            "{name} does not evolve: start {first}, max change {max_change:e}"
        );
    }
    // metrics.json equals the library's CPU backend run of the plant (in the lanes'
    // arithmetic where the lane path is the default), and the f64 reference within the lane
    // path's bound.
    let scn = edfj_mc::scenario::load_file(Path::new("scenarios/adaptive.toml"), &[]).unwrap();
    let reference = edfj_mc::sim::run::simulate::<f64>(&scn.run, None).metrics;
    use edfj_mc::backend::{cpu::CpuBackend, Backend, Precision};
    let backend = CpuBackend::new(Precision::F64, 1).unwrap();
    let lib = backend.simulate_traced(&scn.run, 10).unwrap().metrics;
    let lanes = backend.lanes();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    /// The lane path's bound against the f64 reference (tests/lanes.rs).
    const REL: f64 = 1e-9;
    for j in 0..3 {
        for (name, want, f64_ref) in [
            ("e_rms", lib.e_rms[j], reference.e_rms[j]),
            ("u_max", lib.u_max[j], reference.u_max[j]),
        ] {
            let got = json[name][j].as_f64().unwrap();
            assert_eq!(got, want, "{name}[{j}] (CPU backend, {lanes} lanes)");
            assert!(
                (got - f64_ref).abs() <= REL * f64_ref.abs(),
                "{name}[{j}]: {got} against the f64 reference {f64_ref}"
            );
        }
    }
    assert_eq!(json["diverged"], serde_json::Value::Bool(false));
}
