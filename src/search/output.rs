//! The files of a `worst` output directory:
//!
//! - `worst.json`: the worst plant (parameters, unit point, every metric, the margin, the
//!   violated thresholds, the evaluation and phase that found it), the objective, the budget
//!   and plants used, why the search ended, the box (each column's distribution and searched
//!   interval, with the tail Q cut from unbounded sides) and the phases.
//! - `evaluations.csv`: every simulated plant, with exactly the columns of `plants.csv`
//!   (`plant` is the evaluation's index), so `replay DIR --plant K` re-simulates any of them.
//! - `history.csv`: `evaluation,phase,batch,objective,worst`: each evaluation's objective and
//!   the worst so far (`inf`/`-inf` for a diverged plant).
//! - `convergence.png`, `report.html`, `scenario.toml` (the resolved scenario: what `replay`
//!   reads), `manifest.json` (command `worst`).
//!
//! Everything but `manifest.json` (device, wall time) and `report.html` (which shows them)
//! depends only on the scenario, the options and the backend's results.

use super::driver::{Evaluation, PhaseStats, SearchOptions, SearchResult};
use super::objective::{spec_margin, Objective};
use crate::backend::Backend;
use crate::campaign::error::{encode_err, file_err, io};
use crate::campaign::manifest::{self, Command, Manifest, SearchRecord};
use crate::campaign::{table, Campaign, CampaignError, Distribution};
use crate::metric::{column_names, column_values, MetricColumn};
use crate::report::html::Figure;
use crate::report::number::fmt_value;
use crate::report::search::{self as page, Card, Cell, ConvergencePlot, SearchPage, Table};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// What a finished search is written with.
pub struct Context<'a> {
    /// The campaign searched.
    pub campaign: &'a Campaign,
    /// The backend that simulated it.
    pub backend: &'a dyn Backend,
    /// The options.
    pub opts: &'a SearchOptions,
    /// Wall time (s).
    pub wall_s: f64,
}

/// One axis of the box in `worst.json`.
#[derive(Serialize)]
struct BoxAxis {
    column: String,
    distribution: String,
    low: f64,
    high: f64,
    tail_low: f64,
    tail_high: f64,
}

/// The worst plant in `worst.json`.
#[derive(Serialize)]
pub struct WorstPlant {
    /// Its evaluation index (its `plant` in `evaluations.csv`).
    pub evaluation: usize,
    /// The phase that found it.
    pub phase: &'static str,
    /// Its objective (null when infinite: a diverged plant).
    pub objective: f64,
    /// Its spec margin (null without a spec or when diverged).
    pub margin: Option<f64>,
    /// It passes the spec (null without a spec).
    pub pass: Option<bool>,
    /// It diverged.
    pub diverged: bool,
    /// When it diverged (s).
    pub t_diverged: Option<f64>,
    /// The thresholds it violates.
    pub violations: Vec<String>,
    /// Its parameters: (column, value).
    pub parameters: Vec<(String, f64)>,
    /// Its point in the unit cube of the box.
    pub unit_point: Vec<f64>,
    /// Its metric columns (null when diverged).
    pub metrics: Vec<(String, Option<f64>)>,
}

#[derive(Serialize)]
struct WorstFile<'a> {
    scenario: String,
    scenario_sha256: &'a str,
    objective: String,
    direction: &'static str,
    unit: &'static str,
    seed: u64,
    budget: usize,
    evaluations: usize,
    batches: usize,
    population: usize,
    stop: &'a str,
    failure_found: bool,
    first_failure: Option<usize>,
    guarantee: &'static str,
    tail: f64,
    spec: Vec<String>,
    worst: WorstPlant,
    #[serde(rename = "box")]
    space: Vec<BoxAxis>,
    phases: &'a [PhaseStats],
}

/// What the search's result means.
pub const GUARANTEE: &str = "A plant that fails the spec is a proof that the declared uncertainty admits a failure: its parameters lie in the box and replay reproduces it. Finding none is evidence, not proof: the search simulated finitely many plants.";

/// The worst plant of `e` (evaluation `k`) as written in `worst.json`.
pub fn worst_plant(c: &Campaign, k: usize, e: &Evaluation) -> WorstPlant {
    let spec = c.plan.spec();
    let m = &e.metrics;
    let margin = (!spec.is_empty()).then(|| spec_margin(spec, m));
    WorstPlant {
        evaluation: k,
        phase: e.phase.name(),
        objective: e.objective,
        margin,
        pass: e.pass,
        diverged: m.diverged,
        t_diverged: m.t_diverged,
        violations: if m.diverged {
            vec!["diverged".into()]
        } else {
            spec.violations(m).iter().map(|t| t.to_string()).collect()
        },
        parameters: c
            .plan
            .columns()
            .into_iter()
            .zip(e.values.iter().copied())
            .collect(),
        unit_point: e.unit.clone(),
        metrics: column_names()
            .into_iter()
            .zip(column_values(m))
            .map(|(n, v)| (n, (!m.diverged).then_some(v)))
            .collect(),
    }
}

fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), CampaignError> {
    let p = dir.join(name);
    std::fs::write(&p, bytes).map_err(io(&p))
}

/// Writes every file of a `worst` output into `dir` (a staged directory).
pub fn write_outputs(dir: &Path, cx: &Context, r: &SearchResult) -> Result<(), CampaignError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let c = cx.campaign;
    let opts = cx.opts;
    let file = WorstFile {
        scenario: c.path.display().to_string(),
        scenario_sha256: &c.hash,
        objective: opts.objective.to_string(),
        direction: opts.objective.direction(),
        unit: opts.objective.unit(),
        seed: opts.seed,
        budget: opts.budget,
        evaluations: r.evaluations.len(),
        batches: r.batches,
        population: r.population,
        stop: &r.stop,
        failure_found: r.first_failure.is_some(),
        first_failure: r.first_failure,
        guarantee: GUARANTEE,
        tail: r.space.tail(),
        spec: c
            .plan
            .spec()
            .thresholds()
            .iter()
            .map(|t| t.to_string())
            .collect(),
        worst: worst_plant(c, r.worst, r.worst()),
        space: box_axes(r),
        phases: &r.phases,
    };
    let json = serde_json::to_string_pretty(&file).map_err(encode_err("worst.json"))? + "\n";
    write_file(dir, "worst.json", json.as_bytes())?;
    let mut csv = table::header(&c.plan.columns()) + "\n";
    let mut hist = String::from("evaluation,phase,batch,objective,worst\n");
    let worst = page::worst_so_far(&objectives(r), is_min(&opts.objective));
    for (k, e) in r.evaluations.iter().enumerate() {
        csv.push_str(&table::row(k, &e.values, &e.metrics, e.pass));
        let _ = writeln!(
            hist,
            "{k},{},{},{:?},{:?}",
            e.phase.name(),
            e.batch,
            e.objective,
            worst[k]
        );
    }
    write_file(dir, "evaluations.csv", csv.as_bytes())?;
    write_file(dir, "history.csv", hist.as_bytes())?;
    write_file(dir, "scenario.toml", c.scenario_toml()?.as_bytes())?;
    let png = dir.join("convergence.png");
    convergence(cx, r, &png)?;
    let fig =
        Figure::from_png_file("convergence", &convergence_caption(cx), &png).map_err(io(&png))?;
    let html = dir.join("report.html");
    page::write(&report_page(cx, r, fig), &html).map_err(io(&html))?;
    let m = Manifest::new(
        &c.hash,
        cx.backend.name(),
        cx.backend.precision().name(),
        &cx.backend.device(),
        Command::Worst(SearchRecord {
            scenario: c.path.display().to_string(),
            seed: opts.seed,
            objective: opts.objective.to_string(),
            budget: opts.budget,
            evaluations: r.evaluations.len(),
            wall_time_s: cx.wall_s,
        }),
    );
    let mp = dir.join(manifest::FILE);
    m.write(&mp).map_err(io(&mp))
}

fn is_min(o: &Objective) -> bool {
    matches!(o, Objective::Margin(_))
}

fn objectives(r: &SearchResult) -> Vec<f64> {
    r.evaluations.iter().map(|e| e.objective).collect()
}

fn box_axes(r: &SearchResult) -> Vec<BoxAxis> {
    let d = r.space.dims();
    let lo = r.space.values(&vec![0.0; d]);
    let hi = r.space.values(&vec![1.0; d]);
    r.space
        .axes()
        .iter()
        .enumerate()
        .map(|(i, a)| BoxAxis {
            column: a.column.clone(),
            distribution: a.dist.to_string(),
            low: lo[i],
            high: hi[i],
            tail_low: a.tails().0,
            tail_high: a.tails().1,
        })
        .collect()
}

fn objective_label(o: &Objective) -> String {
    match o {
        Objective::Margin(_) => "spec margin".into(),
        other => other.to_string(),
    }
}

fn convergence_caption(cx: &Context) -> String {
    format!(
        "The objective of every simulated plant and the worst so far ({}), with the phases marked. Diverged plants (±∞) are not drawn as points.",
        cx.opts.objective.direction()
    )
}

fn convergence(cx: &Context, r: &SearchResult, png: &Path) -> Result<(), CampaignError> {
    let values = objectives(r);
    let mut phases: Vec<(String, usize)> = Vec::new();
    for (k, e) in r.evaluations.iter().enumerate() {
        if phases.last().is_none_or(|p| p.0 != e.phase.name()) {
            phases.push((e.phase.name().to_string(), k));
        }
    }
    let title = format!("Worst-case search: {}", cx.campaign.name);
    let label = objective_label(&cx.opts.objective);
    let limit = match cx.opts.objective {
        Objective::Margin(_) => Some(("spec boundary", 0.0)),
        Objective::Column(col) => cx
            .campaign
            .plan
            .spec()
            .limit_of(col)
            .map(|l| ("spec limit", l)),
        Objective::Metric(_) => None,
    };
    page::write_convergence_png(
        &ConvergencePlot {
            title: &title,
            objective: &label,
            unit: cx.opts.objective.unit(),
            minimise: is_min(&cx.opts.objective),
            values: &values,
            phases: &phases,
            reference: limit,
        },
        png,
    )
    .map_err(file_err(png))
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        fmt_value(v)
    } else {
        format!("{v}")
    }
}

fn report_page(cx: &Context, r: &SearchResult, fig: Figure) -> SearchPage {
    let c = cx.campaign;
    let o = &cx.opts.objective;
    let w = r.worst();
    let meta = [
        (
            "objective",
            format!("{} ({})", objective_label(o), o.direction()),
        ),
        ("budget", cx.opts.budget.to_string()),
        ("plants simulated", r.evaluations.len().to_string()),
        ("batches", r.batches.to_string()),
        ("seed", cx.opts.seed.to_string()),
        ("first population λ", r.population.to_string()),
        ("tail Q of unbounded sides", fmt(r.space.tail())),
        (
            "backend",
            format!("{} {}", cx.backend.name(), cx.backend.precision().name()),
        ),
        ("device", cx.backend.device()),
        ("wall time", format!("{} s", fmt_value(cx.wall_s))),
        ("tool version", env!("CARGO_PKG_VERSION").to_string()),
        ("scenario hash", c.hash.clone()),
    ];
    let fails = r.first_failure.is_some();
    let cards = vec![
        Card {
            class: if w.pass == Some(false) { "bad" } else { "" }.into(),
            label: format!("worst {}", objective_label(o)),
            big: fmt(w.objective),
            sub: format!(
                "plant {} ({} phase) in evaluations.csv",
                r.worst,
                w.phase.name()
            ),
        },
        Card {
            class: if fails {
                "bad"
            } else if c.plan.spec().is_empty() {
                ""
            } else {
                "ok"
            }
            .into(),
            label: "failure against the spec".into(),
            big: match r.first_failure {
                Some(k) => format!("found (plant {k})"),
                None if c.plan.spec().is_empty() => "no spec".into(),
                None => "none found".into(),
            },
            sub: if fails {
                "a proof: replay it".into()
            } else {
                format!("in {} plants: evidence, not proof", r.evaluations.len())
            },
        },
        Card {
            class: String::new(),
            label: "the search ended".into(),
            big: format!("{} plants", r.evaluations.len()),
            sub: r.stop.clone(),
        },
    ];
    SearchPage {
        title: format!("Worst-case search: {}", c.name),
        meta: meta.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        cards,
        notes: vec![GUARANTEE.to_string()],
        figures: vec![fig],
        tables: vec![
            worst_table(r),
            metrics_table(cx, w),
            ranking_table(cx, r),
            phase_table(r),
        ],
    }
}

fn worst_table(r: &SearchResult) -> Table {
    let w = r.worst();
    let axes = box_axes(r);
    Table {
        title: "Worst plant".into(),
        caption: format!(
            "Its parameters within the box searched; replay it with `edfj-mc replay DIR --plant {} --out DIR2`.",
            r.worst
        ),
        header: ["parameter", "value", "box low", "box high", "unit coordinate", "distribution"]
            .map(String::from)
            .to_vec(),
        rows: axes
            .iter()
            .zip(&w.values)
            .zip(&w.unit)
            .enumerate()
            .map(|(i, ((a, v), u))| {
                vec![
                    Cell::left(&a.column),
                    Cell::num(fmt(*v)),
                    Cell::num(fmt(a.low)),
                    Cell::num(fmt(a.high)),
                    Cell::num(format!("{u:.4}")),
                    Cell::left(describe(&r.space.axes()[i].dist)),
                ]
            })
            .collect(),
    }
}

/// A distribution for the page, its parameters at four significant digits.
fn describe(d: &Distribution) -> String {
    let f = fmt_value;
    match d {
        Distribution::Uniform { low, high } => format!("uniform({}, {})", f(*low), f(*high)),
        Distribution::LogUniform { low, high } => format!("loguniform({}, {})", f(*low), f(*high)),
        Distribution::Normal { mean, sd } => format!("normal(mean {}, sd {})", f(*mean), f(*sd)),
        Distribution::LogNormal { mu, sigma } => {
            format!("lognormal(mu {}, sigma {})", f(*mu), f(*sigma))
        }
        Distribution::TruncNormal(t) => format!(
            "truncnormal(mean {}, sd {}, [{}, {}])",
            f(t.mean),
            f(t.sd),
            f(t.low),
            f(t.high)
        ),
    }
}

fn metrics_table(cx: &Context, w: &Evaluation) -> Table {
    let spec = cx.campaign.plan.spec();
    let rows = MetricColumn::all()
        .map(|col| {
            let v = col.value(&w.metrics);
            let limit = spec.limit_of(col);
            let over = limit.is_some_and(|l| v > l || v.is_nan()) && !w.metrics.diverged;
            vec![
                Cell::left(col.name()),
                Cell {
                    text: if w.metrics.diverged {
                        "diverged".into()
                    } else {
                        fmt(v)
                    },
                    class: if over { "over" } else { "" },
                },
                Cell::num(limit.map_or("—".into(), fmt)),
                Cell::left(col.unit()),
            ]
        })
        .collect();
    Table {
        title: "Worst plant's metrics".into(),
        caption: "Values over their spec limit are marked.".into(),
        header: ["metric", "value", "spec limit", "unit"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

fn ranking_table(cx: &Context, r: &SearchResult) -> Table {
    let o = &cx.opts.objective;
    let mut order: Vec<usize> = (0..r.evaluations.len()).collect();
    order.sort_by(|&a, &b| {
        let (x, y) = (
            o.badness(r.evaluations[a].objective),
            o.badness(r.evaluations[b].objective),
        );
        y.total_cmp(&x).then(a.cmp(&b))
    });
    let rows = order
        .iter()
        .take(10)
        .map(|&k| {
            let e = &r.evaluations[k];
            vec![
                Cell::left(k.to_string()),
                Cell::left(e.phase.name()),
                Cell::num(fmt(e.objective)),
                Cell::num(match e.pass {
                    Some(true) => "pass",
                    Some(false) => "FAIL",
                    None => "—",
                }),
            ]
        })
        .collect();
    Table {
        title: "Ten worst plants".into(),
        caption: "By objective; the plant number is the row of evaluations.csv.".into(),
        header: ["plant", "phase", &objective_label(o), "spec"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

fn phase_table(r: &SearchResult) -> Table {
    Table {
        title: "Phases".into(),
        caption: String::new(),
        header: ["phase", "plants", "what it did"]
            .map(String::from)
            .to_vec(),
        rows: r
            .phases
            .iter()
            .map(|p| {
                vec![
                    Cell::left(p.phase.name()),
                    Cell::num(p.evaluations.to_string()),
                    Cell::left(&p.note),
                ]
            })
            .collect(),
    }
}
