//! Issue 12 end to end through the binary: `sensitivity` (the indices of `sobol.json`
//! recomputed from `plants.csv` and its design tags), `run --target-halfwidth` (the output
//! is that of a fixed-size run of the final count) and `run --demonstrate` (stops at the
//! first failure, names it, exits 1).

mod common;

use common::{bin, read_csv};
use parquet::file::reader::{FileReader, SerializedFileReader};
use std::collections::HashMap;
use std::path::Path;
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
    let mut a: Vec<&str> = args.to_vec();
    a.extend_from_slice(SMALL);
    let o = bin().args(&a).output().unwrap();
    eprintln!(
        "edfj-mc {a:?} → {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&read(p)).unwrap()
}

/// First-order (Saltelli 2010) and total (Jansen) indices of one output, written out
/// again from the formulas, independently of the library: (S_i, ST_i) per parameter.
fn direct_indices(a: &[f64], b: &[f64], ab: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = a.len() as f64;
    let c = a.iter().chain(b).sum::<f64>() / (2.0 * n);
    let v = a.iter().chain(b).map(|y| (y - c) * (y - c)).sum::<f64>() / (2.0 * n);
    ab.iter()
        .map(|abi| {
            let mut s1 = 0.0;
            let mut st = 0.0;
            for j in 0..a.len() {
                s1 += (b[j] - c) * (abi[j] - a[j]);
                st += (a[j] - abi[j]) * (a[j] - abi[j]);
            }
            (s1 / n / v, st / (2.0 * n) / v)
        })
        .collect()
}

#[test]
fn sobol_json_equals_a_direct_computation_from_plants_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sens");
    let o = run(&[
        "sensitivity",
        "scenarios/paper-mc.toml",
        "--out",
        out.to_str().unwrap(),
        "--base",
        "16",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let (header, rows) = read_csv(&out.join("plants.csv"));
    assert_eq!(&header[..3], ["plant", "design", "base"]);
    let s = json(&out.join("sobol.json"));
    let params: Vec<String> = s["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().to_string())
        .collect();
    let d = params.len();
    assert_eq!(d, 19, "paper-mc samples 6 per-joint keys and one scalar");
    assert_eq!(s["base"], 16);
    assert_eq!(rows.len(), 16 * (d + 2), "N·(d + 2) plants");
    // Every (design, base) pair once; AB:<p> equals A but in column p, which is B's.
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut by_tag: HashMap<(String, usize), &Vec<String>> = HashMap::new();
    for r in &rows {
        let key = (r[1].clone(), r[2].parse().unwrap());
        assert!(by_tag.insert(key, r).is_none(), "row {} twice", r[0]);
    }
    for j in 0..16 {
        let a = by_tag[&("A".to_string(), j)];
        let b = by_tag[&("B".to_string(), j)];
        for p in &params {
            let ab = by_tag[&(format!("AB:{p}"), j)];
            for q in &params {
                let want = if q == p { b } else { a };
                assert_eq!(ab[col(q)], want[col(q)], "AB:{p} row {j} column {q}");
            }
        }
    }
    let column = |tag: &str, name: &str| -> Vec<f64> {
        (0..16)
            .map(|j| {
                let v = &by_tag[&(tag.to_string(), j)][col(name)];
                match name {
                    "pass" => f64::from(u8::from(v == "true")),
                    _ => v.parse().unwrap_or(f64::NAN),
                }
            })
            .collect()
    };
    let mut checked = 0;
    for output in s["outputs"].as_array().unwrap() {
        let name = output["output"].as_str().unwrap();
        let a = column("A", name);
        let b = column("B", name);
        let ab: Vec<Vec<f64>> = params
            .iter()
            .map(|p| column(&format!("AB:{p}"), name))
            .collect();
        if !output["undefined"].is_null() {
            let constant = a.iter().chain(&b).all(|y| *y == a[0]);
            let blank = a
                .iter()
                .chain(&b)
                .chain(ab.iter().flatten())
                .any(|y| y.is_nan());
            assert!(
                constant || blank,
                "{name} undefined: {}",
                output["undefined"]
            );
            continue;
        }
        let direct = direct_indices(&a, &b, &ab);
        let idx = output["indices"].as_array().unwrap();
        for (i, (s1, st)) in direct.iter().enumerate() {
            assert_eq!(idx[i]["parameter"], params[i].as_str());
            let got_s1 = idx[i]["s1"].as_f64().unwrap();
            let got_st = idx[i]["st"].as_f64().unwrap();
            assert!(
                (got_s1 - s1).abs() <= 1e-12,
                "{name} S1 {}: {got_s1} vs {s1}",
                params[i]
            );
            assert!(
                (got_st - st).abs() <= 1e-12,
                "{name} ST {}: {got_st} vs {st}",
                params[i]
            );
            let w = idx[i]["st_interval"].as_array().unwrap();
            assert!(
                w[0].as_f64().unwrap() <= w[1].as_f64().unwrap(),
                "{name}: {w:?}"
            );
        }
        let sum = output["sum_s1"].as_f64().unwrap();
        let sum_direct: f64 = direct.iter().map(|x| x.0).sum();
        assert!(
            (sum - sum_direct).abs() <= 1e-12,
            "{name}: Σ S1 {sum} vs {sum_direct}"
        );
        let hi = output["sum_s1_interval"][1].as_f64().unwrap();
        let lo = output["sum_s1_interval"][0].as_f64().unwrap();
        assert!(sum <= 1.0 + (hi - lo), "{name}: Σ S1 = {sum} [{lo}, {hi}]");
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} outputs have indices");
    // plants.parquet has the same columns, design tags and base rows included.
    let pq = std::fs::File::open(out.join("plants.parquet")).unwrap();
    let pq = SerializedFileReader::new(pq).unwrap();
    let names: Vec<String> = pq
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    assert_eq!(names, header);
    for (row, csv) in pq.get_row_iter(None).unwrap().zip(&rows) {
        let row = row.unwrap();
        let cells: Vec<String> = row
            .get_column_iter()
            .take(3)
            .map(|(_, f)| f.to_string())
            .collect();
        assert_eq!(
            cells,
            [csv[0].clone(), format!("\"{}\"", csv[1]), csv[2].clone()]
        );
    }
    // Any plant of the design replays (plant 5: AB:<the third parameter> of base row 0).
    let o = bin()
        .args(["replay", out.to_str().unwrap(), "--plant", "5", "--out"])
        .arg(dir.path().join("replay"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && said.contains("metrics equal the stored ones"),
        "{said}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let html = String::from_utf8(read(&out.join("report.html"))).unwrap();
    for want in ["Sobol", "PRCC", "exceedance", "sobol.json"] {
        assert!(html.contains(want), "report.html lacks {want}");
    }
}

#[test]
fn target_halfwidth_stops_at_a_chunk_boundary_like_a_fixed_size_run() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    // After 0.1 s about nine plants in ten meet e_ult ≤ 1.2 rad (joint 2 fails the others):
    // some ten chunks of 16 to a half-width of 0.05.
    let spec = "spec.e_ult=1.2";
    let o = run(&[
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        seq.to_str().unwrap(),
        "--target-halfwidth",
        "0.05",
        "--set",
        spec,
    ]);
    assert_eq!(o.status.code(), Some(0));
    let st = json(&seq.join("stopping.json"));
    let n = st["plants"].as_u64().unwrap() as usize;
    let chunk = st["chunk"].as_u64().unwrap() as usize;
    assert_eq!(st["stopped"], "target reached", "{st}");
    assert!(st["halfwidth"].as_f64().unwrap() <= 0.05, "{st}");
    let passes = st["passes"].as_u64().unwrap() as usize;
    assert!(
        passes > 0 && passes < n,
        "a pass rate strictly inside (0, 1): {st}"
    );
    assert_eq!(n % chunk, 0, "stopped inside a chunk: {st}");
    let history = st["history"].as_array().unwrap();
    assert_eq!(history.len(), n / chunk);
    assert!(
        history[..history.len() - 1]
            .iter()
            .all(|h| h["halfwidth"].as_f64().unwrap() > 0.05),
        "it went on past the target: {st}"
    );
    assert!(history.len() >= 3 && n < 1024, "{st}");
    let html = String::from_utf8(read(&seq.join("report.html"))).unwrap();
    assert!(
        html.contains("Sequential run: stopped at"),
        "the report says how it stopped"
    );
    // Killed after its second chunk, then resumed: the same output.
    let again = dir.path().join("again");
    let args = [
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        again.to_str().unwrap(),
        "--target-halfwidth",
        "0.05",
        "--set",
        spec,
    ];
    let mut a: Vec<&str> = args.to_vec();
    a.extend_from_slice(SMALL);
    let killed = bin()
        .args(&a)
        .env("EDFJ_FAULT", "after-chunk-2")
        .output()
        .unwrap();
    assert_eq!(killed.status.code(), None, "killed by SIGABRT");
    assert!(!again.exists(), "nothing published");
    let mut resume = args.to_vec();
    resume.push("--resume");
    assert_eq!(run(&resume).status.code(), Some(0));
    for f in ["plants.csv", "summary.json", "stopping.json"] {
        assert!(
            read(&seq.join(f)) == read(&again.join(f)),
            "{f} differs after a resume"
        );
    }
    let m = json(&again.join("manifest.json"));
    assert!(m["chunks_resumed"].as_u64().unwrap() >= 2, "{m}");
    let fixed = dir.path().join("fixed");
    let o = run(&[
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        fixed.to_str().unwrap(),
        "--plants",
        &n.to_string(),
        "--set",
        spec,
    ]);
    assert_eq!(o.status.code(), Some(0));
    for f in ["plants.csv", "summary.json"] {
        assert!(
            read(&seq.join(f)) == read(&fixed.join(f)),
            "{f} differs from run --plants {n}"
        );
    }
}

#[test]
fn demonstrate_stops_at_the_first_failure_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    // A limit no plant meets after 0.1 s: plant 0 fails.
    let o = run(&[
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        out.to_str().unwrap(),
        "--demonstrate",
        "0.01",
        "--chunk",
        "8",
        "--set",
        "spec.e_ult=1e-9",
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a failed demonstration is a failed check"
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("plant 0 fails"), "{err}");
    let st = json(&out.join("stopping.json"));
    assert_eq!(st["cap"], 299, "⌈ln 0.05 / ln 0.01⌉");
    assert_eq!(st["stopped"], "first failure");
    assert_eq!(st["first_failure"]["plant"], 0);
    assert_eq!(st["plants"], 8, "stopped after the chunk holding it");
    let (_, rows) = read_csv(&out.join("plants.csv"));
    assert_eq!(rows.len(), 8);
    // A sampling method whose prefix is not a sample of its own is refused up front.
    let o = run(&[
        "run",
        "scenarios/paper-mc.toml",
        "--out",
        dir.path().join("lhs").to_str().unwrap(),
        "--demonstrate",
        "0.1",
        "--set",
        "sampling.method=\"lhs\"",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        !dir.path().join("lhs").exists(),
        "refused before touching the output"
    );
}

#[test]
fn diverged_plants_leave_the_metrics_without_indices_and_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("div");
    // Ξ̂a adaptation gains above ≈ 0.3 destabilise the loop within milliseconds.
    let o = run(&[
        "sensitivity",
        "scenarios/paper-mc.toml",
        "--out",
        out.to_str().unwrap(),
        "--base",
        "8",
        "--set",
        "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }",
        "--set",
        "spec.e_ult=1.2",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let (header, rows) = read_csv(&out.join("plants.csv"));
    let div = header.iter().position(|h| h == "diverged").unwrap();
    let diverged: Vec<usize> = rows
        .iter()
        .filter(|r| r[div] == "true")
        .map(|r| r[0].parse().unwrap())
        .collect();
    assert!(!diverged.is_empty() && diverged.len() < rows.len());
    let s = json(&out.join("sobol.json"));
    for output in s["outputs"].as_array().unwrap() {
        let name = output["output"].as_str().unwrap();
        if name == "pass" {
            assert!(
                output["undefined"].is_null(),
                "a diverged plant fails: {output}"
            );
            assert_eq!(output["indices"].as_array().unwrap().len(), 20);
            continue;
        }
        let why = output["undefined"]
            .as_str()
            .unwrap_or_else(|| panic!("{name}"));
        assert!(
            why.contains(&format!("{} plants diverged", diverged.len())),
            "{why}"
        );
        let named: Vec<usize> = output["diverged_plants"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(named, diverged[..diverged.len().min(20)], "{name}");
        assert!(output["indices"].as_array().unwrap().is_empty(), "{name}");
    }
    let html = String::from_utf8(read(&out.join("report.html"))).unwrap();
    assert!(html.contains("Outputs without indices") && html.contains("plants diverged"));
}

#[test]
fn shards_of_a_design_merge_into_the_same_sobol_json() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n);
    let design = |out: &Path, shard: Option<&str>| {
        let mut a = vec![
            "sensitivity",
            "scenarios/paper-mc.toml",
            "--out",
            out.to_str().unwrap(),
            "--base",
            "8",
        ];
        if let Some(s) = shard {
            a.extend(["--shard", s]);
        }
        assert_eq!(run(&a).status.code(), Some(0));
    };
    design(&p("whole"), None);
    design(&p("s0"), Some("0/2"));
    design(&p("s1"), Some("1/2"));
    assert!(
        !p("s0").join("sobol.json").exists(),
        "a shard has no indices"
    );
    let merge = |out: &Path| {
        let o = bin()
            .args([
                "merge",
                p("s0").to_str().unwrap(),
                p("s1").to_str().unwrap(),
            ])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    assert_eq!(merge(&p("merged")).0, Some(0));
    for f in ["plants.csv", "summary.json", "sobol.json"] {
        assert!(
            read(&p("whole").join(f)) == read(&p("merged").join(f)),
            "{f} differs"
        );
    }
    // A row whose design tag was edited is refused.
    let csv = p("s1").join("plants.csv");
    let text = String::from_utf8(read(&csv)).unwrap();
    let line = text.lines().nth(2).unwrap().to_string();
    let (k, rest) = line.split_once(',').unwrap();
    let (tag, rest) = rest.split_once(',').unwrap();
    let swapped = format!("{k},{},{rest}", if tag == "A" { "B" } else { "A" });
    std::fs::write(&csv, text.replacen(&line, &swapped, 1)).unwrap();
    let (code, err) = merge(&p("tampered"));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("Saltelli design gives"), "{err}");
}
