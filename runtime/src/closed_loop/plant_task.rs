//! The plant task: the vehicle on its road with its sensors, one 1 ms step at
//! a time. The vehicle is the built-in car, or a plant FMU (`[vehicle] fmu`)
//! whose outputs fill the same state (signals it lacks stay 0, and the ride
//! figures made from them are NaN: absent from the summary).

use skyloop_controller::estimator::{Estimate, ROUGHNESS_WINDOW_S};
use skyloop_core::channel::{SensorFrame, CHANNELS};
use skyloop_fmu::{FmuError, FmuPlant, SIGNAL_COUNT};
use skyloop_plant::damper::Damper;
use skyloop_plant::manoeuvre::Scenario;
use skyloop_plant::sensors::Sensors;
use skyloop_plant::vehicle::{IntegrationParams, Plant, State};

use super::Trace;
use crate::ride::{Ride, RideMeter, RideSample};
use skyloop_schedule::{ControllerKind, Schedule, Stimuli};

/// The vehicle model. One per run, made before the loop: the size of the larger is no cost.
#[allow(clippy::large_enum_variant)]
enum Body {
    /// The built-in car on the schedule's road and manoeuvre.
    Builtin { plant: Plant, scenario: Scenario },
    /// A plant FMU, with its own road.
    Fmu(Box<FmuPlant>),
}

/// The plant task of a run.
pub struct PlantTask {
    body: Body,
    /// The first error a plant FMU returned: the run stops on it.
    fault: Option<FmuError>,
    sensors: Sensors,
    state: State,
    trace: Option<Trace>,
    meter: RideMeter,
    dt_s: f64,
    passive_current_a: f64,
    /// The running mean square of the compression rates behind the true
    /// state's road roughness (m^2/s^2), windowed as the estimator's is.
    rough_ms2: f64,
    /// The manoeuvre's steering angle and speed of the last step (rad, m/s).
    steer_speed: (f64, f64),
    /// The schedule's `[[stimulus]]` entries, a pure function of the cycle.
    stimuli: Stimuli,
    /// Steps taken: the loop's cycle number, since a plant steps once every cycle.
    cycle: u64,
    /// The damper currents the last step applied, after any current stimulus (A).
    applied_a: [f64; 4],
    /// The road offsets the stimuli put under the wheels in the last step (m).
    road_offset_m: [f64; 4],
}

/// What a finished plant task leaves.
pub struct PlantOutcome {
    /// Every cycle's figures, when the task was asked to keep them.
    pub trace: Option<Trace>,
    /// The ride figures of the run.
    pub ride: Ride,
}

/// What a plant task keeps of each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Every cycle's signals, for plots: memory grows with the run.
    Trace,
    /// Only the ride figures, summarised on the fly, as a node's long run needs.
    Figures,
}

impl PlantTask {
    /// The plant for a schedule: the passive car, or four MR dampers under a
    /// controller, settled at static equilibrium under the passive current,
    /// keeping what `keep` says.
    /// A plant FMU's code is loaded and initialised here, and may fail.
    pub fn new(schedule: &Schedule, kind: ControllerKind, keep: Keep) -> Result<Self, FmuError> {
        let passive_current_a = schedule.controller_params.failsafe.passive_current_a;
        let dt_s = IntegrationParams::default().step_s;
        let (body, state) = match &schedule.vehicle_fmu {
            Some(spec) => {
                let fmu = FmuPlant::open(spec, dt_s)?;
                let mut state = State::default();
                fill(&mut state, fmu.values(), 0.0);
                (Body::Fmu(Box::new(fmu)), state)
            }
            None => {
                let plant = match kind {
                    ControllerKind::Passive => {
                        Plant::passive(schedule.vehicle, IntegrationParams::default())
                    }
                    _ => Plant::new(
                        schedule.vehicle,
                        [Damper::Mr(schedule.mr_damper); 4],
                        IntegrationParams::default(),
                    ),
                };
                let state = plant.static_equilibrium(passive_current_a);
                (
                    Body::Builtin {
                        plant,
                        scenario: schedule.scenario.clone(),
                    },
                    state,
                )
            }
        };
        Ok(PlantTask {
            body,
            fault: None,
            state,
            dt_s,
            sensors: Sensors::new(schedule.sensors, &schedule.vehicle, schedule.seed),
            trace: (keep == Keep::Trace).then(|| Trace::with_capacity(schedule.cycles() as usize)),
            meter: RideMeter::new(dt_s),
            steer_speed: (0.0, schedule.scenario.speed_mps),
            passive_current_a,
            stimuli: schedule.stimuli.clone(),
            cycle: 0,
            applied_a: [passive_current_a; 4],
            road_offset_m: [0.0; 4],
            rough_ms2: 0.0,
        })
    }

    /// Why a plant FMU can step no more: the run stops.
    #[inline]
    pub fn fault(&self) -> Option<&FmuError> {
        self.fault.as_ref()
    }

    /// The fail-safe passive current (A).
    pub fn passive_current_a(&self) -> f64 {
        self.passive_current_a
    }

    /// One step under damper commands `current_a`; returns the sensor frame
    /// sampled after it. The schedule's stimuli drive this cycle's steering,
    /// road offsets and damper currents before the step, and its sensor
    /// channels after it.
    #[inline]
    pub fn step(&mut self, current_a: [f64; 4]) -> SensorFrame {
        let (k, stimuli) = (self.cycle, &self.stimuli);
        self.cycle += 1;
        let current_a = if stimuli.is_empty() {
            current_a
        } else {
            stimuli.current_a(k, current_a)
        };
        self.applied_a = current_a;
        let mut frame = match &mut self.body {
            Body::Builtin { plant, scenario } => {
                let mut input =
                    scenario.input(self.state.time_s, self.dt_s, &self.state, current_a);
                if !stimuli.is_empty() {
                    input.steer_angle_rad = stimuli.steer_rad(k, input.steer_angle_rad);
                    let (now, next) = (stimuli.road_offset_m(k), stimuli.road_offset_m(k + 1));
                    self.road_offset_m = now;
                    for i in 0..4 {
                        input.road_height_m[i] += now[i];
                        input.road_rate_mps[i] += (next[i] - now[i]) / self.dt_s;
                    }
                }
                plant.step(&mut self.state, &input);
                self.steer_speed = (input.steer_angle_rad, input.speed_mps);
                self.sensors
                    .sample(&self.state, input.steer_angle_rad, input.speed_mps)
            }
            Body::Fmu(fmu) => {
                if self.fault.is_none() {
                    if let Err(e) = fmu.step(current_a) {
                        self.fault = Some(e);
                    }
                }
                fill(&mut self.state, fmu.values(), fmu.time_s());
                let v = fmu.values();
                let mut truth = [0.0; CHANNELS];
                truth.copy_from_slice(&v[..CHANNELS]);
                self.sensors.sample_truth(
                    self.state.time_s,
                    &truth,
                    (fmu.present() & ((1 << CHANNELS) - 1)) as u32,
                )
            }
        };
        if !stimuli.is_empty() {
            stimuli.sensors(k, &mut frame);
        }
        self.meter.push(&RideSample::of(&self.state));
        let rates = &self.state.out.deflection_rate_mps;
        let square = rates.iter().map(|r| r * r).sum::<f64>() / 4.0;
        if square.is_finite() {
            self.rough_ms2 += self.dt_s / ROUGHNESS_WINDOW_S * (square - self.rough_ms2);
        }
        if let Some(t) = &mut self.trace {
            t.push(&self.state, current_a);
        }
        frame
    }

    /// Whether the state after the last step is finite (a non-finite one ends the run).
    #[inline]
    pub fn is_finite(&self) -> bool {
        if let Body::Fmu(fmu) = &self.body {
            return fmu.values().iter().all(|v| v.is_finite());
        }
        let s = &self.state;
        s.heave_m.is_finite()
            && s.pitch_rad.is_finite()
            && s.roll_rad.is_finite()
            && s.out.heave_accel_mps2.is_finite()
            && s.wheel_m.iter().all(|w| w.is_finite())
    }

    /// A digest of the state after the last step (every integrated quantity),
    /// for telling the first cycle where a replay leaves its run.
    #[inline]
    pub fn state_hash(&self) -> u64 {
        if let Body::Fmu(fmu) = &self.body {
            return crate::decisions::hash_f64(fmu.values());
        }
        let s = &self.state;
        let d = &s.dampers;
        let w = &s.wheel_m;
        let v = &s.wheel_rate_mps;
        let slip = &s.tyre_slip_rad;
        crate::decisions::hash_f64(&[
            s.heave_m,
            s.heave_rate_mps,
            s.pitch_rad,
            s.pitch_rate_radps,
            s.roll_rad,
            s.roll_rate_radps,
            s.lateral_velocity_mps,
            s.yaw_rate_radps,
            s.yaw_rad,
            s.position_x_m,
            s.position_y_m,
            w[0],
            w[1],
            w[2],
            w[3],
            v[0],
            v[1],
            v[2],
            v[3],
            slip[0],
            slip[1],
            slip[2],
            slip[3],
            d[0].y_m,
            d[1].y_m,
            d[2].y_m,
            d[3].y_m,
            d[0].z_m,
            d[1].z_m,
            d[2].z_m,
            d[3].z_m,
            d[0].current_eff_a,
            d[1].current_eff_a,
            d[2].current_eff_a,
            d[3].current_eff_a,
        ])
    }

    /// The state after the last step, named for a person: the first non-finite field.
    pub fn non_finite_field(&self) -> Option<(&'static str, f64)> {
        if let Body::Fmu(fmu) = &self.body {
            return fmu
                .values()
                .iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite())
                .map(|(i, v)| (skyloop_fmu::SIGNALS[i].0, *v));
        }
        let s = &self.state;
        let fields = [
            ("heave_m", s.heave_m),
            ("pitch_rad", s.pitch_rad),
            ("roll_rad", s.roll_rad),
            ("heave_accel_mps2", s.out.heave_accel_mps2),
        ];
        fields
            .into_iter()
            .chain(s.wheel_m.iter().map(|w| ("wheel_m", *w)))
            .find(|(_, v)| !v.is_finite())
    }

    /// The true value of every sensor channel after the last step, before
    /// sensor errors (what an exported car gives).
    pub fn truth(&self) -> [f64; CHANNELS] {
        if let Body::Fmu(fmu) = &self.body {
            let mut truth = [0.0; CHANNELS];
            truth.copy_from_slice(&fmu.values()[..CHANNELS]);
            return truth;
        }
        self.sensors
            .truth(&self.state, self.steer_speed.0, self.steer_speed.1)
    }

    /// Every plant signal (`skyloop_fmu::SIGNALS`) after the last step: the
    /// sensor channels' true values, then the ride and state signals (what a
    /// device under test's bus can carry). A signal a plant FMU does not
    /// give is NaN: a bus refuses to send it, never sends a made-up 0.
    #[inline]
    pub fn signals(&self) -> [f64; SIGNAL_COUNT] {
        if let Body::Fmu(fmu) = &self.body {
            let mut v = [0.0; SIGNAL_COUNT];
            v.copy_from_slice(fmu.values());
            for (i, x) in v.iter_mut().enumerate() {
                if fmu.present() & (1 << i) == 0 {
                    *x = f64::NAN;
                }
            }
            return v;
        }
        let mut v = [0.0; SIGNAL_COUNT];
        v[..CHANNELS].copy_from_slice(&self.truth());
        let s = &self.state;
        let o = &s.out;
        v[14..17].copy_from_slice(&[s.heave_m, s.heave_rate_mps, o.heave_accel_mps2]);
        v[17..21].copy_from_slice(&[
            s.pitch_rad,
            o.pitch_accel_radps2,
            s.roll_rad,
            o.roll_accel_radps2,
        ]);
        v[21..25].copy_from_slice(&o.tyre_force_n);
        v[25..29].copy_from_slice(&o.damper_force_n);
        v[29..33].copy_from_slice(&s.wheel_m);
        v[33..37].copy_from_slice(&o.current_eff_a);
        v
    }

    /// The damper currents the last step applied (A): the commanded ones, or
    /// a current stimulus's.
    #[inline]
    pub fn applied_a(&self) -> [f64; 4] {
        self.applied_a
    }

    /// What the stimuli drove in the last step, for `/stimulus` (its cycle and
    /// time left for the record to stamp).
    #[inline]
    pub fn stimulus(&self) -> skyloop_io::record::StimulusMsg {
        let k = self.cycle.saturating_sub(1);
        let mut active = 0u64;
        let mut tunable = [None; skyloop_io::messages::MAX_TUNABLES];
        for (i, s) in self.stimuli.list.iter().enumerate() {
            if let Some(v) = s.at(k) {
                active |= 1 << i;
                if let skyloop_schedule::stimulus::Target::Tunable(t) = s.target {
                    // Asked for frame k, the one this step sent; the controller
                    // takes it at its activation on that frame.
                    tunable[t] = Some(v);
                }
            }
        }
        skyloop_io::record::StimulusMsg {
            active,
            tunable,
            steer_angle_rad: self.steer_speed.0,
            road_offset_m: self.road_offset_m,
            current_a: self.applied_a,
            ..Default::default()
        }
    }

    /// The plant step (s).
    pub fn step_s(&self) -> f64 {
        self.dt_s
    }

    /// The state after the last step.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The true state as the controller's estimate, for `sensors.ideal`.
    /// (`sensors.ideal` is refused with a plant FMU: it has no vehicle here.)
    pub fn ideal_estimate(&self) -> Estimate {
        let Body::Builtin { plant, .. } = &self.body else {
            return Estimate::default();
        };
        let (v, s) = (&plant.vehicle, &self.state);
        let mut e = Estimate {
            heave_accel_mps2: s.out.heave_accel_mps2,
            heave_rate_mps: s.heave_rate_mps,
            roll_rad: s.roll_rad,
            roll_rate_radps: s.roll_rate_radps,
            pitch_rate_radps: s.pitch_rate_radps,
            deflection_m: s.out.deflection_m,
            deflection_rate_mps: s.out.deflection_rate_mps,
            speed_mps: self.steer_speed.1,
            lateral_accel_mps2: s.out.lateral_accel_mps2,
            // The true compression rates through the estimator's window.
            roughness_mps: self.rough_ms2.sqrt(),
            ..Estimate::default()
        };
        for i in 0..4 {
            e.body_corner_velocity_mps[i] = s.heave_rate_mps
                + v.corner_y_m(i) * s.roll_rate_radps * s.roll_rad.cos()
                - v.corner_x_m(i) * s.pitch_rate_radps * s.pitch_rad.cos();
            e.wheel_velocity_mps[i] = s.wheel_rate_mps[i];
        }
        e
    }

    /// Ends the task: its trace and ride figures.
    pub fn finish(self) -> PlantOutcome {
        let mut ride = self.meter.ride();
        if let Body::Fmu(fmu) = &self.body {
            absent(&mut ride, fmu.present());
        }
        PlantOutcome {
            ride,
            trace: self.trace,
        }
    }
}

/// The state a plant FMU's signals give (in `skyloop_fmu::SIGNALS` order;
/// those it lacks are 0), at `time_s`.
fn fill(s: &mut State, v: &[f64; SIGNAL_COUNT], time_s: f64) {
    s.time_s = time_s;
    let o = &mut s.out;
    let corners = |at: usize| [v[at], v[at + 1], v[at + 2], v[at + 3]];
    (s.roll_rate_radps, s.pitch_rate_radps, s.yaw_rate_radps) = (v[4], v[5], v[6]);
    o.deflection_m = corners(7);
    o.lateral_accel_mps2 = v[11];
    (s.heave_m, s.heave_rate_mps, o.heave_accel_mps2) = (v[14], v[15], v[16]);
    (
        s.pitch_rad,
        o.pitch_accel_radps2,
        s.roll_rad,
        o.roll_accel_radps2,
    ) = (v[17], v[18], v[19], v[20]);
    o.tyre_force_n = corners(21);
    o.damper_force_n = corners(25);
    s.wheel_m = corners(29);
    o.current_eff_a = corners(33);
}

/// The ride figures a plant FMU cannot give (it lacks a signal they are
/// made of) made NaN: absent from the summary, never a zero that passes.
fn absent(ride: &mut Ride, present: u64) {
    let has = |names: &[&str]| {
        names
            .iter()
            .all(|n| skyloop_fmu::signal(n).is_some_and(|i| present & (1 << i) != 0))
    };
    const TYRES: [&str; 4] = [
        "tyre_force_fl_n",
        "tyre_force_fr_n",
        "tyre_force_rl_n",
        "tyre_force_rr_n",
    ];
    const DEFLECTIONS: [&str; 4] = [
        "deflection_fl_m",
        "deflection_fr_m",
        "deflection_rl_m",
        "deflection_rr_m",
    ];
    let figures: [(&mut f64, &[&str]); 8] = [
        (&mut ride.body_accel_wk_rms_mps2, &["heave_accel_mps2"]),
        (&mut ride.body_accel_rms_mps2, &["heave_accel_mps2"]),
        (&mut ride.pitch_accel_rms_radps2, &["pitch_accel_radps2"]),
        (&mut ride.roll_accel_rms_radps2, &["roll_accel_radps2"]),
        (&mut ride.roll_angle_peak_rad, &["roll_rad"]),
        (&mut ride.yaw_rate_peak_radps, &["yaw_rate_radps"]),
        (&mut ride.tire_load_rms_n, &TYRES),
        (&mut ride.suspension_travel_max_m, &DEFLECTIONS),
    ];
    for (figure, names) in figures {
        if !has(names) {
            *figure = f64::NAN;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyloop_fmu::signal;

    #[test]
    fn every_plant_signal_is_the_state_field_of_its_name() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../schedules/ride_grade_b_80kmh.toml");
        let s = Schedule::resolve(&path, &["duration_s=0.5".parse().unwrap()], None)
            .unwrap()
            .schedule;
        let mut task = PlantTask::new(&s, ControllerKind::Passive, Keep::Figures).unwrap();
        for _ in 0..300 {
            task.step([0.5, 1.0, 1.5, 2.0]);
        }
        let v = task.signals();
        let (st, o) = (task.state(), &task.state().out);
        let at = |name: &str| v[signal(name).unwrap()];
        assert_eq!(v[..CHANNELS], task.truth());
        assert_eq!(at("heave_m"), st.heave_m);
        assert_eq!(at("heave_rate_mps"), st.heave_rate_mps);
        assert_eq!(at("heave_accel_mps2"), o.heave_accel_mps2);
        assert_eq!(at("pitch_rad"), st.pitch_rad);
        assert_eq!(at("pitch_accel_radps2"), o.pitch_accel_radps2);
        assert_eq!(at("roll_rad"), st.roll_rad);
        assert_eq!(at("roll_accel_radps2"), o.roll_accel_radps2);
        for (c, corner) in ["fl", "fr", "rl", "rr"].iter().enumerate() {
            assert_eq!(at(&format!("tyre_force_{corner}_n")), o.tyre_force_n[c]);
            assert_eq!(at(&format!("damper_force_{corner}_n")), o.damper_force_n[c]);
            assert_eq!(at(&format!("wheel_{corner}_m")), st.wheel_m[c]);
            assert_eq!(at(&format!("current_eff_{corner}_a")), o.current_eff_a[c]);
        }
        // A plant FMU's values read back into the same state.
        let mut back = *st;
        back.heave_m = f64::NAN;
        fill(&mut back, &v, st.time_s);
        assert_eq!(back.heave_m, st.heave_m);
        assert_eq!(back.out.tyre_force_n, o.tyre_force_n);
    }
}
