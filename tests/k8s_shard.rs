//! Kubernetes indexed Jobs without a cluster: `JOB_COMPLETION_INDEX` with `EDFJ_SHARD_COUNT`
//! selects the same plants as `--shard`, `--shard` and Slurm's variables take precedence, bad
//! values exit 2 naming the variables before creating anything, and `scripts/k8s-campaign.yaml`
//! is consistent (an Indexed Job whose completions, parallelism and EDFJ_SHARD_COUNT agree).

use std::path::Path;
use std::process::{Command, Output};

const SHARD_VARS: [&str; 4] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_COUNT",
    "JOB_COMPLETION_INDEX",
    "EDFJ_SHARD_COUNT",
];

/// A 24-plant campaign with a short horizon into `out`, with exactly the shard variables
/// `vars` set (the others removed, in case the tests themselves run in a cluster job).
fn campaign(out: &Path, extra: &[&str], vars: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_edfj-mc"));
    c.args(["run", "scenarios/paper-mc.toml", "--out"])
        .arg(out)
        .args(["--plants", "24", "--backend", "cpu"])
        .args(["--set", "simulation.t_end=0.1"])
        .args(["--set", "simulation.t_settle=0.05"])
        .args(extra);
    for v in SHARD_VARS {
        c.env_remove(v);
    }
    c.envs(vars.iter().copied());
    c.output().unwrap()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn plant_range(out: &Path) -> (u64, u64) {
    let m: serde_json::Value = serde_json::from_slice(&read(&out.join("manifest.json"))).unwrap();
    (
        m["first_plant"].as_u64().unwrap(),
        m["end_plant"].as_u64().unwrap(),
    )
}

fn assert_ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn job_completion_index_selects_the_same_plants_as_shard() {
    let dir = tempfile::tempdir().unwrap();
    for index in 0..3 {
        let by_flag = dir.path().join(format!("flag-{index}"));
        let by_env = dir.path().join(format!("k8s-{index}"));
        let s = format!("{index}/3");
        assert_ok(&campaign(&by_flag, &["--shard", &s], &[]), "--shard");
        let i = index.to_string();
        let vars = [
            ("JOB_COMPLETION_INDEX", i.as_str()),
            ("EDFJ_SHARD_COUNT", "3"),
        ];
        let o = campaign(&by_env, &[], &vars);
        assert_ok(&o, "JOB_COMPLETION_INDEX");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("from JOB_COMPLETION_INDEX"),
            "the run names where its shard came from: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let range = plant_range(&by_env);
        assert_eq!(range, plant_range(&by_flag), "shard {s}");
        assert_eq!(range, (8 * index, 8 * index + 8), "shard {s}");
        for f in ["plants.csv", "plants.parquet", "summary.json"] {
            assert!(
                read(&by_flag.join(f)) == read(&by_env.join(f)),
                "shard {s}: {f} differs between --shard and JOB_COMPLETION_INDEX"
            );
        }
    }
}

#[test]
fn shard_flag_then_slurm_then_kubernetes() {
    let dir = tempfile::tempdir().unwrap();
    let k8s = [("JOB_COMPLETION_INDEX", "0"), ("EDFJ_SHARD_COUNT", "2")];
    let flag = dir.path().join("flag");
    assert_ok(&campaign(&flag, &["--shard", "2/3"], &k8s), "--shard");
    assert_eq!(plant_range(&flag), (16, 24));
    let slurm = dir.path().join("slurm");
    let vars = [
        ("SLURM_ARRAY_TASK_ID", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
        // Not read: Slurm's variables apply first.
        ("JOB_COMPLETION_INDEX", "7"),
        ("EDFJ_SHARD_COUNT", "x"),
    ];
    assert_ok(&campaign(&slurm, &[], &vars), "Slurm");
    assert_eq!(plant_range(&slurm), (6, 12));
    let kube = dir.path().join("k8s");
    assert_ok(&campaign(&kube, &[], &k8s), "Kubernetes");
    assert_eq!(plant_range(&kube), (0, 12));
}

/// Environment variables (name, value).
type Vars<'a> = &'a [(&'a str, &'a str)];

#[test]
fn bad_kubernetes_variables_exit_2_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(Vars, &[&str])] = &[
        (
            &[("JOB_COMPLETION_INDEX", "1")],
            &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT"],
        ),
        (
            &[("EDFJ_SHARD_COUNT", "4")],
            &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "4"), ("EDFJ_SHARD_COUNT", "4")],
            &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT", "below"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "one"), ("EDFJ_SHARD_COUNT", "4")],
            &["JOB_COMPLETION_INDEX=`one`", "not a number"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "1"), ("EDFJ_SHARD_COUNT", "4.0")],
            &["EDFJ_SHARD_COUNT=`4.0`", "not a number"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "0"), ("EDFJ_SHARD_COUNT", "0")],
            &["EDFJ_SHARD_COUNT", "at least 1"],
        ),
    ];
    for (vars, needles) in cases {
        let out = dir.path().join("nested/out");
        let o = campaign(&out, &[], vars);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{vars:?}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{vars:?}: stderr should name `{n}`: {err}");
        }
        assert!(
            !dir.path().join("nested").exists(),
            "{vars:?}: created the output's parent"
        );
    }
}

#[test]
fn run_help_documents_the_kubernetes_variables() {
    let o = Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args(["run", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    for v in SHARD_VARS {
        assert!(help.contains(v), "run --help should name {v}: {help}");
    }
}

/// The value of the first `key: value` line at or after line `from`.
fn value_after(lines: &[&str], from: usize, key: &str) -> Option<(usize, String)> {
    lines.iter().enumerate().skip(from).find_map(|(i, l)| {
        let rest = l.trim_start().strip_prefix(key)?.strip_prefix(':')?;
        Some((i, rest.trim().trim_matches('"').to_string()))
    })
}

/// Without a YAML parser (none is a dependency): the manifest's Indexed Job and merge Job
/// hold what the README promises, and the numbers that must agree do.
#[test]
fn k8s_manifest_is_consistent() {
    let text = std::fs::read_to_string("scripts/k8s-campaign.yaml").unwrap();
    let docs: Vec<&str> = text.split("\n---\n").collect();
    let kinds: Vec<String> = docs
        .iter()
        .map(|d| {
            let lines: Vec<&str> = d.lines().collect();
            value_after(&lines, 0, "kind")
                .map(|v| v.1)
                .unwrap_or_default()
        })
        .collect();
    assert_eq!(kinds, ["PersistentVolumeClaim", "Job", "Job"]);
    let job: Vec<&str> = docs[1].lines().collect();
    let get = |key: &str| value_after(&job, 0, key).map(|v| v.1);
    assert_eq!(get("completionMode").as_deref(), Some("Indexed"));
    let completions = get("completions").unwrap();
    assert_eq!(get("parallelism"), Some(completions.clone()));
    let (at, name) = value_after(&job, 0, "- name").unwrap();
    assert_eq!(name, "edfj-mc", "the container comes first");
    let (at, env) = value_after(&job, at + 1, "- name").unwrap();
    assert_eq!(env, "EDFJ_SHARD_COUNT");
    assert_eq!(value_after(&job, at, "value").unwrap().1, completions);
    let job = docs[1];
    for needle in [
        "- run\n",
        "- --resume\n",
        "- /results/paper-mc/shard-$(JOB_COMPLETION_INDEX)\n",
        "accessModes: [ReadWriteMany]",
    ] {
        assert!(
            (docs[0].to_string() + job).contains(needle),
            "k8s-campaign.yaml: {needle:?}"
        );
    }
    assert!(
        !job.contains("--shard"),
        "the shard comes from the environment"
    );
    assert!(
        docs[2].contains("edfj-mc merge /results/paper-mc/shard-* --out /results/paper-mc/merged")
    );
    for (d, step) in docs.iter().zip(["shards", "shards", "merge"]) {
        assert!(d.contains(&format!("edfj-mc/step: {step}\n")), "{d}");
    }
}
