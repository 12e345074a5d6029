//! The figures people look at, drawn from traces of any run: the paper's body
//! acceleration PSDs (its Fig. 13) and roll angle and yaw rate against time
//! (its Fig. 14), and damper currents.

use std::path::Path;

use anyhow::Result;
use skyloop_plant::spectrum::welch;

use crate::plot::{self, Panel, Series};

/// One run's time histories, sampled every `dt_s`.
pub struct Histories<'a> {
    /// Legend text (the controller).
    pub label: String,
    /// Time (s).
    pub time_s: &'a [f64],
    /// Body heave acceleration (m/s^2).
    pub heave_accel_mps2: &'a [f64],
    /// Pitch acceleration (rad/s^2).
    pub pitch_accel_radps2: &'a [f64],
    /// Roll acceleration (rad/s^2).
    pub roll_accel_radps2: &'a [f64],
    /// Roll angle (rad).
    pub roll_rad: &'a [f64],
    /// Yaw rate (rad/s).
    pub yaw_rate_radps: &'a [f64],
}

impl<'a> Histories<'a> {
    /// The histories of a one-process run's trace.
    pub fn of_trace(label: &str, t: &'a skyloop_runtime::closed_loop::Trace) -> Self {
        Histories {
            label: label.to_string(),
            time_s: &t.time_s,
            heave_accel_mps2: &t.heave_accel_mps2,
            pitch_accel_radps2: &t.pitch_accel_radps2,
            roll_accel_radps2: &t.roll_accel_radps2,
            roll_rad: &t.roll_rad,
            yaw_rate_radps: &t.yaw_rate_radps,
        }
    }
}

fn psd<'a>(
    runs: &[Histories<'a>],
    pick: fn(&Histories<'a>) -> &'a [f64],
    dt_s: f64,
) -> Vec<Series> {
    runs.iter()
        .map(|h| {
            let p = welch(pick(h), dt_s, 4096);
            Series {
                label: h.label.clone(),
                points: p
                    .frequency
                    .iter()
                    .zip(&p.psd)
                    .filter(|(f, _)| (0.3..=25.0).contains(*f))
                    .map(|(f, v)| (*f, *v))
                    .collect(),
            }
        })
        .collect()
}

/// PSDs of vertical, pitch and roll body acceleration on log-log axes.
pub fn draw_psd(runs: &[Histories<'_>], dt_s: f64, out: &Path, name: &str) -> Result<()> {
    let heave = psd(runs, |h| h.heave_accel_mps2, dt_s);
    let pitch = psd(runs, |h| h.pitch_accel_radps2, dt_s);
    let roll = psd(runs, |h| h.roll_accel_radps2, dt_s);
    plot::panels(
        out,
        &format!("{name}: PSD of body acceleration (Welch, 4096 samples)"),
        &[
            Panel {
                title: "vertical, at the centre of gravity",
                x_label: "frequency (Hz)",
                y_label: "PSD ((m/s^2)^2/Hz)",
                series: &heave,
                log_x: true,
                log_y: true,
            },
            Panel {
                title: "pitch",
                x_label: "frequency (Hz)",
                y_label: "PSD ((rad/s^2)^2/Hz)",
                series: &pitch,
                log_x: true,
                log_y: true,
            },
            Panel {
                title: "roll",
                x_label: "frequency (Hz)",
                y_label: "PSD ((rad/s^2)^2/Hz)",
                series: &roll,
                log_x: true,
                log_y: true,
            },
        ],
    )
}

/// The window of a time history a person can read: all of it up to 12 s,
/// otherwise 6 s around its largest value.
fn window(time_s: &[f64], y: &[f64]) -> (f64, f64) {
    let end = time_s.last().copied().unwrap_or(0.0);
    if end <= 12.0 {
        return (0.0, end);
    }
    let at = y
        .iter()
        .enumerate()
        .fold(
            (0, 0.0f64),
            |m, (i, v)| if v.abs() > m.1 { (i, v.abs()) } else { m },
        )
        .0;
    let mid = time_s.get(at).copied().unwrap_or(0.0).clamp(3.0, end - 3.0);
    (mid - 3.0, mid + 3.0)
}

fn in_window<'a>(
    runs: &[Histories<'a>],
    pick: fn(&Histories<'a>) -> &'a [f64],
    (t0, t1): (f64, f64),
) -> Vec<Series> {
    runs.iter()
        .map(|h| Series {
            label: h.label.clone(),
            points: h
                .time_s
                .iter()
                .zip(pick(h))
                .filter(|(t, _)| (t0..=t1).contains(*t))
                .step_by(5)
                .map(|(t, v)| (*t, *v))
                .collect(),
        })
        .collect()
}

/// Roll angle, and yaw rate where the car turns, against time, in a readable window.
pub fn draw_roll_yaw(runs: &[Histories<'_>], out: &Path, name: &str) -> Result<()> {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let w = window(first.time_s, first.roll_rad);
    let roll = in_window(runs, |h| h.roll_rad, w);
    let yaw = in_window(runs, |h| h.yaw_rate_radps, w);
    let turns = runs
        .iter()
        .any(|h| h.yaw_rate_radps.iter().any(|v| v.abs() > 1e-6));
    let roll_panel = Panel {
        title: "roll angle",
        x_label: "time (s)",
        y_label: "roll angle (rad)",
        series: &roll,
        ..Default::default()
    };
    if turns {
        plot::panels(
            out,
            &format!("{name}: roll angle and yaw rate"),
            &[
                roll_panel,
                Panel {
                    title: "yaw rate",
                    x_label: "time (s)",
                    y_label: "yaw rate (rad/s)",
                    series: &yaw,
                    ..Default::default()
                },
            ],
        )
    } else {
        // A straight road gives no yaw: a flat line says nothing.
        plot::panels(
            out,
            &format!("{name}: roll angle (straight road: no yaw)"),
            &[roll_panel],
        )
    }
}
