//! The full-car plant: heave, pitch, roll, four wheel hops, and a two-track
//! lateral and yaw model on four load-sensitive tyres, coupled to roll.
//!
//! # Coordinates (ISO 8855: x forward, y left, z up)
//!
//! Every vertical coordinate is measured from the unloaded state, in which the
//! springs and tyres are at their free length on a flat road; gravity then settles
//! the car. Pitch is positive nose down, roll positive left side up. Body corner `i`,
//! at `(x_i, y_i)` from the CG, stands at `z_ci = z + y_i sin(roll) - x_i sin(pitch)`
//! (the paper's Eq. 6 with its sines kept), and forces act on the body through the
//! Jacobian of that map, so that the model is conservative without dampers.
//!
//! Suspension compression is `c_i = z_ui - z_ci`. The corner force on the body,
//! upward, is spring `k c`, bump or rebound stop, anti-roll bar
//! `k_arb (c_left - c_right)` and damper. A tyre pushes, never pulls:
//! `max(0, k_t d + c_t dd/dt)` while its deflection `d = q - z_u` is positive.
//!
//! # Lateral and yaw
//!
//! The forward speed `u` is the input's; lateral velocity `v_y` and yaw rate `r`
//! are states, with `m (dv_y/dt + u r) = sum F_y` and `I_z dr/dt = M_z`.
//!
//! - **Two-track** (the default): each wheel's slip angle comes from its own
//!   velocity, `a_i = delta_i - atan((v_y + x_i r) / (u - y_i r))`, lags through
//!   the tyre's relaxation length `sigma` (`da'/dt = (v_x / sigma) (a - a')`, so
//!   the force builds over distance rolled), and gives a force from the Magic
//!   Formula of [`crate::tyre`] at the wheel's own vertical tyre load of this
//!   substep. Lateral load transfer through springs, bars and dampers therefore
//!   changes what each axle can hold, and a lifted wheel holds nothing.
//! - **Single-track**: the linear bicycle model, each axle's cornering stiffness
//!   at its static load, without relaxation; the closed forms' model.
//!
//! Both roll the body through `m_s a_y h` (CG height `h` above the roll axis,
//! `a_y = sum F_y / m`) plus the gravity moment `m_s g h sin(roll)`; that is the
//! lateral force reaching the body at the roll centre. The rest of the axle's
//! moment, `F_y,axle h_rc`, reaches the wheels through the links (geometric load
//! transfer): each axle's outer wheel is pressed down and its inner wheel lifted
//! by `F_y,axle h_rc / track`. The jacking force (a net heave when the left and
//! right forces differ) is left out. Below 1 m/s the lateral model is frozen:
//! slip angles are undefined at standstill.
//!
//! # Integration
//!
//! A fixed outer step (1 ms in the loop) is split into substeps (default 10, so
//! 100 us). Each substep advances the dampers' internal states (see
//! [`crate::damper`]), then the mechanics by semi-implicit (symplectic) Euler,
//! which keeps the energy of the undamped car bounded. The step allocates nothing
//! and is deterministic.

use crate::damper::{Damper, MrState, MrStepper};
use crate::vehicle_params::{LateralModel, VehicleParams, GRAVITY_MPS2};

/// Speed below which the lateral model is frozen (m/s).
pub const LATERAL_MIN_SPEED_MPS: f64 = 1.0;

/// How the outer step is divided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegrationParams {
    /// Outer step (s); 1 ms in the real-time loop.
    pub step_s: f64,
    /// Substeps per outer step.
    pub substeps: u32,
}

impl Default for IntegrationParams {
    fn default() -> Self {
        IntegrationParams {
            step_s: 1e-3,
            substeps: 10,
        }
    }
}

/// What drives the plant over one outer step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Input {
    /// Damper current commands (A), corners fl, fr, rl, rr; ignored by passive dampers.
    pub current_cmd_a: [f64; 4],
    /// Road height under each tyre at the start of the step (m).
    pub road_height_m: [f64; 4],
    /// Rate of the road height under each tyre over the step (m/s).
    pub road_rate_mps: [f64; 4],
    /// Road-wheel steering angle of the front axle (rad), left positive.
    pub steer_angle_rad: f64,
    /// Forward speed (m/s).
    pub speed_mps: f64,
}

/// Quantities derived during the last step, for sensors and recording.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outputs {
    /// Body heave acceleration at the CG (m/s^2).
    pub heave_accel_mps2: f64,
    /// Body pitch acceleration (rad/s^2).
    pub pitch_accel_radps2: f64,
    /// Body roll acceleration (rad/s^2).
    pub roll_accel_radps2: f64,
    /// Wheel vertical accelerations (m/s^2).
    pub wheel_accel_mps2: [f64; 4],
    /// Lateral acceleration of the CG (m/s^2).
    pub lateral_accel_mps2: f64,
    /// Suspension compression from the static position (m).
    pub deflection_m: [f64; 4],
    /// Suspension compression rate (m/s).
    pub deflection_rate_mps: [f64; 4],
    /// Damper forces, positive resisting compression (N).
    pub damper_force_n: [f64; 4],
    /// Vertical tyre forces (N); zero when a tyre is off the ground.
    pub tyre_force_n: [f64; 4],
    /// Lateral tyre forces in each wheel's frame, all tyres of the corner (N, left positive).
    pub lateral_force_n: [f64; 4],
    /// Effective damper currents (A); zero for passive dampers.
    pub current_eff_a: [f64; 4],
}

/// The plant's full state. Vertical positions are from the unloaded state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct State {
    /// Time since the start (s).
    pub time_s: f64,
    /// Body CG vertical displacement (m).
    pub heave_m: f64,
    /// Body CG vertical velocity (m/s).
    pub heave_rate_mps: f64,
    /// Pitch angle, nose down positive (rad).
    pub pitch_rad: f64,
    /// Pitch rate (rad/s).
    pub pitch_rate_radps: f64,
    /// Roll angle, left side up positive (rad).
    pub roll_rad: f64,
    /// Roll rate (rad/s).
    pub roll_rate_radps: f64,
    /// Wheel vertical displacements (m).
    pub wheel_m: [f64; 4],
    /// Wheel vertical velocities (m/s).
    pub wheel_rate_mps: [f64; 4],
    /// Lateral velocity of the CG in the vehicle frame (m/s).
    pub lateral_velocity_mps: f64,
    /// Yaw rate, left turn positive (rad/s).
    pub yaw_rate_radps: f64,
    /// Heading (rad).
    pub yaw_rad: f64,
    /// Position on the ground plane (m).
    pub position_x_m: f64,
    /// Position on the ground plane, left positive (m).
    pub position_y_m: f64,
    /// Each corner's lagged (deflection) slip angle, which sets its lateral force (rad).
    pub tyre_slip_rad: [f64; 4],
    /// Internal states of MR dampers (unused for passive ones).
    pub dampers: [MrState; 4],
    /// What the last step derived.
    pub out: Outputs,
}

/// Mechanical energy of the body and wheels (J), for energy-balance checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// Kinetic energy of the vertical motions and of the lateral and yaw motion.
    pub kinetic_j: f64,
    /// Gravity, springs, stops, anti-roll bars and tyres.
    pub potential_j: f64,
}

impl Energy {
    /// Kinetic plus potential.
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.potential_j
    }
}

/// The plant: checked parameters, dampers and step constants.
#[derive(Debug, Clone, Copy)]
pub struct Plant {
    /// The vehicle.
    pub vehicle: VehicleParams,
    /// The damper at each corner.
    pub dampers: [Damper; 4],
    integration: IntegrationParams,
    substep_s: f64,
    steppers: [Option<MrStepper>; 4],
    corner_x_m: [f64; 4],
    corner_y_m: [f64; 4],
    static_compression_m: [f64; 4],
    /// Roll-centre height over track, signed by side (+ left): the upward link
    /// force on each wheel per newton of its axle's lateral force.
    link_transfer: [f64; 4],
    /// Single-track axle cornering stiffnesses, front and rear (N/rad).
    axle_stiffness_n_per_rad: [f64; 2],
}

/// What the lateral model gives one substep.
struct LateralForces {
    /// Sum of lateral forces in the vehicle frame (N).
    sum_n: f64,
    /// Yaw moment about the CG (N m).
    yaw_moment_nm: f64,
    /// Each wheel's force in its own frame (N).
    wheel_n: [f64; 4],
    /// Each axle's lateral force in the vehicle frame, per corner (N).
    axle_n: [f64; 4],
}

impl LateralForces {
    /// No lateral force: below the lateral model's speed.
    const NONE: LateralForces = LateralForces {
        sum_n: 0.0,
        yaw_moment_nm: 0.0,
        wheel_n: [0.0; 4],
        axle_n: [0.0; 4],
    };
}

struct CornerKinematics {
    compression_m: [f64; 4],
    compression_rate_mps: [f64; 4],
}

impl Plant {
    /// A plant with the given dampers.
    pub fn new(
        vehicle: VehicleParams,
        dampers: [Damper; 4],
        integration: IntegrationParams,
    ) -> Self {
        let substep_s = integration.step_s / integration.substeps.max(1) as f64;
        let steppers = dampers.map(|d| match d {
            Damper::Mr(p) => Some(MrStepper::new(&p, substep_s)),
            Damper::Passive(_) => None,
        });
        Plant {
            vehicle,
            dampers,
            integration,
            substep_s,
            steppers,
            corner_x_m: [0, 1, 2, 3].map(|i| vehicle.corner_x_m(i)),
            corner_y_m: [0, 1, 2, 3].map(|i| vehicle.corner_y_m(i)),
            static_compression_m: [0, 1, 2, 3].map(|i| vehicle.static_compression_m(i)),
            link_transfer: [0, 1, 2, 3].map(|i| {
                vehicle.roll_axis_height_m / vehicle.axle(i).track_m
                    * vehicle.corner_y_m(i).signum()
            }),
            axle_stiffness_n_per_rad: [0, 2]
                .map(|i| vehicle.static_axle_cornering_stiffness_n_per_rad(i)),
        }
    }

    /// A plant with the vehicle's own passive dampers.
    pub fn passive(vehicle: VehicleParams, integration: IntegrationParams) -> Self {
        let d = [0, 1, 2, 3].map(|i| Damper::Passive(vehicle.axle(i).passive_damper));
        Plant::new(vehicle, d, integration)
    }

    /// The integration settings.
    pub fn integration(&self) -> IntegrationParams {
        self.integration
    }

    /// The static equilibrium on a flat road, from the lever rule and the spring
    /// and tyre rates, with MR dampers at rest at `current_a`.
    pub fn static_equilibrium(&self, current_a: f64) -> State {
        let v = &self.vehicle;
        let mut s = State::default();
        let mut body_corner = [0.0; 4];
        for i in 0..4 {
            let axle = v.axle(i);
            s.wheel_m[i] = -v.static_tyre_load_n(i) / axle.tyre_stiffness_n_per_m;
            body_corner[i] = s.wheel_m[i] - self.static_compression_m[i];
        }
        // Left and right sink alike, so the body only heaves and pitches.
        let front = body_corner[0];
        let rear = body_corner[2];
        let sin_pitch = (rear - front) / v.wheelbase_m();
        s.pitch_rad = sin_pitch.asin();
        s.heave_m = front + v.cg_to_front_axle_m * sin_pitch;
        for i in 0..4 {
            if let Damper::Mr(p) = &self.dampers[i] {
                s.dampers[i] = MrState::at_rest(p, current_a);
            }
        }
        s
    }

    fn kinematics(&self, s: &State) -> CornerKinematics {
        let (sin_p, cos_p) = s.pitch_rad.sin_cos();
        let (sin_r, cos_r) = s.roll_rad.sin_cos();
        let mut k = CornerKinematics {
            compression_m: [0.0; 4],
            compression_rate_mps: [0.0; 4],
        };
        for i in 0..4 {
            let (x, y) = (self.corner_x_m[i], self.corner_y_m[i]);
            let z_c = s.heave_m + y * sin_r - x * sin_p;
            let z_c_rate =
                s.heave_rate_mps + y * cos_r * s.roll_rate_radps - x * cos_p * s.pitch_rate_radps;
            k.compression_m[i] = s.wheel_m[i] - z_c;
            k.compression_rate_mps[i] = s.wheel_rate_mps[i] - z_c_rate;
        }
        k
    }

    /// Spring, stop and anti-roll bar force on the body at each corner (N, upward).
    fn elastic_forces_n(&self, compression_m: &[f64; 4]) -> [f64; 4] {
        let mut f = [0.0; 4];
        for i in 0..4 {
            let axle = self.vehicle.axle(i);
            let c = compression_m[i];
            let d = c - self.static_compression_m[i];
            let mut force = axle.spring_rate_n_per_m * c;
            if d > axle.jounce_travel_m {
                force += axle.bump_stop_rate_n_per_m * (d - axle.jounce_travel_m);
            } else if d < -axle.rebound_travel_m {
                force += axle.bump_stop_rate_n_per_m * (d + axle.rebound_travel_m);
            }
            f[i] = force;
        }
        for (left, axle) in [(0, &self.vehicle.front), (2, &self.vehicle.rear)] {
            let bar =
                axle.anti_roll_bar_rate_n_per_m * (compression_m[left] - compression_m[left + 1]);
            f[left] += bar;
            f[left + 1] -= bar;
        }
        f
    }

    /// Advances `s` by one outer step under `input`.
    pub fn step(&self, s: &mut State, input: &Input) {
        let h = self.substep_s;
        let v = &self.vehicle;
        let m_s = v.sprung_mass_kg;
        let arm_m = v.cg_height_m - v.roll_axis_height_m;
        let total_mass_kg = v.total_mass_kg();
        let u = input.speed_mps;
        // The steer holds over the outer step: its sine and cosine once, not per substep.
        let steer_sin_cos = input.steer_angle_rad.sin_cos();
        for j in 0..self.integration.substeps {
            let tau = j as f64 * h;
            let k = self.kinematics(s);

            // Dampers first: their internal states move with the current corner motion.
            let mut damper_n = [0.0; 4];
            for i in 0..4 {
                let x = k.compression_m[i] - self.static_compression_m[i];
                let rate = k.compression_rate_mps[i];
                damper_n[i] = match (&self.dampers[i], &self.steppers[i]) {
                    (Damper::Mr(p), Some(st)) => {
                        // The accumulator preload k1 * x0 belongs to the static corner load,
                        // carried by the spring calibration, so the car sees k1 * x only.
                        st.advance(p, &mut s.dampers[i], x, rate, input.current_cmd_a[i])
                            + p.k1_n_per_m * p.x0_m
                    }
                    (Damper::Passive(p), _) => p.force_n(rate),
                    (Damper::Mr(_), None) => 0.0,
                };
            }
            let elastic = self.elastic_forces_n(&k.compression_m);

            let mut tyre_n = [0.0; 4];
            for i in 0..4 {
                let axle = v.axle(i);
                let q = input.road_height_m[i] + input.road_rate_mps[i] * tau;
                let deflection = q - s.wheel_m[i];
                if deflection > 0.0 {
                    let rate = input.road_rate_mps[i] - s.wheel_rate_mps[i];
                    tyre_n[i] = (axle.tyre_stiffness_n_per_m * deflection
                        + axle.tyre_damping_ns_per_m * rate)
                        .max(0.0);
                }
            }

            let lateral = if u >= LATERAL_MIN_SPEED_MPS {
                match v.lateral_model {
                    LateralModel::TwoTrack => self.two_track(s, input, steer_sin_cos, &tyre_n),
                    LateralModel::SingleTrack => self.single_track(s, input),
                }
            } else {
                LateralForces::NONE
            };
            let lateral_accel = lateral.sum_n / total_mass_kg;
            let vy_dot = lateral_accel - u * s.yaw_rate_radps;
            let r_dot = lateral.yaw_moment_nm / v.yaw_inertia_kg_m2;

            let cos_p = s.pitch_rad.cos();
            let (sin_r, cos_r) = s.roll_rad.sin_cos();
            let mut sum_f = 0.0;
            let mut pitch_moment = 0.0;
            let mut roll_moment = m_s * arm_m * (lateral_accel + GRAVITY_MPS2 * sin_r);
            let mut wheel_accel = [0.0; 4];
            for i in 0..4 {
                let f = elastic[i] + damper_n[i];
                sum_f += f;
                pitch_moment -= f * self.corner_x_m[i] * cos_p;
                roll_moment += f * self.corner_y_m[i] * cos_r;
                let m_u = v.axle(i).unsprung_mass_kg;
                // The links lift the inner wheel and press the outer one (left is inner
                // when the axle's force is to the left).
                let link_n = lateral.axle_n[i] * self.link_transfer[i];
                wheel_accel[i] = (tyre_n[i] - f + link_n) / m_u - GRAVITY_MPS2;
            }
            let heave_accel = sum_f / m_s - GRAVITY_MPS2;
            let pitch_accel = pitch_moment / v.pitch_inertia_kg_m2;
            let roll_accel = roll_moment / v.roll_inertia_kg_m2;

            // Semi-implicit Euler: velocities first, positions with the new velocities.
            s.heave_rate_mps += h * heave_accel;
            s.pitch_rate_radps += h * pitch_accel;
            s.roll_rate_radps += h * roll_accel;
            s.heave_m += h * s.heave_rate_mps;
            s.pitch_rad += h * s.pitch_rate_radps;
            s.roll_rad += h * s.roll_rate_radps;
            for i in 0..4 {
                s.wheel_rate_mps[i] += h * wheel_accel[i];
                s.wheel_m[i] += h * s.wheel_rate_mps[i];
            }
            if u >= LATERAL_MIN_SPEED_MPS {
                s.lateral_velocity_mps += h * vy_dot;
                s.yaw_rate_radps += h * r_dot;
            }
            s.yaw_rad += h * s.yaw_rate_radps;
            let (sin_y, cos_y) = s.yaw_rad.sin_cos();
            s.position_x_m += h * (u * cos_y - s.lateral_velocity_mps * sin_y);
            s.position_y_m += h * (u * sin_y + s.lateral_velocity_mps * cos_y);

            let o = &mut s.out;
            o.heave_accel_mps2 = heave_accel;
            o.pitch_accel_radps2 = pitch_accel;
            o.roll_accel_radps2 = roll_accel;
            o.wheel_accel_mps2 = wheel_accel;
            o.lateral_accel_mps2 = lateral_accel;
            o.damper_force_n = damper_n;
            o.tyre_force_n = tyre_n;
            o.lateral_force_n = lateral.wheel_n;
        }
        let k = self.kinematics(s);
        for i in 0..4 {
            s.out.deflection_m[i] = k.compression_m[i] - self.static_compression_m[i];
            s.out.deflection_rate_mps[i] = k.compression_rate_mps[i];
            s.out.current_eff_a[i] = match self.dampers[i] {
                Damper::Mr(_) => s.dampers[i].current_eff_a,
                Damper::Passive(_) => 0.0,
            };
        }
        s.time_s += self.integration.step_s;
    }

    /// Four Magic Formula tyres: lag each wheel's slip by its relaxation length over
    /// this substep, then its force at its own load.
    fn two_track(
        &self,
        s: &mut State,
        input: &Input,
        steer_sin_cos: (f64, f64),
        tyre_n: &[f64; 4],
    ) -> LateralForces {
        let v = &self.vehicle;
        let h = self.substep_s;
        let (vy, r, u) = (s.lateral_velocity_mps, s.yaw_rate_radps, input.speed_mps);
        let (sin_d, cos_d) = steer_sin_cos;
        let mut f = LateralForces::NONE;
        for i in 0..4 {
            let (x, y) = (self.corner_x_m[i], self.corner_y_m[i]);
            let (wheel_vx, wheel_vy) = (u - y * r, vy + x * r);
            let steer = if i < 2 { input.steer_angle_rad } else { 0.0 };
            let slip = steer - (wheel_vy / wheel_vx).atan();
            let tyres = v.axle(i).tyres_per_corner as f64;
            let load_n = tyre_n[i] / tyres;
            // Explicit first order; capped at reaching the slip, for a nearly lifted
            // tyre whose relaxation length shrinks to nothing.
            let blend = (h * wheel_vx / v.tyre.relaxation_length_m(load_n)).min(1.0);
            s.tyre_slip_rad[i] += blend * (slip - s.tyre_slip_rad[i]);
            let fy = tyres * v.tyre.lateral_force_n(s.tyre_slip_rad[i], load_n);
            f.wheel_n[i] = fy;
            let (fx_body, fy_body) = if i < 2 {
                (-fy * sin_d, fy * cos_d)
            } else {
                (0.0, fy)
            };
            f.sum_n += fy_body;
            f.yaw_moment_nm += x * fy_body - y * fx_body;
        }
        for left in [0, 2] {
            let axle = if left == 0 {
                (f.wheel_n[0] + f.wheel_n[1]) * cos_d
            } else {
                f.wheel_n[2] + f.wheel_n[3]
            };
            f.axle_n[left] = axle;
            f.axle_n[left + 1] = axle;
        }
        f
    }

    /// The linear single-track model with static axle stiffnesses.
    fn single_track(&self, s: &State, input: &Input) -> LateralForces {
        let v = &self.vehicle;
        let (vy, r, u) = (s.lateral_velocity_mps, s.yaw_rate_radps, input.speed_mps);
        let slip_front = input.steer_angle_rad - (vy + v.cg_to_front_axle_m * r) / u;
        let slip_rear = -(vy - v.cg_to_rear_axle_m * r) / u;
        let fy_front = self.axle_stiffness_n_per_rad[0] * slip_front;
        let fy_rear = self.axle_stiffness_n_per_rad[1] * slip_rear;
        LateralForces {
            sum_n: fy_front + fy_rear,
            yaw_moment_nm: v.cg_to_front_axle_m * fy_front - v.cg_to_rear_axle_m * fy_rear,
            wheel_n: [0.5 * fy_front, 0.5 * fy_front, 0.5 * fy_rear, 0.5 * fy_rear],
            axle_n: [fy_front, fy_front, fy_rear, fy_rear],
        }
    }

    /// Mechanical energy of `s` on a road of heights `road_height_m`.
    ///
    /// Damper internals are outside it: what the dampers take out is the integral
    /// of damper force times compression rate.
    pub fn energy(&self, s: &State, road_height_m: &[f64; 4]) -> Energy {
        let v = &self.vehicle;
        let k = self.kinematics(s);
        let mut kinetic = 0.5 * v.sprung_mass_kg * s.heave_rate_mps.powi(2)
            + 0.5 * v.pitch_inertia_kg_m2 * s.pitch_rate_radps.powi(2)
            + 0.5 * v.roll_inertia_kg_m2 * s.roll_rate_radps.powi(2)
            + 0.5 * v.total_mass_kg() * s.lateral_velocity_mps.powi(2)
            + 0.5 * v.yaw_inertia_kg_m2 * s.yaw_rate_radps.powi(2);
        let arm_m = v.cg_height_m - v.roll_axis_height_m;
        let mut potential =
            v.sprung_mass_kg * GRAVITY_MPS2 * (s.heave_m + arm_m * (s.roll_rad.cos() - 1.0));
        for i in 0..4 {
            let axle = v.axle(i);
            kinetic += 0.5 * axle.unsprung_mass_kg * s.wheel_rate_mps[i].powi(2);
            potential += axle.unsprung_mass_kg * GRAVITY_MPS2 * s.wheel_m[i];
            let c = k.compression_m[i];
            potential += 0.5 * axle.spring_rate_n_per_m * c * c;
            let d = c - self.static_compression_m[i];
            let over = if d > axle.jounce_travel_m {
                d - axle.jounce_travel_m
            } else if d < -axle.rebound_travel_m {
                d + axle.rebound_travel_m
            } else {
                0.0
            };
            potential += 0.5 * axle.bump_stop_rate_n_per_m * over * over;
            let tyre = (road_height_m[i] - s.wheel_m[i]).max(0.0);
            potential += 0.5 * axle.tyre_stiffness_n_per_m * tyre * tyre;
        }
        for (left, axle) in [(0, &v.front), (2, &v.rear)] {
            let diff = k.compression_m[left] - k.compression_m[left + 1];
            potential += 0.5 * axle.anti_roll_bar_rate_n_per_m * diff * diff;
        }
        Energy {
            kinetic_j: kinetic,
            potential_j: potential,
        }
    }
}
