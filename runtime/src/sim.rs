//! The closed loop in one process, as fast as possible: plant, sensors and
//! controller stepped in turn with the one-cycle command delay of a real ECU (the
//! command computed from cycle k's sensors is applied in step k+1).

use skyloop_controller::estimator::Estimate;
use skyloop_controller::failsafe::ControllerInput;
use skyloop_controller::{Command, Controller};
use skyloop_plant::damper::Damper;
use skyloop_plant::sensors::Sensors;
use skyloop_plant::vehicle::{IntegrationParams, Plant, State};

use crate::schedule::{ControllerKind, Schedule};

/// What every cycle leaves for the summary and the plots.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time (s).
    pub time_s: Vec<f64>,
    /// Body heave acceleration at the CG (m/s^2).
    pub heave_accel_mps2: Vec<f64>,
    /// Pitch acceleration (rad/s^2).
    pub pitch_accel_radps2: Vec<f64>,
    /// Roll acceleration (rad/s^2).
    pub roll_accel_radps2: Vec<f64>,
    /// Roll angle (rad).
    pub roll_rad: Vec<f64>,
    /// Yaw rate (rad/s).
    pub yaw_rate_radps: Vec<f64>,
    /// Tyre forces (N).
    pub tyre_force_n: Vec<[f64; 4]>,
    /// Suspension deflections (m).
    pub deflection_m: Vec<[f64; 4]>,
    /// Commands applied (A).
    pub current_a: Vec<[f64; 4]>,
    /// Cycles with the fail-safe engaged.
    pub failsafe_cycles: u64,
}

impl Trace {
    /// An empty trace with room for `n` cycles, so that pushing never allocates.
    pub fn with_capacity(n: usize) -> Self {
        Trace {
            time_s: Vec::with_capacity(n),
            heave_accel_mps2: Vec::with_capacity(n),
            pitch_accel_radps2: Vec::with_capacity(n),
            roll_accel_radps2: Vec::with_capacity(n),
            roll_rad: Vec::with_capacity(n),
            yaw_rate_radps: Vec::with_capacity(n),
            tyre_force_n: Vec::with_capacity(n),
            deflection_m: Vec::with_capacity(n),
            current_a: Vec::with_capacity(n),
            failsafe_cycles: 0,
        }
    }

    /// Appends one cycle.
    pub fn push(&mut self, s: &State, current_a: [f64; 4]) {
        self.time_s.push(s.time_s);
        self.heave_accel_mps2.push(s.out.heave_accel_mps2);
        self.pitch_accel_radps2.push(s.out.pitch_accel_radps2);
        self.roll_accel_radps2.push(s.out.roll_accel_radps2);
        self.roll_rad.push(s.roll_rad);
        self.yaw_rate_radps.push(s.yaw_rate_radps);
        self.tyre_force_n.push(s.out.tyre_force_n);
        self.deflection_m.push(s.out.deflection_m);
        self.current_a.push(current_a);
    }
}

/// The plant for a schedule and controller: passive dampers, or four MR dampers.
pub fn plant_for(schedule: &Schedule, kind: ControllerKind) -> Plant {
    match kind {
        ControllerKind::Passive => Plant::passive(schedule.vehicle, IntegrationParams::default()),
        _ => Plant::new(schedule.vehicle, [Damper::Mr(schedule.mr_damper); 4], IntegrationParams::default()),
    }
}

/// The controller for a schedule, or none for the passive car.
pub fn controller_for(schedule: &Schedule, kind: ControllerKind) -> Option<Controller> {
    let mut p = schedule.controller_params;
    p.law = match kind {
        ControllerKind::Passive => return None,
        ControllerKind::Skyhook => skyloop_controller::Law::Skyhook,
        ControllerKind::NnPid => skyloop_controller::Law::NnPid,
    };
    Some(Controller::new(p, &schedule.calibration, schedule.weights))
}

/// The true state as an estimate, for `ideal_sensors`.
pub fn ideal_estimate(plant: &Plant, s: &State) -> Estimate {
    let v = &plant.vehicle;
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
        let body = s.heave_rate_mps + v.corner_y_m(i) * s.roll_rate_radps * s.roll_rad.cos()
            - v.corner_x_m(i) * s.pitch_rate_radps * s.pitch_rad.cos();
        e.body_corner_velocity_mps[i] = body;
        e.wheel_velocity_mps[i] = s.wheel_rate_mps[i];
    }
    e
}

/// Runs a schedule with a controller; `controller` carries over between runs when
/// given (training), otherwise a fresh one is built.
pub fn simulate(schedule: &Schedule, kind: ControllerKind, controller: Option<&mut Controller>) -> Trace {
    let plant = plant_for(schedule, kind);
    let mut own = if controller.is_none() { controller_for(schedule, kind) } else { None };
    let mut ctl: Option<&mut Controller> = match controller {
        Some(c) if kind != ControllerKind::Passive => Some(c),
        Some(_) => None,
        None => own.as_mut(),
    };
    let mut sensors = Sensors::new(schedule.sensors, &schedule.vehicle, schedule.seed);
    let passive_a = schedule.controller_params.failsafe.passive_current_a;
    let mut s = plant.static_equilibrium(passive_a);
    let cycles = schedule.cycles() as usize;
    let mut trace = Trace::with_capacity(cycles);
    let mut cmd = Command { current_cmd_a: [passive_a; 4], ..Command::default() };
    let sc = &schedule.scenario;
    let dt = plant.integration().step_s;
    for k in 0..cycles {
        let input = sc.input(s.time_s, dt, &s, cmd.current_cmd_a);
        plant.step(&mut s, &input);
        trace.push(&s, cmd.current_cmd_a);
        if let Some(c) = ctl.as_deref_mut() {
            cmd = if schedule.ideal_sensors {
                c.step_ideal(&ideal_estimate(&plant, &s))
            } else {
                let frame = sensors.sample(&s, input.steer_angle_rad, input.speed_mps);
                c.step(&ControllerInput { frame, alive_counter: k as u8, fresh: true, link_ok: true })
            };
            if cmd.failsafe.is_some() {
                trace.failsafe_cycles += 1;
            }
        }
    }
    trace
}
