//! The Slurm scripts in `scripts/`: the array task runs its shard through the real binary,
//! and the submission script submits the array and a dependent merge (with a stand-in
//! `sbatch` that records its arguments).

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

#[test]
fn submit_script_submits_the_array_and_a_dependent_merge() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    let log = dir.path().join("sbatch.log");
    let fake = bin.join("sbatch");
    std::fs::write(
        &fake,
        format!(
            "#!/usr/bin/env bash\necho \"$*\" >> {}\necho 4242\n",
            log.display()
        ),
    )
    .unwrap();
    Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let root = dir.path().join("big");
    let o = Command::new("bash")
        .arg("scripts/slurm-submit.sh")
        .args([
            "16",
            "scenarios/paper-mc.toml",
            root.to_str().unwrap(),
            "--plants",
            "1000000",
        ])
        .env("PATH", path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let calls = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = calls.lines().collect();
    assert_eq!(lines.len(), 2, "two submissions: {calls}");
    assert!(
        lines[0].contains("--array=0-15") && lines[0].contains("slurm-campaign.sbatch"),
        "{}",
        lines[0]
    );
    assert!(lines[0].contains("--plants 1000000"), "{}", lines[0]);
    assert!(
        lines[1].contains("--dependency=afterok:4242") && lines[1].contains("merge"),
        "{}",
        lines[1]
    );
    assert!(Path::new(&root).exists());
}
