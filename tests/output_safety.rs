//! Output safety under concurrency, kills and partial failures (issue 10, docs/guarantees.md):
//! one lock per output, one atomic publish, nothing clobbered, bad input changes nothing.
//! Kill points are reached deterministically through the `EDFJ_FAULT` test hook.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A small campaign: 16 plants in chunks of 4, 100 steps each.
const SMALL: &[&str] = &[
    "--backend",
    "cpu",
    "--threads",
    "1",
    "--plants",
    "16",
    "--chunk",
    "4",
    "--set",
    "simulation.t_end=0.02",
    "--set",
    "simulation.t_settle=0.01",
];

/// The binary with no shard variables and no fault hook from the environment.
fn edfj() -> Command {
    let mut c = common::bin();
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
        "EDFJ_SHARD_COUNT",
        "EDFJ_FAULT",
    ] {
        c.env_remove(v);
    }
    c
}

/// `run scenarios/paper-mc.toml --out OUT SMALL… extra…` as a command.
fn run_cmd(out: &Path, extra: &[&str]) -> Command {
    let mut c = edfj();
    c.args(["run", "scenarios/paper-mc.toml", "--out"])
        .arg(out)
        .args(SMALL)
        .args(extra);
    c
}

fn run(out: &Path, extra: &[&str]) -> Output {
    run_cmd(out, extra).output().unwrap()
}

fn run_with_fault(out: &Path, extra: &[&str], fault: &str) -> Output {
    run_cmd(out, extra)
        .env("EDFJ_FAULT", fault)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output, what: &str) {
    assert_eq!(o.status.code(), Some(0), "{what}: {}", stderr(o));
}

fn exits_2(o: &Output, what: &str, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    assert!(
        err.contains(needle),
        "{what}: expected `{needle}` in: {err}"
    );
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `a` and `b` hold the same campaign result (plants.csv, plants.parquet, summary.json and
/// the histogram tables; report.html and manifest.json carry wall times).
fn assert_same_result(a: &Path, b: &Path, what: &str) {
    let mut files = vec![
        "plants.csv".to_string(),
        "plants.parquet".to_string(),
        "summary.json".to_string(),
    ];
    for e in std::fs::read_dir(a.join("histograms")).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        if n.ends_with(".csv") {
            files.push(format!("histograms/{n}"));
        }
    }
    for f in files {
        assert!(
            read(&a.join(&f)) == read(&b.join(&f)),
            "{what}: {f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    let seed = |d: &Path| manifest(d)["seed"].clone();
    assert_eq!(seed(a), seed(b), "{what}: manifest seeds");
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&read(&dir.join("manifest.json"))).unwrap()
}

/// Every path under `dir` with its content (files), its target (links) or nothing (dirs),
/// and its permission bits.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (Option<Vec<u8>>, u32)> {
    use std::os::unix::fs::PermissionsExt;
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let md = std::fs::symlink_metadata(&p).unwrap();
            let content = if md.file_type().is_symlink() {
                Some(
                    std::fs::read_link(&p)
                        .unwrap()
                        .into_os_string()
                        .into_encoded_bytes(),
                )
            } else if md.is_dir() {
                stack.push(p.clone());
                None
            } else {
                Some(std::fs::read(&p).unwrap())
            };
            out.insert(
                p.strip_prefix(dir).unwrap().to_path_buf(),
                (content, md.permissions().mode()),
            );
        }
    }
    out
}

/// The entries of `dir` whose names contain `name` (the output, its lock and work dir).
fn entries_named(dir: &Path, name: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(name))
        .collect();
    v.sort();
    v
}

/// Whether process `pid` is stopped (state `T` in /proc), polled for at most 60 s.
fn wait_stopped(pid: u32) {
    let start = Instant::now();
    loop {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let state = stat
            .rsplit(')')
            .next()
            .and_then(|r| r.split_whitespace().next());
        if state == Some("T") {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "process {pid} did not stop at its lock: {stat}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn concurrent_runs_one_refuses_and_the_other_equals_a_solo_run() {
    let dir = tempfile::tempdir().unwrap();
    let solo1 = dir.path().join("solo1");
    let solo2 = dir.path().join("solo2");
    ok(&run(&solo1, &["--seed", "1"]), "solo seed 1");
    ok(&run(&solo2, &["--seed", "2"]), "solo seed 2");

    // Deterministic: the first run stops once it holds the lock; the second is refused,
    // naming it; the first then completes as if alone.
    let x = dir.path().join("x");
    let mut first = run_cmd(&x, &["--seed", "1"])
        .env("EDFJ_FAULT", "stop-after-lock")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_stopped(first.id());
    let second = run(&x, &["--seed", "2"]);
    exits_2(&second, "second run", &format!("pid {}", first.id()));
    assert!(stderr(&second).contains("in use by another edfj-mc process"));
    let resumed = Command::new("kill")
        .args(["-CONT", &first.id().to_string()])
        .status()
        .unwrap();
    assert!(resumed.success());
    assert!(first.wait().unwrap().success(), "the first run completes");
    assert_same_result(&x, &solo1, "the run that held the lock");
    assert_eq!(
        entries_named(dir.path(), "x"),
        ["x"],
        "no lock or work left"
    );

    // Racing: exactly one of two simultaneous runs writes the output, and it equals its
    // solo run.
    for trial in 0..5 {
        let z = dir.path().join(format!("z{trial}"));
        let children: Vec<_> = ["1", "2"]
            .iter()
            .map(|s| {
                run_cmd(&z, &["--seed", s])
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        let outs: Vec<Output> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let codes: Vec<_> = outs.iter().map(|o| o.status.code()).collect();
        let winner = match codes.as_slice() {
            [Some(0), Some(2)] => &solo1,
            [Some(2), Some(0)] => &solo2,
            _ => panic!(
                "trial {trial}: expected one success and one refusal, got {codes:?}: {} | {}",
                stderr(&outs[0]),
                stderr(&outs[1])
            ),
        };
        assert_same_result(&z, winner, "the run that won the race");
    }
}

/// The kill points of a run, in order (EDFJ_FAULT names).
const KILL_POINTS: &[&str] = &[
    "after-lock",
    "after-progress",
    "after-chunk-2",
    "after-plants-csv",
    "after-stage-commit",
    "after-exchange",
    "no-exchange,after-old-moved",
    "after-publish",
];

#[test]
fn every_kill_point_leaves_the_old_output_a_resumable_one_or_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old");
    let new = dir.path().join("new");
    ok(&run(&old, &["--seed", "1"]), "seed 1");
    ok(&run(&new, &["--seed", "5"]), "seed 5");
    for (i, point) in KILL_POINTS.iter().enumerate() {
        // A --force rerun over an earlier result, killed at `point`.
        let y = dir.path().join(format!("y{i}"));
        let copied = Command::new("cp").arg("-a").arg(&old).arg(&y).status();
        assert!(copied.unwrap().success());
        let o = run_with_fault(&y, &["--seed", "5", "--force"], point);
        assert_eq!(o.status.code(), None, "{point}: killed: {}", stderr(&o));
        let name = format!("y{i}");
        if y.join("manifest.json").exists() {
            let seed = manifest(&y)["seed"].as_u64();
            let whole = if seed == Some(1) { &old } else { &new };
            assert_same_result(&y, whole, &format!("{point}: what the output holds"));
        } else {
            assert_eq!(
                *point, "no-exchange,after-old-moved",
                "only then is it absent"
            );
        }
        let r = run(&y, &["--seed", "5", "--resume"]);
        if *point == "after-lock" {
            // Nothing was started: the old result is intact and is not this campaign.
            exits_2(&r, point, "different campaign");
            assert_same_result(&y, &old, "after-lock");
            ok(&run(&y, &["--seed", "5", "--force"]), "rerun");
        } else {
            ok(&r, &format!("{point}: --resume"));
        }
        assert_same_result(&y, &new, &format!("{point}: resumed"));
        assert_eq!(entries_named(dir.path(), &name), [name.as_str()], "{point}");

        // A fresh run killed at `point` (the publishing points that need an earlier output
        // are skipped).
        if ["after-exchange", "no-exchange,after-old-moved"].contains(point) {
            continue;
        }
        let f = dir.path().join(format!("f{i}"));
        let o = run_with_fault(&f, &["--seed", "5"], point);
        assert_eq!(o.status.code(), None, "{point}: killed: {}", stderr(&o));
        let plain = run(&f, &["--seed", "5"]);
        match *point {
            "after-lock" => ok(&plain, "nothing started: a plain rerun"),
            "after-publish" => exits_2(&plain, point, "--force"),
            _ => exits_2(&plain, point, "--resume"),
        }
        ok(&run(&f, &["--seed", "5", "--resume"]), point);
        assert_same_result(&f, &new, &format!("fresh run killed {point}, resumed"));
        let name = format!("f{i}");
        assert_eq!(entries_named(dir.path(), &name), [name.as_str()], "{point}");
    }
}

/// `cmd` as the unprivileged user `nobody` when running as root (root ignores permission
/// bits), else as is; `None` when root cannot drop privileges here.
fn unprivileged(cmd: &[&str]) -> Option<Command> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let mut c = Command::new(cmd[0]);
        c.args(&cmd[1..]);
        return Some(c);
    }
    let probe = Command::new("setpriv")
        .args([
            "--reuid=nobody",
            "--regid=nogroup",
            "--clear-groups",
            "true",
        ])
        .status();
    if !probe.is_ok_and(|s| s.success()) {
        return None;
    }
    let mut c = Command::new("setpriv");
    c.args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"])
        .args(cmd);
    Some(c)
}

#[test]
fn a_force_rerun_over_a_read_only_part_of_the_old_output_does_not_mix_runs() {
    let Some(_) = unprivileged(&["true"]) else {
        eprintln!("SKIPPED: running as root without setpriv: permission bits cannot be tested");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("u");
    std::fs::create_dir(&base).unwrap();
    let bin = env!("CARGO_BIN_EXE_edfj-mc");
    let scn = std::fs::canonicalize("scenarios/paper-mc.toml").unwrap();
    let as_user = |args: &[&str]| {
        let mut a = vec![bin];
        a.extend_from_slice(args);
        let mut c = unprivileged(&a).unwrap();
        c.env_remove("EDFJ_FAULT").output().unwrap()
    };
    let chown = Command::new("chown").arg("nobody").arg(&base).status();
    if unsafe { libc::geteuid() } == 0 {
        assert!(chown.unwrap().success());
    }
    let x = base.join("x");
    let reference = base.join("ref");
    let small = |out: &Path, seed: &str, force: bool| {
        let mut a = vec!["run", scn.to_str().unwrap(), "--out", out.to_str().unwrap()];
        a.extend_from_slice(SMALL);
        a.extend(["--seed", seed]);
        if force {
            a.push("--force");
        }
        as_user(&a)
    };
    ok(&small(&x, "1", false), "seed 1");
    ok(&small(&reference, "5", false), "seed 5");
    let ro = unprivileged(&["chmod", "555", x.join("histograms").to_str().unwrap()]);
    assert!(ro.unwrap().status().unwrap().success());
    let o = small(&x, "5", true);
    ok(&o, "--force over a read-only histograms/");
    assert_same_result(&x, &reference, "the replaced output is the new run, whole");
    assert_eq!(entries_named(&base, "x"), ["x"], "nothing left beside it");

    // A read-only output directory is refused before any work and left as it was.
    let ro = unprivileged(&["chmod", "555", x.to_str().unwrap()]);
    assert!(ro.unwrap().status().unwrap().success());
    let before = snapshot(&base);
    exits_2(&small(&x, "6", true), "read-only --out", "not writable");
    assert_eq!(snapshot(&base), before, "read-only --out: nothing changed");
    let inside = base.join("x").join("sub");
    exits_2(
        &small(&inside, "6", false),
        "--out inside a read-only directory",
        "not writable",
    );
    assert_eq!(snapshot(&base), before, "nothing changed");
}

#[test]
fn foreign_files_dangerous_outputs_and_bad_paths_exit_2_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    // The user's own directory holding the scenario itself.
    let d = root.join("d");
    std::fs::create_dir(&d).unwrap();
    let scn = d.join("scenario.toml");
    let text = format!(
        "# my campaign\n{}",
        std::fs::read_to_string("scenarios/paper-mc.toml").unwrap()
    );
    std::fs::write(&scn, &text).unwrap();
    // A directory of the user's files with result-like names.
    let e = root.join("e");
    std::fs::create_dir_all(e.join("histograms")).unwrap();
    std::fs::write(e.join("report.html"), "my report").unwrap();
    std::fs::write(e.join("histograms/mine.csv"), "1,2").unwrap();
    std::fs::write(root.join("file"), "a file").unwrap();
    std::os::unix::fs::symlink(root.join("nowhere"), root.join("dangling")).unwrap();
    std::os::unix::fs::symlink(root.join("loop1"), root.join("loop2")).unwrap();
    std::os::unix::fs::symlink(root.join("loop2"), root.join("loop1")).unwrap();
    let before = snapshot(root);
    let cases: Vec<(&str, Vec<&str>, PathBuf, &str)> = vec![
        ("the scenario's directory", vec![], d.clone(), "holds the input"),
        ("the scenario's directory, --force", vec!["--force"], d.clone(), "holds the input"),
        ("the user's files", vec![], e.clone(), "not the output of edfj-mc"),
        ("the user's files, --force", vec!["--force"], e.clone(), "not the output of edfj-mc"),
        ("the root", vec!["--force"], PathBuf::from("/"), "root directory"),
        ("inside a regular file", vec![], root.join("file/out"), "regular file"),
        ("a regular file", vec![], root.join("file"), "not a directory"),
        ("a dangling symlink", vec![], root.join("dangling"), "dangling symbolic link"),
        ("a symlink loop", vec![], root.join("loop1"), "symbolic link loop"),
        ("below a symlink loop", vec![], root.join("loop1/out"), "symbolic link loop"),
        ("--threads 10000", vec!["--threads", "10000"], root.join("t/u"), "--threads"),
        (
            "an invalid sampled plant, missing parents",
            vec!["--set", "uncertainty.\"simulation.t_settle\"={ dist = \"uniform\", low = 0.0, high = 0.03 }"],
            root.join("p/q/r"),
            "simulation.t_settle",
        ),
    ];
    for (what, extra, out, needle) in cases {
        let scenario = if out == d {
            scn.to_str().unwrap()
        } else {
            "scenarios/paper-mc.toml"
        };
        let mut c = edfj();
        c.args(["run", scenario, "--out"])
            .arg(&out)
            .args(SMALL)
            .args(&extra);
        let o = c.output().unwrap();
        exits_2(&o, what, needle);
        assert_eq!(snapshot(root), before, "{what}: the file system changed");
    }
    assert_eq!(read(&scn), text.as_bytes(), "the scenario is untouched");

    // A merge with missing plants creates no parents either.
    let shard = root.join("s0");
    ok(&run(&shard, &["--shard", "0/2"]), "shard 0 of 2");
    let before = snapshot(root);
    let o = edfj()
        .arg("merge")
        .arg(&shard)
        .arg("--out")
        .arg(root.join("m/n/o"))
        .output()
        .unwrap();
    exits_2(&o, "merge with a missing shard", "missing");
    assert_eq!(snapshot(root), before, "merge: the file system changed");

    // An --adapter that names no adapter is bad input (where there is a Vulkan adapter).
    let o = edfj()
        .args([
            "simulate",
            "scenarios/paper.toml",
            "--backend",
            "gpu",
            "--adapter",
        ])
        .arg("no-such-adapter-xyz")
        .arg("--out")
        .arg(root.join("g"))
        .output()
        .unwrap();
    if stderr(&o).contains("no Vulkan adapter") {
        eprintln!("SKIPPED the --adapter case: no Vulkan adapter here");
    } else {
        exits_2(&o, "a nonexistent --adapter", "no-such-adapter-xyz");
    }
    assert_eq!(snapshot(root), before, "--adapter: the file system changed");
}

#[test]
fn a_full_disk_leaves_an_output_that_a_plain_run_or_resume_completes() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("ref");
    ok(&run(&reference, &[]), "reference");
    // At start (progress.json): nothing is kept, a plain run starts over.
    let a = dir.path().join("a");
    let o = run_with_fault(&a, &[], "enospc-at-progress");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );
    assert!(
        !dir.path().join(".a.partial/progress.json").exists(),
        "no empty or partial progress.json"
    );
    ok(&run(&a, &[]), "plain run after a full disk at start");
    assert_same_result(&a, &reference, "after a full disk at start");
    // Mid-run (the second chunk) and while aggregating: --resume completes.
    for (i, point) in ["enospc-at-chunk-2", "enospc-at-stage"].iter().enumerate() {
        let b = dir.path().join(format!("b{i}"));
        let o = run_with_fault(&b, &[], point);
        assert_eq!(o.status.code(), Some(1), "{point}: {}", stderr(&o));
        assert!(!b.exists(), "{point}: no partial result is published");
        exits_2(&run(&b, &[]), point, "--resume");
        ok(&run(&b, &["--resume"]), point);
        assert_same_result(&b, &reference, point);
    }
    real_full_disk(&reference);
}

/// Unmounts a tmpfs on drop.
struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// A real full disk: a 512 KiB tmpfs holds the chunks but not the report; after growing it,
/// --resume completes. Needs root (mount); skipped otherwise.
fn real_full_disk(reference: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("mnt");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=512k", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("SKIPPED the real full disk: cannot mount a tmpfs (not root?)");
        return;
    }
    let _m = Mount(mnt.clone());
    let out = mnt.join("out");
    let o = run(&out, &[]);
    assert_eq!(o.status.code(), Some(1), "a full disk: {}", stderr(&o));
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "no partial result is published");
    let grown = Command::new("mount")
        .args(["-o", "remount,size=16m"])
        .arg(&mnt)
        .status()
        .unwrap();
    assert!(grown.success());
    ok(&run(&out, &["--resume"]), "--resume after freeing space");
    assert_same_result(&out, reference, "after a real full disk");
}

#[test]
fn resume_does_not_depend_on_threads_and_says_in_words_what_differs() {
    let dir = tempfile::tempdir().unwrap();
    let default_chunk = |threads: &str| {
        // SMALL with the default chunk (no --chunk).
        let out = dir.path().join(format!("t{threads}"));
        let o = edfj()
            .args(["run", "scenarios/paper-mc.toml", "--out"])
            .arg(&out)
            .args(["--backend", "cpu", "--plants", "16", "--threads", threads])
            .args([
                "--set",
                "simulation.t_end=0.02",
                "--set",
                "simulation.t_settle=0.01",
            ])
            .env("EDFJ_FAULT", "after-progress")
            .output()
            .unwrap();
        assert_eq!(o.status.code(), None, "killed after progress.json");
        out
    };
    let one = default_chunk("1");
    let two = default_chunk("2");
    let resume = |out: &Path, threads: &str, extra: &[&str]| {
        edfj()
            .args(["run", "scenarios/paper-mc.toml", "--out"])
            .arg(out)
            .args([
                "--backend",
                "cpu",
                "--plants",
                "16",
                "--threads",
                threads,
                "--resume",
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
    ok(
        &resume(&one, "2", &[]),
        "started with 1 thread, resumed with 2",
    );
    ok(
        &resume(&two, "1", &[]),
        "started with 2 threads, resumed with 1",
    );
    assert_same_result(&one, &two, "1 vs 2 threads");
    assert_eq!(manifest(&one)["chunk"], manifest(&two)["chunk"]);

    let k = dir.path().join("k");
    let o = edfj()
        .args(["run", "scenarios/paper-mc.toml", "--out"])
        .arg(&k)
        .args(["--backend", "cpu", "--plants", "16", "--chunk", "4"])
        .args([
            "--set",
            "simulation.t_end=0.02",
            "--set",
            "simulation.t_settle=0.01",
        ])
        .env("EDFJ_FAULT", "after-chunk-1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), None, "killed after one chunk");
    for (extra, needle) in [
        (
            &["--chunk", "3"][..],
            "chunks hold 4 plants, this run's 3 (pass --chunk 4",
        ),
        (
            &["--chunk", "4", "--seed", "9"][..],
            "another scenario or other --set values",
        ),
        (
            &["--chunk", "4", "--shard", "1/2"][..],
            "covers plants 0..16, this run 8..16",
        ),
        (
            &["--chunk", "4", "--precision", "f32"][..],
            "in f64, this run on cpu in f32",
        ),
    ] {
        let o = resume(&k, "1", extra);
        exits_2(&o, &format!("{extra:?}"), needle);
        assert!(
            !stderr(&o).contains("Progress {"),
            "no Debug struct: {}",
            stderr(&o)
        );
    }
    // A chunk whose numbers file was cut short is computed again, not trusted.
    let bin = dir.path().join(".k.partial/chunk-000000000000.bin");
    let len = std::fs::metadata(&bin).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&bin).unwrap();
    f.set_len(len - 1).unwrap();
    ok(&resume(&k, "2", &["--chunk", "4"]), "the same run resumes");
    assert_eq!(
        manifest(&k)["chunks_resumed"],
        0,
        "the damaged chunk is recomputed"
    );
    assert_eq!(manifest(&k)["chunks_computed"], 4);
    let solo = dir.path().join("solo");
    ok(&resume(&solo, "1", &["--chunk", "4"]), "solo");
    assert_same_result(&k, &solo, "resumed after a damaged chunk");
}

#[test]
fn merge_checks_the_shards_instead_of_trusting_them() {
    let dir = tempfile::tempdir().unwrap();
    let shard = |s: usize, extra: &[&str]| {
        let out = dir.path().join(format!("s{s}{}", extra.join("")));
        let mut a = vec!["--shard".to_string(), format!("{s}/3")];
        a.extend(extra.iter().map(|x| x.to_string()));
        ok(
            &run(&out, &a.iter().map(String::as_str).collect::<Vec<_>>()),
            "shard",
        );
        out
    };
    let s0 = shard(0, &[]);
    let s1 = shard(1, &[]);
    let s2 = shard(2, &[]);
    let s1_f32 = shard(1, &["--precision", "f32"]);
    let merged = dir.path().join("merged");
    let merge = |shards: &[&Path]| {
        let mut c = edfj();
        c.arg("merge").args(shards).arg("--out").arg(&merged);
        c.output().unwrap()
    };
    exits_2(
        &merge(&[&s0, &s1_f32, &s2]),
        "mixed precision",
        "different precisions",
    );
    assert!(!merged.exists());

    // Edited rows: a pass flipped to true, a diverged row that keeps its metrics.
    let edit = |name: &str, f: &dyn Fn(&str) -> String| {
        let copy = dir.path().join(name);
        let cp = Command::new("cp").arg("-a").arg(&s1).arg(&copy).status();
        assert!(cp.unwrap().success());
        let text = String::from_utf8(read(&copy.join("plants.csv"))).unwrap();
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        lines[2] = f(&lines[2]);
        std::fs::write(copy.join("plants.csv"), lines.join("\n") + "\n").unwrap();
        copy
    };
    let flipped = edit("flipped", &|l| {
        assert!(l.ends_with(",false"), "{l}");
        format!("{},true", l.trim_end_matches(",false"))
    });
    exits_2(
        &merge(&[&s0, &flipped, &s2]),
        "a flipped pass",
        "pass is true",
    );
    let diverged = edit("diverged", &|l| {
        let f: Vec<&str> = l.split(',').collect();
        let n = f.len();
        format!("{},true,0.01,false", f[..n - 3].join(","))
    });
    exits_2(
        &merge(&[&s0, &diverged, &s2]),
        "a diverged row with metrics",
        "marked diverged but it has metrics",
    );
    assert!(!merged.exists());
    ok(&merge(&[&s2, &s0, &s1]), "the real shards");
}

#[test]
fn empty_shards_diverged_plants_tiny_steps_and_huge_campaigns_are_reported_in_words() {
    let dir = tempfile::tempdir().unwrap();
    // An empty shard: no NaN, and the report does not claim there is no [spec].
    let empty = dir.path().join("empty");
    let o = edfj()
        .args(["run", "scenarios/paper-mc.toml", "--out"])
        .arg(&empty)
        .args(["--backend", "cpu", "--plants", "8", "--shard", "0/9"])
        .args([
            "--set",
            "simulation.t_end=0.02",
            "--set",
            "simulation.t_settle=0.01",
        ])
        .output()
        .unwrap();
    ok(&o, "an empty shard");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(!stdout.contains("NaN"), "{stdout}");
    let report = String::from_utf8(read(&empty.join("report.html"))).unwrap();
    assert!(!report.contains("NaN") && !report.contains("no [spec]"));
    assert!(report.contains("no plants in this output"));

    // Diverged plants in the worst-plants table: their time, no NaN.
    let div = dir.path().join("div");
    let o = run(
        &div,
        &["--set", "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.4, high = 0.6, shared = true }",
          "--set", "simulation.t_end=0.2"],
    );
    ok(&o, "diverging plants");
    assert!(manifest(&div).is_object());
    let report = String::from_utf8(read(&div.join("report.html"))).unwrap();
    let worst = &report[report.find("id=\"worst\"").unwrap()..];
    assert!(
        worst.contains("diverged at t = "),
        "the worst table names the time"
    );
    assert!(!report.contains(">NaN<"), "no NaN cell in report.html");

    // A tiny dt: the step count in words, not a saturated integer.
    let o = run(&dir.path().join("dt"), &["--set", "simulation.dt=1e-300"]);
    exits_2(&o, "dt = 1e-300", "2^24");
    assert!(
        !stderr(&o).contains("18446744073709551615"),
        "{}",
        stderr(&o)
    );

    // 10¹² plants: the validation pre-pass says how long it will take, then the run is
    // stopped.
    let mut child = edfj()
        .args(["run", "scenarios/paper-mc.toml", "--out"])
        .arg(dir.path().join("huge"))
        .args(["--backend", "cpu", "--plants", "1000000000000"])
        .args(["--set", "sampling.method=\"random\""])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let err = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut seen = Vec::new();
    let found = loop {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(l) if l.contains("validating the 1000000000000 sampled plants") => break Some(l),
            Ok(l) => seen.push(l),
            Err(_) => break None,
        }
    };
    child.kill().unwrap();
    child.wait().unwrap();
    let line = found.unwrap_or_else(|| panic!("no estimate within 2 minutes: {seen:?}"));
    assert!(line.contains("takes about"), "{line}");
}

#[test]
fn an_interrupted_merge_leaves_nothing_that_the_next_one_trips_over() {
    let dir = tempfile::tempdir().unwrap();
    let s0 = dir.path().join("s0");
    let s1 = dir.path().join("s1");
    ok(&run(&s0, &["--shard", "0/2"]), "shard 0");
    ok(&run(&s1, &["--shard", "1/2"]), "shard 1");
    let m = dir.path().join("m");
    let merge = |fault: Option<&str>| {
        let mut c = edfj();
        c.arg("merge").arg(&s0).arg(&s1).arg("--out").arg(&m);
        if let Some(f) = fault {
            c.env("EDFJ_FAULT", f);
        }
        c.output().unwrap()
    };
    let o = merge(Some("after-plants-csv"));
    assert_eq!(o.status.code(), None, "killed while aggregating");
    assert!(!m.exists());
    ok(&merge(None), "the next merge");
    assert_eq!(entries_named(dir.path(), "m"), ["m"], "no hidden leftovers");
    let whole = dir.path().join("whole");
    ok(&run(&whole, &[]), "unsharded");
    assert_same_result(&m, &whole, "merge vs unsharded");
}

#[test]
fn merge_refuses_a_shard_that_a_run_is_writing() {
    let dir = tempfile::tempdir().unwrap();
    let s0 = dir.path().join("s0");
    let s1 = dir.path().join("s1");
    ok(&run(&s0, &["--shard", "0/2"]), "shard 0");
    ok(&run(&s1, &["--shard", "1/2"]), "shard 1");
    let mut writer = run_cmd(&s0, &["--shard", "0/2", "--force"])
        .env("EDFJ_FAULT", "stop-after-lock")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_stopped(writer.id());
    let m = dir.path().join("m");
    let o = edfj()
        .arg("merge")
        .arg(&s0)
        .arg(&s1)
        .arg("--out")
        .arg(&m)
        .output()
        .unwrap();
    exits_2(
        &o,
        "merge during a --force rerun of a shard",
        &format!("pid {}", writer.id()),
    );
    assert!(!m.exists());
    let cont = Command::new("kill")
        .args(["-CONT", &writer.id().to_string()])
        .status()
        .unwrap();
    assert!(cont.success());
    assert!(writer.wait().unwrap().success());
    ok(
        &edfj()
            .arg("merge")
            .arg(&s0)
            .arg(&s1)
            .arg("--out")
            .arg(&m)
            .output()
            .unwrap(),
        "merge afterwards",
    );
    assert_eq!(
        entries_named(dir.path(), "s0"),
        ["s0"],
        "the shard's lock is gone"
    );
}
