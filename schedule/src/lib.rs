//! skyloop-schedule: run files (`schedules/*.toml`), what one skyloop run is
//! made of, below skyloop-runtime, which runs them.
//!
//! A schedule names the vehicle and damper parameter files (paths relative to the
//! schedule), the road and speed, the manoeuvre, the duration, the sensors and
//! their faults, the controller with its calibration and parameters, the task
//! table and the CAN link. It loads in two phases: TOML into the `Raw*` types of
//! each section's module (unknown keys and unknown `kind`s refused by serde),
//! then each section's `check` into types that cannot be wrong, every number
//! against the bounds of [`limits`]. Every error names the file, the line and the key.
//!
//! The supervisor resolves a schedule once ([`Schedule::resolve`]: the file,
//! overrides such as `controller.law=skyhook`, and the `[run]` options) and
//! writes the result into the run folder ([`Resolved::write`]); the nodes load
//! that file and nothing else. See `schedules/README.md` for every key.
//!
//! [`names`] is the one rule for the names that become file and folder names.
#![warn(missing_docs)]

pub mod bound_expr;
pub mod can;
pub mod controller;
pub mod expect;
pub mod limits;
pub mod live;
pub mod manoeuvre;
pub mod names;
pub mod realtime;
pub mod record;
pub mod road;
pub mod run;
pub mod stimulus;
pub mod xcp;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_controller::calibration::Calibration;
use skyloop_controller::nn::Network;
use skyloop_controller::ControllerParams;
use skyloop_core::params::{echo, parse_toml, read_file, Checker, ParamError};
use skyloop_plant::damper::MrParams;
use skyloop_plant::manoeuvre::Scenario;
use skyloop_plant::road::Surface;
use skyloop_plant::sensors::{RawFault, SensorFault, SensorParams, MAX_FAULTS};
use skyloop_plant::vehicle_params::VehicleParams;

pub use can::{CanFault, CanFaultKind, CanSettings};
pub use controller::{ControllerKind, DEFAULT_C_SKY_NS_PER_M};
pub use expect::Expectation;
pub use realtime::{Delay, Overrun, Realtime, Task, Trigger};
pub use record::{RecordMode, Recording};
pub use road::RandomRoad;
pub use run::{Mode, RunOptions, Transport};
pub use stimulus::{Stimuli, Stimulus};

/// The name of the resolved schedule in a run folder.
pub const RESOLVED_FILE: &str = "schedule.resolved.toml";

/// A checked schedule, with every file it names loaded.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// The file it came from.
    pub path: PathBuf,
    /// Its name (the `name` key, or the file stem).
    pub name: String,
    /// Duration of the run (s): the schedule's, or the `[run]` cut of it.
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
    /// The currents of `law = "constant"` (A), fl, fr, rl, rr.
    pub constant_currents_a: Option<[f64; 4]>,
    /// The virtual ECU of `law = "fmu"`.
    pub controller_fmu: Option<skyloop_fmu::Spec>,
    /// A plant FMU in place of the built-in car (`[vehicle] fmu`).
    pub vehicle_fmu: Option<skyloop_fmu::Spec>,
    /// The recipe of an ISO 8608 road, to draw other roads of the same kind.
    pub random_road: Option<RandomRoad>,
    /// Tasks, overrun policy and injected faults for `skyloop run`.
    pub realtime: Realtime,
    /// The stimuli the plant task applies (`[[stimulus]]`).
    pub stimuli: Stimuli,
    /// The CAN link for `transport = "can"`.
    pub can: CanSettings,
    /// How it is run.
    pub run: RunOptions,
    /// What it records.
    pub record: Recording,
    /// The live view (`[live]`), if one is asked for.
    pub live: Option<skyloop_io::live::LiveOptions>,
    /// The XCP slave (`[xcp]`), if one is asked for.
    pub xcp: Option<skyloop_io::xcp::XcpOptions>,
    /// What must hold of the run.
    pub expectations: Vec<Expectation>,
}

/// The whole file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSchedule {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
    duration_s: f64,
    #[serde(default)]
    seed: u64,
    vehicle: RawVehicle,
    road: road::RawRoad,
    #[serde(default)]
    manoeuvre: manoeuvre::RawManoeuvre,
    #[serde(default)]
    sensors: RawSensors,
    controller: controller::RawController,
    #[serde(default)]
    realtime: realtime::RawRealtime,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    inject: Vec<realtime::RawInject>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    stimulus: Vec<stimulus::RawStimulus>,
    #[serde(default)]
    can: can::CanTable,
    #[serde(default)]
    run: RunOptions,
    #[serde(default)]
    record: record::RawRecord,
    #[serde(default)]
    live: live::RawLive,
    #[serde(default)]
    xcp: xcp::RawXcp,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    expect: Vec<expect::RawExpect>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    params: PathBuf,
    mr_damper: PathBuf,
    /// A `[load.NAME]` of the parameter file in place of its `[body]` ("empty",
    /// "laden"). The ECU's calibration stays as it is: an ECU does not know
    /// what its car carries.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    load: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fmu: Option<skyloop_fmu::Spec>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensors {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    params: Option<PathBuf>,
    #[serde(default)]
    ideal: bool,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    fault: Vec<RawFault>,
}

/// One `key=value` override of a schedule key (`controller.law=skyhook`,
/// `road.seed=3`, `duration_s=5`). The value is TOML; a bare word is a string.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted key.
    pub key: String,
    /// Its new value.
    pub value: toml::Value,
}

impl std::str::FromStr for Override {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (key, text) = s
            .split_once('=')
            .ok_or_else(|| format!("`{}`: write KEY=VALUE", echo(s)))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
            return Err(format!(
                "`{}`: the key must be dotted words, like controller.law",
                echo(key)
            ));
        }
        let text = text.trim();
        let value = toml::from_str::<toml::Table>(&format!("v = {text}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(text.to_string()));
        Ok(Override {
            key: key.to_string(),
            value,
        })
    }
}

fn apply(table: &mut toml::Table, o: &Override) -> Result<(), String> {
    let mut parts: Vec<&str> = o.key.split('.').collect();
    let last = parts.pop().unwrap_or_default();
    let mut t = table;
    for p in parts {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{p}` in `{}` is not a table", o.key))?;
    }
    t.insert(last.to_string(), o.value.clone());
    Ok(())
}

/// Whether resolving builds the bulk of a run (a random road's profile).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bulk {
    Build,
    Skip,
}

/// What a suite keeps of a case's schedule after checking it.
#[derive(Debug, Clone)]
pub struct Checked {
    /// The schedule's name.
    pub name: String,
    /// Its `[run]` options, or the ones given.
    pub run: RunOptions,
    /// Its expectations.
    pub expectations: Vec<Expectation>,
}

/// A schedule resolved for one run: the checked form and the document the nodes load.
pub struct Resolved {
    /// The checked schedule.
    pub schedule: Schedule,
    text: String,
}

impl Resolved {
    /// The resolved document: every path absolute, every override in place.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Writes the resolved document as `dir/schedule.resolved.toml` and returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ParamError> {
        let path = dir.join(RESOLVED_FILE);
        let tmp = dir.join(format!(".{RESOLVED_FILE}.tmp"));
        let fail = |e: std::io::Error| ParamError {
            file: path.clone(),
            line: None,
            key: String::new(),
            problem: format!("cannot write: {e}"),
        };
        std::fs::write(&tmp, &self.text).map_err(fail)?;
        std::fs::rename(&tmp, &path).map_err(fail)?;
        Ok(path)
    }
}

impl Schedule {
    /// Loads and checks a schedule and every file it names.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        Ok(Self::resolve(path, &[], None)?.schedule)
    }

    /// Loads a schedule with `overrides` applied and `run` options (replacing the
    /// file's `[run]` table where given), and the self-contained document of the
    /// result: every path absolute, every override in place.
    pub fn resolve(
        path: &Path,
        overrides: &[Override],
        run: Option<RunOptions>,
    ) -> Result<Resolved, ParamError> {
        Self::resolve_text(path, &read_file(path)?, overrides, run)
    }

    /// [`Schedule::resolve`] of a schedule's text, as if read from `path` (its
    /// folder anchors the files it names; errors name it).
    pub fn resolve_text(
        path: &Path,
        text: &str,
        overrides: &[Override],
        run: Option<RunOptions>,
    ) -> Result<Resolved, ParamError> {
        Self::resolve_as(path, text, overrides, run, Bulk::Build)
    }

    /// Checks what [`Schedule::resolve_text`] checks, without building a road
    /// profile or writing the document: a suite checks each of its cases this
    /// way at load, in memory that does not grow with the run's length.
    pub fn check_text(
        path: &Path,
        text: &str,
        overrides: &[Override],
        run: Option<RunOptions>,
    ) -> Result<Checked, ParamError> {
        let s = Self::resolve_as(path, text, overrides, run, Bulk::Skip)?.schedule;
        Ok(Checked {
            name: s.name,
            run: s.run,
            expectations: s.expectations,
        })
    }

    fn resolve_as(
        path: &Path,
        text: &str,
        overrides: &[Override],
        run: Option<RunOptions>,
        bulk: Bulk,
    ) -> Result<Resolved, ParamError> {
        let text = text.to_string();
        let mut raw: RawSchedule = parse_toml(path, &text)?;
        if !overrides.is_empty() {
            let mut table: toml::Table = parse_toml(path, &text)?;
            for o in overrides {
                apply(&mut table, o).map_err(|problem| override_error(path, o, problem))?;
            }
            raw = table.try_into().map_err(|e: toml::de::Error| {
                let key = overrides
                    .iter()
                    .map(|o| o.key.as_str())
                    .collect::<Vec<_>>()
                    .join(", ");
                ParamError {
                    file: path.to_path_buf(),
                    line: None,
                    key,
                    problem: format!(
                        "after the overrides: {}",
                        skyloop_core::params::one_line(e.message())
                    ),
                }
            })?;
        }
        if let Some(r) = run {
            raw.run = r;
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        stimulus::load_tables(&Checker::with_text(path, &text), &mut raw.stimulus, &dir)?;
        raw.anchor(&dir);
        let schedule = raw.check(path, &text, bulk)?;
        if bulk == Bulk::Skip {
            return Ok(Resolved {
                schedule,
                text: String::new(),
            });
        }
        let text = toml::to_string(&raw).map_err(|e| ParamError {
            file: path.to_path_buf(),
            line: None,
            key: String::new(),
            problem: format!("cannot write the resolved schedule: {e}"),
        })?;
        Ok(Resolved {
            schedule,
            text: format!("# Resolved from {} by skyloop.\n{text}", path.display()),
        })
    }

    /// The same schedule on another ISO 8608 road of its class, drawn from `seed`;
    /// unchanged for other roads.
    pub fn with_road_seed(&self, seed: u64) -> Schedule {
        let mut s = self.clone();
        if let Some(r) = self.random_road {
            let r = RandomRoad { seed, ..r };
            s.scenario.road.surface =
                Surface::Random(r.profile(&s.vehicle, s.scenario.speed_mps, s.duration_s));
            s.random_road = Some(r);
        }
        s
    }

    /// Number of 1 ms cycles.
    pub fn cycles(&self) -> u64 {
        (self.duration_s / limits::PLANT_STEP_S).round() as u64
    }
}

/// `path` from `dir`, without `..` where the file exists.
pub(crate) fn absolute(dir: &Path, path: &Path) -> PathBuf {
    let joined = dir.join(path);
    std::fs::canonicalize(&joined).unwrap_or(joined)
}

fn override_error(path: &Path, o: &Override, problem: String) -> ParamError {
    ParamError {
        file: path.to_path_buf(),
        line: None,
        key: o.key.clone(),
        problem,
    }
}

impl RawSchedule {
    /// Makes every path it names absolute from `dir`, the schedule's folder.
    fn anchor(&mut self, dir: &Path) {
        self.vehicle.params = absolute(dir, &self.vehicle.params);
        self.vehicle.mr_damper = absolute(dir, &self.vehicle.mr_damper);
        if let Some(f) = &mut self.vehicle.fmu {
            f.anchor(dir);
        }
        if let Some(p) = &mut self.sensors.params {
            *p = absolute(dir, p);
        }
        self.controller.anchor(dir);
        self.can.anchor(dir);
    }

    fn check(&self, path: &Path, text: &str, bulk: Bulk) -> Result<Schedule, ParamError> {
        let c = Checker::with_text(path, text);
        let name = match &self.name {
            Some(n) => {
                crate::names::check(n).map_err(|why| c.error("name", why))?;
                n.clone()
            }
            None => crate::names::from_text(
                &path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            ),
        };
        let duration_s = c.within(
            "duration_s",
            self.duration_s,
            limits::DURATION_MIN_S,
            limits::DURATION_MAX_S,
        )?;
        let vehicle = VehicleParams::load_as(&self.vehicle.params, self.vehicle.load.as_deref())?;
        let mr_damper = MrParams::load(&self.vehicle.mr_damper)?;
        let road = self.road.check(
            &c.table("road"),
            &vehicle,
            self.seed,
            duration_s,
            bulk == Bulk::Build,
        )?;
        let manoeuvre = self.manoeuvre.check(&c.table("manoeuvre"))?;
        let sensors = self.sensors(&c.table("sensors"))?;
        let ctl = self.controller.check(&c.table("controller"), self.seed)?;
        if let Some(x) = self.run.lockstep_speed_max {
            c.table("run")
                .within("lockstep_speed_max", x, 0.01, 1000.0)?;
        }
        if let Some(s) = self.run.lockstep_silence_s {
            c.table("run")
                .within("lockstep_silence_s", s, 0.1, 86_400.0)?;
        }
        let run_duration_s = match self.run.duration_s {
            Some(d) => {
                c.table("run")
                    .within("duration_s", d, limits::DURATION_MIN_S, duration_s)?
            }
            None => duration_s,
        };
        let can = self.can.check(&c, text)?;
        let mut realtime = self.realtime_checked(&c)?;
        self.external_ecu(&c, ctl.kind, &can, &mut realtime)?;
        let stimuli = self.stimuli(
            &c,
            &mr_damper,
            ctl.kind,
            ctl.calibration.damper.current_max_a,
            run_duration_s,
            realtime.ratio(),
        )?;
        let mut record = self.record.check(&c)?;
        record.options.stimulus = !stimuli.is_empty();
        Ok(Schedule {
            path: path.to_path_buf(),
            name,
            duration_s: run_duration_s,
            seed: self.seed,
            vehicle,
            mr_damper,
            scenario: Scenario {
                road: road.road,
                speed_mps: road.speed_mps,
                manoeuvre,
            },
            sensors,
            ideal_sensors: self.sensors.ideal,
            controller: ctl.kind,
            constant_currents_a: ctl.constant_a,
            controller_fmu: ctl.fmu,
            vehicle_fmu: self.vehicle_fmu(&c)?,
            controller_params: ctl.params,
            calibration: ctl.calibration,
            weights: ctl.weights,
            random_road: road.random,
            realtime,
            stimuli,
            can,
            run: self.run.clone(),
            record,
            live: self.live.check(
                &c.table("live"),
                self.record.check(&c)?.mode != RecordMode::Off,
            )?,
            xcp: {
                let r = self.record.check(&c)?;
                self.xcp.check(
                    &c.table("xcp"),
                    r.mode != RecordMode::Off,
                    r.options.every_cycles,
                )?
            },
            expectations: expect::check_all(&c, "expect", &self.expect)?,
        })
    }

    /// `[vehicle] fmu`, its model description read and bound (its code loads in the plant).
    fn vehicle_fmu(&self, c: &Checker<'_>) -> Result<Option<skyloop_fmu::Spec>, ParamError> {
        let Some(spec) = &self.vehicle.fmu else {
            return Ok(None);
        };
        let vc = c.table("vehicle");
        if self.sensors.ideal {
            return Err(vc.error("fmu", "sensors.ideal feeds the built-in car's true state to the controller; a plant FMU gives sensor channels"));
        }
        let fmu = skyloop_fmu::Fmu::open(&spec.path).map_err(|e| vc.error("fmu", e.to_string()))?;
        skyloop_fmu::PlantBinding::of(&fmu, spec).map_err(|e| vc.error("fmu", e.to_string()))?;
        Ok(Some(spec.clone()))
    }

    /// An ECU on the bus (`law = "external"`) and its own DBC come together,
    /// over CAN; lockstep needs an ECU that answers a message; its control
    /// period is its command message's.
    fn external_ecu(
        &self,
        c: &Checker<'_>,
        kind: ControllerKind,
        can: &CanSettings,
        realtime: &mut Realtime,
    ) -> Result<(), ParamError> {
        let external = kind == ControllerKind::External;
        let Some(plan) = &can.bus else {
            if external {
                return Err(c.table("can").error("dbc", "law = \"external\" is an ECU on the bus: name its DBC, [can] dbc = \"PATH\", and its node, ecu = \"NODE\""));
            }
            return Ok(());
        };
        if !external {
            return Err(c.table("controller").error("law", format!("[can] dbc names the bus of a device under test, which is the controller: law = \"external\", not \"{}\"", kind.name())));
        }
        if self.run.transport != Transport::Can {
            return Err(c.table("run").error("transport", "law = \"external\" is an ECU on the CAN bus: transport = \"can\" (or --transport can)"));
        }
        if self.run.mode == Mode::Lockstep && plan.answers.is_none() {
            return Err(c.table("can").error("answers", "lockstep needs an ECU that answers a message: name it, answers = \"MESSAGE\"; a time-triggered ECU runs in real time only (mode = \"realtime\"), since nothing tells the bench when it is done with a frame"));
        }
        if let (Mode::Lockstep, Some(a)) = (self.run.mode, plan.answers) {
            // Whether the ECU answers these, or how often, only it knows: a
            // lockstep run that waits for it could not be the same twice.
            for (k, f) in can.faults.iter().enumerate() {
                let unknowable = matches!(
                    f.kind,
                    CanFaultKind::Duplicate | CanFaultKind::OutOfRange(_) | CanFaultKind::Period(_)
                );
                if f.message == can::Message::Bus(a) && unknowable {
                    return Err(c.table("can").table(&format!("fault[{k}]")).error("kind", format!("in lockstep the bench waits for the answer to each {}; whether the ECU answers a duplicated, out-of-range or re-timed one is its own choice, so this fault runs in real time only", plan.messages[a].codec.name)));
                }
            }
        }
        realtime.controller.period_ns = plan.command_period_ns();
        Ok(())
    }

    /// `[[stimulus]]`, each checked, and refused where nothing could feel it:
    /// a plant FMU has its own road and driver, a passive car no MR damper, a
    /// law without the tunable (or a run whose controller takes no
    /// calibration) no tunable stimulus. A tunable's bounds are the XCP
    /// slave's, with the ECU's calibrated `calibrated_current_max_a`.
    fn stimuli(
        &self,
        c: &Checker<'_>,
        mr: &MrParams,
        kind: ControllerKind,
        calibrated_current_max_a: f64,
        duration_s: f64,
        controller_ratio: u64,
    ) -> Result<Stimuli, ParamError> {
        use stimulus::Target;
        let cycles = (duration_s / limits::PLANT_STEP_S).round() as u64;
        let stimuli = stimulus::check_all(
            c,
            &self.stimulus,
            mr.current_max_a,
            calibrated_current_max_a,
            cycles,
        )?;
        for (k, s) in stimuli.list.iter().enumerate() {
            let sc = c.table(&format!("stimulus[{k}]"));
            let outside = matches!(s.target, Target::Steer | Target::Road(_));
            if outside && self.vehicle.fmu.is_some() {
                return Err(sc.error("target", "a plant FMU ([vehicle] fmu) has its own road and driver: drive a sensor or a damper current"));
            }
            if matches!(s.target, Target::Current(_)) && kind == ControllerKind::Passive {
                return Err(sc.error("target", "law = \"passive\" fits passive dampers: a damper current drives nothing; choose an MR law (law = \"constant\", \"skyhook\", ...)"));
            }
            if let Target::Tunable(i) = s.target {
                // The controller takes a tunable at its activations only: a
                // window between them would be recorded but not ridden.
                let r = controller_ratio.max(1);
                let on_activation = |k: u64| k % r == 0 || k >= cycles;
                if !(on_activation(s.start_cycle) && on_activation(s.end_cycle)) {
                    return Err(sc.error("target", format!("a tunable stimulus's window must open and close on a controller activation, every {r} plant cycles here (the realtime controller period): got cycles {} to {}", s.start_cycle, s.end_cycle)));
                }
                if let Some(why) = kind.tunable_refused(self.run.transport, i) {
                    let name = skyloop_controller::tune::TABLE[i].name;
                    return Err(sc.error(
                        "target",
                        format!("`{name}` cannot change in this run: {why}"),
                    ));
                }
            }
        }
        Ok(stimuli)
    }

    fn realtime_checked(&self, c: &Checker<'_>) -> Result<Realtime, ParamError> {
        let rt = self.realtime.check(c, &self.inject)?;
        if rt.controller_trigger == realtime::Trigger::Frame && self.run.transport == Transport::Can
        {
            return Err(c.table("realtime").error("task", "a controller with trigger = \"frame\" is woken by shared-memory events: it needs transport = \"shm\""));
        }
        Ok(rt)
    }

    fn sensors(&self, c: &Checker<'_>) -> Result<SensorParams, ParamError> {
        let mut sensors = match &self.sensors.params {
            Some(p) => SensorParams::load(p)?,
            None => SensorParams::default(),
        };
        if self.sensors.fault.len() > MAX_FAULTS {
            return Err(c.error(
                "fault",
                format!(
                    "at most {MAX_FAULTS} faults, got {}",
                    self.sensors.fault.len()
                ),
            ));
        }
        for (k, f) in self.sensors.fault.iter().enumerate() {
            let fc = c.table(&format!("fault[{k}]"));
            if !sensors.add_fault(SensorFault::check(
                &fc, &f.channel, f.mode, f.start_s, f.end_s,
            )?) {
                return Err(fc.error("channel", format!("too many faults: the sensor file and the schedule together may have {MAX_FAULTS}")));
            }
        }
        Ok(sensors)
    }
}
