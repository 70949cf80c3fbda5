//! What every ttfs plot draws its text with: the bundled DejaVu Sans Mono (`assets/`), so a
//! figure looks the same on a machine without fonts. Campaign, SIL and training plots register
//! it through [`register_font`] once per process.
use std::sync::Once;

use plotters::style::FontStyle;

/// The font family name plots ask for.
pub const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");

/// Registers the bundled font as [`FONT`] (once; later calls return at once).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES)
            .unwrap_or_else(|_| panic!("the bundled font is a valid TrueType file"));
    });
}
