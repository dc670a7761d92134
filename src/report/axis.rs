//! Where a spec limit goes on a value axis: the axis follows the data, and a limit is drawn
//! on it only when it lies near the data (within the data's span beyond either end, in log10
//! units on a log axis: the data keep at least half the axis). A limit farther out would squeeze the data into a sliver
//! (`i_max` of joint 3: 25–28 A against a 300 A limit), so it is drawn as an arrow at the
//! edge of the plot, pointing towards it, labelled with its value.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::number::fmt_value;

/// How far beyond the data a limit may lie and still be drawn on the axis, as a fraction
/// of the data's span (in log10 units on a log axis).
pub const NEAR: f64 = 1.0;

/// A limit's place relative to an axis over the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LimitMark {
    /// No limit.
    None,
    /// On the axis (include it in the range).
    Inside(f64),
    /// Far above the data: an arrow at the upper end.
    Above(f64),
    /// Far below the data (or ≤ 0 on a log axis): an arrow at the lower end.
    Below(f64),
}

impl LimitMark {
    /// The limit, wherever it is.
    pub fn value(self) -> Option<f64> {
        match self {
            LimitMark::None => None,
            LimitMark::Inside(v) | LimitMark::Above(v) | LimitMark::Below(v) => Some(v),
        }
    }
}

/// Where `limit` goes on an axis over data `lo..=hi` (linear or `log`).
pub fn place_limit(lo: f64, hi: f64, limit: Option<f64>, log: bool) -> LimitMark {
    let Some(t) = limit.filter(|t| t.is_finite()) else {
        return LimitMark::None;
    };
    if log && t <= 0.0 {
        return LimitMark::Below(t);
    }
    let f = |v: f64| if log { v.log10() } else { v };
    let (a, b, x) = (f(lo), f(hi), f(t));
    let span = if b > a {
        b - a
    } else if log {
        0.1
    } else {
        0.1 * a.abs().max(1e-12)
    };
    if x > b + NEAR * span {
        LimitMark::Above(t)
    } else if x < a - NEAR * span {
        LimitMark::Below(t)
    } else {
        LimitMark::Inside(t)
    }
}

/// Extends `lo..hi` to an inside limit.
pub fn include(lo: f64, hi: f64, mark: LimitMark) -> (f64, f64) {
    match mark {
        LimitMark::Inside(t) => (lo.min(t), hi.max(t)),
        _ => (lo, hi),
    }
}

/// Draws an off-scale limit as an arrow at the left or right edge of `area` (a chart's
/// plotting area in pixels), `frac` of its height from the top, with `label` beside it
/// (e.g. `spec limit 300 A`). Nothing for [`LimitMark::None`] and [`LimitMark::Inside`].
pub fn draw_offscale_x<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mark: LimitMark,
    label: &str,
    color: RGBColor,
    frac: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let (w, y) = (w as i32, (h as f64 * frac) as i32);
    let (tip, tail, anchor, text_x) = match mark {
        LimitMark::Above(_) => (w - 4, w - 44, HPos::Right, w - 50),
        LimitMark::Below(_) => (4, 44, HPos::Left, 50),
        _ => return Ok(()),
    };
    let style = color.stroke_width(3);
    area.draw(&PathElement::new(vec![(tail, y), (tip, y)], style))?;
    let back = if tip > tail { tip - 12 } else { tip + 12 };
    area.draw(&Polygon::new(
        vec![(tip, y), (back, y - 7), (back, y + 7)],
        color.filled(),
    ))?;
    let font = TextStyle::from(("sans-serif", 14).into_font())
        .color(&color)
        .pos(Pos::new(anchor, VPos::Center));
    let (tw, th) = area.estimate_text_size(label, &font)?;
    let (tw, th) = (tw as i32, th as i32);
    let x0 = if matches!(anchor, HPos::Right) {
        text_x - tw
    } else {
        text_x
    };
    area.draw(&Rectangle::new(
        [(x0 - 4, y - th / 2 - 3), (x0 + tw + 4, y + th / 2 + 3)],
        WHITE.mix(0.85).filled(),
    ))?;
    area.draw_text(label, &font, (text_x, y))?;
    Ok(())
}

/// [`draw_offscale_x`] for a value on the y axis: an arrow at the top (above) or bottom
/// (below) edge, `frac` of the width from the left, pointing up or down.
pub fn draw_offscale_y<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mark: LimitMark,
    label: &str,
    color: RGBColor,
    frac: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let (h, x) = (h as i32, (w as f64 * frac) as i32);
    let (tip, tail, vpos, text_y) = match mark {
        LimitMark::Above(_) => (4, 40, VPos::Top, 4),
        LimitMark::Below(_) => (h - 4, h - 40, VPos::Bottom, h - 4),
        _ => return Ok(()),
    };
    area.draw(&PathElement::new(
        vec![(x, tail), (x, tip)],
        color.stroke_width(3),
    ))?;
    let back = if tip > tail { tip - 12 } else { tip + 12 };
    area.draw(&Polygon::new(
        vec![(x, tip), (x - 7, back), (x + 7, back)],
        color.filled(),
    ))?;
    let font = TextStyle::from(("sans-serif", 14).into_font())
        .color(&color)
        .pos(Pos::new(HPos::Left, vpos));
    let (tw, th) = area.estimate_text_size(label, &font)?;
    let (tw, th) = (tw as i32, th as i32);
    let y0 = if matches!(vpos, VPos::Top) {
        text_y
    } else {
        text_y - th
    };
    area.draw(&Rectangle::new(
        [(x + 8, y0 - 3), (x + 16 + tw, y0 + th + 3)],
        WHITE.mix(0.85).filled(),
    ))?;
    area.draw_text(label, &font, (x + 12, text_y))?;
    Ok(())
}

/// The label of an off-scale limit: `spec limit 300 A (off scale)`.
pub fn offscale_label(limit: f64, unit: &str) -> String {
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    format!("spec limit {}{unit} (off scale)", fmt_value(limit))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_limits_stay_off_the_axis() {
        // i_max of joint 3 in the default campaign: data 25–28 A, limit 300 A.
        assert_eq!(
            place_limit(25.0, 28.0, Some(300.0), false),
            LimitMark::Above(300.0)
        );
        assert_eq!(
            place_limit(25.0, 28.0, Some(29.0), false),
            LimitMark::Inside(29.0)
        );
        assert_eq!(
            place_limit(25.0, 28.0, Some(10.0), false),
            LimitMark::Below(10.0)
        );
        assert_eq!(
            place_limit(0.1, 10.0, Some(50.0), true),
            LimitMark::Inside(50.0)
        );
        assert_eq!(
            place_limit(0.1, 10.0, Some(1e4), true),
            LimitMark::Above(1e4)
        );
        assert_eq!(
            place_limit(0.1, 10.0, Some(-1.0), true),
            LimitMark::Below(-1.0)
        );
        assert_eq!(
            place_limit(5.0, 5.0, Some(5.2), false),
            LimitMark::Inside(5.2)
        );
        // e_ult of joint 2 after 0.1 s: data 0.65–1.23 rad keep two thirds of the axis.
        assert_eq!(
            place_limit(0.65, 1.23, Some(0.35), false),
            LimitMark::Inside(0.35)
        );
        assert_eq!(place_limit(1.0, 2.0, None, false), LimitMark::None);
        assert_eq!(include(25.0, 28.0, LimitMark::Inside(29.0)), (25.0, 29.0));
        assert_eq!(include(25.0, 28.0, LimitMark::Above(300.0)), (25.0, 28.0));
    }
}
