//! The Slurm scripts in `scripts/` without a cluster: the array task runs its shard through
//! the real binary, and the submission script submits the array and a dependent merge with the
//! options it was given, or refuses bad input before submitting (with stand-ins for `sbatch`,
//! which records its arguments, and `sinfo`). `tests/slurm_cluster.rs` runs them on a real
//! single-node cluster.

use std::path::Path;
use std::process::Command;

#[test]
fn array_task_runs_its_shard() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("campaign");
    let o = Command::new("bash")
        .arg("scripts/slurm-campaign.sbatch")
        .args(["scenarios/paper-mc.toml", root.to_str().unwrap()])
        .args(["--plants", "6", "--backend", "cpu"])
        .args([
            "--set",
            "simulation.t_end=0.02",
            "--set",
            "simulation.t_settle=0.01",
        ])
        .env("EDFJ_MC", env!("CARGO_BIN_EXE_edfj-mc"))
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_CPUS_PER_TASK", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root.join("shard-0001/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(
        (m["first_plant"].as_u64(), m["end_plant"].as_u64()),
        (Some(3), Some(6))
    );
}

/// A directory with stand-ins for `sbatch` (records its arguments and `EDFJ_MC`, answers job
/// ids 4242, 4243...; refuses the merge job when FAIL_MERGE is set) and `sinfo` (a cluster whose largest node has `cpus` CPUs).
struct FakeSlurm {
    dir: tempfile::TempDir,
}

impl FakeSlurm {
    fn new(cpus: u32) -> FakeSlurm {
        let dir = tempfile::tempdir().unwrap();
        let bin = dir.path().join("bin");
        std::fs::create_dir(&bin).unwrap();
        let log = dir.path().join("sbatch.log");
        let n = dir.path().join("n");
        std::fs::write(&n, "4242").unwrap();
        let sbatch = format!(
            "#!/usr/bin/env bash\n[[ -n $FAIL_MERGE && $* == *--dependency* ]] && exit 1\nprintf '%s\\n' \"$*\" \"EDFJ_MC=$EDFJ_MC\" >> {log}\nid=$(cat {n}); echo $((id + 1)) > {n}\necho \"$id;cluster\"\n",
            log = log.display(),
            n = n.display()
        );
        let sinfo = format!(
            "#!/usr/bin/env bash\n[ \"$*\" = \"-h -e -o %c\" ] || exit 1\necho 1\necho {cpus}\n"
        );
        for (name, text) in [("sbatch", sbatch), ("sinfo", sinfo)] {
            std::fs::write(bin.join(name), text).unwrap();
            Command::new("chmod")
                .arg("+x")
                .arg(bin.join(name))
                .status()
                .unwrap();
        }
        FakeSlurm { dir }
    }

    /// Runs slurm-submit.sh with `args` and environment `vars`.
    fn submit(&self, args: &[&str], vars: &[(&str, &str)]) -> std::process::Output {
        let path = format!(
            "{}:{}",
            self.dir.path().join("bin").display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let mut c = Command::new("bash");
        c.arg("scripts/slurm-submit.sh")
            .args(args)
            .env("PATH", path);
        c.env_remove("EDFJ_MC").env_remove("EDFJ_CPUS_PER_TASK");
        c.envs(vars.iter().copied()).output().unwrap()
    }

    /// The recorded submissions: (arguments, EDFJ_MC) per call.
    fn calls(&self) -> Vec<(String, String)> {
        let text = std::fs::read_to_string(self.dir.path().join("sbatch.log")).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines
            .chunks(2)
            .map(|c| (c[0].to_string(), c[1].to_string()))
            .collect()
    }
}

#[test]
fn submit_script_submits_the_array_and_a_dependent_merge() {
    let slurm = FakeSlurm::new(32);
    let root = slurm.dir.path().join("big");
    let bin = env!("CARGO_BIN_EXE_edfj-mc");
    let o = slurm.submit(
        &[
            "--partition=short",
            "--qos",
            "low",
            "--",
            "16",
            "scenarios/paper-mc.toml",
            root.to_str().unwrap(),
            "--plants",
            "1000000",
        ],
        &[("EDFJ_MC", bin)],
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("array job 4242 (16 shards) and merge job 4243"),
        "{stdout}"
    );
    let calls = slurm.calls();
    assert_eq!(calls.len(), 2, "two submissions: {calls:?}");
    let (array, merge) = (&calls[0].0, &calls[1].0);
    for needle in [
        "--array=0-15 ",
        "--cpus-per-task=16 ",
        "--partition=short --qos low ",
        "/scripts/slurm-campaign.sbatch ",
        "--plants 1000000",
        "/logs/%x-%A_%a.log",
    ] {
        assert!(
            array.contains(needle),
            "array submission lacks {needle:?}: {array}"
        );
    }
    for needle in [
        "--dependency=afterok:4242 ",
        "--kill-on-invalid-dep=yes ",
        "--partition=short --qos low ",
        " merge ",
        "/shard-0000 ",
        "/shard-0015 --out ",
        "/merged",
    ] {
        assert!(
            merge.contains(needle),
            "merge submission lacks {needle:?}: {merge}"
        );
    }
    assert!(!merge.contains("shard-0016"), "{merge}");
    // The binary travels to the jobs as an absolute path.
    let abs = std::fs::canonicalize(bin).unwrap();
    assert_eq!(calls[0].1, format!("EDFJ_MC={}", abs.display()));
    assert!(merge.contains(&abs.display().to_string()), "{merge}");
    assert!(root.join("logs").is_dir());
}

#[test]
fn submit_script_takes_the_cpu_count_and_resolves_a_relative_binary() {
    let slurm = FakeSlurm::new(2);
    let root = slurm.dir.path().join("small");
    // A relative EDFJ_MC, from the repository root (the tests' working directory).
    let bin = Path::new(env!("CARGO_BIN_EXE_edfj-mc"));
    let rel = bin.strip_prefix(std::env::current_dir().unwrap()).unwrap();
    let rel = rel.to_str().unwrap();
    let args = ["4", "scenarios/paper-mc.toml", root.to_str().unwrap()];
    let o = slurm.submit(&args, &[("EDFJ_MC", rel), ("EDFJ_CPUS_PER_TASK", "2")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let calls = slurm.calls();
    assert!(calls[0].0.contains("--cpus-per-task=2 "), "{}", calls[0].0);
    let abs = std::fs::canonicalize(bin).unwrap();
    assert_eq!(calls[0].1, format!("EDFJ_MC={}", abs.display()));
}

/// Environment variables (name, value).
type Vars<'a> = &'a [(&'a str, &'a str)];

#[test]
fn submit_script_refuses_bad_input_before_submitting() {
    let slurm = FakeSlurm::new(2);
    let root = slurm.dir.path().join("r");
    let root = root.to_str().unwrap();
    let bin = env!("CARGO_BIN_EXE_edfj-mc");
    let scn = "scenarios/paper-mc.toml";
    let cases: &[(&[&str], Vars, &str)] = &[
        // The default of 16 CPUs per task cannot run on a 2-CPU cluster: it would pend forever.
        (
            &["4", scn, root],
            &[("EDFJ_MC", bin)],
            "largest node has 2 CPUs",
        ),
        (
            &["4", scn, root],
            &[("EDFJ_MC", bin), ("EDFJ_CPUS_PER_TASK", "0")],
            "EDFJ_CPUS_PER_TASK",
        ),
        (
            &["-c", "2", "--", "4", scn, root],
            &[("EDFJ_MC", bin)],
            "EDFJ_CPUS_PER_TASK",
        ),
        (
            &["--partition=x", "4", scn, root],
            &[("EDFJ_MC", bin)],
            "--",
        ),
        (&["0", scn, root], &[("EDFJ_MC", bin)], "SHARDS"),
        (&["4", "nope.toml", root], &[("EDFJ_MC", bin)], "nope.toml"),
        (
            &["4", scn, root],
            &[("EDFJ_MC", "/no/such/edfj-mc")],
            "EDFJ_MC",
        ),
        (&["4", scn, root], &[("PATH", "/usr/bin:/bin")], "EDFJ_MC"),
    ];
    for (args, vars, needle) in cases {
        let o = slurm.submit(args, vars);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?} {vars:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?} {vars:?}: stderr should name {needle:?}: {err}"
        );
        assert!(slurm.calls().is_empty(), "{args:?}: submitted");
    }
}

#[test]
fn array_script_refuses_to_run_outside_an_array_or_without_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("campaign");
    let run = |vars: &[(&str, &str)]| {
        let mut c = Command::new("bash");
        c.arg("scripts/slurm-campaign.sbatch")
            .args(["scenarios/paper-mc.toml", root.to_str().unwrap()])
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env("EDFJ_MC", env!("CARGO_BIN_EXE_edfj-mc"));
        c.envs(vars.iter().copied()).output().unwrap()
    };
    let o = run(&[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an array task"));
    let o = run(&[
        ("SLURM_ARRAY_TASK_ID", "0"),
        ("EDFJ_MC", "/no/such/edfj-mc"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("EDFJ_MC"));
    assert!(!root.exists());
}

#[test]
fn submit_script_names_the_array_when_the_merge_cannot_be_submitted() {
    let slurm = FakeSlurm::new(32);
    let root = slurm.dir.path().join("r");
    let args = ["2", "scenarios/paper-mc.toml", root.to_str().unwrap()];
    let bin = env!("CARGO_BIN_EXE_edfj-mc");
    let o = slurm.submit(&args, &[("EDFJ_MC", bin), ("FAIL_MERGE", "1")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("array job 4242 was submitted") && err.contains(" merge "),
        "{err}"
    );
    assert_eq!(slurm.calls().len(), 1);
}
