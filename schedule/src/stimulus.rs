//! `[[stimulus]]`: a signal generator on one of the plant's inputs, as a HIL
//! bench's stimulus channel or fault insertion unit drives it.
//!
//! A stimulus is a waveform (`step`, `ramp`, `sine`, `chirp`, or a `table` of
//! time against value, from a CSV file or inline `points`) over a window of
//! plant cycles, driving one target:
//!
//! | `target` | what it drives | `mode` | bound |
//! |---|---|---|---|
//! | `steer` | the manoeuvre's road-wheel angle (rad) | `replace` (default) or `add` | ±0.5 rad, the driver model's limit |
//! | `road.fl` .. `road.rr`, `road.all` | a height offset under a wheel (m), its rate following | `add` only | ±0.5 m, a wheel's travel |
//! | `sensor.<channel>` | a sensor channel as sent (channel units) | `replace` (default) or `add` | twice the channel's physical range, so an out-of-range reading can be inserted |
//! | `current.fl` .. `current.rr`, `current.all` | the damper current at the plant (A), whatever the controller commands | `replace` (default) or `add` | 0 to the MR damper's maximum |
//! | `tunable.<name>` | a controller tunable (`skyloop_controller::tune::TABLE`'s name, `tunable.skyhook.c_sky_ns_per_m`), as a calibration tool's automated sweep sets it; back to its value without the stimulus when the window ends | `replace` only | the tunable's own (the XCP slave's, the ECU's calibrated damper current for a current); a switch 0 or 1 only, from a `step` or a `table` with `interpolate = "hold"` |
//!
//! A tunable stimulus is applied by the controller, not the plant: before
//! the activation that processes the frame of plant cycle `k`, a stimulus
//! whose window holds `k` sets the tunable to its value at `k`, when the
//! value's bits change (a constant step is one change). When its window ends
//! the tunable goes back to its value without the stimulus: the one it had
//! before the window opened, or the last calibration (XCP, a session's `set`)
//! that came during the window, which the stimulus overrode there: inside its
//! window the stimulus wins, as a bench's signal generator holds its channel
//! until it stops. It is refused where the run's law cannot take the tunable
//! (`ControllerKind::tunable_refused`). Its changes are not calibrations: a
//! run's `calibrations` (and a session's `changes`) keep only those from
//! outside, and a replay computes the stimulus again from the resolved
//! schedule, so nothing is applied twice; a calibration that came inside
//! the window is kept with the frame it arrived at, though the law rides it
//! only from the window's end. `/stimulus` records the value asked for each
//! cycle's frame (`tunable`, in `TABLE` order, null for a tunable no stimulus
//! drives that cycle). With a realtime controller period of several plant
//! cycles the controller takes the value at its activations only, so the
//! window must open and close on one (a cycle that is a multiple of the
//! period), and a waveform between activations is recorded as asked.
//!
//! The value is a pure function of the plant cycle and the schedule: cycle `k`
//! (the step from `k` ms to `k + 1` ms) is driven when `start <= k < end`, at the
//! waveform's time `(k - start) * 1 ms`, computed from the integer cycle so no
//! sum of steps drifts. A replay re-steps the same plant task and so re-drives
//! every stimulus by itself. Outside its window a stimulus does nothing.
//! Stimuli on one target apply in file order (a `replace` then an `add` gives
//! the sum). The values of every cycle are checked at load against the
//! target's bound (a waveform's extremes: a sine's `offset ± amplitude`).
//!
//! A table's CSV (two columns, `time_s,value`, an optional header row, `#`
//! comments) is read at load, its path relative to the schedule and kept
//! under the schedule's folder; the resolved schedule carries its points
//! inline, so a run folder needs no other file. A table's times are from the
//! window's start; before its first point it reads the first value, after its
//! last the last. A sensor table's empty cell is a channel not delivered
//! (valid bit cleared, reading zero, as a `dropout` fault).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_controller::failsafe::CHANNEL_LIMITS;
use skyloop_controller::tune::{self, TunableKind};
use skyloop_core::channel::{Channel, SensorFrame};
use skyloop_core::params::{closest, echo, read_bounded, Checker, ParamError};
use skyloop_plant::manoeuvre::STEER_LIMIT_RAD;

use super::limits::{CYCLES_MAX, MAX_ENTRIES, PLANT_STEP_S, ROAD_EVENT_MAX_M};

/// Largest table CSV (bytes).
pub const TABLE_FILE_MAX_BYTES: u64 = 4 << 20;
/// Most points of all a schedule's tables together: the resolved schedule
/// holds them inline (so a run folder replays on its own), and a schedule file
/// is at most 1 MiB: 20 000 points of two numbers fit with room to spare
/// (20 s of a 1 kHz trace; a longer signal at a lower rate, interpolated).
pub const TABLE_POINTS_MAX: usize = 20_000;
/// Highest frequency of a sine or chirp (Hz): the 1 kHz plant's Nyquist frequency.
pub const FREQUENCY_MAX_HZ: f64 = 500.0;

/// What a stimulus drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The road-wheel steering angle (rad).
    Steer,
    /// A road height offset under the corners whose bits are set (m).
    Road(u8),
    /// A sensor channel as sent.
    Sensor(Channel),
    /// The damper current applied at the corners whose bits are set (A).
    Current(u8),
    /// A controller tunable, its index in `skyloop_controller::tune::TABLE`.
    Tunable(usize),
}

/// How a stimulus combines with what it drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Its value instead of the input's own.
    #[default]
    Replace,
    /// Its value added to the input's own.
    Add,
}

/// How a table reads between its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolate {
    /// A straight line between neighbouring points (default).
    #[default]
    Linear,
    /// The value of the last point passed, held until the next (zero-order hold).
    Hold,
}

/// A waveform of the time `t` since its window's start (s).
#[derive(Debug, Clone, PartialEq)]
pub enum Wave {
    /// `value` throughout.
    Step {
        /// The value.
        value: f64,
    },
    /// `from` at the start, a straight line to `to` at `ramp_s`, then `to`.
    Ramp {
        /// Value at the start.
        from: f64,
        /// Value at the end of the ramp and after it.
        to: f64,
        /// Length of the ramp (s).
        ramp_s: f64,
    },
    /// `offset + amplitude sin(2 pi f t + phase)`.
    Sine {
        /// Mean value.
        offset: f64,
        /// Amplitude.
        amplitude: f64,
        /// Frequency (Hz).
        frequency_hz: f64,
        /// Phase at the start (rad).
        phase_rad: f64,
    },
    /// A linear chirp `offset + amplitude sin(phase(t))`, its instantaneous
    /// frequency `f0 + (f1 - f0) t / sweep_s` up to `sweep_s`, `f1` after.
    Chirp {
        /// Mean value.
        offset: f64,
        /// Amplitude.
        amplitude: f64,
        /// Frequency at the start (Hz).
        f0_hz: f64,
        /// Frequency at the end of the sweep (Hz).
        f1_hz: f64,
        /// Length of the sweep (s).
        sweep_s: f64,
    },
    /// Time against value, read between points as `interpolate` says. A NaN
    /// value is a channel not delivered.
    Table {
        /// Times from the window's start, increasing (s).
        time_s: Vec<f64>,
        /// Values.
        value: Vec<f64>,
        /// Between points.
        interpolate: Interpolate,
    },
}

impl Wave {
    /// The value at `t_s` after the window's start.
    #[inline]
    pub fn at(&self, t_s: f64) -> f64 {
        use std::f64::consts::TAU;
        match self {
            Wave::Step { value } => *value,
            Wave::Ramp { from, to, ramp_s } => {
                if t_s >= *ramp_s {
                    *to
                } else {
                    from + (to - from) * t_s / ramp_s
                }
            }
            Wave::Sine {
                offset,
                amplitude,
                frequency_hz,
                phase_rad,
            } => offset + amplitude * (TAU * frequency_hz * t_s + phase_rad).sin(),
            Wave::Chirp {
                offset, amplitude, ..
            } => offset + amplitude * self.chirp_phase_rad(t_s).sin(),
            Wave::Table {
                time_s,
                value,
                interpolate,
            } => {
                let i = time_s.partition_point(|&t| t <= t_s);
                if i == 0 {
                    return value[0];
                }
                if i == time_s.len() || *interpolate == Interpolate::Hold {
                    return value[i - 1];
                }
                let (t0, t1, v0, v1) = (time_s[i - 1], time_s[i], value[i - 1], value[i]);
                if v1.is_nan() {
                    // An empty cell drops the channel from its own time, not before.
                    return v0;
                }
                v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
            }
        }
    }

    /// A chirp's phase at `t_s` (rad): the integral of its instantaneous frequency.
    fn chirp_phase_rad(&self, t_s: f64) -> f64 {
        let Wave::Chirp {
            f0_hz,
            f1_hz,
            sweep_s,
            ..
        } = *self
        else {
            return 0.0;
        };
        let swept = t_s.min(sweep_s);
        let k = (f1_hz - f0_hz) / sweep_s;
        std::f64::consts::TAU
            * (f0_hz * swept + 0.5 * k * swept * swept + f1_hz * (t_s - swept).max(0.0))
    }

    /// The least and greatest value it takes (NaN cells left out).
    fn extremes(&self) -> (f64, f64) {
        match self {
            Wave::Step { value } => (*value, *value),
            Wave::Ramp { from, to, .. } => (from.min(*to), from.max(*to)),
            Wave::Sine {
                offset, amplitude, ..
            }
            | Wave::Chirp {
                offset, amplitude, ..
            } => (offset - amplitude.abs(), offset + amplitude.abs()),
            Wave::Table { value, .. } => value
                .iter()
                .filter(|v| !v.is_nan())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                }),
        }
    }
}

/// One checked stimulus.
#[derive(Debug, Clone, PartialEq)]
pub struct Stimulus {
    /// What it drives.
    pub target: Target,
    /// How.
    pub mode: Mode,
    /// First plant cycle driven.
    pub start_cycle: u64,
    /// First plant cycle no longer driven.
    pub end_cycle: u64,
    /// The waveform.
    pub wave: Wave,
}

impl Stimulus {
    /// Its value on plant cycle `cycle`, or `None` outside its window.
    #[inline]
    pub fn at(&self, cycle: u64) -> Option<f64> {
        if cycle < self.start_cycle || cycle >= self.end_cycle {
            return None;
        }
        Some(
            self.wave
                .at((cycle - self.start_cycle) as f64 * PLANT_STEP_S),
        )
    }

    #[inline]
    fn combine(&self, base: f64, v: f64) -> f64 {
        match self.mode {
            Mode::Replace => v,
            Mode::Add => base + v,
        }
    }
}

/// Every stimulus of a run, applied by the plant task each cycle (a tunable
/// one by the controller, `skyloop_runtime::calibrate::stimulus`). Nothing
/// here allocates: each call walks the list (at most [`MAX_ENTRIES`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stimuli {
    /// In file order.
    pub list: Vec<Stimulus>,
    /// The MR damper's largest current (A), the ceiling of a current stimulus's sum.
    pub current_max_a: f64,
}

impl Stimuli {
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The steering angle on `cycle`, from the manoeuvre's `base_rad`.
    #[inline]
    pub fn steer_rad(&self, cycle: u64, base_rad: f64) -> f64 {
        let mut v = base_rad;
        for s in &self.list {
            if let (Target::Steer, Some(x)) = (s.target, s.at(cycle)) {
                v = s.combine(v, x);
            }
        }
        v
    }

    /// The road height offset under each corner on `cycle` (m).
    #[inline]
    pub fn road_offset_m(&self, cycle: u64) -> [f64; 4] {
        let mut v = [0.0; 4];
        for s in &self.list {
            if let (Target::Road(corners), Some(x)) = (s.target, s.at(cycle)) {
                for (i, o) in v.iter_mut().enumerate() {
                    if corners & (1 << i) != 0 {
                        *o += x;
                    }
                }
            }
        }
        v
    }

    /// The damper currents applied on `cycle`, from those commanded (A); an
    /// added current is kept within the damper's range.
    #[inline]
    pub fn current_a(&self, cycle: u64, commanded_a: [f64; 4]) -> [f64; 4] {
        let mut v = commanded_a;
        for s in &self.list {
            if let (Target::Current(corners), Some(x)) = (s.target, s.at(cycle)) {
                for (i, c) in v.iter_mut().enumerate() {
                    if corners & (1 << i) != 0 {
                        *c = s.combine(*c, x).clamp(0.0, self.current_max_a);
                    }
                }
            }
        }
        v
    }

    /// Drives the sensor channels of `frame`, sampled on `cycle`: a NaN
    /// replacement is a channel not delivered.
    #[inline]
    pub fn sensors(&self, cycle: u64, frame: &mut SensorFrame) {
        for s in &self.list {
            if let (Target::Sensor(c), Some(x)) = (s.target, s.at(cycle)) {
                let i = c as usize;
                if x.is_nan() {
                    frame.values[i] = 0.0;
                    frame.valid &= !(1 << i);
                } else {
                    frame.values[i] = s.combine(frame.values[i], x);
                }
            }
        }
    }
}

/// A `[[stimulus]]` entry as written: one flat table whose keys the `kind` decides.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStimulus {
    kind: String,
    target: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mode: Option<Mode>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    start_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    end_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    start_cycle: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    end_cycle: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    value: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    from: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    to: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ramp_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offset: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    amplitude: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    frequency_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    phase_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    f0_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    f1_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sweep_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    file: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    points: Option<Vec<[f64; 2]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    interpolate: Option<Interpolate>,
}

/// The keys each kind takes, besides `kind`, `target`, `mode` and the window's.
const KIND_KEYS: [(&str, &[&str]); 5] = [
    ("step", &["value"]),
    ("ramp", &["from", "to", "ramp_s"]),
    (
        "sine",
        &["offset", "amplitude", "frequency_hz", "phase_rad"],
    ),
    (
        "chirp",
        &["offset", "amplitude", "f0_hz", "f1_hz", "sweep_s"],
    ),
    ("table", &["file", "points", "interpolate"]),
];

impl RawStimulus {
    /// The wave keys that are set, by name.
    fn set_keys(&self) -> [(&'static str, bool); 16] {
        [
            ("value", self.value.is_some()),
            ("from", self.from.is_some()),
            ("to", self.to.is_some()),
            ("ramp_s", self.ramp_s.is_some()),
            ("offset", self.offset.is_some()),
            ("amplitude", self.amplitude.is_some()),
            ("frequency_hz", self.frequency_hz.is_some()),
            ("phase_rad", self.phase_rad.is_some()),
            ("f0_hz", self.f0_hz.is_some()),
            ("f1_hz", self.f1_hz.is_some()),
            ("sweep_s", self.sweep_s.is_some()),
            ("file", self.file.is_some()),
            ("points", self.points.is_some()),
            ("interpolate", self.interpolate.is_some()),
            ("", false),
            ("", false),
        ]
    }

    /// Reads a table's CSV `file` (relative to `dir`, the schedule's folder,
    /// and under it) into inline `points`, so the resolved schedule stands alone.
    pub(crate) fn load_table(&mut self, c: &Checker<'_>, dir: &Path) -> Result<(), ParamError> {
        let Some(file) = self.file.take() else {
            return Ok(());
        };
        if self.kind != "table" {
            self.file = Some(file);
            return Ok(());
        }
        if self.points.is_some() {
            return Err(c.error(
                "file",
                "give a table's points in a file or inline as points, not both",
            ));
        }
        let path = crate::absolute(dir, &file);
        if file.is_absolute() || !path.starts_with(dir) {
            return Err(c.error(
                "file",
                format!(
                    "`{}` must be a path under the schedule's folder ({})",
                    echo(&file.display().to_string()),
                    dir.display()
                ),
            ));
        }
        let text = read_bounded(&path, TABLE_FILE_MAX_BYTES, "a stimulus table")
            .map_err(|why| c.error("file", format!("{}: {why}", path.display())))?;
        let points = parse_csv(&text).map_err(|(line, why)| {
            c.error("file", format!("{} line {line}: {why}", path.display()))
        })?;
        self.points = Some(points);
        Ok(())
    }

    fn check(
        &self,
        c: &Checker<'_>,
        current_max_a: f64,
        tunable_current_max_a: f64,
        run_cycles: u64,
    ) -> Result<Stimulus, ParamError> {
        let Some((_, allowed)) = KIND_KEYS.iter().find(|(k, _)| *k == self.kind) else {
            let kinds: Vec<_> = KIND_KEYS.iter().map(|(k, _)| *k).collect();
            return Err(c.error(
                "kind",
                format!(
                    "unknown kind `{}`; known: {}",
                    echo(&self.kind),
                    kinds.join(", ")
                ),
            ));
        };
        for (key, set) in self.set_keys() {
            if set && !allowed.contains(&key) {
                return Err(c.error(
                    key,
                    format!(
                        "is not a key of kind = \"{}\" (its keys: {})",
                        self.kind,
                        allowed.join(", ")
                    ),
                ));
            }
        }
        let (target, lo, hi, default_mode) =
            self.target(c, current_max_a, tunable_current_max_a)?;
        let mode = self.mode.unwrap_or(default_mode);
        if matches!(target, Target::Road(_)) && mode != Mode::Add {
            return Err(c.error(
                "mode",
                "a road stimulus is an offset added to the road's height: mode = \"add\"",
            ));
        }
        if matches!(target, Target::Tunable(_)) && mode != Mode::Replace {
            return Err(c.error(
                "mode",
                "a tunable stimulus sets the tunable's value, as a calibration does: mode = \"replace\"",
            ));
        }
        let (lo, hi) = match (mode, target) {
            // A road's bound is the offset's own.
            (Mode::Replace, _) | (_, Target::Road(_)) => (lo, hi),
            // An addition may take the input anywhere in its range, from either end.
            (Mode::Add, _) => (-(hi - lo), hi - lo),
        };
        let (start_cycle, end_cycle) = self.window(c, run_cycles)?;
        let window_s = (end_cycle - start_cycle) as f64 * PLANT_STEP_S;
        let wave = self.wave(c, window_s, end_cycle < CYCLES_MAX)?;
        if let Wave::Table { value, .. } = &wave {
            let dropped = value.iter().any(|v| v.is_nan());
            if dropped && !(matches!(target, Target::Sensor(_)) && mode == Mode::Replace) {
                return Err(c.error("points", "an empty value (a channel not delivered) is for a sensor target with mode = \"replace\" only"));
            }
        }
        if let Target::Tunable(i) = target {
            check_switch(c, i, &wave)?;
        }
        let (min, max) = wave.extremes();
        let key = wave_key(&wave);
        // min > max: a table of empty cells only, which drives no value.
        for v in [min, max].into_iter().filter(|_| min <= max) {
            if !(lo..=hi).contains(&v) {
                return Err(c.error(
                    key,
                    format!(
                        "the stimulus reaches {v}, outside [{lo}, {hi}], the bound of target `{}`",
                        echo(&self.target)
                    ),
                ));
            }
        }
        Ok(Stimulus {
            target,
            mode,
            start_cycle,
            end_cycle,
            wave,
        })
    }

    /// The target, its bound in replace mode, and its default mode.
    fn target(
        &self,
        c: &Checker<'_>,
        current_max_a: f64,
        tunable_current_max_a: f64,
    ) -> Result<(Target, f64, f64, Mode), ParamError> {
        let (head, tail) = self
            .target
            .split_once('.')
            .unwrap_or((self.target.as_str(), ""));
        let corners = |what: &str| -> Result<u8, ParamError> {
            match tail {
                "fl" => Ok(1),
                "fr" => Ok(2),
                "rl" => Ok(4),
                "rr" => Ok(8),
                "all" => Ok(15),
                _ => Err(c.error(
                    "target",
                    format!(
                        "`{}`: name a corner, {what}.fl, .fr, .rl, .rr or .all",
                        echo(&self.target)
                    ),
                )),
            }
        };
        Ok(match head {
            "steer" if tail.is_empty() => (
                Target::Steer,
                -STEER_LIMIT_RAD,
                STEER_LIMIT_RAD,
                Mode::Replace,
            ),
            "road" => (
                Target::Road(corners("road")?),
                -ROAD_EVENT_MAX_M,
                ROAD_EVENT_MAX_M,
                Mode::Add,
            ),
            "current" => (
                Target::Current(corners("current")?),
                0.0,
                current_max_a,
                Mode::Replace,
            ),
            "sensor" => {
                let ch = Channel::from_name(tail).ok_or_else(|| {
                    let names: Vec<_> = Channel::ALL.iter().map(|c| c.name()).collect();
                    c.error(
                        "target",
                        format!(
                            "unknown sensor channel `{}`; known: {}",
                            echo(tail),
                            names.join(", ")
                        ),
                    )
                })?;
                let range = 2.0 * CHANNEL_LIMITS[ch as usize];
                (Target::Sensor(ch), -range, range, Mode::Replace)
            }
            "tunable" => {
                let i = tune::index(tail).ok_or_else(|| {
                    let near = closest(tail, tune::TABLE.iter().map(|t| t.name));
                    let all: Vec<_> = tune::TABLE.iter().map(|t| t.name).collect();
                    let near = if near.is_empty() {
                        String::new()
                    } else {
                        format!("did you mean {}? ", near.join(", "))
                    };
                    c.error(
                        "target",
                        format!(
                            "unknown tunable `{}`; {near}known: {}",
                            echo(tail),
                            all.join(", ")
                        ),
                    )
                })?;
                let (lo, hi) = tune::bounds(i, tunable_current_max_a);
                (Target::Tunable(i), lo, hi, Mode::Replace)
            }
            _ => {
                return Err(c.error("target", format!("unknown target `{}`; known: steer, road.CORNER, sensor.CHANNEL, current.CORNER (CORNER: fl, fr, rl, rr, all), tunable.NAME", echo(&self.target))));
            }
        })
    }

    /// The window in plant cycles, `[start, end)`: seconds on the 1 ms grid, or cycles.
    fn window(&self, c: &Checker<'_>, run_cycles: u64) -> Result<(u64, u64), ParamError> {
        let in_s = self.start_s.is_some() || self.end_s.is_some();
        let in_cycles = self.start_cycle.is_some() || self.end_cycle.is_some();
        if in_s && in_cycles {
            let key = if self.start_cycle.is_some() {
                "start_cycle"
            } else {
                "end_cycle"
            };
            return Err(c.error(key, "give the window in seconds (start_s, end_s) or in cycles (start_cycle, end_cycle), not both"));
        }
        let cycle_of = |key: &str, s: f64| -> Result<u64, ParamError> {
            let s = c.within(key, s, 0.0, CYCLES_MAX as f64 * PLANT_STEP_S)?;
            let k = (s / PLANT_STEP_S).round();
            if (k * PLANT_STEP_S - s).abs() > 1e-9 {
                return Err(c.error(
                    key,
                    format!("must fall on a plant cycle (a whole number of ms), got {s}"),
                ));
            }
            Ok(k as u64)
        };
        let (start, end, end_key) = if in_s {
            (
                self.start_s
                    .map(|s| cycle_of("start_s", s))
                    .transpose()?
                    .unwrap_or(0),
                self.end_s.map(|s| cycle_of("end_s", s)).transpose()?,
                "end_s",
            )
        } else {
            (
                c.count("start_cycle", self.start_cycle.unwrap_or(0), 0, CYCLES_MAX)?,
                self.end_cycle
                    .map(|k| c.count("end_cycle", k, 0, CYCLES_MAX))
                    .transpose()?,
                "end_cycle",
            )
        };
        let end = end.unwrap_or(CYCLES_MAX);
        if end <= start {
            return Err(c.error(end_key, "must be after the window's start"));
        }
        if start >= run_cycles {
            let key = if in_s { "start_s" } else { "start_cycle" };
            return Err(c.error(
                key,
                format!("starts after the run's end (cycle {run_cycles})"),
            ));
        }
        Ok((start, end))
    }

    fn wave(&self, c: &Checker<'_>, window_s: f64, closed: bool) -> Result<Wave, ParamError> {
        let need = |key: &str, v: Option<f64>| -> Result<f64, ParamError> {
            let v =
                v.ok_or_else(|| c.error(key, format!("kind = \"{}\" needs `{key}`", self.kind)))?;
            c.finite(key, v)
        };
        let or_zero = |key: &str, v: Option<f64>| c.finite(key, v.unwrap_or(0.0));
        let span = |key: &str, v: Option<f64>| -> Result<f64, ParamError> {
            match v {
                Some(s) => {
                    c.positive(key, s)?;
                    c.within(key, s, 0.0, CYCLES_MAX as f64 * PLANT_STEP_S)
                }
                None if closed => Ok(window_s),
                None => Err(c.error(
                    key,
                    format!("give `{key}`, or close the window (end_s or end_cycle)"),
                )),
            }
        };
        let frequency = |key: &str, v: Option<f64>| -> Result<f64, ParamError> {
            let f = need(key, v)?;
            c.within(key, f, 0.0, FREQUENCY_MAX_HZ)
        };
        Ok(match self.kind.as_str() {
            "step" => Wave::Step {
                value: need("value", self.value)?,
            },
            "ramp" => Wave::Ramp {
                from: or_zero("from", self.from)?,
                to: need("to", self.to)?,
                ramp_s: span("ramp_s", self.ramp_s)?,
            },
            "sine" => Wave::Sine {
                offset: or_zero("offset", self.offset)?,
                amplitude: need("amplitude", self.amplitude)?,
                frequency_hz: frequency("frequency_hz", self.frequency_hz)?,
                phase_rad: or_zero("phase_rad", self.phase_rad)?,
            },
            "chirp" => Wave::Chirp {
                offset: or_zero("offset", self.offset)?,
                amplitude: need("amplitude", self.amplitude)?,
                f0_hz: frequency("f0_hz", self.f0_hz)?,
                f1_hz: frequency("f1_hz", self.f1_hz)?,
                sweep_s: span("sweep_s", self.sweep_s)?,
            },
            _ => {
                let points = self.points.as_ref().ok_or_else(|| {
                    c.error(
                        "file",
                        "kind = \"table\" needs `file` (a CSV of time_s,value) or `points`",
                    )
                })?;
                check_points(points).map_err(|why| c.error("points", why))?;
                Wave::Table {
                    time_s: points.iter().map(|p| p[0]).collect(),
                    value: points.iter().map(|p| p[1]).collect(),
                    interpolate: self.interpolate.unwrap_or_default(),
                }
            }
        })
    }
}

/// A switch tunable takes 0 or 1 only: a step, or a table held between its
/// points, of those values. A sine, ramp or an interpolated table would pass
/// through the values between.
fn check_switch(c: &Checker<'_>, i: usize, wave: &Wave) -> Result<(), ParamError> {
    let t = &tune::TABLE[i];
    if t.kind != TunableKind::Switch {
        return Ok(());
    }
    let values: &[f64] = match wave {
        Wave::Step { value } => std::slice::from_ref(value),
        Wave::Table {
            value,
            interpolate: Interpolate::Hold,
            ..
        } => value,
        Wave::Table { .. } => {
            return Err(c.error("interpolate", format!("`{}` is a switch (0 or 1): a table drives it with interpolate = \"hold\", never a value between", t.name)));
        }
        _ => {
            return Err(c.error("kind", format!("`{}` is a switch (0 or 1): drive it with kind = \"step\", or a \"table\" with interpolate = \"hold\"", t.name)));
        }
    };
    if let Some(v) = values.iter().find(|&&v| v != 0.0 && v != 1.0) {
        return Err(c.error(
            wave_key(wave),
            format!("`{}` is a switch: 0 (off) or 1 (on), got {v}", t.name),
        ));
    }
    Ok(())
}

/// The key that holds a wave's values, for naming a bound it breaks.
fn wave_key(w: &Wave) -> &'static str {
    match w {
        Wave::Step { .. } => "value",
        Wave::Ramp { .. } => "to",
        Wave::Sine { .. } | Wave::Chirp { .. } => "amplitude",
        Wave::Table { .. } => "points",
    }
}

/// Points of a table: at least one, at most [`TABLE_POINTS_MAX`], times finite,
/// from zero and strictly increasing, values finite or NaN (not delivered).
fn check_points(points: &[[f64; 2]]) -> Result<(), String> {
    if points.is_empty() {
        return Err("a table needs at least one point".into());
    }
    if points.len() > TABLE_POINTS_MAX {
        return Err(format!(
            "at most {TABLE_POINTS_MAX} points, got {}",
            points.len()
        ));
    }
    for (i, p) in points.iter().enumerate() {
        if !p[0].is_finite() || p[0] < 0.0 {
            return Err(format!(
                "point {i}: time {} must be finite and not negative",
                p[0]
            ));
        }
        if i > 0 && p[0] <= points[i - 1][0] {
            return Err(format!(
                "point {i}: time {} must be after {}",
                p[0],
                points[i - 1][0]
            ));
        }
        if p[1].is_infinite() {
            return Err(format!("point {i}: value must be finite"));
        }
    }
    Ok(())
}

/// A two-column CSV, `time_s,value`: an optional header row, `#` comments and
/// blank lines skipped, an empty value read as NaN. Errors give the 1-based line.
fn parse_csv(text: &str) -> Result<Vec<[f64; 2]>, (usize, String)> {
    let mut points = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != 2 {
            return Err((
                n + 1,
                format!("expected two columns, time_s,value; got {}", cells.len()),
            ));
        }
        let Ok(t) = cells[0].parse::<f64>() else {
            if points.is_empty() {
                continue; // the header row
            }
            return Err((n + 1, format!("time `{}` is not a number", echo(cells[0]))));
        };
        let v = if cells[1].is_empty() {
            f64::NAN
        } else {
            match cells[1].parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => return Err((n + 1, format!("value `{}` is not a finite number (leave it empty for a channel not delivered)", echo(cells[1])))),
            }
        };
        points.push([t, v]);
        if points.len() > TABLE_POINTS_MAX {
            return Err((n + 1, format!("at most {TABLE_POINTS_MAX} points")));
        }
    }
    check_points(&points).map_err(|why| (0, why))?;
    Ok(points)
}

/// Checks every `[[stimulus]]` entry.
pub(crate) fn check_all(
    c: &Checker<'_>,
    raw: &[RawStimulus],
    current_max_a: f64,
    tunable_current_max_a: f64,
    run_cycles: u64,
) -> Result<Stimuli, ParamError> {
    if raw.len() > MAX_ENTRIES {
        return Err(c.error(
            "stimulus",
            format!("at most {MAX_ENTRIES} entries, got {}", raw.len()),
        ));
    }
    let list = raw
        .iter()
        .enumerate()
        .map(|(k, s)| {
            s.check(
                &c.table(&format!("stimulus[{k}]")),
                current_max_a,
                tunable_current_max_a,
                run_cycles,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Stimuli {
        list,
        current_max_a,
    })
}

/// Reads every table's CSV into its points (see [`RawStimulus::load_table`]).
pub(crate) fn load_tables(
    c: &Checker<'_>,
    raw: &mut [RawStimulus],
    dir: &Path,
) -> Result<(), ParamError> {
    let mut total = 0;
    for (k, s) in raw.iter_mut().enumerate() {
        let c = c.table(&format!("stimulus[{k}]"));
        s.load_table(&c, dir)?;
        total += s.points.as_ref().map_or(0, Vec::len);
        if total > TABLE_POINTS_MAX {
            return Err(c.error(
                "points",
                format!("the schedule's tables hold more than {TABLE_POINTS_MAX} points together; a run folder keeps them inline in its schedule"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Schedule;

    /// The shipped step-steer schedule with its manoeuvre taken out, `extra`
    /// appended, its parameter files named absolutely, written into a fresh
    /// folder of its own (with `files` beside it) and loaded.
    fn load(tag: &str, extra: &str, files: &[(&str, &str)]) -> Result<Schedule, ParamError> {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let repo = std::fs::canonicalize(repo).unwrap();
        let text = std::fs::read_to_string(repo.join("schedules/step_steer_80kmh.toml")).unwrap();
        let (head, rest) = text.split_once("[manoeuvre]").unwrap();
        let rest = &rest[rest.find("[sensors]").unwrap()..];
        let text =
            format!("{head}{rest}\n{extra}").replace("\"../", &format!("\"{}/", repo.display()));
        let dir =
            std::env::temp_dir().join(format!("skyloop-stimulus-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (name, body) in files {
            std::fs::write(dir.join(name), body).unwrap();
        }
        let path = dir.join("s.toml");
        std::fs::write(&path, &text).unwrap();
        let s = Schedule::load(&path);
        std::fs::remove_dir_all(&dir).unwrap();
        s
    }

    fn one(tag: &str, extra: &str) -> Stimulus {
        load(tag, extra, &[]).unwrap().stimuli.list.remove(0)
    }

    #[test]
    fn a_ramp_reads_its_straight_line_then_holds() {
        let s = one("ramp", "[[stimulus]]\nkind = \"ramp\"\ntarget = \"steer\"\nstart_s = 1.0\nfrom = 0.01\nto = 0.05\nramp_s = 0.2\n");
        assert_eq!(s.at(999), None);
        assert_eq!(s.at(1000), Some(0.01));
        // 50 ms into 200 ms: a quarter of the way from 0.01 to 0.05.
        assert!((s.at(1050).unwrap() - 0.02).abs() < 1e-15);
        assert_eq!(s.at(1200), Some(0.05));
        assert_eq!(s.at(5000), Some(0.05));
    }

    #[test]
    fn a_chirps_instantaneous_frequency_sweeps_linearly_then_stays() {
        let w = Wave::Chirp {
            offset: 0.0,
            amplitude: 1.0,
            f0_hz: 2.0,
            f1_hz: 22.0,
            sweep_s: 4.0,
        };
        let h = 1e-6;
        let f = |t: f64| {
            (w.chirp_phase_rad(t + h) - w.chirp_phase_rad(t - h))
                / (2.0 * h)
                / std::f64::consts::TAU
        };
        for (t, want) in [(0.5, 4.5), (2.0, 12.0), (3.5, 19.5), (6.0, 22.0)] {
            assert!(
                (f(t) - want).abs() < 1e-5,
                "at {t} s: {} Hz, want {want}",
                f(t)
            );
        }
        // It starts at its offset, rising: sin of a zero phase.
        assert_eq!(w.at(0.0), 0.0);
    }

    #[test]
    fn a_table_interpolates_or_holds_between_points() {
        let points = "points = [[0.0, 0.0], [0.1, 1.0], [0.3, -1.0]]";
        let lin = one("lin", &format!("[[stimulus]]\nkind = \"table\"\ntarget = \"sensor.accel_fl_mps2\"\nstart_cycle = 100\n{points}\n"));
        let hold = one("hold", &format!("[[stimulus]]\nkind = \"table\"\ntarget = \"sensor.accel_fl_mps2\"\nstart_cycle = 100\ninterpolate = \"hold\"\n{points}\n"));
        // 50 ms after the start: half-way up the first segment, or its first point held.
        assert!((lin.at(150).unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(hold.at(150), Some(0.0));
        // 200 ms: half-way down the second.
        assert!(lin.at(300).unwrap().abs() < 1e-12);
        assert_eq!(hold.at(300), Some(1.0));
        // On a point, and after the last: its value.
        assert_eq!(lin.at(200), Some(1.0));
        assert_eq!(hold.at(200), Some(1.0));
        assert_eq!(lin.at(900), Some(-1.0));
        assert_eq!(hold.at(900), Some(-1.0));
    }

    #[test]
    fn a_window_drives_from_its_first_cycle_up_to_not_including_its_end() {
        let s = one("edges", "[[stimulus]]\nkind = \"step\"\ntarget = \"current.fr\"\nstart_s = 0.25\nend_s = 0.5\nvalue = 1.5\n");
        assert_eq!((s.start_cycle, s.end_cycle), (250, 500));
        assert_eq!(
            [249, 250, 499, 500].map(|k| s.at(k)),
            [None, Some(1.5), Some(1.5), None]
        );
        let c = one("cycles", "[[stimulus]]\nkind = \"sine\"\ntarget = \"sensor.accel_fl_mps2\"\nstart_cycle = 7\nend_cycle = 8\namplitude = 2.0\nfrequency_hz = 250.0\nphase_rad = 1.5707963267948966\n");
        assert_eq!([c.at(6), c.at(8)], [None, None]);
        assert!((c.at(7).unwrap() - 2.0).abs() < 1e-15);
    }

    #[test]
    fn a_csv_table_loads_from_beside_the_schedule_with_an_empty_cell_not_delivered() {
        let csv = "time_s,value\n# the accelerometer drops out\n0.0,\n0.2,3.5\n";
        let s = load("csv", "[[stimulus]]\nkind = \"table\"\ntarget = \"sensor.accel_fl_mps2\"\nstart_s = 1.0\nend_s = 1.3\ninterpolate = \"hold\"\nfile = \"drop.csv\"\n", &[("drop.csv", csv)]).unwrap();
        let st = &s.stimuli;
        let mut frame = SensorFrame {
            time_s: 0.0,
            values: [1.0; 14],
            valid: (1 << 14) - 1,
        };
        st.sensors(1100, &mut frame);
        assert_eq!((frame.values[0], frame.valid & 1), (0.0, 0));
        let mut frame = SensorFrame {
            time_s: 0.0,
            values: [1.0; 14],
            valid: (1 << 14) - 1,
        };
        st.sensors(1200, &mut frame);
        assert_eq!((frame.values[0], frame.valid & 1), (3.5, 1));
    }

    #[test]
    fn an_interpolated_table_drops_a_channel_from_its_empty_cell_not_before() {
        let csv = "time_s,value\n0.0,2.0\n0.1,\n0.2,4.0\n";
        let s = load("lin-empty", "[[stimulus]]\nkind = \"table\"\ntarget = \"sensor.accel_fl_mps2\"\nstart_s = 1.0\nend_s = 1.3\nfile = \"drop.csv\"\n", &[("drop.csv", csv)]).unwrap();
        let at = |k: u64| {
            let mut frame = SensorFrame {
                time_s: 0.0,
                values: [1.0; 14],
                valid: (1 << 14) - 1,
            };
            s.stimuli.sensors(k, &mut frame);
            (frame.values[0], frame.valid & 1)
        };
        // Before the empty cell the first point holds; from it until the next point the channel is gone.
        assert_eq!(at(1000), (2.0, 1));
        assert_eq!(at(1050), (2.0, 1));
        assert_eq!(at(1150).1, 0);
        assert_eq!(at(1200), (4.0, 1));
    }

    /// [`load`] with `overrides` (`--set`) applied.
    fn load_set(tag: &str, extra: &str, overrides: &[&str]) -> Result<Schedule, ParamError> {
        let repo = std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).unwrap();
        let text = std::fs::read_to_string(repo.join("schedules/step_steer_80kmh.toml"))
            .unwrap()
            .replace("\"../", &format!("\"{}/", repo.display()))
            + "\n"
            + extra;
        let dir =
            std::env::temp_dir().join(format!("skyloop-stimulus-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let set: Vec<crate::Override> = overrides.iter().map(|o| o.parse().unwrap()).collect();
        let r = Schedule::resolve_text(&dir.join("s.toml"), &text, &set, None);
        std::fs::remove_dir_all(&dir).unwrap();
        r.map(|r| r.schedule)
    }

    fn set_error(tag: &str, extra: &str, overrides: &[&str]) -> String {
        match load_set(tag, extra, overrides) {
            Ok(_) => panic!("{tag}: loaded"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_tunable_stimulus_names_its_tunable_within_the_slaves_bounds() {
        let sky = tune::index("skyhook.c_sky_ns_per_m").unwrap();
        let s = one("tunable", "[[stimulus]]\nkind = \"sine\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nstart_cycle = 2000\nend_cycle = 3000\noffset = 4000.0\namplitude = 1500.0\nfrequency_hz = 2.0\n");
        assert_eq!(
            (s.target, s.mode, s.start_cycle, s.end_cycle),
            (Target::Tunable(sky), Mode::Replace, 2000, 3000)
        );
        assert_eq!(s.at(2000), Some(4000.0));
        // A quarter period (125 ms) in: the crest.
        assert!((s.at(2125).unwrap() - 5500.0).abs() < 1e-9);
        // A switch from a held table of 0 and 1, and the fail-safe's current
        // up to the ECU's calibrated maximum.
        let s = load("switch", "[[stimulus]]\nkind = \"table\"\ntarget = \"tunable.nnpid.balanced_roll\"\ninterpolate = \"hold\"\npoints = [[0.0, 0.0], [1.0, 1.0]]\n\n[[stimulus]]\nkind = \"ramp\"\ntarget = \"tunable.failsafe.passive_current_a\"\nto = 0.5\nramp_s = 1.0\n", &[]).unwrap();
        let list = &s.stimuli.list;
        assert_eq!(
            list[0].target,
            Target::Tunable(tune::index("nnpid.balanced_roll").unwrap())
        );
        assert_eq!([list[0].at(999), list[0].at(1000)], [Some(0.0), Some(1.0)]);
        let max_a = s.calibration.damper.current_max_a;
        let e = error("current_max", &format!("[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.failsafe.passive_current_a\"\nvalue = {}\n", max_a + 0.25), &[]);
        assert!(
            e.contains("key `stimulus[0].value`") && e.contains(&format!("[0, {max_a}]")),
            "{e}"
        );
    }

    #[test]
    fn bad_tunable_stimuli_are_refused_naming_the_key_and_why() {
        let e = error("t_bound", "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nvalue = 2e6\n", &[]);
        assert!(
            e.contains("s.toml:")
                && e.contains("key `stimulus[0].value`")
                && e.contains("[0, 1000000]"),
            "{e}"
        );
        // A sine's crest past the bound, though its offset is inside.
        let e = error("t_sine", "[[stimulus]]\nkind = \"sine\"\ntarget = \"tunable.nnpid.roll_front_share\"\noffset = 1.5\namplitude = 0.6\nfrequency_hz = 1.0\n", &[]);
        assert!(
            e.contains("key `stimulus[0].amplitude`") && e.contains("2.1") && e.contains("[0, 2]"),
            "{e}"
        );
        let e = error(
            "t_unknown",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.c_sky\"\nvalue = 1.0\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].target`")
                && e.contains("unknown tunable `c_sky`")
                && e.contains("did you mean skyhook.c_sky_ns_per_m?"),
            "{e}"
        );
        let e = error("t_add", "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nmode = \"add\"\nvalue = 100.0\n", &[]);
        assert!(
            e.contains("key `stimulus[0].mode`") && e.contains("mode = \"replace\""),
            "{e}"
        );
        let e = error("t_switch_sine", "[[stimulus]]\nkind = \"sine\"\ntarget = \"tunable.nnpid.skyhook_roll_share\"\noffset = 0.5\namplitude = 0.5\nfrequency_hz = 1.0\n", &[]);
        assert!(
            e.contains("key `stimulus[0].kind`") && e.contains("is a switch"),
            "{e}"
        );
        let e = error("t_switch_lin", "[[stimulus]]\nkind = \"table\"\ntarget = \"tunable.nnpid.skyhook_roll_share\"\npoints = [[0.0, 0.0], [1.0, 1.0]]\n", &[]);
        assert!(
            e.contains("key `stimulus[0].interpolate`") && e.contains("\"hold\""),
            "{e}"
        );
        let e = error("t_switch_half", "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.nnpid.balanced_roll\"\nvalue = 0.5\n", &[]);
        assert!(
            e.contains("key `stimulus[0].value`") && e.contains("0 (off) or 1 (on), got 0.5"),
            "{e}"
        );
        // A law without the tunable, and a run whose controller takes no calibration.
        let sky = "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nvalue = 4000.0\n";
        let e = set_error(
            "t_constant",
            sky,
            &[
                "controller.law=constant",
                "controller.currents_a=[1.0, 1.0, 1.0, 1.0]",
            ],
        );
        assert!(
            e.contains("key `stimulus[0].target`")
                && e.contains("cannot change in this run")
                && e.contains("only failsafe.passive_current_a"),
            "{e}"
        );
        let fallback = "[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.failsafe.passive_current_a\"\nvalue = 0.5\n";
        assert!(load_set(
            "t_constant_ok",
            fallback,
            &[
                "controller.law=constant",
                "controller.currents_a=[1.0, 1.0, 1.0, 1.0]"
            ]
        )
        .is_ok());
        let e = set_error("t_passive", fallback, &["controller.law=passive"]);
        assert!(e.contains("law = \"passive\" has no controller"), "{e}");
        let e = set_error("t_can", sky, &["run.transport=can"]);
        assert!(e.contains("over CAN"), "{e}");
    }

    /// The error of a bad schedule, as a person reads it.
    fn error(tag: &str, extra: &str, files: &[(&str, &str)]) -> String {
        match load(tag, extra, files) {
            Ok(_) => panic!("{tag}: loaded"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_tunable_window_must_open_and_close_on_a_controller_activation() {
        let rt = "[[realtime.task]]\nname = \"controller\"\nperiod_us = 2000\n";
        let stim = |start: u64, end: u64| {
            format!("{rt}[[stimulus]]\nkind = \"step\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\nvalue = 4000.0\nstart_cycle = {start}\nend_cycle = {end}\n")
        };
        let e = error("ratio", &stim(1001, 2000), &[]);
        assert!(
            e.contains("key `stimulus[0].target`")
                && e.contains("every 2 plant cycles")
                && e.contains("1001 to 2000"),
            "{e}"
        );
        assert!(error("ratio-end", &stim(1000, 1999), &[]).contains("1000 to 1999"));
        load("ratio-ok", &stim(1000, 2000), &[]).unwrap();
    }

    #[test]
    fn a_sine_whose_extremes_overflow_is_refused() {
        let e = error(
            "overflow",
            "[[stimulus]]\nkind = \"sine\"\ntarget = \"tunable.skyhook.c_sky_ns_per_m\"\noffset = 1e308\namplitude = 1e308\nfrequency_hz = 1.0\n",
            &[],
        );
        assert!(e.contains("reaches inf, outside"), "{e}");
    }

    #[test]
    fn bad_stimuli_are_refused_naming_file_line_and_key() {
        let e = error(
            "bound",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"steer\"\nvalue = 0.8\n",
            &[],
        );
        assert!(
            e.contains("s.toml:")
                && e.contains("key `stimulus[0].value`")
                && e.contains("[-0.5, 0.5]"),
            "{e}"
        );
        let line = e
            .split("s.toml:")
            .nth(1)
            .unwrap()
            .split(':')
            .next()
            .unwrap()
            .parse::<usize>()
            .unwrap();
        let e2 = error(
            "bound2",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"steer\"\n\nvalue = 0.8\n",
            &[],
        );
        assert!(
            e2.contains(&format!("s.toml:{}:", line + 1)),
            "the line moves with the key: {e2}"
        );
        let e = error(
            "kind",
            "[[stimulus]]\nkind = \"square\"\ntarget = \"steer\"\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].kind`") && e.contains("step, ramp, sine, chirp, table"),
            "{e}"
        );
        let e = error(
            "key",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"steer\"\nvalue = 0.1\namplitude = 1.0\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].amplitude`") && e.contains("not a key of kind = \"step\""),
            "{e}"
        );
        let e = error(
            "channel",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"sensor.accel\"\nvalue = 1.0\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].target`") && e.contains("accel_fl_mps2"),
            "{e}"
        );
        let e = error("road", "[[stimulus]]\nkind = \"step\"\ntarget = \"road.all\"\nmode = \"replace\"\nvalue = 0.01\n", &[]);
        assert!(e.contains("key `stimulus[0].mode`"), "{e}");
        let e = error(
            "current",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"current.rl\"\nvalue = 9.0\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].value`") && e.contains("[0, "),
            "{e}"
        );
        let e = error(
            "grid",
            "[[stimulus]]\nkind = \"step\"\ntarget = \"steer\"\nstart_s = 1.0005\nvalue = 0.1\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].start_s`") && e.contains("plant cycle"),
            "{e}"
        );
        let e = error("both", "[[stimulus]]\nkind = \"step\"\ntarget = \"steer\"\nstart_s = 1.0\nend_cycle = 2000\nvalue = 0.1\n", &[]);
        assert!(e.contains("key `stimulus[0].end_cycle`"), "{e}");
        let e = error("open", "[[stimulus]]\nkind = \"chirp\"\ntarget = \"steer\"\namplitude = 0.01\nf0_hz = 0.1\nf1_hz = 2.0\n", &[]);
        assert!(e.contains("key `stimulus[0].sweep_s`"), "{e}");
        let e = error("nyquist", "[[stimulus]]\nkind = \"sine\"\ntarget = \"steer\"\namplitude = 0.01\nfrequency_hz = 600.0\n", &[]);
        assert!(e.contains("key `stimulus[0].frequency_hz`"), "{e}");
        let e = error(
            "escape",
            "[[stimulus]]\nkind = \"table\"\ntarget = \"steer\"\nfile = \"../elsewhere.csv\"\n",
            &[],
        );
        assert!(
            e.contains("key `stimulus[0].file`") && e.contains("under the schedule's folder"),
            "{e}"
        );
        let e = error(
            "csv",
            "[[stimulus]]\nkind = \"table\"\ntarget = \"steer\"\nfile = \"t.csv\"\n",
            &[("t.csv", "time_s,value\n0.0,0.1\n0.0,0.2\n")],
        );
        assert!(
            e.contains("key `stimulus[0].file`") && e.contains("t.csv"),
            "{e}"
        );
        let e = error(
            "csvline",
            "[[stimulus]]\nkind = \"table\"\ntarget = \"steer\"\nfile = \"t.csv\"\n",
            &[("t.csv", "time_s,value\n0.0,0.1\n0.5,x\n")],
        );
        assert!(e.contains("t.csv line 3"), "{e}");
        let e = error(
            "drop",
            "[[stimulus]]\nkind = \"table\"\ntarget = \"steer\"\nfile = \"t.csv\"\n",
            &[("t.csv", "0.0,\n")],
        );
        assert!(
            e.contains("key `stimulus[0].points`") && e.contains("sensor"),
            "{e}"
        );
    }

    #[test]
    fn the_resolved_schedule_carries_a_tables_points_inline() {
        let repo = std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).unwrap();
        let dir =
            std::env::temp_dir().join(format!("skyloop-stimulus-{}-resolved", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("t.csv"), "0.0,\n0.2,1.0\n").unwrap();
        let text = std::fs::read_to_string(repo.join("schedules/step_steer_80kmh.toml"))
            .unwrap()
            .replace("\"../", &format!("\"{}/", repo.display()))
            + "\n[[stimulus]]\nkind = \"table\"\ntarget = \"sensor.speed_mps\"\nfile = \"t.csv\"\n";
        let path = dir.join("s.toml");
        let r = Schedule::resolve_text(&path, &text, &[], None).unwrap();
        let again = dir.join("again");
        std::fs::create_dir_all(&again).unwrap();
        std::fs::remove_file(dir.join("t.csv")).unwrap();
        let back = Schedule::resolve_text(&again.join("r.toml"), r.text(), &[], None).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(!r.text().contains("t.csv"), "{}", r.text());
        let (a, b) = (
            &r.schedule.stimuli.list[0].wave,
            &back.schedule.stimuli.list[0].wave,
        );
        let (
            Wave::Table {
                value: va,
                time_s: ta,
                ..
            },
            Wave::Table {
                value: vb,
                time_s: tb,
                ..
            },
        ) = (a, b)
        else {
            panic!("not tables");
        };
        assert_eq!(ta, tb);
        assert!(va[0].is_nan() && vb[0].is_nan() && va[1] == vb[1]);
    }
}
