//! Charts, as PNG or SVG by the output file's extension.
//!
//! Text is laid out with DejaVu Sans compiled into the binary, so plotting needs
//! no system fonts.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, bail, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One labelled line.
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points in chart units.
    pub points: Vec<(f64, f64)>,
}

/// One chart of a figure.
pub struct Panel<'a> {
    /// X axis label.
    pub x_label: &'a str,
    /// Y axis label.
    pub y_label: &'a str,
    /// Its lines.
    pub series: &'a [Series],
}

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| anyhow!("the built-in DejaVu Sans font could not be loaded"));
    });
    result
}

/// Draws two panels side by side into `out` (.png or .svg).
pub fn two_panels(out: &Path, title: &str, left: Panel<'_>, right: Panel<'_>) -> Result<()> {
    panels(out, title, &[left, right])
}

/// Draws panels side by side into `out` (.png or .svg).
pub fn panels(out: &Path, title: &str, panels: &[Panel<'_>]) -> Result<()> {
    let size = (700 * panels.len() as u32, 620);
    // Both backends measure text with the font, so register it for either.
    register_font()?;
    match out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(&root, title, panels).map_err(|e| anyhow!("{}: {e}", out.display()))
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(&root, title, panels).map_err(|e| anyhow!("{}: {e}", out.display()))
        }
        _ => bail!("{}: plot files end in .png or .svg", out.display()),
    }
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for &(px, py) in series.iter().flat_map(|s| s.points.iter()) {
        if px.is_finite() && py.is_finite() {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
    }
    let pad = |(lo, hi): (f64, f64)| {
        if !lo.is_finite() {
            return (-1.0, 1.0);
        }
        let m = ((hi - lo) * 0.05).max(1e-9);
        (lo - m, hi + m)
    };
    (pad(x), pad(y))
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, panels: &[Panel<'_>]) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let areas = root.split_evenly((1, panels.len()));
    for (area, panel) in areas.iter().zip(panels) {
        let ((x0, x1), (y0, y1)) = bounds(panel.series);
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label)
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(err)?;
        let n = panel.series.len().max(1);
        for (k, s) in panel.series.iter().enumerate() {
            let color = HSLColor(0.72 * k as f64 / n as f64, 0.85, 0.42);
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
