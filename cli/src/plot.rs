//! Charts, as PNG or SVG by the output file's extension.
//!
//! Each panel has a title and units on its axes, either axis may be
//! logarithmic, and the legend sits in a column beside the plot area, never on
//! the data. Text is laid out with DejaVu Sans compiled into the binary, so
//! plotting needs no system fonts.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, bail, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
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
#[derive(Default)]
pub struct Panel<'a> {
    /// Its title.
    pub title: &'a str,
    /// X axis label, with unit.
    pub x_label: &'a str,
    /// Y axis label, with unit.
    pub y_label: &'a str,
    /// Its lines.
    pub series: &'a [Series],
    /// Logarithmic x axis (non-positive points are left out).
    pub log_x: bool,
    /// Logarithmic y axis (non-positive points are left out).
    pub log_y: bool,
}

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        )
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
    grid(out, title, panels, panels.len())
}

/// Draws panels in rows of `columns` into `out` (.png or .svg).
pub fn grid(out: &Path, title: &str, panels: &[Panel<'_>], columns: usize) -> Result<()> {
    let columns = columns.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let size = (760 * columns as u32, 80 + 460 * rows as u32);
    // Both backends measure text with the font, so register it for either.
    register_font()?;
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(&root, title, panels, (rows, columns))
                .map_err(|e| anyhow!("{}: {e}", out.display()))
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(&root, title, panels, (rows, columns))
                .map_err(|e| anyhow!("{}: {e}", out.display()))
        }
        _ => bail!("{}: plot files end in .png or .svg", out.display()),
    }
}

fn bounds(series: &[Series], log_x: bool, log_y: bool) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for &(px, py) in series.iter().flat_map(|s| s.points.iter()) {
        if px.is_finite() && py.is_finite() && (!log_x || px > 0.0) && (!log_y || py > 0.0) {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
    }
    let pad = |(lo, hi): (f64, f64), log: bool| {
        if !lo.is_finite() {
            return if log { (1.0, 10.0) } else { (-1.0, 1.0) };
        }
        if log {
            return (lo / 1.5, hi * 1.5);
        }
        let m = ((hi - lo) * 0.05).max(1e-9 * hi.abs().max(1.0));
        (lo - m, hi + m)
    };
    (pad(x, log_x), pad(y, log_y))
}

fn color(k: usize, n: usize) -> RGBColor {
    // Distinct hues a reader tells apart; more series cycle through them.
    const PALETTE: [RGBColor; 6] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(86, 180, 233),
        RGBColor(230, 159, 0),
    ];
    let _ = n;
    PALETTE[k % PALETTE.len()]
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel<'_>],
    shape: (usize, usize),
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 26)).map_err(err)?;
    let areas = root.split_evenly(shape);
    for (area, panel) in areas.iter().zip(panels) {
        let (w, _) = area.dim_in_pixel();
        let (plot, legend) = area.split_horizontally(w.saturating_sub(150));
        let ((x0, x1), (y0, y1)) = bounds(panel.series, panel.log_x, panel.log_y);
        match (panel.log_x, panel.log_y) {
            (false, false) => chart(&plot, panel, x0..x1, y0..y1).map_err(err)?,
            (true, false) => chart(&plot, panel, (x0..x1).log_scale(), y0..y1).map_err(err)?,
            (false, true) => chart(&plot, panel, x0..x1, (y0..y1).log_scale()).map_err(err)?,
            (true, true) => {
                chart(&plot, panel, (x0..x1).log_scale(), (y0..y1).log_scale()).map_err(err)?
            }
        }
        let n = panel.series.len().max(1);
        for (k, s) in panel.series.iter().enumerate() {
            let y = 60 + 24 * k as i32;
            let c = color(k, n);
            legend
                .draw(&PathElement::new(vec![(4, y), (28, y)], c.stroke_width(3)))
                .map_err(err)?;
            legend
                .draw(&Text::new(s.label.clone(), (34, y - 8), ("sans-serif", 15)))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

fn chart<DB, X, Y>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel<'_>,
    x: X,
    y: Y,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(panel.title, ("sans-serif", 19))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label)
        .y_desc(panel.y_label)
        .label_style(("sans-serif", 14))
        .draw()?;
    let n = panel.series.len().max(1);
    for (k, s) in panel.series.iter().enumerate() {
        let pts = s.points.iter().copied().filter(|&(px, py)| {
            px.is_finite()
                && py.is_finite()
                && (!panel.log_x || px > 0.0)
                && (!panel.log_y || py > 0.0)
        });
        // Thick polylines spike past sharp turns (miter joins): dense series are drawn thin.
        let width = if s.points.len() > 400 { 1 } else { 2 };
        chart.draw_series(LineSeries::new(pts, color(k, n).stroke_width(width)))?;
    }
    Ok(())
}
