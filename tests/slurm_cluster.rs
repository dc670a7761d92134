//! The Slurm scripts on a real single-node cluster (`scripts/slurm-local-cluster.sh`: munged,
//! slurmctld and slurmd from Debian's packages, on localhost): `scripts/slurm-submit.sh` runs a
//! small campaign as 4 array tasks and a dependent merge job, and
//! - the merged `plants.csv` and `summary.json` are byte-identical to an unsharded run;
//! - a task requeued while running (`scontrol requeue`) continues with `--resume` (it keeps its
//!   finished chunks) and the merge is still byte-identical;
//! - a failing task shows as FAILED in `sacct` (job completion records) and its merge job is
//!   cancelled without writing a result; after fixing the cause, requeueing that task and
//!   merging give the same bytes again.
//!
//! Each test starts its own cluster in a temporary directory and stops it (every daemon, by
//! pid) when it ends, also when an assertion fails. The tests run one at a time. Skipped when
//! Slurm is not installed, unless `EDFJ_REQUIRE_SLURM=1`, which makes a cluster that cannot
//! start (or cannot be installed) a failure. Needs root.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The campaign: 48 plants, 12 per shard, 2 per chunk, a horizon long enough (≈ 0.1 s per
/// plant) to catch a task between its first chunk and its last.
const CAMPAIGN: &[&str] = &[
    "--plants",
    "48",
    "--backend",
    "cpu",
    "--chunk",
    "2",
    "--set",
    "simulation.t_end=2",
    "--set",
    "simulation.t_settle=1",
];
const SHARDS: usize = 4;
const TERMINAL: &[&str] = &[
    "COMPLETED",
    "FAILED",
    "CANCELLED",
    "TIMEOUT",
    "NODE_FAIL",
    "OUT_OF_MEMORY",
    "BOOT_FAIL",
    "DEADLINE",
    "PREEMPTED",
];

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_edfj-mc")
}

/// A running cluster; dropping it stops its daemons (then removes its directory).
struct Cluster {
    dir: tempfile::TempDir,
    conf: PathBuf,
}

impl Cluster {
    /// Starts a cluster, or `None` (skip) when Slurm is not installed and not required.
    fn start() -> Option<Cluster> {
        let required = std::env::var("EDFJ_REQUIRE_SLURM").as_deref() == Ok("1");
        if !required && !installed() {
            eprintln!("skipped: Slurm is not installed (EDFJ_REQUIRE_SLURM=1 installs it)");
            return None;
        }
        let dir = tempfile::tempdir().unwrap();
        // A port of its own per test process, so that clusters of concurrent runs do not meet.
        let port = 20000 + 2 * (std::process::id() % 4000);
        let o = Command::new("timeout")
            .args(["600", "bash", "scripts/slurm-local-cluster.sh", "start"])
            .arg(dir.path())
            .env("EDFJ_SLURM_PORT", port.to_string())
            // Only a required test may install packages.
            .env("EDFJ_SLURM_INSTALL", if required { "1" } else { "0" })
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        let conf = stdout
            .lines()
            .find_map(|l| l.strip_prefix("SLURM_CONF="))
            .map(PathBuf::from);
        let cluster = Cluster {
            conf: conf.clone().unwrap_or_default(),
            dir,
        };
        match conf {
            Some(_) if o.status.success() => Some(cluster),
            _ => {
                let why = format!(
                    "cannot start a Slurm cluster: {}{}",
                    stdout,
                    String::from_utf8_lossy(&o.stderr)
                );
                assert!(!required, "EDFJ_REQUIRE_SLURM=1: {why}");
                eprintln!("skipped: {why}");
                None
            }
        }
    }

    /// A command with this cluster's SLURM_CONF and the campaign's environment.
    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf)
            .env("EDFJ_MC", bin())
            .env("EDFJ_CPUS_PER_TASK", "1");
        c
    }

    /// Runs a Slurm client command (bounded) and returns its stdout; panics on failure.
    fn query(&self, program: &str, args: &[&str]) -> String {
        let o = self
            .cmd("timeout")
            .arg("60")
            .arg(program)
            .args(args)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{program} {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Submits the campaign into `root` with `scripts/slurm-submit.sh`: (array job, merge job).
    fn submit(&self, root: &Path) -> (String, String) {
        let o = self
            .cmd("timeout")
            .args([
                "120",
                "bash",
                "scripts/slurm-submit.sh",
                &SHARDS.to_string(),
            ])
            .arg("scenarios/paper-mc.toml")
            .arg(root)
            .args(CAMPAIGN)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        // "submitted array job A (4 shards) and merge job M into …"
        let words: Vec<&str> = out.split_whitespace().collect();
        let id = |kind: &str| {
            let i = words.windows(2).position(|w| w == [kind, "job"]);
            let id = i.and_then(|i| words.get(i + 2)).copied().unwrap_or("");
            assert!(
                !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()),
                "{kind} job id `{id}` in: {out}"
            );
            id.to_string()
        };
        (id("array"), id("merge"))
    }

    /// The jobs of `id` (an array gives one record per task) from `scontrol show job`.
    fn jobs(&self, id: &str) -> Vec<Job> {
        self.query("scontrol", &["-o", "show", "job", id])
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(Job::parse)
            .collect()
    }

    /// Waits (at most `limit`) until every job of `ids` has ended, and returns them.
    fn wait_ended(&self, ids: &[&str], limit: Duration) -> Vec<Job> {
        let start = Instant::now();
        loop {
            let jobs: Vec<Job> = ids.iter().flat_map(|id| self.jobs(id)).collect();
            if jobs.iter().all(|j| TERMINAL.contains(&j.get("JobState"))) {
                return jobs;
            }
            assert!(
                start.elapsed() < limit,
                "jobs {ids:?} still not ended after {limit:?}: {:?}\n{}",
                jobs.iter()
                    .map(|j| (j.get("JobId"), j.get("JobState"), j.get("Reason")))
                    .collect::<Vec<_>>(),
                self.log_tail()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// `sacct -c` (job completion records): (raw job id, state, exit code) per record.
    fn sacct(&self, raw_ids: &[&str]) -> Vec<(String, String, String)> {
        let ids = raw_ids.join(",");
        self.query(
            "sacct",
            &["-c", "-n", "-P", "-o", "jobid,state,exitcode", "-j", &ids],
        )
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('|').collect();
            (f.len() == 3).then(|| (f[0].into(), f[1].into(), f[2].into()))
        })
        .collect()
    }

    fn log_tail(&self) -> String {
        let mut s = String::new();
        for f in ["slurmctld.log", "slurmd.log"] {
            let text = std::fs::read_to_string(self.dir.path().join(f)).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            s += &format!(
                "--- {f}\n{}\n",
                lines[lines.len().saturating_sub(15)..].join("\n")
            );
        }
        s
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let o = Command::new("timeout")
            .args(["120", "bash", "scripts/slurm-local-cluster.sh", "stop"])
            .arg(self.dir.path())
            .output();
        match o {
            Ok(o) if o.status.success() => {}
            Ok(o) => eprintln!(
                "stopping the cluster in {}: {}",
                self.dir.path().display(),
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) => eprintln!("stopping the cluster: {e}"),
        }
    }
}

/// One `scontrol show job -o` record.
struct Job(Vec<(String, String)>);

impl Job {
    fn parse(line: &str) -> Job {
        Job(line
            .split_whitespace()
            .filter_map(|w| w.split_once('='))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect())
    }
    fn get(&self, key: &str) -> &str {
        self.0
            .iter()
            .find(|(k, _)| k == key)
            .map_or("", |(_, v)| v.as_str())
    }
}

fn installed() -> bool {
    ["munged", "slurmctld", "slurmd", "sbatch", "sacct"]
        .iter()
        .all(|c| {
            ["/usr/sbin", "/usr/bin", "/usr/local/sbin", "/usr/local/bin"]
                .iter()
                .any(|d| Path::new(d).join(c).exists())
        })
}

/// One cluster test at a time (each has its own cluster on a 2-CPU node).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The unsharded run of the campaign (computed once per test process).
fn reference() -> &'static Path {
    static REF: OnceLock<PathBuf> = OnceLock::new();
    REF.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("slurm-cluster-reference");
        let o = run(Command::new(bin())
            .args(["run", "scenarios/paper-mc.toml", "--force", "--out"])
            .arg(&out)
            .args(CAMPAIGN));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    })
}

fn run(c: &mut Command) -> Output {
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(v);
    }
    c.env_remove("EDFJ_SHARD_COUNT").output().unwrap()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn assert_same_as_unsharded(merged: &Path, what: &str) {
    for f in ["plants.csv", "plants.parquet", "summary.json"] {
        assert!(
            read(&merged.join(f)) == read(&reference().join(f)),
            "{what}: {f} of {} differs from the unsharded run",
            merged.display()
        );
    }
}

fn manifest(shard: &Path) -> serde_json::Value {
    serde_json::from_slice(&read(&shard.join("manifest.json"))).unwrap()
}

fn shard_dir(root: &Path, s: usize) -> PathBuf {
    root.join(format!("shard-{s:04}"))
}

/// The work directory of shard `s` (its progress and finished chunks, beside the output).
fn work_dir(root: &Path, s: usize) -> PathBuf {
    root.join(format!(".shard-{s:04}.partial"))
}

/// The record of array task `s` among `jobs`.
fn task<'a>(jobs: &'a [Job], array: &str, s: usize) -> &'a Job {
    jobs.iter()
        .find(|j| j.get("ArrayJobId") == array && j.get("ArrayTaskId") == s.to_string())
        .unwrap_or_else(|| panic!("no record of task {array}_{s}"))
}

const LIMIT: Duration = Duration::from_secs(180);

#[test]
fn array_and_merge_give_the_unsharded_bytes() {
    let _serial = serial();
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let root = cluster.dir.path().join("campaign");
    // More CPUs per task than the node has: refused, rather than left pending forever.
    let cpus: usize = cluster
        .query("sinfo", &["-h", "-e", "-o", "%c"])
        .trim()
        .parse()
        .unwrap();
    let o = cluster
        .cmd("timeout")
        .args(["60", "bash", "scripts/slurm-submit.sh", "4"])
        .arg("scenarios/paper-mc.toml")
        .arg(&root)
        .env("EDFJ_CPUS_PER_TASK", (cpus + 1).to_string())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let msg = format!(
        "EDFJ_CPUS_PER_TASK={}, but the largest node has {cpus} CPUs",
        cpus + 1
    );
    assert!(err.contains(&msg), "{err}");
    assert_eq!(
        cluster.query("squeue", &["-h"]).trim(),
        "",
        "nothing submitted"
    );

    let (array, merge) = cluster.submit(&root);
    let jobs = cluster.wait_ended(&[&array, &merge], LIMIT);
    for j in &jobs {
        assert_eq!(
            (j.get("JobState"), j.get("ExitCode")),
            ("COMPLETED", "0:0"),
            "job {} {}",
            j.get("JobId"),
            j.get("JobName")
        );
    }
    for s in 0..SHARDS {
        let m = manifest(&shard_dir(&root, s));
        assert_eq!(m["shard"]["index"], s, "task {s} ran shard {s}");
        assert_eq!(m["shard"]["count"], SHARDS);
        assert_eq!(
            m["device"].as_str().map(|d| d.contains("(1 threads)")),
            Some(true)
        );
        let log = std::fs::read_to_string(root.join(format!("logs/edfj-mc-{array}_{s}.log")));
        assert!(log.unwrap().contains("from SLURM_ARRAY_TASK_ID"));
    }
    assert_same_as_unsharded(&root.join("merged"), "4 array tasks merged");
    // Accounting: every task and the merge recorded as completed.
    let raw: Vec<&str> = jobs.iter().map(|j| j.get("JobId")).collect();
    let records = cluster.sacct(&raw);
    for id in &raw {
        assert!(
            records
                .iter()
                .any(|r| &r.0 == id && r.1 == "COMPLETED" && r.2 == "0:0"),
            "sacct -c: no COMPLETED record of job {id}: {records:?}"
        );
    }
}

#[test]
fn a_task_requeued_while_running_resumes_and_the_merge_is_unchanged() {
    let _serial = serial();
    let Some(cluster) = Cluster::start() else {
        return;
    };
    reference();
    let root = cluster.dir.path().join("campaign");
    let (array, merge) = cluster.submit(&root);
    // Catch task 1 after its first chunk and before its last (of 6).
    let partial = work_dir(&root, 1);
    let start = Instant::now();
    while !std::fs::read_dir(&partial).is_ok_and(|d| {
        d.flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".csv"))
    }) {
        assert!(
            start.elapsed() < LIMIT,
            "task 1 wrote no chunk in {LIMIT:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let target = format!("{array}_1");
    cluster.query("scontrol", &["requeue", &target]);
    let jobs = cluster.wait_ended(&[&array, &merge], LIMIT);
    for j in &jobs {
        assert_eq!(j.get("JobState"), "COMPLETED", "job {}", j.get("JobId"));
    }
    let t1 = task(&jobs, &array, 1);
    assert_eq!(t1.get("Restarts"), "1", "task 1 was requeued once");
    let m = manifest(&shard_dir(&root, 1));
    let (computed, resumed) = (m["chunks_computed"].as_u64(), m["chunks_resumed"].as_u64());
    assert!(
        resumed >= Some(1) && computed >= Some(1),
        "task 1 should have been requeued between its first and last chunk and resumed: \
         computed {computed:?}, resumed {resumed:?} (the requeue came too late?)"
    );
    let log = std::fs::read_to_string(root.join(format!("logs/edfj-mc-{target}.log"))).unwrap();
    assert!(
        log.contains("DUE TO JOB REQUEUE") && log.contains("(restart 1)"),
        "{log}"
    );
    assert_same_as_unsharded(&root.join("merged"), "with task 1 requeued");
    // Accounting: the interrupted run and the completed rerun of task 1.
    let raw = t1.get("JobId");
    let records = cluster.sacct(&[raw]);
    assert!(
        records.len() >= 2,
        "sacct -c: two runs of job {raw}: {records:?}"
    );
    assert_eq!(records.last().map(|r| r.1.as_str()), Some("COMPLETED"));
}

#[test]
fn a_failing_task_shows_in_sacct_and_the_merge_writes_nothing() {
    let _serial = serial();
    let Some(cluster) = Cluster::start() else {
        return;
    };
    let root = cluster.dir.path().join("campaign");
    // Task 2's output holds an interrupted run that is not one of this campaign's: exit 2.
    let bad = work_dir(&root, 2);
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("progress.json"), "{}").unwrap();
    let (array, merge) = cluster.submit(&root);
    let jobs = cluster.wait_ended(&[&array, &merge], LIMIT);
    let t2 = task(&jobs, &array, 2);
    assert_eq!((t2.get("JobState"), t2.get("ExitCode")), ("FAILED", "2:0"));
    for s in [0, 1, 3] {
        assert_eq!(task(&jobs, &array, s).get("JobState"), "COMPLETED");
    }
    let m = jobs.iter().find(|j| j.get("JobId") == merge).unwrap();
    assert_eq!(m.get("JobState"), "CANCELLED", "the merge never runs");
    assert!(!root.join("merged").exists(), "merge wrote a result");
    let log = std::fs::read_to_string(root.join(format!("logs/edfj-mc-{array}_2.log"))).unwrap();
    assert!(log.contains("progress.json"), "{log}");
    let records = cluster.sacct(&[t2.get("JobId"), &merge]);
    let has = |id: &str, state: &str, code: &str| {
        records
            .iter()
            .any(|r| r.0 == id && r.1 == state && r.2 == code)
    };
    assert!(
        has(t2.get("JobId"), "FAILED", "2:0"),
        "sacct -c: {records:?}"
    );
    assert!(has(&merge, "CANCELLED", "0:0"), "sacct -c: {records:?}");

    // The README's recovery: remove the cause, requeue the task (it keeps the array's shard
    // count, a new --array=2 submission would not), merge.
    reference();
    std::fs::remove_dir_all(work_dir(&root, 2)).unwrap();
    cluster.query("scontrol", &["requeue", &format!("{array}_2")]);
    let jobs = cluster.wait_ended(&[&array], LIMIT);
    assert_eq!(task(&jobs, &array, 2).get("JobState"), "COMPLETED");
    let mut c = Command::new(bin());
    c.arg("merge");
    for s in 0..SHARDS {
        c.arg(shard_dir(&root, s));
    }
    let o = run(c.arg("--out").arg(root.join("merged")));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_as_unsharded(&root.join("merged"), "after requeueing the failed task");
}
