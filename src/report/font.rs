//! The font of every figure: DejaVu Sans, embedded in the binary (assets/DejaVuSans.ttf,
//! licence in assets/DejaVuSans.LICENSE), so plots render identically on any machine.

use std::sync::Once;

static REGISTER: Once = Once::new();

/// Registers the embedded font as plotters' `"sans-serif"` family (idempotent). Call before
/// drawing any text.
pub fn ensure_registered() {
    REGISTER.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        for style in [
            plotters::style::FontStyle::Normal,
            plotters::style::FontStyle::Bold,
            plotters::style::FontStyle::Italic,
            plotters::style::FontStyle::Oblique,
        ] {
            // A font that fails to parse leaves text undrawn; the bytes are fixed at build
            // time and covered by the figure tests.
            let _ = plotters::style::register_font("sans-serif", style, bytes);
        }
    });
}
