//! What every ttfs plot draws with: the bundled DejaVu Sans Mono (`assets/`), so a figure looks
//! the same on a machine without fonts, and the one colour table. Every figure registers the
//! font through [`register_font`] once per process.
use std::sync::Once;

use plotters::style::{FontStyle, RGBColor};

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

/// What a figure returns when it cannot be drawn or written.
pub type DynErr = Box<dyn std::error::Error>;

/// The colour of series `i` of a figure (an arm, a curve, a tether): up to twelve apart, then
/// again from the first. The Pareto plots also vary the marker by index mod 4, so a colour and
/// a marker together stay distinct for twelve arms.
pub const COLORS: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(174, 99, 0),
];

/// [`COLORS`]' colour of series `i`.
pub fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}
