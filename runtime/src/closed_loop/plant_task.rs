//! The plant task: the vehicle on its road with its sensors, one 1 ms step at a time.

use skyloop_controller::estimator::Estimate;
use skyloop_core::channel::SensorFrame;
use skyloop_plant::damper::Damper;
use skyloop_plant::manoeuvre::Scenario;
use skyloop_plant::sensors::Sensors;
use skyloop_plant::vehicle::{IntegrationParams, Plant, State};

use super::Trace;
use crate::ride::{Ride, RideMeter, RideSample};
use crate::schedule::{ControllerKind, Schedule};

/// The plant task of a run.
pub struct PlantTask {
    plant: Plant,
    sensors: Sensors,
    scenario: Scenario,
    state: State,
    trace: Option<Trace>,
    meter: RideMeter,
    dt_s: f64,
    passive_current_a: f64,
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
    pub fn new(schedule: &Schedule, kind: ControllerKind, keep: Keep) -> Self {
        let plant = match kind {
            ControllerKind::Passive => Plant::passive(schedule.vehicle, IntegrationParams::default()),
            _ => Plant::new(schedule.vehicle, [Damper::Mr(schedule.mr_damper); 4], IntegrationParams::default()),
        };
        let passive_current_a = schedule.controller_params.failsafe.passive_current_a;
        PlantTask {
            state: plant.static_equilibrium(passive_current_a),
            dt_s: plant.integration().step_s,
            sensors: Sensors::new(schedule.sensors, &schedule.vehicle, schedule.seed),
            scenario: schedule.scenario.clone(),
            trace: (keep == Keep::Trace).then(|| Trace::with_capacity(schedule.cycles() as usize)),
            meter: RideMeter::new(plant.integration().step_s),
            plant,
            passive_current_a,
        }
    }

    /// The fail-safe passive current (A).
    pub fn passive_current_a(&self) -> f64 {
        self.passive_current_a
    }

    /// One step under damper commands `current_a`; returns the sensor frame sampled after it.
    #[inline]
    pub fn step(&mut self, current_a: [f64; 4]) -> SensorFrame {
        let input = self.scenario.input(self.state.time_s, self.dt_s, &self.state, current_a);
        self.plant.step(&mut self.state, &input);
        self.meter.push(&RideSample::of(&self.state));
        if let Some(t) = &mut self.trace {
            t.push(&self.state, current_a);
        }
        self.sensors.sample(&self.state, input.steer_angle_rad, input.speed_mps)
    }

    /// Whether the state after the last step is finite (a non-finite one ends the run).
    #[inline]
    pub fn is_finite(&self) -> bool {
        let s = &self.state;
        s.heave_m.is_finite() && s.pitch_rad.is_finite() && s.roll_rad.is_finite() && s.out.heave_accel_mps2.is_finite() && s.wheel_m.iter().all(|w| w.is_finite())
    }

    /// A digest of the state after the last step (every integrated quantity),
    /// for telling the first cycle where a replay leaves its run.
    #[inline]
    pub fn state_hash(&self) -> u64 {
        let s = &self.state;
        let d = &s.dampers;
        let w = &s.wheel_m;
        let v = &s.wheel_rate_mps;
        let slip = &s.tyre_slip_rad;
        crate::decisions::hash_f64(&[
            s.heave_m, s.heave_rate_mps, s.pitch_rad, s.pitch_rate_radps, s.roll_rad, s.roll_rate_radps,
            s.lateral_velocity_mps, s.yaw_rate_radps, s.yaw_rad, s.position_x_m, s.position_y_m,
            w[0], w[1], w[2], w[3], v[0], v[1], v[2], v[3], slip[0], slip[1], slip[2], slip[3],
            d[0].y_m, d[1].y_m, d[2].y_m, d[3].y_m, d[0].z_m, d[1].z_m, d[2].z_m, d[3].z_m,
            d[0].current_eff_a, d[1].current_eff_a, d[2].current_eff_a, d[3].current_eff_a,
        ])
    }

    /// The state after the last step, named for a person: the first non-finite field.
    pub fn non_finite_field(&self) -> Option<(&'static str, f64)> {
        let s = &self.state;
        let fields = [("heave_m", s.heave_m), ("pitch_rad", s.pitch_rad), ("roll_rad", s.roll_rad), ("heave_accel_mps2", s.out.heave_accel_mps2)];
        fields.into_iter().chain(s.wheel_m.iter().map(|w| ("wheel_m", *w))).find(|(_, v)| !v.is_finite())
    }

    /// The state after the last step.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The true state as the controller's estimate, for `sensors.ideal`.
    pub fn ideal_estimate(&self) -> Estimate {
        let (v, s) = (&self.plant.vehicle, &self.state);
        let mut e = Estimate {
            heave_accel_mps2: s.out.heave_accel_mps2,
            heave_rate_mps: s.heave_rate_mps,
            roll_rad: s.roll_rad,
            roll_rate_radps: s.roll_rate_radps,
            pitch_rate_radps: s.pitch_rate_radps,
            deflection_m: s.out.deflection_m,
            deflection_rate_mps: s.out.deflection_rate_mps,
            ..Estimate::default()
        };
        for i in 0..4 {
            e.body_corner_velocity_mps[i] = s.heave_rate_mps + v.corner_y_m(i) * s.roll_rate_radps * s.roll_rad.cos()
                - v.corner_x_m(i) * s.pitch_rate_radps * s.pitch_rad.cos();
            e.wheel_velocity_mps[i] = s.wheel_rate_mps[i];
        }
        e
    }

    /// Ends the task: its trace and ride figures.
    pub fn finish(self) -> PlantOutcome {
        PlantOutcome { ride: self.meter.ride(), trace: self.trace }
    }
}
