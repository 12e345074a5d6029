//! Sensors as a bench carries them: four corner body accelerometers, a three-axis
//! gyro, four suspension deflection sensors, lateral acceleration, speed and
//! steering angle; each with noise, bias, quantisation and fault modes.
//!
//! Noise is Gaussian from a ChaCha8 generator seeded by the run, so a run is
//! reproducible. Faults act on one channel over a time window:
//! `stuck` holds the value read when the fault began, `dropout` clears the
//! channel's bit in [`SensorFrame::valid`] and reads zero (a "signal not available"
//! as a CAN node reports it), `nan` reads NaN with the valid bit still set (the
//! controller must catch it).

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

use crate::vehicle::State;
use crate::vehicle_params::VehicleParams;
use skyloop_core::params::{parse_toml, read_file, Checker, ParamError};

pub use skyloop_core::channel::{Channel, SensorFrame, CHANNELS};

/// Noise, bias and resolution of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelSpec {
    /// Standard deviation of white noise, channel units.
    pub noise_std: f64,
    /// Constant offset, channel units.
    pub bias: f64,
    /// Quantisation step (LSB), channel units; zero for none.
    pub lsb: f64,
}

/// What a faulty channel does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultMode {
    /// Holds the value it had when the fault began.
    Stuck,
    /// Delivers nothing: valid bit cleared, value zero.
    Dropout,
    /// Reads NaN.
    Nan,
}

/// A fault on one channel from `start_s` until `end_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    /// The channel.
    pub channel: Channel,
    /// What it does.
    pub mode: FaultMode,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

impl SensorFault {
    /// Checks a fault entry (`channel`, `mode`, `start_s`, `end_s`) of a parameter file.
    pub fn check(
        t: &Checker<'_>,
        channel: &str,
        mode: FaultMode,
        start_s: f64,
        end_s: f64,
    ) -> Result<Self, ParamError> {
        let channel = Channel::from_name(channel).ok_or_else(|| {
            let names: Vec<_> = Channel::ALL.iter().map(|c| c.name()).collect();
            t.error(
                "channel",
                format!(
                    "unknown channel `{}`; known: {}",
                    skyloop_core::params::echo(channel),
                    names.join(", ")
                ),
            )
        })?;
        // A fault window lies within the longest run (3600 s).
        let start_s = t.within("start_s", start_s, 0.0, 3600.0)?;
        let end_s = t.within("end_s", end_s, 0.0, 3600.0)?;
        if end_s <= start_s {
            return Err(t.error("end_s", "must be after start_s"));
        }
        Ok(SensorFault {
            channel,
            mode,
            start_s,
            end_s,
        })
    }
}

/// Most faults one run may carry.
pub const MAX_FAULTS: usize = 16;

/// All sensor settings of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorParams {
    /// One spec per channel, [`Channel::ALL`] order.
    pub channels: [ChannelSpec; CHANNELS],
    faults: [Option<SensorFault>; MAX_FAULTS],
}

impl Default for SensorParams {
    /// Ideal sensors: no noise, no bias, no quantisation, no faults.
    fn default() -> Self {
        SensorParams {
            channels: [ChannelSpec::default(); CHANNELS],
            faults: [None; MAX_FAULTS],
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensors {
    source: Option<String>,
    #[serde(default)]
    channel: std::collections::BTreeMap<String, RawChannel>,
    #[serde(default)]
    fault: Vec<RawFault>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChannel {
    #[serde(default)]
    noise_std: f64,
    #[serde(default)]
    bias: f64,
    #[serde(default)]
    lsb: f64,
}

/// A `[[fault]]` entry as written in a file, before [`SensorFault::check`].
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawFault {
    /// Channel name.
    pub channel: String,
    /// `stuck`, `dropout` or `nan`.
    pub mode: FaultMode,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

impl SensorParams {
    /// Loads a sensor file: `[channel.<name>]` tables and `[[fault]]` entries.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        let text = read_file(path)?;
        let raw: RawSensors = parse_toml(path, &text)?;
        let _ = &raw.source;
        let c = Checker::with_text(path, &text);
        let mut p = SensorParams::default();
        for (name, ch) in &raw.channel {
            let t = c.table(&format!("channel.{name}"));
            let id = Channel::from_name(name).ok_or_else(|| {
                let names: Vec<_> = Channel::ALL.iter().map(|c| c.name()).collect();
                c.error(
                    &format!("channel.{name}"),
                    format!("unknown channel; known: {}", names.join(", ")),
                )
            })?;
            p.channels[id as usize] = ChannelSpec {
                // Far beyond any channel's range (an accelerometer's 10 g is 98 m/s^2).
                noise_std: t.within("noise_std", ch.noise_std, 0.0, 1e3)?,
                bias: t.within("bias", ch.bias, -1e3, 1e3)?,
                lsb: t.within("lsb", ch.lsb, 0.0, 1e2)?,
            };
        }
        if raw.fault.len() > MAX_FAULTS {
            return Err(c.error(
                "fault",
                format!("at most {MAX_FAULTS} faults, got {}", raw.fault.len()),
            ));
        }
        for (k, f) in raw.fault.iter().enumerate() {
            p.faults[k] = Some(SensorFault::check(
                &c.table(&format!("fault[{k}]")),
                &f.channel,
                f.mode,
                f.start_s,
                f.end_s,
            )?);
        }
        Ok(p)
    }

    /// Adds a fault; returns false when the table is full.
    pub fn add_fault(&mut self, fault: SensorFault) -> bool {
        match self.faults.iter_mut().find(|f| f.is_none()) {
            Some(slot) => {
                *slot = Some(fault);
                true
            }
            None => false,
        }
    }
}

/// The sensor set of one car: its specs, noise generator and held values.
#[derive(Debug, Clone)]
pub struct Sensors {
    params: SensorParams,
    corner_x_m: [f64; 4],
    corner_y_m: [f64; 4],
    rng: ChaCha8Rng,
    last: [f64; CHANNELS],
    held: [Option<f64>; CHANNELS],
}

impl Sensors {
    /// A sensor set for `vehicle`, with noise seeded by `seed`.
    pub fn new(params: SensorParams, vehicle: &VehicleParams, seed: u64) -> Self {
        Sensors {
            params,
            corner_x_m: [0, 1, 2, 3].map(|i| vehicle.corner_x_m(i)),
            corner_y_m: [0, 1, 2, 3].map(|i| vehicle.corner_y_m(i)),
            rng: ChaCha8Rng::seed_from_u64(seed),
            last: [0.0; CHANNELS],
            held: [None; CHANNELS],
        }
    }

    /// The true value of every channel for a plant state, before sensor errors.
    pub fn truth(&self, s: &State, steer_angle_rad: f64, speed_mps: f64) -> [f64; CHANNELS] {
        let o = &s.out;
        let mut v = [0.0; CHANNELS];
        for i in 0..4 {
            // A body-fixed vertical accelerometer at the corner, gravity removed,
            // in the small-angle model: the body's vertical acceleration at the
            // corner only. Kept small-angle with the two-track model too: a real
            // one tilted by 0.05 rad of roll would also read g sin(roll) and the
            // lateral acceleration times sin(roll), which this leaves out.
            v[i] = o.heave_accel_mps2 + self.corner_y_m[i] * o.roll_accel_radps2
                - self.corner_x_m[i] * o.pitch_accel_radps2;
            v[Channel::DeflectionFl as usize + i] = o.deflection_m[i];
        }
        v[Channel::RollRate as usize] = s.roll_rate_radps;
        v[Channel::PitchRate as usize] = s.pitch_rate_radps;
        v[Channel::YawRate as usize] = s.yaw_rate_radps;
        // The CG's lateral acceleration in the ground plane (small angles: no
        // g sin(roll) that a body-fixed sensor would add).
        v[Channel::LateralAccel as usize] = o.lateral_accel_mps2;
        v[Channel::Speed as usize] = speed_mps;
        v[Channel::SteerAngle as usize] = steer_angle_rad;
        v
    }

    /// Samples every channel at the plant state `s`.
    pub fn sample(&mut self, s: &State, steer_angle_rad: f64, speed_mps: f64) -> SensorFrame {
        let truth = self.truth(s, steer_angle_rad, speed_mps);
        self.sample_truth(s.time_s, &truth, (1u32 << CHANNELS) - 1)
    }

    /// Samples every channel from its true value at `time_s` (a plant model's
    /// own, such as an FMU's); a channel whose bit `present` lacks has no
    /// sensor and is invalid in every frame.
    pub fn sample_truth(
        &mut self,
        time_s: f64,
        truth: &[f64; CHANNELS],
        present: u32,
    ) -> SensorFrame {
        let mut frame = SensorFrame {
            time_s,
            values: [0.0; CHANNELS],
            valid: (1u32 << CHANNELS) - 1,
        };
        for (i, spec) in self.params.channels.iter().enumerate() {
            // Draw noise for every channel every sample, so a fault never shifts the
            // noise of the others.
            let noise: f64 = StandardNormal.sample(&mut self.rng);
            let mut value = truth[i] + spec.bias + spec.noise_std * noise;
            if spec.lsb > 0.0 {
                value = (value / spec.lsb).round() * spec.lsb;
            }
            frame.values[i] = value;
        }
        let mut faulty = [None; CHANNELS];
        for f in self.params.faults.iter().flatten() {
            if time_s >= f.start_s && time_s < f.end_s {
                faulty[f.channel as usize] = Some(f.mode);
            }
        }
        for i in 0..CHANNELS {
            match faulty[i] {
                None => {
                    self.held[i] = None;
                }
                Some(FaultMode::Stuck) => {
                    let held = *self.held[i].get_or_insert(self.last[i]);
                    frame.values[i] = held;
                }
                Some(FaultMode::Dropout) => {
                    frame.values[i] = 0.0;
                    frame.valid &= !(1 << i);
                }
                Some(FaultMode::Nan) => frame.values[i] = f64::NAN,
            }
            if faulty[i].is_none() {
                self.last[i] = frame.values[i];
            }
            if present & (1 << i) == 0 {
                frame.values[i] = 0.0;
                frame.valid &= !(1 << i);
            }
        }
        frame
    }
}
