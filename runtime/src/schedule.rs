//! Run files (`schedules/*.toml`): what one skyloop run is made of.
//!
//! A schedule names the vehicle and damper parameter files (paths relative to the
//! schedule), the road and speed, the manoeuvre, the duration, the sensors and
//! their faults, and the controller with its parameters. Unknown keys are refused
//! and every error names the file, the line and the key. See `schedules/README.md`
//! for every key and its default.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use skyloop_controller::estimator::EstimatorParams;
use skyloop_controller::failsafe::FailsafeParams;
use skyloop_controller::nn::Network;
use skyloop_controller::nnpid::NnPidParams;
use skyloop_controller::skyhook::{Skyhook, SkyhookLaw};
use skyloop_controller::calibration::Calibration;
use skyloop_controller::{ControllerParams, Law};
use skyloop_plant::damper::MrParams;
use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::params::{parse_toml, read_file, Checker, ParamError};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface, Tracks};
use skyloop_plant::sensors::{Fault, RawFault, SensorParams};
use skyloop_plant::vehicle_params::VehicleParams;

/// Which controller a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// The vehicle's passive dampers, no controller.
    Passive,
    /// MR dampers under the sky-hook reference alone.
    Skyhook,
    /// MR dampers under the NN-PID over sky-hook.
    NnPid,
}

impl ControllerKind {
    /// The name used on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Passive => "passive",
            ControllerKind::Skyhook => "skyhook",
            ControllerKind::NnPid => "nnpid",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "passive" => Some(ControllerKind::Passive),
            "skyhook" => Some(ControllerKind::Skyhook),
            "nnpid" => Some(ControllerKind::NnPid),
            _ => None,
        }
    }
}

/// A checked schedule, with every file it names loaded.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// The file it came from.
    pub path: PathBuf,
    /// Its name (the `name` key, or the file stem).
    pub name: String,
    /// Duration (s).
    pub duration_s: f64,
    /// Seed of sensor noise and of the network's initial weights.
    pub seed: u64,
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// The MR damper fitted at all four corners when a controller runs.
    pub mr_damper: MrParams,
    /// Road, speed and manoeuvre.
    pub scenario: Scenario,
    /// Sensors.
    pub sensors: SensorParams,
    /// Feed the controller the true state instead of sensor estimates.
    pub ideal_sensors: bool,
    /// The controller named in the file.
    pub controller: ControllerKind,
    /// Its parameters.
    pub controller_params: ControllerParams,
    /// The ECU's calibration (vehicle and damper as the controller knows them).
    pub calibration: Calibration,
    /// Trained weights, when the file names them.
    pub weights: Option<Network>,
    /// The weights file.
    pub weights_path: Option<PathBuf>,
    /// Class, seed and coherence decay of an ISO 8608 road, to draw other roads of the same kind.
    pub random_road: Option<(RoadClass, u64, f64)>,
    /// Tasks, overrun policy and injected faults for `skyloop run`.
    pub realtime: Realtime,
    /// The CAN link for `skyloop run --transport can`.
    pub can: CanSettings,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    name: Option<String>,
    description: Option<String>,
    duration_s: f64,
    #[serde(default)]
    seed: u64,
    vehicle: RawVehicle,
    road: RawRoad,
    #[serde(default)]
    manoeuvre: RawManoeuvre,
    #[serde(default)]
    sensors: RawSensors,
    controller: RawController,
    #[serde(default)]
    realtime: RawRealtime,
    #[serde(default)]
    inject: Vec<RawInject>,
    #[serde(default)]
    can: RawCan,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawCan {
    layout: Option<String>,
    bitrate: Option<f64>,
    data_bitrate: Option<f64>,
    stale_after_us: Option<u64>,
    #[serde(default)]
    fault: Vec<RawCanFault>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCanFault {
    message: String,
    kind: String,
    from_cycle: u64,
    to_cycle: u64,
    delay_us: Option<u64>,
}

/// A fault on the CAN link, applied by the sender of `message` on cycles `from..=to`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFault {
    /// The sensor frame (sent by the plant) or the command (sent by the controller).
    pub sensor: bool,
    /// What goes wrong.
    pub kind: CanFaultKind,
    /// First cycle.
    pub from_cycle: u64,
    /// Last cycle.
    pub to_cycle: u64,
}

/// What goes wrong on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanFaultKind {
    /// Not sent.
    Drop,
    /// Sent this much later (ns).
    Delay(u64),
    /// A payload bit flipped after the CRC was computed.
    Corrupt,
    /// Sent twice.
    Duplicate,
    /// The sending node is bus-off: it sends nothing at all.
    BusOff,
}

impl CanFault {
    /// The fault acting on `cycle` for the sensor (`true`) or command messages.
    pub fn at(faults: &[CanFault], sensor: bool, cycle: u64) -> Option<CanFaultKind> {
        faults.iter().find(|f| f.sensor == sensor && (f.from_cycle..=f.to_cycle).contains(&cycle)).map(|f| f.kind)
    }
}

/// The CAN part of a schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct CanSettings {
    /// Frame layout.
    pub layout: skyloop_io::can::protocol::Layout,
    /// Nominal bitrate (bit/s).
    pub bitrate: f64,
    /// CAN FD data-phase bitrate (bit/s).
    pub data_bitrate: f64,
    /// A command older than this at the plant is stale (ns).
    pub stale_after_ns: u64,
    /// Injected bus faults.
    pub faults: Vec<CanFault>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawRealtime {
    overrun: Option<String>,
    stop_after_misses: Option<u32>,
    command_timeout_cycles: Option<u32>,
    #[serde(default)]
    task: Vec<RawTask>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTask {
    name: String,
    period_us: u64,
    #[serde(default)]
    phase_us: u64,
    priority: Option<u8>,
    cpu: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInject {
    task: String,
    kind: String,
    extra_us: u64,
    from_cycle: u64,
    to_cycle: u64,
}

/// One task of the task table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// Period (ns).
    pub period_ns: u64,
    /// Offset of its wake-ups from the common time base (ns).
    pub phase_ns: u64,
    /// SCHED_FIFO priority.
    pub priority: u8,
    /// CPU to pin to.
    pub cpu: Option<usize>,
}

/// What to do when a cycle overruns its period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overrun {
    /// Skip the missed wake-ups and count them (default).
    Skip,
    /// Run the missed cycles back to back until caught up.
    CatchUp,
    /// Stop the run after this many consecutive misses.
    Stop(u32),
}

/// An injected execution delay: `extra_ns` more on cycles `from..=to` of a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delay {
    /// Extra execution time (ns).
    pub extra_ns: u64,
    /// First cycle.
    pub from_cycle: u64,
    /// Last cycle.
    pub to_cycle: u64,
}

impl Delay {
    /// The extra time on `cycle` (ns).
    pub fn at(delays: &[Delay], cycle: u64) -> u64 {
        delays.iter().filter(|d| (d.from_cycle..=d.to_cycle).contains(&cycle)).map(|d| d.extra_ns).sum()
    }
}

/// The real-time part of a schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Realtime {
    /// The plant task (1 kHz).
    pub plant: Task,
    /// The controller task.
    pub controller: Task,
    /// The recorder's drain period (ns).
    pub logger_period_ns: u64,
    /// Overrun policy.
    pub overrun: Overrun,
    /// Cycles without a command before the plant applies the passive current.
    pub command_timeout_cycles: u32,
    /// Delays injected into the plant task.
    pub plant_delays: Vec<Delay>,
    /// Delays injected into the controller task.
    pub controller_delays: Vec<Delay>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    params: PathBuf,
    mr_damper: PathBuf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoad {
    kind: String,
    speed_kmh: f64,
    class: Option<String>,
    seed: Option<u64>,
    coherence_decay: Option<f64>,
    at_m: Option<f64>,
    length_m: Option<f64>,
    height_m: Option<f64>,
    depth_m: Option<f64>,
    edge_m: Option<f64>,
    tracks: Option<String>,
    amplitude_m: Option<f64>,
    wavelength_m: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawManoeuvre {
    kind: Option<String>,
    amplitude_rad: Option<f64>,
    frequency_hz: Option<f64>,
    start_s: Option<f64>,
    cycles: Option<f64>,
    spacing_m: Option<f64>,
    stakes: Option<u32>,
    amplitude_m: Option<f64>,
    first_stake_m: Option<f64>,
    preview_s: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSensors {
    params: Option<PathBuf>,
    #[serde(default)]
    ideal: bool,
    #[serde(default)]
    fault: Vec<RawFault>,
}


#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    law: String,
    calibration: PathBuf,
    weights: Option<PathBuf>,
    lag_compensation: Option<bool>,
    #[serde(default)]
    skyhook: RawSkyhook,
    #[serde(default)]
    nnpid: RawNnPid,
    #[serde(default)]
    failsafe: RawFailsafe,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSkyhook {
    law: Option<String>,
    c_sky_ns_per_m: Option<f64>,
    c_ground_ns_per_m: Option<f64>,
    hybrid_alpha: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawNnPid {
    hidden: Option<usize>,
    theta0: Option<f64>,
    learning_rate: Option<f64>,
    adapt: Option<bool>,
    roll_gain_max: Option<[f64; 3]>,
    heave_gain_max: Option<[f64; 3]>,
    roll_error_scale_rad: Option<f64>,
    heave_error_scale_mps2: Option<f64>,
    roll_moment_max_nm: Option<f64>,
    heave_force_max_n: Option<f64>,
    roll_lowpass_hz: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawFailsafe {
    passive_current_a: Option<f64>,
    timeout_cycles: Option<u32>,
    frozen_cycles: Option<u32>,
    recover_cycles: Option<u32>,
}

/// Default sky-hook damping (N s/m); see `schedules/README.md`.
pub const DEFAULT_C_SKY_NS_PER_M: f64 = 6000.0;

fn can_settings(c: &Checker<'_>, r: &RawCan) -> Result<CanSettings, ParamError> {
    use skyloop_io::can::protocol::Layout;
    let cc = c.table("can");
    let layout = match r.layout.as_deref().unwrap_or("classic") {
        "classic" => Layout::Classic,
        "fd" => Layout::Fd,
        other => return Err(cc.error("layout", format!("`{other}`: use classic or fd"))),
    };
    let bitrate = cc.within("bitrate", r.bitrate.unwrap_or(1_000_000.0), 10_000.0, 1_000_000.0)?;
    let data_bitrate = cc.within("data_bitrate", r.data_bitrate.unwrap_or(5_000_000.0), bitrate, 8_000_000.0)?;
    let mut faults = Vec::new();
    for (k, f) in r.fault.iter().enumerate() {
        let fc = cc.table(&format!("fault[{k}]"));
        let sensor = match f.message.as_str() {
            "sensor" => true,
            "command" => false,
            other => return Err(fc.error("message", format!("`{other}`: use sensor or command"))),
        };
        let kind = match f.kind.as_str() {
            "drop" => CanFaultKind::Drop,
            "delay" => CanFaultKind::Delay(f.delay_us.ok_or_else(|| fc.error("delay_us", "is required for kind = \"delay\""))? * 1000),
            "corrupt" => CanFaultKind::Corrupt,
            "duplicate" => CanFaultKind::Duplicate,
            "bus_off" => CanFaultKind::BusOff,
            other => return Err(fc.error("kind", format!("`{other}`: use drop, delay, corrupt, duplicate or bus_off"))),
        };
        if f.to_cycle < f.from_cycle {
            return Err(fc.error("to_cycle", "must not be before from_cycle"));
        }
        faults.push(CanFault { sensor, kind, from_cycle: f.from_cycle, to_cycle: f.to_cycle });
    }
    Ok(CanSettings { layout, bitrate, data_bitrate, stale_after_ns: r.stale_after_us.unwrap_or(50_000) * 1000, faults })
}

fn realtime(c: &Checker<'_>, r: &RawRealtime, inject: &[RawInject]) -> Result<Realtime, ParamError> {
    let rc = c.table("realtime");
    let mut plant = Task { period_ns: 1_000_000, phase_ns: 0, priority: 80, cpu: Some(1) };
    let mut controller = Task { period_ns: 1_000_000, phase_ns: 200_000, priority: 79, cpu: Some(0) };
    let mut logger_period_ns = 10_000_000;
    for (k, t) in r.task.iter().enumerate() {
        let tc = rc.table(&format!("task[{k}]"));
        if t.period_us == 0 {
            return Err(tc.error("period_us", "must be greater than zero"));
        }
        let task = Task { period_ns: t.period_us * 1000, phase_ns: t.phase_us * 1000, priority: t.priority.unwrap_or(80).clamp(1, 99), cpu: t.cpu };
        if t.phase_us >= t.period_us {
            return Err(tc.error("phase_us", "must be less than period_us"));
        }
        match t.name.as_str() {
            "plant" => {
                if t.period_us != 1000 {
                    return Err(tc.error("period_us", "the plant steps at 1 kHz: its period is 1000 us"));
                }
                plant = task;
            }
            "controller" => {
                if t.period_us % 1000 != 0 {
                    return Err(tc.error("period_us", "must be a whole multiple of the plant's 1000 us"));
                }
                controller = Task { priority: t.priority.unwrap_or(79).clamp(1, 99), ..task };
            }
            "logger" => logger_period_ns = task.period_ns,
            other => return Err(tc.error("name", format!("`{other}`: use plant, controller or logger"))),
        }
    }
    let overrun = match r.overrun.as_deref().unwrap_or("skip") {
        "skip" => Overrun::Skip,
        "catch_up" => Overrun::CatchUp,
        "stop" => Overrun::Stop(r.stop_after_misses.unwrap_or(10).max(1)),
        other => return Err(rc.error("overrun", format!("`{other}`: use skip, catch_up or stop"))),
    };
    let mut plant_delays = Vec::new();
    let mut controller_delays = Vec::new();
    for (k, i) in inject.iter().enumerate() {
        let ic = c.table(&format!("inject[{k}]"));
        if i.kind != "delay" {
            return Err(ic.error("kind", format!("`{}`: use delay", i.kind)));
        }
        if i.to_cycle < i.from_cycle {
            return Err(ic.error("to_cycle", "must not be before from_cycle"));
        }
        if i.extra_us > 100_000 {
            return Err(ic.error("extra_us", "must be at most 100000 us"));
        }
        let d = Delay { extra_ns: i.extra_us * 1000, from_cycle: i.from_cycle, to_cycle: i.to_cycle };
        match i.task.as_str() {
            "plant" => plant_delays.push(d),
            "controller" => controller_delays.push(d),
            other => return Err(ic.error("task", format!("`{other}`: use plant or controller"))),
        }
    }
    Ok(Realtime {
        plant,
        controller,
        logger_period_ns,
        overrun,
        command_timeout_cycles: r.command_timeout_cycles.unwrap_or(20).max(1),
        plant_delays,
        controller_delays,
    })
}

/// The random profile under a run: from one wheelbase behind the start to the end.
fn random_profile(v: &VehicleParams, class: RoadClass, seed: u64, decay: f64, speed_mps: f64, duration_s: f64) -> Profile {
    Profile::iso8608(class, seed, -v.wheelbase_m(), speed_mps * duration_s + v.wheelbase_m() + 10.0, v.front.track_m, decay)
}

/// A key that must be present for this kind of road or manoeuvre.
fn need(c: &Checker<'_>, key: &str, v: Option<f64>, kind: &str) -> Result<f64, ParamError> {
    v.ok_or_else(|| c.error(key, format!("is required for kind = \"{kind}\"")))
}

impl Schedule {
    /// Loads and checks a schedule and every file it names.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        let text = read_file(path)?;
        let raw: Raw = parse_toml(path, &text)?;
        let _ = &raw.description;
        let c = Checker::with_text(path, &text);
        let dir = path.parent().unwrap_or(Path::new("."));
        let duration_s = c.positive("duration_s", raw.duration_s)?;
        if duration_s > 3600.0 {
            return Err(c.error("duration_s", "must be at most 3600 s"));
        }
        let vehicle = VehicleParams::load(&dir.join(&raw.vehicle.params))?;
        let mr_damper = MrParams::load(&dir.join(&raw.vehicle.mr_damper))?;

        let r = &raw.road;
        let rc = c.table("road");
        let speed_mps = rc.non_negative("speed_kmh", r.speed_kmh)? / 3.6;
        if speed_mps > 60.0 {
            return Err(rc.error("speed_kmh", "must be at most 216 km/h"));
        }
        let tracks = match r.tracks.as_deref() {
            None | Some("both") => Tracks::Both,
            Some("left") => Tracks::Left,
            Some("right") => Tracks::Right,
            Some(other) => return Err(rc.error("tracks", format!("`{other}`: use both, left or right"))),
        };
        let mut random_road = None;
        let surface = match r.kind.as_str() {
            "flat" => Surface::Flat,
            "iso8608" => {
                let class_name = r.class.as_deref().ok_or_else(|| rc.error("class", "is required for kind = \"iso8608\""))?;
                let class = RoadClass::parse(class_name).ok_or_else(|| rc.error("class", format!("`{class_name}`: use A to H")))?;
                let decay = rc.non_negative("coherence_decay", r.coherence_decay.unwrap_or(1.0))?;
                let seed = r.seed.unwrap_or(raw.seed);
                random_road = Some((class, seed, decay));
                Surface::Random(random_profile(&vehicle, class, seed, decay, speed_mps, duration_s))
            }
            "bump" => Surface::Bump {
                at_m: rc.non_negative("at_m", need(&rc, "at_m", r.at_m, "bump")?)?,
                length_m: rc.positive("length_m", need(&rc, "length_m", r.length_m, "bump")?)?,
                height_m: rc.finite("height_m", need(&rc, "height_m", r.height_m, "bump")?)?,
                tracks,
            },
            "pothole" => Surface::Pothole {
                at_m: rc.non_negative("at_m", need(&rc, "at_m", r.at_m, "pothole")?)?,
                length_m: rc.positive("length_m", need(&rc, "length_m", r.length_m, "pothole")?)?,
                depth_m: rc.positive("depth_m", need(&rc, "depth_m", r.depth_m, "pothole")?)?,
                edge_m: rc.positive("edge_m", r.edge_m.unwrap_or(0.05))?,
                tracks,
            },
            "sine" => Surface::Sine {
                amplitude_m: rc.finite("amplitude_m", need(&rc, "amplitude_m", r.amplitude_m, "sine")?)?,
                wavelength_m: rc.positive("wavelength_m", need(&rc, "wavelength_m", r.wavelength_m, "sine")?)?,
            },
            other => return Err(rc.error("kind", format!("`{other}`: use flat, iso8608, bump, pothole or sine"))),
        };

        let m = &raw.manoeuvre;
        let mc = c.table("manoeuvre");
        let manoeuvre = match m.kind.as_deref().unwrap_or("straight") {
            "straight" => Manoeuvre::Straight,
            "sine_steer" => Manoeuvre::SineSteer {
                amplitude_rad: mc.within("amplitude_rad", need(&mc, "amplitude_rad", m.amplitude_rad, "sine_steer")?, -0.5, 0.5)?,
                frequency_hz: mc.positive("frequency_hz", need(&mc, "frequency_hz", m.frequency_hz, "sine_steer")?)?,
                start_s: mc.non_negative("start_s", m.start_s.unwrap_or(0.0))?,
                cycles: mc.positive("cycles", m.cycles.unwrap_or(1.0))?,
            },
            "snaking" => {
                let Manoeuvre::Snaking { spacing_m, stakes, amplitude_m, first_stake_m, preview_s } = Manoeuvre::paper_snaking() else {
                    unreachable!("the paper's snaking test is a snaking manoeuvre")
                };
                Manoeuvre::Snaking {
                    spacing_m: mc.positive("spacing_m", m.spacing_m.unwrap_or(spacing_m))?,
                    stakes: m.stakes.unwrap_or(stakes),
                    amplitude_m: mc.positive("amplitude_m", m.amplitude_m.unwrap_or(amplitude_m))?,
                    first_stake_m: mc.non_negative("first_stake_m", m.first_stake_m.unwrap_or(first_stake_m))?,
                    preview_s: mc.positive("preview_s", m.preview_s.unwrap_or(preview_s))?,
                }
            }
            other => return Err(mc.error("kind", format!("`{other}`: use straight, sine_steer or snaking"))),
        };
        let scenario = Scenario { road: Road { surface, wheelbase_m: vehicle.wheelbase_m() }, speed_mps, manoeuvre };

        let sc = c.table("sensors");
        let mut sensors = match &raw.sensors.params {
            Some(p) => SensorParams::load(&dir.join(p))?,
            None => SensorParams::default(),
        };
        for (k, f) in raw.sensors.fault.iter().enumerate() {
            let fc = sc.table(&format!("fault[{k}]"));
            if !sensors.add_fault(Fault::check(&fc, &f.channel, &f.mode, f.start_s, f.end_s)?) {
                return Err(fc.error("channel", "too many faults"));
            }
        }

        let rc = &raw.controller;
        let cc = c.table("controller");
        let controller = ControllerKind::parse(&rc.law)
            .ok_or_else(|| cc.error("law", format!("`{}`: use passive, skyhook or nnpid", rc.law)))?;
        let shc = cc.table("skyhook");
        let c_sky = shc.non_negative("c_sky_ns_per_m", rc.skyhook.c_sky_ns_per_m.unwrap_or(DEFAULT_C_SKY_NS_PER_M))?;
        let c_ground = shc.non_negative("c_ground_ns_per_m", rc.skyhook.c_ground_ns_per_m.unwrap_or(0.0))?;
        let law = match rc.skyhook.law.as_deref().unwrap_or("continuous") {
            "on_off" => SkyhookLaw::OnOff,
            "continuous" => SkyhookLaw::Continuous,
            "groundhook" => SkyhookLaw::Groundhook,
            "hybrid" => SkyhookLaw::Hybrid { alpha: shc.within("hybrid_alpha", rc.skyhook.hybrid_alpha.unwrap_or(0.7), 0.0, 1.0)? },
            other => return Err(shc.error("law", format!("`{other}`: use on_off, continuous, groundhook or hybrid"))),
        };
        let n = &rc.nnpid;
        let nc = cc.table("nnpid");
        let d = NnPidParams::default();
        let gains = |key: &str, v: Option<[f64; 3]>, dflt: &[f64]| -> Result<[f64; 3], ParamError> {
            let g = v.unwrap_or([dflt[0], dflt[1], dflt[2]]);
            for (i, x) in g.iter().enumerate() {
                nc.non_negative(&format!("{key}[{i}]"), *x)?;
            }
            Ok(g)
        };
        let roll_g = gains("roll_gain_max", n.roll_gain_max, &d.gain_max[..3])?;
        let heave_g = gains("heave_gain_max", n.heave_gain_max, &d.gain_max[3..])?;
        let hidden = n.hidden.unwrap_or(d.hidden);
        if hidden == 0 || hidden > skyloop_controller::nn::MAX_HIDDEN {
            return Err(nc.error("hidden", format!("must lie in [1, {}], got {hidden}", skyloop_controller::nn::MAX_HIDDEN)));
        }
        let nnpid = NnPidParams {
            dt_s: 1e-3,
            hidden,
            theta0: nc.positive("theta0", n.theta0.unwrap_or(d.theta0))?,
            learning_rate: nc.non_negative("learning_rate", n.learning_rate.unwrap_or(d.learning_rate))?,
            adapt: n.adapt.unwrap_or(d.adapt),
            gain_max: [roll_g[0], roll_g[1], roll_g[2], heave_g[0], heave_g[1], heave_g[2]],
            roll_error_scale_rad: nc.positive("roll_error_scale_rad", n.roll_error_scale_rad.unwrap_or(d.roll_error_scale_rad))?,
            heave_error_scale_mps2: nc.positive("heave_error_scale_mps2", n.heave_error_scale_mps2.unwrap_or(d.heave_error_scale_mps2))?,
            rate_scale_s: d.rate_scale_s,
            roll_moment_max_nm: nc.positive("roll_moment_max_nm", n.roll_moment_max_nm.unwrap_or(d.roll_moment_max_nm))?,
            heave_force_max_n: nc.positive("heave_force_max_n", n.heave_force_max_n.unwrap_or(d.heave_force_max_n))?,
            roll_lowpass_hz: nc.non_negative("roll_lowpass_hz", n.roll_lowpass_hz.unwrap_or(d.roll_lowpass_hz))?,
            seed: raw.seed,
        };
        let fcfg = cc.table("failsafe");
        let fd = FailsafeParams::default();
        let passive_current_a = fcfg.non_negative("passive_current_a", rc.failsafe.passive_current_a.unwrap_or(fd.passive_current_a))?;
        if passive_current_a > mr_damper.current_max_a {
            return Err(fcfg.error("passive_current_a", format!("is above the damper's current_max_a of {} A", mr_damper.current_max_a)));
        }
        let failsafe = FailsafeParams {
            passive_current_a,
            timeout_cycles: rc.failsafe.timeout_cycles.unwrap_or(fd.timeout_cycles).max(1),
            frozen_cycles: rc.failsafe.frozen_cycles.unwrap_or(fd.frozen_cycles).max(1),
            recover_cycles: rc.failsafe.recover_cycles.unwrap_or(fd.recover_cycles),
        };
        let calibration = Calibration::load(&dir.join(&rc.calibration))?;
        if passive_current_a > calibration.damper.current_max_a {
            return Err(fcfg.error("passive_current_a", format!("is above the calibration's damper current_max_a of {} A", calibration.damper.current_max_a)));
        }
        let weights_path = rc.weights.as_ref().map(|w| dir.join(w));
        let weights = match &weights_path {
            Some(w) => Some(Network::load(w).map_err(|problem| cc.error("weights", problem))?),
            None => None,
        };
        if let Some(w) = &weights {
            if w.hidden() != hidden && n.hidden.is_some() {
                return Err(nc.error("hidden", format!("the weights file has {} hidden units", w.hidden())));
            }
        }
        Ok(Schedule {
            path: path.to_path_buf(),
            name: raw.name.clone().unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()),
            duration_s,
            seed: raw.seed,
            vehicle,
            mr_damper,
            scenario,
            sensors,
            ideal_sensors: raw.sensors.ideal,
            controller,
            controller_params: ControllerParams {
                law: if controller == ControllerKind::NnPid { Law::NnPid } else { Law::Skyhook },
                dt_s: 1e-3,
                skyhook: Skyhook { law, c_sky_ns_per_m: c_sky, c_ground_ns_per_m: c_ground },
                nnpid,
                failsafe,
                estimator: EstimatorParams::default(),
                lag_compensation: rc.lag_compensation.unwrap_or(false),
            },
            calibration,
            weights,
            weights_path,
            random_road,
            realtime: realtime(&c, &raw.realtime, &raw.inject)?,
            can: can_settings(&c, &raw.can)?,
        })
    }

    /// The same schedule on another ISO 8608 road of its class, drawn from `seed`;
    /// unchanged for other roads.
    pub fn with_road_seed(&self, seed: u64) -> Schedule {
        let mut s = self.clone();
        if let Some((class, _, decay)) = self.random_road {
            s.scenario.road.surface =
                Surface::Random(random_profile(&s.vehicle, class, seed, decay, s.scenario.speed_mps, s.duration_s));
            s.random_road = Some((class, seed, decay));
        }
        s
    }

    /// The schedule cut to its first `duration_s` seconds (the road stays as it is,
    /// so a shortened run sees the same road as the full one).
    pub fn shortened(mut self, duration_s: Option<f64>) -> Result<Schedule, ParamError> {
        if let Some(d) = duration_s {
            if !(d.is_finite() && d > 0.0 && d <= self.duration_s) {
                return Err(ParamError {
                    file: self.path.clone(),
                    line: None,
                    key: "duration_s".into(),
                    problem: format!("--duration-s {d} must lie in (0, {}]", self.duration_s),
                });
            }
            self.duration_s = d;
        }
        Ok(self)
    }

    /// Number of 1 ms cycles.
    pub fn cycles(&self) -> u64 {
        (self.duration_s * 1e3).round() as u64
    }
}
