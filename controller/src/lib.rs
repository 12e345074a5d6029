//! skyloop-controller: the ECU side of a skyloop run.
//!
//! It sees only what a real ECU sees, sensor frames, and answers with four damper
//! current commands each cycle:
//!
//! 1. [`failsafe`] checks the frame (dropouts, NaN, ranges, alive counter, timeout)
//!    and falls back to a fixed passive current when it is bad.
//! 2. [`estimator`] turns the frame into body and wheel velocities and the roll angle.
//! 3. [`skyhook`] gives a reference damper force per corner; with the NN-PID,
//!    [`nnpid`] adds a heave force and a roll moment from two [`pid`] loops whose
//!    gains the network of [`nn`] sets and adapts.
//! 4. [`inverse`] turns each corner's desired force into a current in
//!    `[0, current_max_a]`, respecting that the damper can only dissipate.
//!
//! Steps 2 to 4 are the built-in [`ControlLaw`], [`BuiltinLaw`]; the
//! [`Controller`] is the fail-safe over any law, so a virtual ECU's law gets
//! skyloop's fail-safe too.
//!
//! The step is deterministic and allocates nothing. Like `skyloop-plant` this is a
//! pure library, and it does not depend on the plant: it reads sensor frames
//! (`skyloop-core`) and its own [`calibration`], the vehicle and damper as the ECU
//! knows them, which a schedule may set apart from the car under test.
#![warn(missing_docs)]

pub mod calibration;
pub mod damper_map;
pub mod estimator;
pub mod failsafe;
pub mod inverse;
pub mod lowpass;
pub mod nn;
pub mod nnpid;
pub mod pid;
pub mod skyhook;
pub mod tune;

use calibration::Calibration;
use skyloop_core::channel::SensorFrame;

use estimator::{Estimate, Estimator, EstimatorParams};
use failsafe::{ControllerInput, Failsafe, FailsafeParams, Fault};
use inverse::InverseDamper;
use nn::{Network, OUTPUTS};
use nnpid::{NnPid, NnPidParams};
use skyhook::Skyhook;

/// Which control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Law {
    /// The sky-hook reference alone.
    Skyhook,
    /// Sky-hook plus the NN-tuned heave and roll PIDs.
    NnPid,
}

/// Everything the controller is configured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    /// The law.
    pub law: Law,
    /// Cycle time (s).
    pub dt_s: f64,
    /// The sky-hook reference.
    pub skyhook: Skyhook,
    /// The NN-PID.
    pub nnpid: NnPidParams,
    /// The fail-safe.
    pub failsafe: FailsafeParams,
    /// The estimator.
    pub estimator: EstimatorParams,
    /// Drive the coil current to its target in one cycle despite the coil lag.
    pub lag_compensation: bool,
}

/// One cycle's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Damper current commands (A), fl, fr, rl, rr.
    pub current_cmd_a: [f64; 4],
    /// The forces the law asked for (N).
    pub desired_force_n: [f64; 4],
    /// Set while the fail-safe holds the passive current, with its reason.
    pub failsafe: Option<Fault>,
    /// NN-PID gains used (zero for sky-hook alone).
    pub gains: [f64; OUTPUTS],
    /// NN-PID roll moment (N m).
    pub roll_moment_nm: f64,
    /// NN-PID heave force (N).
    pub heave_force_n: f64,
}

/// A control law: what the controller does with a frame its fail-safe let
/// through. The built-in laws ([`BuiltinLaw`]: sky-hook, and NN-PID over it)
/// are one implementation; a virtual ECU stepped by the runtime is another.
/// The fail-safe stays the [`Controller`]'s whatever the law.
pub trait ControlLaw {
    /// Four current commands, and what the law says of them, from a good frame.
    fn command(&mut self, frame: &SensorFrame) -> Command;
    /// The fail-safe held `current_a` on every corner this cycle instead.
    fn held(&mut self, current_a: f64);
    /// The fail-safe released: the law's filters, fed by bad data, restart
    /// from this first good frame.
    fn restart(&mut self);
    /// Whether the law judges each channel's validity itself, as a virtual ECU
    /// does: the fail-safe then watches the link only (timeout, frozen alive
    /// counter, link errors), and invalid channels reach the law, flagged.
    fn judges_channels(&self) -> bool {
        false
    }
    /// Sets [`tune::TABLE`]`[i]` to `value` (checked), from the next frame on;
    /// false where the law has no such parameter. The fail-safe's current is
    /// the [`Controller`]'s, never the law's.
    fn tune(&mut self, _i: usize, _value: f64) -> bool {
        false
    }
}

/// The built-in laws: the estimator, the sky-hook reference, the NN-PID's
/// heave force and roll moment over it, and the inverse damper maps.
#[derive(Debug, Clone)]
pub struct BuiltinLaw {
    p: ControllerParams,
    estimator: Estimator,
    inverse: [InverseDamper; 4],
    nnpid: NnPid,
    corner_y_m: [f64; 4],
    axle_y2_m2: [f64; 2],
    last_cmd_a: [f64; 4],
}

impl BuiltinLaw {
    /// The law for the calibrated vehicle and dampers, optionally with trained weights.
    pub fn new(p: ControllerParams, calibration: &Calibration, weights: Option<Network>) -> Self {
        let corner_y_m = calibration.corner_y_m();
        BuiltinLaw {
            p,
            estimator: Estimator::new(p.estimator, calibration),
            inverse: [InverseDamper::new(calibration.damper, p.dt_s); 4],
            nnpid: NnPid::new(p.nnpid, weights),
            corner_y_m,
            axle_y2_m2: [0, 2]
                .map(|i| corner_y_m[i] * corner_y_m[i] + corner_y_m[i + 1] * corner_y_m[i + 1]),
            last_cmd_a: [p.failsafe.passive_current_a; 4],
        }
    }

    /// One cycle from an estimate of the car's motion (the estimator's, or
    /// the true state with `ideal_sensors`).
    pub fn control(&mut self, est: &Estimate) -> Command {
        let mut cmd = Command::default();
        for i in 0..4 {
            self.inverse[i].observe(
                est.deflection_m[i],
                est.deflection_rate_mps[i],
                self.last_cmd_a[i],
            );
            cmd.desired_force_n[i] = self
                .p
                .skyhook
                .force_n(est.body_corner_velocity_mps[i], est.wheel_velocity_mps[i]);
        }
        if self.p.law == Law::NnPid {
            let share = self.p.nnpid.roll_front_share;
            // Cornering harder, more of sky-hook's roll moment goes to the
            // front: less yaw overshoot where it matters, the ride kept where
            // the car runs straight.
            let part = if self.p.nnpid.skyhook_roll_share {
                1.0
            } else {
                ramp(
                    est.lateral_accel_mps2.abs(),
                    self.p.nnpid.skyhook_roll_share_ramp_mps2,
                )
            };
            if part > 0.0 {
                let mut shared = cmd.desired_force_n;
                share_roll(&mut shared, &self.corner_y_m, share, part);
                // Only where every damper can give its shared force: one that
                // cannot falls to its 0 A force, and the axles' sums, heave
                // and pitch, would move with it.
                if (0..4).all(|i| shared[i] * est.deflection_rate_mps[i] >= 0.0) {
                    cmd.desired_force_n = shared;
                }
            }
            let condition = nnpid::Condition {
                speed_mps: est.speed_mps,
                lateral_accel_mps2: est.lateral_accel_mps2,
                roll_rate_radps: est.roll_rate_radps,
                roughness_mps: est.roughness_mps,
            };
            let out = self
                .nnpid
                .step(est.roll_rad, est.heave_accel_mps2, &condition);
            // A steady roll is beyond a damper: ask for the moment only while the
            // body rolls the way the moment resists, fast enough to be damped.
            let gate = self.p.nnpid.roll_rate_gate_radps;
            let rolling = gate <= 0.0
                || (out.roll_moment_nm * est.roll_rate_radps < 0.0
                    && est.roll_rate_radps.abs() > gate);
            let mut acted = false;
            for left in [0, 2] {
                let axle_moment = out.roll_moment_nm * if left == 0 { share } else { 1.0 - share };
                let pair = [left, left + 1]
                    .map(|i| axle_moment * self.corner_y_m[i] / self.axle_y2_m2[left / 2]);
                // A semi-active damper only resists its own motion. The axle's roll
                // pair is asked for only when both of its dampers can give their
                // half; one half alone would be a heave kick, not a roll moment.
                let both =
                    rolling && (0..2).all(|k| pair[k] * est.deflection_rate_mps[left + k] >= 0.0);
                let asked = both || !self.p.nnpid.balanced_roll;
                acted |= asked && axle_moment != 0.0;
                for k in 0..2 {
                    cmd.desired_force_n[left + k] +=
                        0.25 * out.heave_force_n + if asked { pair[k] } else { 0.0 };
                }
            }
            self.nnpid.roll_acted(acted);
            cmd.gains = out.gains;
            cmd.roll_moment_nm = out.roll_moment_nm;
            cmd.heave_force_n = out.heave_force_n;
        }
        for i in 0..4 {
            let target = self.inverse[i].current_for_a(
                cmd.desired_force_n[i],
                est.deflection_m[i],
                est.deflection_rate_mps[i],
            );
            cmd.current_cmd_a[i] = if self.p.lag_compensation {
                self.inverse[i].lead_command_a(target, self.p.dt_s)
            } else {
                target
            };
        }
        self.last_cmd_a = cmd.current_cmd_a;
        cmd
    }
}

impl ControlLaw for BuiltinLaw {
    #[inline]
    fn command(&mut self, frame: &SensorFrame) -> Command {
        let est = self.estimator.update(frame);
        self.control(&est)
    }

    #[inline]
    fn held(&mut self, current_a: f64) {
        self.last_cmd_a = [current_a; 4];
    }

    fn restart(&mut self) {
        self.estimator.reset();
        self.nnpid.reset();
    }

    fn tune(&mut self, i: usize, value: f64) -> bool {
        tune::set(&mut self.p, i, value);
        self.nnpid.retune(self.p.nnpid);
        true
    }
}

/// The same currents every cycle (`law = "constant"`): an open-loop
/// reference, such as a damper held at a current on a test bench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantLaw {
    /// The currents (A), fl, fr, rl, rr.
    pub current_a: [f64; 4],
}

impl ControlLaw for ConstantLaw {
    #[inline]
    fn command(&mut self, _frame: &SensorFrame) -> Command {
        Command {
            current_cmd_a: self.current_a,
            ..Command::default()
        }
    }

    fn held(&mut self, _current_a: f64) {}

    fn restart(&mut self) {}
}

/// The controller: its fail-safe over a control law.
#[derive(Debug, Clone)]
pub struct Controller<L: ControlLaw = BuiltinLaw> {
    failsafe: Failsafe,
    law: L,
    was_failsafe: bool,
}

impl<L: ControlLaw> Controller<L> {
    /// `law` under the fail-safe of `failsafe`.
    pub fn with_law(failsafe: FailsafeParams, law: L) -> Self {
        Controller {
            failsafe: Failsafe::new(failsafe),
            law,
            was_failsafe: false,
        }
    }

    /// One cycle from a sensor frame: the passive current while the fail-safe
    /// holds, the law's command otherwise.
    pub fn step(&mut self, input: &ControllerInput) -> Command {
        if let Some(fault) = self
            .failsafe
            .update_judging(input, !self.law.judges_channels())
        {
            self.was_failsafe = true;
            let i = self.failsafe.passive_current_a();
            self.law.held(i);
            return Command {
                current_cmd_a: [i; 4],
                failsafe: Some(fault),
                ..Command::default()
            };
        }
        if self.was_failsafe {
            self.was_failsafe = false;
            self.law.restart();
        }
        self.law.command(&input.frame)
    }

    /// The law.
    pub fn law(&self) -> &L {
        &self.law
    }

    /// Sets [`tune::TABLE`]`[i]` to `value` between two steps; false where
    /// neither the fail-safe nor the law has it. The caller checks the value
    /// with [`tune::check`].
    pub fn tune(&mut self, i: usize, value: f64) -> bool {
        if tune::TABLE
            .get(i)
            .is_some_and(|t| t.name == "failsafe.passive_current_a")
        {
            self.failsafe.set_passive_current_a(value);
            return true;
        }
        self.law.tune(i, value)
    }
}

impl Controller<BuiltinLaw> {
    /// A controller of the built-in laws for the calibrated vehicle and
    /// dampers, optionally with trained weights.
    pub fn new(p: ControllerParams, calibration: &Calibration, weights: Option<Network>) -> Self {
        Controller::with_law(p.failsafe, BuiltinLaw::new(p, calibration, weights))
    }

    /// The same controller, at rest, with another network.
    pub fn with_network(self, net: Network) -> Self {
        let law = BuiltinLaw {
            nnpid: NnPid::new(self.law.p.nnpid, Some(net)),
            ..self.law
        };
        Controller { law, ..self }
    }

    /// The NN-PID's network as it stands.
    pub fn network(&self) -> &Network {
        self.law.nnpid.network()
    }

    /// One cycle from the true state (`ideal_sensors`): no estimation, no fail-safe.
    pub fn step_ideal(&mut self, est: &Estimate) -> Command {
        self.law.control(est)
    }
}

/// Moves the roll part of corner forces between the axles: each axle's
/// left-right difference becomes its share of the total roll moment, and each
/// axle's sum (its heave and pitch) stays as it was.
/// Moves `part` (0 to 1) of the way from the axles' own split of the roll
/// moment in `force_n` to `front_share` of it at the front, keeping the
/// moment and each axle's sum (so heave and pitch are untouched).
fn share_roll(force_n: &mut [f64; 4], corner_y_m: &[f64; 4], front_share: f64, part: f64) {
    let half_diff = [0, 2].map(|l| 0.5 * (force_n[l] - force_n[l + 1]));
    let moment = 2.0 * (half_diff[0] * corner_y_m[0] + half_diff[1] * corner_y_m[2]);
    for (axle, l) in [(0, 0), (1, 2)] {
        let share = if axle == 0 {
            front_share
        } else {
            1.0 - front_share
        };
        let change = part * (share * moment / (2.0 * corner_y_m[l]) - half_diff[axle]);
        force_n[l] += change;
        force_n[l + 1] -= change;
    }
}

/// 0 at or below `lo`, 1 at or above `hi`, linear between (0 for NaN).
fn ramp(x: f64, [lo, hi]: [f64; 2]) -> f64 {
    let r = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    if r.is_nan() {
        0.0
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn sharing_roll_keeps_the_moment_and_each_axles_sum() {
        let y = [0.85, -0.85, 0.8, -0.8];
        let before = [1200.0, -300.0, 500.0, 900.0];
        let moment = |f: &[f64; 4]| (0..4).map(|i| f[i] * y[i]).sum::<f64>();
        for share in [0.0, 0.5, 0.9, 1.3] {
            let mut f = before;
            super::share_roll(&mut f, &y, share, 1.0);
            assert!((moment(&f) - moment(&before)).abs() < 1e-9);
            assert!((f[0] + f[1] - before[0] - before[1]).abs() < 1e-9);
            assert!((f[2] + f[3] - before[2] - before[3]).abs() < 1e-9);
            assert!(((f[0] - f[1]) * y[0] - share * moment(&before)).abs() < 1e-9);
            // Part of the way is that part of the front moment's change.
            let mut half = before;
            super::share_roll(&mut half, &y, share, 0.25);
            let front = |f: &[f64; 4]| (f[0] - f[1]) * y[0];
            let want = front(&before) + 0.25 * (front(&f) - front(&before));
            assert!((front(&half) - want).abs() < 1e-9);
            assert!((moment(&half) - moment(&before)).abs() < 1e-9);
            assert!((half[0] + half[1] - before[0] - before[1]).abs() < 1e-9);
            let mut none = before;
            super::share_roll(&mut none, &y, share, 0.0);
            assert_eq!(none, before);
        }
    }

    #[test]
    fn the_share_ramps_with_lateral_acceleration() {
        let r = |x| super::ramp(x, [2.0, 4.0]);
        assert_eq!(
            [r(0.0), r(2.0), r(3.0), r(4.0), r(9.0)],
            [0.0, 0.0, 0.5, 1.0, 1.0]
        );
        assert_eq!(r(f64::NAN), 0.0);
    }
}
