//! The rows of `plants.csv`: one per plant, `plant`, every sampled parameter, the metric
//! columns ([`MetricColumn::all`]: `e_max_1` … `i_max_3`), `diverged`, `t_diverged` and
//! `pass` ([`columns`], with what each holds: [`ColumnKind`]).
//!
//! Numbers are written in Rust's shortest round-trip form, so parsing a row gives back the
//! exact `f64` values; the metrics of a diverged plant are left blank (they describe a
//! trajectory cut short and must not enter error statistics), and `pass` is blank when the
//! scenario has no `[spec]`.
//!
//! A `saltelli` campaign's rows carry two more columns after `plant`
//! ([`DESIGN_COLUMNS`]): the plant's `design` block (`A`, `B`, `AB:<parameter>`) and its
//! `base` index ([`super::saltelli`]).

use crate::metric::{column_names, column_values, ColumnValues, MetricColumn};
use crate::sim::metrics::RunMetrics;
use std::fmt::Write as _;

/// The first column.
const PLANT: &str = "plant";
/// The columns after the metric columns.
const TRAILING: [(&str, ColumnKind); 3] = [
    ("diverged", ColumnKind::Diverged),
    ("t_diverged", ColumnKind::TDiverged),
    ("pass", ColumnKind::Pass),
];

/// What a column of `plants.csv` holds, and so where it may be blank (`plants.parquet`
/// gives each kind its type: [`super::parquetfile`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    /// `plant`: the plant's global index, an integer, never blank.
    Plant,
    /// `design` (a `saltelli` campaign): the plant's block, `A`, `B` or `AB:<parameter>`.
    Design,
    /// `base` (a `saltelli` campaign): the plant's base row, an integer.
    Base,
    /// A sampled parameter: a number, never blank.
    Parameter,
    /// A metric column: a number, blank for a diverged plant.
    Metric,
    /// `diverged`: `true` or `false`, never blank.
    Diverged,
    /// `t_diverged`: a number (s), blank unless the plant diverged.
    TDiverged,
    /// `pass`: `true` or `false`, blank when the scenario has no `[spec]`.
    Pass,
}

/// The columns of `plants.csv` for these sampled columns, in order, with their kinds.
pub fn columns(param_columns: &[String]) -> Vec<(String, ColumnKind)> {
    columns_with_design(param_columns, false)
}

/// [`columns`], with the [`DESIGN_COLUMNS`] after `plant` when `design`.
pub fn columns_with_design(param_columns: &[String], design: bool) -> Vec<(String, ColumnKind)> {
    let mut cols = vec![(PLANT.to_string(), ColumnKind::Plant)];
    if design {
        cols.push((DESIGN_COLUMNS[0].to_string(), ColumnKind::Design));
        cols.push((DESIGN_COLUMNS[1].to_string(), ColumnKind::Base));
    }
    cols.extend(
        param_columns
            .iter()
            .map(|p| (p.clone(), ColumnKind::Parameter)),
    );
    cols.extend(column_names().into_iter().map(|m| (m, ColumnKind::Metric)));
    cols.extend(TRAILING.map(|(n, k)| (n.to_string(), k)));
    cols
}

/// The columns after `plant` of a `saltelli` campaign's rows.
pub const DESIGN_COLUMNS: [&str; 2] = ["design", "base"];

/// The header of `plants.csv` for these sampled columns.
pub fn header(param_columns: &[String]) -> String {
    header_with_design(param_columns, false)
}

/// The header of `plants.csv`, with the [`DESIGN_COLUMNS`] when `design`.
pub fn header_with_design(param_columns: &[String], design: bool) -> String {
    let names: Vec<String> = columns_with_design(param_columns, design)
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    names.join(",")
}

/// One CSV line (with its newline).
pub fn row(plant: usize, params: &[f64], m: &RunMetrics, pass: Option<bool>) -> String {
    row_with_design(plant, None, params, m, pass)
}

/// One CSV line (with its newline), with the `design` tag and `base` index of a `saltelli`
/// campaign's plant when `design` is given.
pub fn row_with_design(
    plant: usize,
    design: Option<&(String, usize)>,
    params: &[f64],
    m: &RunMetrics,
    pass: Option<bool>,
) -> String {
    let mut s = String::with_capacity(512);
    write_row_with_design(&mut s, plant, design, params, m, pass);
    s
}

/// Appends one CSV line (with its newline) to `s`: [`row`] without an allocation per row.
pub fn write_row(s: &mut String, plant: usize, params: &[f64], m: &RunMetrics, pass: Option<bool>) {
    write_row_with_design(s, plant, None, params, m, pass);
}

/// Appends one CSV line (with its newline) to `s`: [`row_with_design`] without an
/// allocation per row.
pub fn write_row_with_design(
    s: &mut String,
    plant: usize,
    design: Option<&(String, usize)>,
    params: &[f64],
    m: &RunMetrics,
    pass: Option<bool>,
) {
    s.push_str(itoa::Buffer::new().format(plant));
    if let Some((tag, base)) = design {
        let _ = write!(s, ",{tag},{base}");
    }
    for &v in params {
        s.push(',');
        push_f64(s, v);
    }
    for v in column_values(m) {
        s.push(',');
        if !m.diverged {
            push_f64(s, v);
        }
    }
    s.push_str(if m.diverged { ",true" } else { ",false" });
    s.push(',');
    if let Some(t) = m.t_diverged {
        push_f64(s, t);
    }
    s.push_str(match pass {
        Some(true) => ",true\n",
        Some(false) => ",false\n",
        None => ",\n",
    });
}

/// Appends `v` exactly as `format!("{v:?}")` writes it (Rust's shortest round-trip form:
/// decimal for 10⁻⁴ ≤ |v| < 10¹⁶ and zero, with at least one fractional digit, else
/// `1.5e-7`), about three times faster, from the digits of Ryū: the same shortest digits,
/// the ones nearest to `v`, except when `v` lies exactly halfway between two such
/// candidates (Ryū takes the even one, Rust the larger): those values, found by their
/// binary valuation ([`maybe_tie`]), go through `format!`. Checked against `format!` in the
/// tests.
pub fn push_f64(s: &mut String, v: f64) {
    if !v.is_finite() {
        let _ = write!(s, "{v:?}");
        return;
    }
    let mut buf = ryu::Buffer::new();
    let text = buf.format_finite(v);
    let (sign, body) = match text.strip_prefix('-') {
        Some(b) => ("-", b),
        None => ("", text),
    };
    if maybe_tie(v, body) {
        let _ = write!(s, "{v:?}");
        return;
    }
    // Ryū writes 10⁻⁵ ≤ |v| < 10⁻⁴ as `0.0000ddd`, Rust's Debug as `d.dde-5`; every other
    // finite value the same way.
    let tiny = (1e-5..1e-4).contains(&v.abs());
    match body.strip_prefix("0.0000").filter(|_| tiny) {
        Some(digits) if !digits.is_empty() => {
            s.push_str(sign);
            let (first, rest) = digits.split_at(1);
            s.push_str(first);
            if !rest.is_empty() {
                s.push('.');
                s.push_str(rest);
            }
            s.push_str("e-5");
        }
        _ => s.push_str(text),
    }
}

/// `v` (finite, written `body` by Ryū, without its sign) may lie exactly halfway between
/// two shortest candidates: then `v` = (10 m + 5) · 10^(k−1), where 10^k is the place of
/// the last digit written, so its binary valuation (the exponent of its lowest set bit) is
/// k − 1. A necessary condition, true for few values (e.g. large ones with a short binary
/// fraction); zero is never a tie.
fn maybe_tie(v: f64, body: &str) -> bool {
    let bits = v.to_bits();
    let (exp, frac) = ((bits >> 52) & 0x7ff, bits & ((1 << 52) - 1));
    let (m, e) = if exp == 0 {
        (frac, -1074)
    } else {
        (frac | 1 << 52, exp as i32 - 1075)
    };
    if m == 0 {
        return false; // zero
    }
    let valuation = e + m.trailing_zeros() as i32;
    // Without parsing: k − 1 < 0 (k ≥ 1 would make v a multiple of 10^k/2 with a lower
    // valuation than k − 1), and (10 m + 5) · 10^(k−1), at most 18 digits, would be
    // v = odd · 2^valuation = odd · 5^(−valuation) / 10^(−valuation): a number of more
    // than 18 digits when 0.69 · (−valuation) plus the odd part's digits exceeds 18.
    if valuation >= 0 {
        return false;
    }
    let odd_bits = 64 - (m >> m.trailing_zeros()).leading_zeros() as i32;
    if 0.301 * f64::from(odd_bits - 1) + 0.698 * f64::from(-valuation) > 18.5 {
        return false;
    }
    let (mantissa, exp10) = match body.split_once('e') {
        Some((m, e)) => (m, e.parse::<i32>().unwrap_or(0)),
        None => (body, 0),
    };
    // The place of the last significant digit.
    let k = match mantissa.split_once('.') {
        // `1200.0`: an integer; its trailing zeros are not digits Ryū chose.
        Some((int, "0")) => {
            let digits = int.trim_end_matches('0');
            exp10 + (int.len() - digits.len()) as i32
        }
        Some((_, frac)) => exp10 - frac.len() as i32,
        None => exp10,
    };
    valuation == k - 1
}

/// A parsed row.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Plant index.
    pub plant: usize,
    /// Sampled parameters.
    pub params: Vec<f64>,
    /// The metric columns, in column order (NaN where blank).
    pub metrics: ColumnValues,
    /// Diverged.
    pub diverged: bool,
    /// Time of divergence (s).
    pub t_diverged: Option<f64>,
    /// Pass against the spec (None without a spec).
    pub pass: Option<bool>,
    /// The `design` tag and `base` index (a `saltelli` campaign's row).
    pub design: Option<(String, usize)>,
}

fn num(field: &str, what: &str) -> Result<f64, String> {
    if field.is_empty() {
        Ok(f64::NAN)
    } else {
        field
            .parse()
            .map_err(|_| format!("{what}: `{field}` is not a number"))
    }
}

/// Parses one line written by [`row`] for a table of `n_params` sampled columns.
pub fn parse_row(line: &str, n_params: usize) -> Result<Row, String> {
    parse_row_with_design(line, n_params, false)
}

/// Parses one line written by [`row_with_design`]; `design`: the row has the
/// [`DESIGN_COLUMNS`].
pub fn parse_row_with_design(line: &str, n_params: usize, design: bool) -> Result<Row, String> {
    let mut f: Vec<&str> = line.trim_end_matches(['\n', '\r']).split(',').collect();
    let tags = if design { DESIGN_COLUMNS.len() } else { 0 };
    let expected = 1 + tags + n_params + MetricColumn::COUNT + TRAILING.len();
    if f.len() != expected {
        return Err(format!("expected {expected} fields, found {}", f.len()));
    }
    let plant = f[0]
        .parse()
        .map_err(|_| format!("plant index `{}` is not an integer", f[0]))?;
    let design = if design {
        let base = f[2]
            .parse()
            .map_err(|_| format!("base index `{}` is not an integer", f[2]))?;
        let tag = f[1].to_string();
        f.drain(1..1 + tags);
        Some((tag, base))
    } else {
        None
    };
    let params = f[1..1 + n_params]
        .iter()
        .map(|v| num(v, "parameter"))
        .collect::<Result<Vec<_>, _>>()?;
    let (metric_fields, trailing) = f[1 + n_params..].split_at(MetricColumn::COUNT);
    let mut metrics = [f64::NAN; MetricColumn::COUNT];
    for (k, v) in metric_fields.iter().enumerate() {
        metrics[k] = num(v, "metric")?;
    }
    let b = |s: &str, what: &str| -> Result<Option<bool>, String> {
        match s {
            "true" => Ok(Some(true)),
            "false" => Ok(Some(false)),
            "" => Ok(None),
            _ => Err(format!("{what}: `{s}` is not true/false")),
        }
    };
    let [diverged, t_diverged, pass] = trailing else {
        unreachable!("the field count was checked")
    };
    let diverged = b(diverged, "diverged")?.ok_or("diverged is blank")?;
    let t = num(t_diverged, "t_diverged")?;
    Ok(Row {
        plant,
        params,
        metrics,
        diverged,
        t_diverged: if t.is_nan() { None } else { Some(t) },
        pass: b(pass, "pass")?,
        design,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `push_f64` writes what `format!("{v:?}")` writes, for random bit patterns (every
    /// exponent), random values near each power of ten (where the layout switches) and the
    /// special values.
    #[test]
    fn push_f64_writes_what_debug_writes() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut values = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            5e-324,
            1e-4,
            1e-5,
            1e16,
            0.1 + 0.2,
            // Exactly halfway between two shortest candidates (Rust takes the larger).
            f64::from_bits(0x4317_9085_685d_83c9),
            1.0 + 2f64.powi(-17),
            -(1.0 + 2f64.powi(-17)),
        ];
        for _ in 0..400_000 {
            values.push(f64::from_bits(next()));
        }
        for e in -330..=310 {
            let p = 10f64.powi(e);
            for _ in 0..200 {
                let f = (next() >> 11) as f64 / (1u64 << 53) as f64;
                values.push(p * (0.5 + f));
                values.push(-p * (1.0 + 9.0 * f));
            }
            values.extend([p, p.next_down(), p.next_up()]);
        }
        let mut s = String::new();
        for v in values {
            s.clear();
            push_f64(&mut s, v);
            assert_eq!(s, format!("{v:?}"), "bits {:#x}", v.to_bits());
        }
    }

    #[test]
    fn rows_round_trip_exactly() {
        let m = RunMetrics {
            e_max: [0.5, 1.2, 0.1 + 0.2],
            e_ult: [1e-300, 2.5e-7, 3.0],
            e_rms: [0.1, 0.2, 0.3],
            u_max: [10747.567519523189, 1.0, 2.0],
            i_max: [171.68667513216533, 4.0, 5.0],
            g_hat_end: [0.0; 3],
            diverged: false,
            t_diverged: None,
            steps: 10,
        };
        let line = row(42, &[1.0 / 3.0, 2.0], &m, Some(true));
        let r = parse_row(&line, 2).unwrap();
        assert_eq!(r.plant, 42);
        assert_eq!(r.params, vec![1.0 / 3.0, 2.0]);
        assert_eq!(r.metrics, column_values(&m));
        assert_eq!(r.pass, Some(true));
        let d = RunMetrics {
            diverged: true,
            t_diverged: Some(0.0042),
            ..m
        };
        let r = parse_row(&row(7, &[1.0, 2.0], &d, None), 2).unwrap();
        assert!(r.diverged && r.metrics.iter().all(|v| v.is_nan()));
        assert_eq!(r.t_diverged, Some(0.0042));
        assert_eq!(r.pass, None);
        assert_eq!(
            header(&["a_1".into()]).split(',').count(),
            1 + 1 + MetricColumn::COUNT + 3
        );
        let tag = ("AB:x_2".to_string(), 17);
        let line = row_with_design(3, Some(&tag), &[0.25, 2.0], &m, Some(false));
        assert!(line.starts_with("3,AB:x_2,17,0.25,2.0,"), "{line}");
        let r = parse_row_with_design(&line, 2, true).unwrap();
        assert_eq!(r.design, Some(tag), "{line}");
        assert_eq!((r.plant, r.params.clone()), (3, vec![0.25, 2.0]));
        assert!(
            parse_row(&line, 2).is_err(),
            "a tagged row is not an untagged one"
        );
        assert!(header_with_design(&["a".into()], true).starts_with("plant,design,base,a,"));
        let kinds: Vec<ColumnKind> = columns(&["a_1".into()]).iter().map(|c| c.1).collect();
        assert_eq!(kinds[..2], [ColumnKind::Plant, ColumnKind::Parameter]);
        assert!(kinds[2..2 + MetricColumn::COUNT]
            .iter()
            .all(|k| *k == ColumnKind::Metric));
        assert_eq!(
            kinds[2 + MetricColumn::COUNT..],
            [
                ColumnKind::Diverged,
                ColumnKind::TDiverged,
                ColumnKind::Pass
            ]
        );
    }
}
