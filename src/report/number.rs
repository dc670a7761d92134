//! How numbers are written in figures and on the report page: [`fmt_value`] for every value
//! (tables, captions, legends, histogram and scatter ticks), and [`axis_tick`] for the time
//! series axes of the trajectory figures, whose ticks may be closer together than four
//! significant digits tell apart.

/// A number for tables, captions, legends and histogram and scatter ticks: at most four
/// significant digits, trailing zeros trimmed, exponent form below 1e-3 and from 1e5 on.
pub fn fmt_value(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if a < 1e-12 {
        return "0".to_string();
    }
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        // "1.50e-4" → "1.5e-4", "1.00e6" → "1e6"
        let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
        let mant = trim_zeros(mant);
        return format!("{mant}e{exp}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    trim_zeros(&format!("{v:.decimals$}")).to_string()
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// A duration in words: `12 s`, `3 min 20 s`, `2 h 5 min`, `6.2 days`.
pub fn duration_words(s: f64) -> String {
    if s < 60.0 {
        format!("{} s", fmt_value(s))
    } else if s < 3600.0 {
        format!("{} min {:.0} s", (s / 60.0).floor(), s % 60.0)
    } else if s < 86400.0 {
        format!("{} h {:.0} min", (s / 3600.0).floor(), (s % 3600.0) / 60.0)
    } else {
        format!("{} days", fmt_value(s / 86400.0))
    }
}

/// Tick labels for an axis spanning [lo, hi]: enough decimals to tell ticks apart
/// (ticks are about a tenth of the span apart), scientific notation for very large or very
/// small magnitudes, and 0 for values that are zero up to round-off.
pub fn axis_tick(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let mag = lo.abs().max(hi.abs());
    if v.abs() < 1e-9 * span {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&mag) {
        let digits = ((mag / span).log10().ceil().max(0.0) as usize + 1).min(6);
        return format!("{v:.digits$e}");
    }
    let step = span / 10.0;
    let decimals = (-step.log10()).ceil().clamp(0.0, 8.0) as usize;
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_formatting() {
        assert_eq!(fmt_value(0.0), "0");
        assert_eq!(fmt_value(1e-17), "0");
        assert_eq!(fmt_value(0.05), "0.05");
        assert_eq!(fmt_value(0.0125), "0.0125");
        assert_eq!(fmt_value(1.0), "1");
        assert_eq!(fmt_value(12.5), "12.5");
        assert_eq!(fmt_value(1234.5678), "1235");
        assert_eq!(fmt_value(0.30000000000000004), "0.3");
        assert_eq!(fmt_value(1e-4), "1e-4");
        assert_eq!(fmt_value(1.5e-4), "1.5e-4");
        assert_eq!(fmt_value(2.0e6), "2e6");
        assert_eq!(fmt_value(-0.25), "-0.25");
    }
}
