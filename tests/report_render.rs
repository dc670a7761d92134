//! End-to-end check of the campaign report: synthetic plants → statistics, histograms,
//! sensitivities, figures → `report.html`, rendered in headless Chromium, which must decode
//! every embedded image and produce a screenshot.
//!
//! Chromium is `/usr/bin/chromium` (or `$CHROMIUM`). Without it the test prints that it skipped,
//! unless `EDFJ_REQUIRE_CHROMIUM` is set, in which case it fails. Set `EDFJ_REPORT_OUT=DIR` to
//! keep the page, figures and screenshot in DIR instead of a temporary directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use edfj_mc::metric::{Metric, MetricColumn};
use edfj_mc::report::histplot::{
    write_histogram_png, write_scatter_png, HistogramPlot, ScatterPlot,
};
use edfj_mc::report::html::{write_report, Figure, ReportData, RunInfo};
use edfj_mc::report::summary::{
    ColumnStats, Headline, PassRate, SpecThreshold, Summary, WorstPlant,
};
use edfj_mc::stats::{most_influential, rank_parameters, summarize, Histogram};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

const PLANTS: usize = 400;
const DIVERGED: [usize; 2] = [37, 311];
const E_ULT_LIMIT: f64 = 0.05;

struct Campaign {
    param_names: Vec<String>,
    params: Vec<Vec<f64>>,
    /// (metric key, unit, quantity) and per joint columns.
    metric_keys: Vec<(&'static str, &'static str, &'static str)>,
    metrics: Vec<[Vec<f64>; 3]>,
    diverged: Vec<bool>,
}

fn synthetic_campaign() -> Campaign {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(20240611);
    let mut param_names = Vec::new();
    let mut params: Vec<Vec<f64>> = Vec::new();
    for key in ["actual.mass", "actual.km", "actual.l"] {
        for j in 1..=3 {
            param_names.push(format!("{key}_{j}"));
            let (lo, hi) = match key {
                "actual.mass" => (0.5, 1.5),
                "actual.km" => (90.0, 110.0),
                _ => (0.035, 0.065),
            };
            params.push((0..PLANTS).map(|_| rng.gen_range(lo..hi)).collect());
        }
    }
    param_names.push("simulation.disturbance_scale".into());
    params.push((0..PLANTS).map(|_| rng.gen_range(0.0..2.0)).collect());

    let metric_keys = vec![
        ("e_max", "rad", "peak tracking error e_max"),
        ("e_ult", "rad", "ultimate error e_ult"),
        ("e_rms", "rad", "RMS error e_rms"),
        ("u_max", "V", "peak voltage u_max"),
        ("i_max", "A", "peak current i_max"),
    ];
    let mut metrics: Vec<[Vec<f64>; 3]> = vec![Default::default(); metric_keys.len()];
    let diverged: Vec<bool> = (0..PLANTS).map(|k| DIVERGED.contains(&k)).collect();
    for k in 0..PLANTS {
        let dist = params[9][k];
        for j in 0..3 {
            let mass = params[j][k];
            let km = params[3 + j][k];
            let z: f64 = StandardNormal.sample(&mut rng);
            let z2: f64 = StandardNormal.sample(&mut rng);
            // Lognormal-ish, driven by the mass and the disturbance; e_max has a heavy tail
            // (a few nearly-unstable plants) so that it spans decades.
            let e_ult = 0.012 * mass * mass * (0.3 + dist) * (0.35 * z).exp();
            let e_max = 0.08
                * (0.6 * z2 + 1.4 * (mass - 1.0)).exp()
                * if k % 97 == 5 { 300.0 } else { 1.0 };
            let e_rms = 0.4 * e_ult * (0.1 * z2).exp();
            let u_max = 6.0 * mass * (100.0 / km) * (1.0 + 0.3 * dist) * (0.1 * z).exp();
            let i_max = u_max / 2.2 * (0.05 * z2).exp();
            let vals = [e_max, e_ult, e_rms, u_max, i_max];
            for (m, v) in vals.into_iter().enumerate() {
                metrics[m][j].push(if diverged[k] { f64::NAN } else { v });
            }
        }
    }
    Campaign {
        param_names,
        params,
        metric_keys,
        metrics,
        diverged,
    }
}

fn out_dir() -> (PathBuf, Option<tempfile::TempDir>) {
    match std::env::var_os("EDFJ_REPORT_OUT") {
        Some(d) => {
            let p = PathBuf::from(d);
            std::fs::create_dir_all(&p).unwrap();
            (p, None)
        }
        None => {
            let t = tempfile::tempdir().unwrap();
            (t.path().to_path_buf(), Some(t))
        }
    }
}

/// Builds the report into `dir`; returns (page, figures embedded).
fn build_report(dir: &Path) -> (PathBuf, usize) {
    let c = synthetic_campaign();
    let hist_dir = dir.join("histograms");
    let fig_dir = dir.join("figures");
    std::fs::create_dir_all(&hist_dir).unwrap();
    std::fs::create_dir_all(&fig_dir).unwrap();
    let spec = vec![SpecThreshold {
        key: "e_ult".into(),
        limit: E_ULT_LIMIT,
        unit: "rad".into(),
    }];

    let mut summary = Vec::new();
    let mut histograms = Vec::new();
    let mut metric_cols: Vec<(String, &[f64])> = Vec::new();
    for (m, (key, unit, quantity)) in c.metric_keys.iter().enumerate() {
        let limit = spec.iter().find(|s| s.key == *key).map(|s| s.limit);
        for j in 0..3 {
            let col = &c.metrics[m][j];
            let name = format!("{key}_{}", j + 1);
            let stats = summarize(col);
            let hist = Histogram::auto(col);
            assert_eq!(hist.total() as usize, stats.count);
            hist.write_csv_file(&hist_dir.join(format!("{name}.csv")))
                .unwrap();
            let png = hist_dir.join(format!("{name}.png"));
            let title = format!("{key}, joint {}", j + 1);
            write_histogram_png(
                &hist,
                &HistogramPlot {
                    title: &title,
                    quantity,
                    unit,
                    threshold: limit,
                    p95: stats.p95,
                    excluded: (col.len() - stats.count) as u64,
                },
                &png,
            )
            .unwrap();
            let caption = format!(
                "{} finite values, {} bins{}; p95 = {:.4} {unit}",
                stats.count,
                hist.counts.len(),
                if hist.log_scale { ", log-spaced" } else { "" },
                stats.p95.unwrap()
            );
            histograms.push(Figure::from_png_file(&title, &caption, &png).unwrap());
            let column = MetricColumn {
                metric: Metric::parse(key).unwrap(),
                joint: j + 1,
            };
            assert_eq!(column.unit(), *unit);
            summary.push(ColumnStats::new(column, limit, stats));
            metric_cols.push((name, col));
        }
    }

    let params: Vec<(&str, &[f64])> = c
        .param_names
        .iter()
        .zip(&c.params)
        .map(|(n, v)| (n.as_str(), v.as_slice()))
        .collect();
    let metrics: Vec<(&str, &[f64])> = metric_cols.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    let sensitivity = rank_parameters(&params, &metrics);
    // The synthetic e_ult_1 is driven by mass_1 and the disturbance scale.
    let top = most_influential(&sensitivity);
    assert_eq!(top.len(), metrics.len());
    let e_ult_1 = top.iter().find(|s| s.metric == "e_ult_1").unwrap();
    assert!(
        e_ult_1.parameter == "simulation.disturbance_scale" || e_ult_1.parameter == "actual.mass_1",
        "{e_ult_1:?}"
    );

    let mut scatters = Vec::new();
    for s in &top {
        let x = params.iter().find(|(n, _)| *n == s.parameter).unwrap().1;
        let y = metrics.iter().find(|(n, _)| *n == s.metric).unwrap().1;
        let key = s.metric.rsplit_once('_').unwrap().0;
        let (_, unit, _) = c.metric_keys.iter().find(|(k, _, _)| *k == key).unwrap();
        let limit = spec.iter().find(|l| l.key == key).map(|l| l.limit);
        let png = fig_dir.join(format!("scatter_{}.png", s.metric));
        write_scatter_png(
            x,
            y,
            &ScatterPlot {
                metric: &s.metric,
                metric_unit: unit,
                parameter: &s.parameter,
                parameter_unit: if s.parameter.starts_with("actual.mass") {
                    "kg"
                } else {
                    ""
                },
                rho: Some(s.rho),
                threshold: limit,
            },
            &png,
        )
        .unwrap();
        let title = format!("{} vs {}", s.metric, s.parameter);
        let caption = format!("Spearman ρ = {:+.3}", s.rho);
        scatters.push(Figure::from_png_file(&title, &caption, &png).unwrap());
    }

    // Pass: every joint's e_ult ≤ limit, diverged plants fail; worst by max e_ult / limit.
    let e_ult = &c.metrics[1];
    let score: Vec<f64> = (0..PLANTS)
        .map(|k| {
            if c.diverged[k] {
                f64::INFINITY
            } else {
                (0..3)
                    .map(|j| e_ult[j][k] / E_ULT_LIMIT)
                    .fold(0.0, f64::max)
            }
        })
        .collect();
    let passes = score.iter().filter(|s| **s <= 1.0).count();
    let mut order: Vec<usize> = (0..PLANTS).collect();
    order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
    let rows = order
        .iter()
        .take(10)
        .map(|&k| WorstPlant {
            plant: k,
            diverged: c.diverged[k],
            t_diverged: None,
            score: Some(score[k]).filter(|s| s.is_finite()),
            parameters: c
                .param_names
                .iter()
                .cloned()
                .zip(c.params.iter().map(|p| p[k]))
                .collect(),
            metrics: metric_cols
                .iter()
                .map(|(n, v)| {
                    (
                        MetricColumn::parse(n).unwrap(),
                        Some(v[k]).filter(|x| x.is_finite()),
                    )
                })
                .collect(),
        })
        .collect();

    let n_figs = histograms.len() + scatters.len();
    let data = ReportData {
        run: RunInfo {
            scenario: "synthetic <test> & co".into(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            backend: "cpu".into(),
            device: "synthetic (no simulation)".into(),
            seed: 20240611,
            method: "random".into(),
            wall_time_s: 83.4,
            notes: Vec::new(),
        },
        summary: Summary {
            scenario_sha256: "sha256:0123456789abcdef".into(),
            first_plant: 0,
            end_plant: PLANTS,
            headline: Headline {
                plants: PLANTS,
                diverged: DIVERGED.len(),
                spec: Some(PassRate::new(spec, passes, PLANTS)),
            },
            metrics: summary,
            worst: rows,
            worst_ranked_by: "largest e_ult / limit over the joints (diverged first)".into(),
            sensitivity,
            prcc_plants: 0,
            prcc: Vec::new(),
        },
        histograms,
        scatters,
        notes: vec!["Synthetic data for the report test.".into()],
        sections: Vec::new(),
    };
    let page = dir.join("report.html");
    write_report(&data, &page).unwrap();
    (page, n_figs)
}

fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    p.exists().then_some(p)
}

/// Runs headless Chromium with `args` then `url`, stdout to `stdout_file`, with a time limit.
fn run_chromium(exe: &Path, profile: &Path, args: &[String], url: &str, stdout_file: &Path) {
    let out = std::fs::File::create(stdout_file).unwrap();
    let err = std::fs::File::create(stdout_file.with_extension("stderr")).unwrap();
    let mut child = Command::new(exe)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::from(out))
        .stderr(Stdio::from(err))
        .spawn()
        .expect("start chromium");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(
                status.success(),
                "chromium {args:?} exited with {status}; stderr: {}",
                std::fs::read_to_string(stdout_file.with_extension("stderr")).unwrap_or_default()
            );
            return;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium {args:?} timed out");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn attr(dom: &str, name: &str) -> Option<usize> {
    let key = format!("{name}=\"");
    let start = dom.find(&key)? + key.len();
    let end = start + dom[start..].find('"')?;
    dom[start..end].parse().ok()
}

/// Chromium, or `None` after printing that the test skipped (a failure when
/// `EDFJ_REQUIRE_CHROMIUM` is set).
fn chromium_or_skip() -> Option<PathBuf> {
    let exe = chromium();
    if exe.is_none() {
        if std::env::var_os("EDFJ_REQUIRE_CHROMIUM").is_some() {
            panic!("chromium not found and EDFJ_REQUIRE_CHROMIUM is set");
        }
        eprintln!("SKIPPED: chromium not found (set EDFJ_REQUIRE_CHROMIUM to make this fail)");
    }
    exe
}

/// Renders `url` and returns the page's (data-images-ok, data-images-total).
fn rendered_images(exe: &Path, url: &str, dir: &Path) -> (Option<usize>, Option<usize>) {
    let profile = tempfile::tempdir().unwrap();
    let dom_file = dir.join("dom.html");
    run_chromium(
        exe,
        profile.path(),
        &["--virtual-time-budget=5000".into(), "--dump-dom".into()],
        url,
        &dom_file,
    );
    let dom = std::fs::read_to_string(&dom_file).unwrap();
    (
        attr(&dom, "data-images-ok"),
        attr(&dom, "data-images-total"),
    )
}

#[test]
fn report_renders_in_headless_chromium() {
    let (dir, _guard) = out_dir();
    let t0 = Instant::now();
    let (page, n_figs) = build_report(&dir);
    eprintln!(
        "report built in {:.2} s: {}",
        t0.elapsed().as_secs_f64(),
        page.display()
    );
    assert_eq!(n_figs, 30);
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(!html.contains("<test>"), "scenario name must be escaped");
    assert!(!html.contains("http://") && !html.contains("https://"));
    assert_eq!(html.matches("<img ").count(), n_figs);

    let Some(exe) = chromium_or_skip() else {
        return;
    };
    let url = format!("file://{}", page.canonicalize().unwrap().display());

    let (ok, total) = rendered_images(&exe, &url, &dir);
    assert_eq!(total, Some(n_figs), "data-images-total in the rendered DOM");
    assert_eq!(ok, Some(n_figs), "data-images-ok in the rendered DOM");

    let profile = tempfile::tempdir().unwrap();
    let shot = dir.join("report.png");
    let _ = std::fs::remove_file(&shot);
    run_chromium(
        &exe,
        profile.path(),
        &[
            format!("--screenshot={}", shot.display()),
            "--window-size=1280,4000".into(),
        ],
        &url,
        &dir.join("screenshot.log"),
    );
    let png = std::fs::read(&shot).expect("screenshot written");
    assert!(png.len() > 10_000, "screenshot is {} bytes", png.len());
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    eprintln!(
        "rendered: {ok:?}/{total:?} images; screenshot {}",
        shot.display()
    );
}

#[test]
fn campaign_report_renders_with_every_histogram_visible() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("campaign");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args([
            "run",
            "scenarios/paper-mc.toml",
            "--plants",
            "16",
            "--backend",
            "cpu",
        ])
        .args([
            "--set",
            "simulation.t_end=0.1",
            "--set",
            "simulation.t_settle=0.05",
        ])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    let n_imgs = html.matches("<img ").count();
    // 15 histograms (5 metrics × 3 joints) plus one scatter per metric with a defined ρ.
    assert!(n_imgs >= 15, "only {n_imgs} images in the campaign report");
    let Some(exe) = chromium_or_skip() else {
        return;
    };
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let (ok, total) = rendered_images(&exe, &url, dir.path());
    assert_eq!(total, Some(n_imgs), "images in the rendered DOM");
    assert_eq!(ok, Some(n_imgs), "images that decoded and have a size");
}

#[test]
fn search_pages_render_with_their_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("margin");
    // `margin` writes its own page and, in k_fail/, a `worst` page.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args(["margin", "scenarios/rare-corner.toml", "--budget", "100"])
        .args(["--tol", "0.2", "--backend", "cpu"])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pages = [out.join("report.html"), out.join("k_fail/report.html")];
    for page in &pages {
        let html = std::fs::read_to_string(page).unwrap();
        assert_eq!(
            html.matches("<img ").count(),
            1,
            "{}: one figure",
            page.display()
        );
        assert!(!html.contains("http://") && !html.contains("https://"));
    }
    let Some(exe) = chromium_or_skip() else {
        return;
    };
    for page in &pages {
        let url = format!("file://{}", page.canonicalize().unwrap().display());
        let (ok, total) = rendered_images(&exe, &url, dir.path());
        assert_eq!(
            total,
            Some(1),
            "{}: images in the rendered DOM",
            page.display()
        );
        assert_eq!(ok, Some(1), "{}: images that decoded", page.display());
    }
}
