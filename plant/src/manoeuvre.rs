//! Manoeuvres: what the driver does with the steering wheel (straight, sine
//! steer, ISO 7401 step steer, the paper's snaking), and the scenario
//! that turns road, speed and steering into the plant's input each step.

use crate::road::Road;
use crate::vehicle::{Input, State};

/// Largest road-wheel angle the driver model commands (rad).
pub const STEER_LIMIT_RAD: f64 = 0.5;

/// Steering input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Manoeuvre {
    /// Straight ahead, no steering.
    Straight,
    /// Open-loop sine steer `amplitude * sin(2 pi f (t - start))` for `cycles` cycles.
    SineSteer {
        /// Road-wheel angle amplitude (rad).
        amplitude_rad: f64,
        /// Frequency (Hz).
        frequency_hz: f64,
        /// When the steering starts (s).
        start_s: f64,
        /// Number of full cycles.
        cycles: f64,
    },
    /// A step steer (ISO 7401): from straight ahead, a ramp to `amplitude_rad`
    /// over `ramp_s` starting at `start_s`, then held. ISO 7401 asks for the ramp
    /// to take at most 0.15 s; a long ramp makes a steady-state test of it.
    StepSteer {
        /// Road-wheel angle held after the ramp (rad).
        amplitude_rad: f64,
        /// When the ramp starts (s).
        start_s: f64,
        /// Length of the ramp (s).
        ramp_s: f64,
    },
    /// The paper's snaking test: weave through a line of stakes `spacing_m` apart
    /// (30 m in the paper), passing `amplitude_m` to alternate sides of each, with a
    /// pure-pursuit driver that looks `preview_s` ahead.
    Snaking {
        /// Distance between stakes (m).
        spacing_m: f64,
        /// Number of stakes (six in the paper).
        stakes: u32,
        /// Lateral offset of the path at each stake (m).
        amplitude_m: f64,
        /// Distance from the start to the first stake (m).
        first_stake_m: f64,
        /// Driver preview time (s).
        preview_s: f64,
    },
}

impl Manoeuvre {
    /// The paper's snaking test: six stakes 30 m apart. The 1.5 m offset (a lateral
    /// acceleration near 3.2 m/s^2 at 50 km/h) and the 0.5 s preview are assumptions.
    pub fn paper_snaking() -> Self {
        Manoeuvre::Snaking {
            spacing_m: 30.0,
            stakes: 6,
            amplitude_m: 1.5,
            first_stake_m: 45.0,
            preview_s: 0.5,
        }
    }

    /// The lateral position of the snaking path at distance `x_m`, zero elsewhere.
    pub fn path_y_m(&self, x_m: f64) -> f64 {
        match *self {
            Manoeuvre::Snaking {
                spacing_m,
                stakes,
                amplitude_m,
                first_stake_m,
                ..
            } => {
                let start = first_stake_m - 0.5 * spacing_m;
                let s = x_m - start;
                if s <= 0.0 || s >= stakes as f64 * spacing_m {
                    0.0
                } else {
                    amplitude_m * (std::f64::consts::PI * s / spacing_m).sin()
                }
            }
            _ => 0.0,
        }
    }

    /// The road-wheel angle at time `t_s` for a car in state `s` (rad).
    pub fn steer_angle_rad(&self, t_s: f64, s: &State, wheelbase_m: f64, speed_mps: f64) -> f64 {
        match *self {
            Manoeuvre::Straight => 0.0,
            Manoeuvre::SineSteer {
                amplitude_rad,
                frequency_hz,
                start_s,
                cycles,
            } => {
                let tau = t_s - start_s;
                if tau < 0.0 || tau > cycles / frequency_hz {
                    0.0
                } else {
                    amplitude_rad * (2.0 * std::f64::consts::PI * frequency_hz * tau).sin()
                }
            }
            Manoeuvre::StepSteer {
                amplitude_rad,
                start_s,
                ramp_s,
            } => {
                let tau = t_s - start_s;
                if tau < 0.0 {
                    0.0
                } else if tau >= ramp_s {
                    amplitude_rad
                } else {
                    amplitude_rad * tau / ramp_s
                }
            }
            Manoeuvre::Snaking { preview_s, .. } => {
                // Pure pursuit towards the path point one preview distance ahead.
                let look_m = (speed_mps * preview_s).max(2.0);
                let target_x = s.position_x_m + look_m;
                let target_y = self.path_y_m(target_x);
                let (dx, dy) = (target_x - s.position_x_m, target_y - s.position_y_m);
                let (sin_y, cos_y) = s.yaw_rad.sin_cos();
                let local_x = cos_y * dx + sin_y * dy;
                let local_y = -sin_y * dx + cos_y * dy;
                let dist2 = local_x * local_x + local_y * local_y;
                let curvature = 2.0 * local_y / dist2;
                (wheelbase_m * curvature)
                    .atan()
                    .clamp(-STEER_LIMIT_RAD, STEER_LIMIT_RAD)
            }
        }
    }
}

/// A road, a constant speed and a manoeuvre: everything outside the car.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The road.
    pub road: Road,
    /// Forward speed (m/s).
    pub speed_mps: f64,
    /// The steering.
    pub manoeuvre: Manoeuvre,
}

impl Scenario {
    /// The plant's input for the step from `t_s` to `t_s + step_s`, with the car in `s`.
    /// The front axle is at the road's origin at `t = 0`.
    pub fn input(&self, t_s: f64, step_s: f64, s: &State, current_cmd_a: [f64; 4]) -> Input {
        let now = self.road.heights_m(self.speed_mps * t_s);
        let next = self.road.heights_m(self.speed_mps * (t_s + step_s));
        let mut rate = [0.0; 4];
        for i in 0..4 {
            rate[i] = (next[i] - now[i]) / step_s;
        }
        Input {
            current_cmd_a,
            road_height_m: now,
            road_rate_mps: rate,
            steer_angle_rad: self.manoeuvre.steer_angle_rad(
                t_s,
                s,
                self.road.wheelbase_m,
                self.speed_mps,
            ),
            speed_mps: self.speed_mps,
        }
    }
}
