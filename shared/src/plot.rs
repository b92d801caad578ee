//! Text in pictures. plotters draws text with ab_glyph from fonts registered at run time, so
//! throng ships one (DejaVu Sans Mono, under its free licence in `assets/`) and needs no system
//! font library: every plot and picture calls [`register_font`] first.

use plotters::style::{FontStyle, register_font as register};

static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

/// Registers the shipped font as "sans-serif" (idempotent).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The font is compiled in and parses (a test checks it); an error would only mean
            // text is not drawn.
            if register("sans-serif", style, FONT).is_err() {
                tracing::warn!("the shipped font did not load: plots will have no text");
            }
        }
    });
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shipped_font_parses() {
        assert!(
            plotters::style::register_font(
                "test-font",
                plotters::style::FontStyle::Normal,
                super::FONT
            )
            .is_ok()
        );
    }
}
