//! Ride and handling figures of a run, computed from the plant's true state.

use serde::Serialize;
use skyloop_plant::comfort::wk_weighted_rms;

use crate::closed_loop::Trace;

/// The `ride` block of `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, serde::Deserialize)]
pub struct Ride {
    /// ISO 2631-1 Wk-weighted RMS of the body's vertical acceleration at the CG (m/s^2).
    pub body_accel_wk_rms_mps2: f64,
    /// Unweighted RMS of the same (m/s^2).
    pub body_accel_rms_mps2: f64,
    /// RMS pitch acceleration (rad/s^2).
    pub pitch_accel_rms_radps2: f64,
    /// RMS roll acceleration (rad/s^2).
    pub roll_accel_rms_radps2: f64,
    /// Largest roll angle magnitude (rad).
    pub roll_angle_peak_rad: f64,
    /// Largest yaw rate magnitude (rad/s).
    pub yaw_rate_peak_radps: f64,
    /// RMS of the dynamic tyre load (force minus its mean), mean over the four tyres (N).
    pub tire_load_rms_n: f64,
    /// Largest suspension deflection from static, either way (m).
    pub suspension_travel_max_m: f64,
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

impl Ride {
    /// The figures of a trace sampled every `dt_s`.
    pub fn of(t: &Trace, dt_s: f64) -> Self {
        let mut tire = 0.0;
        for i in 0..4 {
            let f: Vec<f64> = t.tyre_force_n.iter().map(|f| f[i]).collect();
            let mean = f.iter().sum::<f64>() / f.len().max(1) as f64;
            tire += rms(&f.iter().map(|v| v - mean).collect::<Vec<_>>()) / 4.0;
        }
        Ride {
            body_accel_wk_rms_mps2: wk_weighted_rms(&t.heave_accel_mps2, dt_s),
            body_accel_rms_mps2: rms(&t.heave_accel_mps2),
            pitch_accel_rms_radps2: rms(&t.pitch_accel_radps2),
            roll_accel_rms_radps2: rms(&t.roll_accel_radps2),
            roll_angle_peak_rad: peak(&t.roll_rad),
            yaw_rate_peak_radps: peak(&t.yaw_rate_radps),
            tire_load_rms_n: tire,
            suspension_travel_max_m: t.deflection_m.iter().flatten().fold(0.0, |m, v| m.max(v.abs())),
        }
    }

    /// Each figure with its name, in `summary.json` order.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("body_accel_wk_rms_mps2", self.body_accel_wk_rms_mps2),
            ("body_accel_rms_mps2", self.body_accel_rms_mps2),
            ("pitch_accel_rms_radps2", self.pitch_accel_rms_radps2),
            ("roll_accel_rms_radps2", self.roll_accel_rms_radps2),
            ("roll_angle_peak_rad", self.roll_angle_peak_rad),
            ("yaw_rate_peak_radps", self.yaw_rate_peak_radps),
            ("tire_load_rms_n", self.tire_load_rms_n),
            ("suspension_travel_max_m", self.suspension_travel_max_m),
        ]
    }
}
