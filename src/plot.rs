//! PNG line charts (plotters, bitmap backend, the embedded DejaVu font): the shared drawing of
//! named series in panels, used for detail spectra and for error-against-run-time curves.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::{Error, Result};

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process).
pub(crate) fn register_plot_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is a valid TTF shipped by the `dejavu` crate; failure would be a packaging bug.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// A named series of (x, y) points.
pub type Series = (String, Vec<(f64, f64)>);

/// Draws `series` as lines with point markers into `area`, axes fitted to the data; an empty
/// panel says "no data".
pub fn draw_lines(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> std::result::Result<(), String> {
    let all: Vec<&(f64, f64)> = series
        .iter()
        .flat_map(|(_, p)| p.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    if all.is_empty() {
        area.titled(&format!("{caption}: no data"), ("sans-serif", 20))
            .map_err(|e| e.to_string())?;
        return Ok(());
    }
    let (x0, x1) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = all
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let pad = |a: f64, b: f64| 0.05 * (b - a).abs().max(1e-9);
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, (name, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(|e| e.to_string())?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// A PNG of `panels` (caption, x label, y label, series) side by side.
pub fn plot_panels(path: &Path, panels: &[(&str, &str, &str, Vec<Series>)]) -> Result<()> {
    register_plot_font();
    let err = |e: String| Error::data(path, format!("cannot draw the plot: {e}"));
    // One panel: 800 × 600; several: 640 × 480 each, side by side.
    let (w, h) = if panels.len() <= 1 {
        (800, 600)
    } else {
        (640, 480)
    };
    let root = BitMapBackend::new(path, (w * panels.len().max(1) as u32, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, (caption, x, y, series)) in areas.iter().zip(panels) {
        draw_lines(area, caption, x, y, series).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
