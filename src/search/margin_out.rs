//! The files of a `margin` output directory:
//!
//! - `margin.json`: k_pass, k_fail, their ratio, the admissible limit on k, every level (k,
//!   verdict, plants, worst margin), the worst plant at k_fail, the plants simulated in all;
//! - `levels.csv`: `k,verdict,evaluations,worst_margin,stop`;
//! - `scenario-k_pass.toml`, `scenario-k_fail.toml`: the scaled scenarios (ordinary
//!   scenarios: `run`, `worst`, `margin` accept them);
//! - `k_fail/`: the full search at k_fail as a `worst` output (so `replay DIR/k_fail --plant K`
//!   re-simulates its worst plant);
//! - `levels.png` (each level's worst margin against k), `report.html`, `manifest.json`
//!   (command `margin`).

use super::margin::{MarginOptions, MarginResult};
use super::output::{self, worst_plant, Context, WorstPlant, GUARANTEE};
use crate::backend::Backend;
use crate::campaign::error::{encode_err, file_err, io};
use crate::campaign::manifest::{self, Command, Manifest, SearchRecord};
use crate::campaign::{Campaign, CampaignError};
use crate::report::html::Figure;
use crate::report::number::fmt_value;
use crate::report::search::{self as page, Card, Cell, LevelsPlot, SearchPage, Table};
use std::fmt::Write as _;
use std::path::Path;

/// How the spread is scaled, for `margin.json`.
pub const SPREAD: &str = "k scales every [uncertainty] spread about its nominal: uniform rel → k·rel about the scenario's value; uniform low/high → half-width·k about the centre; normal and truncnormal sd → k·sd (finite truncation bounds move to mean + k·(bound − mean)); lognormal sigma → k·sigma; loguniform → log-half-width·k about the geometric centre. A non-negative key's lower bound is held at zero; a positive key limits k below the value where it would reach zero.";

#[derive(serde::Serialize)]
struct MarginFile<'a> {
    scenario: String,
    scenario_sha256: &'a str,
    seed: u64,
    budget_per_search: usize,
    evaluations: usize,
    tail: f64,
    tol: f64,
    k_pass: Option<f64>,
    k_fail: Option<f64>,
    ratio: Option<f64>,
    verdict: String,
    limit: &'a Option<super::scale::Limit>,
    held_at_zero_at_k_fail: Vec<String>,
    spread: &'static str,
    guarantee: &'static str,
    levels: &'a [super::margin::Level],
    worst_at_k_fail: Option<WorstPlant>,
}

/// What the result says, in one sentence.
pub fn verdict(r: &MarginResult) -> String {
    match (r.k_pass, r.k_fail) {
        (_, Some(f)) if f <= 1.0 => format!(
            "the declared uncertainty admits a failing plant (found at k = {}, a proof); the margin is below 1",
            fmt_value(f)
        ),
        (Some(p), Some(f)) => format!(
            "no failure found up to k = {} (evidence), a failure at k = {} (a proof): the declared uncertainty is covered with a margin of about {}",
            fmt_value(p),
            fmt_value(f),
            fmt_value(p)
        ),
        (Some(p), None) => format!(
            "no failure found up to k = {} (evidence), the largest k tried{}",
            fmt_value(p),
            r.limit
                .as_ref()
                .map(|l| format!(" (the admissible limit set by {} is {})", l.entry, fmt_value(l.k)))
                .unwrap_or_default()
        ),
        (None, _) => "every level tried fails, down to the smallest k".into(),
    }
}

/// Writes the output into `dir` (a staged directory).
pub fn write_outputs(
    dir: &Path,
    c: &Campaign,
    backend: &dyn Backend,
    opts: &MarginOptions,
    r: &MarginResult,
    wall_s: f64,
) -> Result<(), CampaignError> {
    let write = |name: &str, text: &str| -> Result<(), CampaignError> {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(io(&p))
    };
    if let Some(p) = &r.pass {
        write("scenario-k_pass.toml", &p.campaign.scenario_toml()?)?;
    }
    if let Some(f) = &r.fail {
        write("scenario-k_fail.toml", &f.scaled.campaign.scenario_toml()?)?;
        let cx = Context {
            campaign: &f.scaled.campaign,
            backend,
            opts: &f.options,
            wall_s,
        };
        output::write_outputs(&dir.join("k_fail"), &cx, &f.result)?;
    }
    let file = MarginFile {
        scenario: c.path.display().to_string(),
        scenario_sha256: &c.hash,
        seed: opts.seed,
        budget_per_search: opts.budget,
        evaluations: r.evaluations,
        tail: opts.tail,
        tol: opts.tol,
        k_pass: r.k_pass,
        k_fail: r.k_fail,
        ratio: r.k_pass.zip(r.k_fail).map(|(p, f)| f / p),
        verdict: verdict(r),
        limit: &r.limit,
        held_at_zero_at_k_fail: r
            .fail
            .as_ref()
            .map(|f| f.scaled.held_at_zero.clone())
            .unwrap_or_default(),
        spread: SPREAD,
        guarantee: GUARANTEE,
        levels: &r.levels,
        worst_at_k_fail: r
            .fail
            .as_ref()
            .map(|f| worst_plant(&f.scaled.campaign, f.result.worst, f.result.worst())),
    };
    let json = serde_json::to_string_pretty(&file).map_err(encode_err("margin.json"))? + "\n";
    write("margin.json", &json)?;
    let mut csv = String::from("k,verdict,evaluations,worst_margin,stop\n");
    for l in &r.levels {
        let _ = writeln!(
            csv,
            "{:?},{},{},{:?},\"{}\"",
            l.k,
            if l.failed { "fail" } else { "pass" },
            l.evaluations,
            l.worst_margin,
            l.stop
        );
    }
    write("levels.csv", &csv)?;
    let png = dir.join("levels.png");
    let levels: Vec<(f64, f64, bool)> = r
        .levels
        .iter()
        .map(|l| (l.k, l.worst_margin, l.failed))
        .collect();
    page::write_levels_png(
        &LevelsPlot {
            title: &format!("Robustness margin: {}", c.name),
            levels: &levels,
            bracket: (r.k_pass, r.k_fail),
        },
        &png,
    )
    .map_err(file_err(&png))?;
    let fig = Figure::from_png_file(
        "levels",
        "The worst spec margin found at each level (red: a failing plant found; blue: none), the spec boundary (margin 0) and the bracket [k_pass, k_fail] (dashed).",
        &png,
    )
    .map_err(io(&png))?;
    let html = dir.join("report.html");
    let mut p = report_page(c, backend, opts, r, wall_s);
    p.figures.push(fig);
    page::write(&p, &html).map_err(io(&html))?;
    let m = Manifest::new(
        &c.hash,
        backend.name(),
        backend.precision().name(),
        &backend.device(),
        Command::Margin(SearchRecord {
            scenario: c.path.display().to_string(),
            seed: opts.seed,
            objective: "margin".into(),
            budget: opts.budget,
            evaluations: r.evaluations,
            wall_time_s: wall_s,
        }),
    );
    let mp = dir.join(manifest::FILE);
    m.write(&mp).map_err(io(&mp))
}

fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), fmt_value)
}

fn report_page(
    c: &Campaign,
    backend: &dyn Backend,
    opts: &MarginOptions,
    r: &MarginResult,
    wall_s: f64,
) -> SearchPage {
    let meta = [
        ("budget per search", opts.budget.to_string()),
        ("plants simulated", r.evaluations.to_string()),
        ("levels", r.levels.len().to_string()),
        ("seed", opts.seed.to_string()),
        (
            "tolerance on k_fail/k_pass",
            format!("1 + {}", fmt_value(opts.tol)),
        ),
        (
            "backend",
            format!("{} {}", backend.name(), backend.precision().name()),
        ),
        ("device", backend.device()),
        ("wall time", format!("{} s", fmt_value(wall_s))),
        ("scenario hash", c.hash.clone()),
    ];
    let covered = r.k_pass.is_some_and(|p| p >= 1.0);
    let cards = vec![
        Card {
            class: if covered { "ok" } else { "bad" }.into(),
            label: "k_pass: no failure found".into(),
            big: opt(r.k_pass),
            sub: "evidence, not proof".into(),
        },
        Card {
            class: if r.k_fail.is_some() { "bad" } else { "" }.into(),
            label: "k_fail: a failing plant".into(),
            big: opt(r.k_fail),
            sub: if r.fail.is_some() {
                "a proof: k_fail/report.html has its worst plant".into()
            } else {
                "none found".into()
            },
        },
    ];
    let rows = r
        .levels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            vec![
                Cell::left(i.to_string()),
                Cell::num(fmt_value(l.k)),
                Cell {
                    text: if l.failed { "FAIL" } else { "pass" }.into(),
                    class: if l.failed { "over" } else { "" },
                },
                Cell::num(l.evaluations.to_string()),
                Cell::num(if l.worst_margin.is_finite() {
                    fmt_value(l.worst_margin)
                } else {
                    format!("{}", l.worst_margin)
                }),
                Cell::left(&l.stop),
            ]
        })
        .collect();
    SearchPage {
        title: format!("Robustness margin: {}", c.name),
        meta: meta.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        cards,
        notes: vec![verdict(r), SPREAD.to_string(), GUARANTEE.to_string()],
        figures: Vec::new(),
        tables: vec![Table {
            title: "Levels".into(),
            caption: "Each level is one worst-case search of the box scaled by k; a failing level ends at its first failing plant.".into(),
            header: ["level", "k", "verdict", "plants", "worst margin", "why it ended"]
                .map(String::from)
                .to_vec(),
            rows,
        }],
    }
}
