//! The NN-PID of the paper's section 3.2: two incremental PIDs, a roll loop and
//! a heave loop, whose six gains a neural network sets every cycle and adapts
//! online.
//!
//! # Loops
//!
//! - Roll: error `e_r = 0 - roll` (rad), output a roll moment on the body (N m).
//!   The roll angle first passes a first-order low-pass (`roll_lowpass_hz`,
//!   0.5 Hz): steering rolls the body below 1 Hz, the road mostly above, and
//!   resisting road roll only stiffens the ride.
//! - Heave: error `e_h = 0 - heave acceleration` (m/s^2), output a heave force (N).
//!
//! Both plants have a positive input-output sensitivity (a positive roll moment
//! raises the roll angle, a positive heave force raises the acceleration), so the
//! sign of `dy/du` is +1 for both.
//!
//! # Online adaptation (the paper's Eqs. 16-22, in the standard BP-PID form)
//!
//! With normalised errors `n = e / e_scale`, the cost at cycle `k` is
//! `J(k) = 1/2 (n_r(k)^2 + n_h(k)^2)`. The gains of cycle `k-1` produced `u(k-1)`,
//! which produced `e(k)`; the chain rule with the sensitivity sign gives
//!
//! ```text
//! dJ/dK_l = dJ/dn * dn/dy * dy/du * du/dK_l
//!         = n(k) * (-1 / e_scale) * sgn(dy/du) |dy/du| * s_l(k-1)
//!        ~= -n(k) * sgn(dy/du) * s_l(k-1) / u_scale
//! ```
//!
//! where `s_l(k-1)` is the PID's sensitivity to gain `l` at cycle `k-1`
//! (`e`, `dt e`, `(e - e1) / dt` for the tuned form of [`crate::pid`]), `u_scale` the loop's output limit,
//! and the unknown magnitude `|dy/du| / e_scale` is folded into the learning rate
//! `eta`. The network's weights then descend, `w(k+1) = w(k) - eta dJ/dw`, with
//! `dJ/dw` by back-propagation (see [`crate::nn`]).
//!
//! # What the adaptation weighs
//!
//! Errors alone always ask for more gain: a larger roll moment always lowers
//! the roll error, and the price, damper forces that shake the body, is not in
//! `J`. The cost therefore also carries the control effort,
//! `J = 1/2 (n_r^2 + n_h^2) + w/2 ((u_r / u_r,max)^2 + (u_h / u_h,max)^2)`,
//! whose gradient adds `w u(k-1) / u_max * s_l(k-1) / u_max` to each loop's
//! gains (`effort_weight` is `w`): a gain grows only while what it buys in error
//! outweighs what it costs in force. And the weights relax towards those the
//! controller started from at `weight_leak_per_s`, so that hours of adaptation
//! on one kind of road cannot walk the gains to their limits.
//!
//! A roll moment the law did not ask of the dampers (gated by roll rate, or
//! no axle able to give its pair, see [`NnPid::roll_acted`]) did not act on the
//! car: the next cycle's roll error then says nothing of the roll gains, and
//! they are not adapted on it. Without this, the error a gated loop leaves
//! standing reads as a call for more gain, and training walks the roll Kp to
//! its limit.

use crate::lowpass::LowPass;
use crate::nn::{Activations, Network, OUTPUTS};
use crate::pid::{Gains, IncrementalPid};

/// NN-PID settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NnPidParams {
    /// Cycle time (s).
    pub dt_s: f64,
    /// Hidden units (paper: 9).
    pub hidden: usize,
    /// Shape of the hidden sigmoid (paper Eq. 14's theta0).
    pub theta0: f64,
    /// Learning rate `eta`.
    pub learning_rate: f64,
    /// Adapt online every cycle.
    pub adapt: bool,
    /// Gain limits: roll (Kp N m/rad, Ki N m/(rad s), Kd N m s/rad), heave (Kp kg, Ki kg/s, Kd kg s).
    pub gain_max: [f64; OUTPUTS],
    /// Roll error scale (rad).
    pub roll_error_scale_rad: f64,
    /// Heave error scale (m/s^2).
    pub heave_error_scale_mps2: f64,
    /// Time scale of the error-rate inputs (s).
    pub rate_scale_s: f64,
    /// Roll moment limit (N m).
    pub roll_moment_max_nm: f64,
    /// Heave force limit (N).
    pub heave_force_max_n: f64,
    /// Corner frequency of a first-order low-pass on the roll angle the roll loop
    /// sees (Hz; 0: none). Steering rolls the body below 1 Hz; the road rolls it
    /// mostly above, where fighting roll costs ride comfort.
    pub roll_lowpass_hz: f64,
    /// Weight of the control effort in the adaptation's cost (see the module doc):
    /// 0 adapts on the errors alone and pushes the gains up without regard for
    /// what the damper forces cost in comfort.
    pub effort_weight: f64,
    /// Rate at which adapted weights relax back to those the controller started
    /// from (1/s); bounds the drift of a long run.
    pub weight_leak_per_s: f64,
    /// Share of the roll moment asked of the front axle (0.5: even). More at the
    /// front moves lateral load transfer to the front in transients, and the
    /// tyres' degressive load sensitivity then softens the front axle first:
    /// less yaw overshoot in an open-loop step steer.
    pub roll_front_share: f64,
    /// With balanced pairs: ask for the roll moment only while the roll rate is
    /// above this and of the sign the moment resists (rad/s; 0: always).
    pub roll_rate_gate_radps: f64,
    /// Share the sky-hook forces' roll moment between the axles by
    /// `roll_front_share` too (off by default: in the ISO 7401 step steer it takes
    /// a quarter off the yaw overshoot, but costs snaking comfort).
    pub skyhook_roll_share: bool,
    /// Without `skyhook_roll_share`: share sky-hook's roll moment by
    /// `roll_front_share` in part, from none at the first lateral acceleration
    /// to all at the second (m/s^2, magnitude, as the ECU's accelerometer
    /// reads it). Sharing always takes yaw overshoot out but costs comfort
    /// on a straight road; in a manoeuvre fast enough to need it (snaking at
    /// 100 km/h is about 3 m/s^2) it takes 3 to 5 % off the yaw-rate peak.
    /// Either way a cycle's forces are shared only where all four dampers can
    /// give theirs (each force of its damper's compression rate's sign).
    pub skyhook_roll_share_ramp_mps2: [f64; 2],
    /// Ask for an axle's share of the roll moment only in cycles where both of its
    /// dampers can give their half (a semi-active damper only resists its own
    /// motion, and half a pair is a heave force).
    pub balanced_roll: bool,
    /// Seed of the initial weights when no weights file is given.
    pub seed: u64,
    /// Adapt the weights of the condition inputs too ([`Condition`]). Off in
    /// a deployed controller: online, on whatever road the car is on, they
    /// would learn that road rather than what tells conditions apart, so they
    /// stay as the weights file gives them. `skyloop train` turns it on, where
    /// the network meets the whole training set.
    pub adapt_condition: bool,
}

impl Default for NnPidParams {
    fn default() -> Self {
        NnPidParams {
            dt_s: 1e-3,
            hidden: 9,
            theta0: 1.0,
            learning_rate: 0.002,
            adapt: true,
            gain_max: [1.0e5, 2.5e4, 5.0e3, 2000.0, 2000.0, 0.5],
            roll_error_scale_rad: 0.02,
            heave_error_scale_mps2: 1.0,
            rate_scale_s: 0.1,
            roll_moment_max_nm: 8000.0,
            heave_force_max_n: 4000.0,
            roll_lowpass_hz: 0.5,
            effort_weight: 3.0,
            weight_leak_per_s: 0.01,
            roll_front_share: 0.9,
            balanced_roll: true,
            skyhook_roll_share: false,
            skyhook_roll_share_ramp_mps2: [2.0, 4.0],
            roll_rate_gate_radps: 0.03,
            seed: 1,
            adapt_condition: false,
        }
    }
}

/// What identifies the driving condition to the network, each from the ECU's
/// own sensors and estimator, never the plant's true state. Magnitudes only:
/// a left turn asks for the gains a right one does.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Condition {
    /// Forward speed (m/s).
    pub speed_mps: f64,
    /// Lateral acceleration (m/s^2).
    pub lateral_accel_mps2: f64,
    /// Roll rate (rad/s).
    pub roll_rate_radps: f64,
    /// Road roughness as the suspension feels it (m/s, `Estimate::roughness_mps`).
    pub roughness_mps: f64,
}

/// Scales of the condition inputs, so that each is of order one across the
/// envelope: 30 m/s (108 km/h), 5 m/s^2 (a brisk lane change), 0.2 rad/s (the
/// snaking test's roll rate peaks), 0.1 m/s (suspension velocity RMS on an
/// ISO 8608 class C road at 80 km/h).
pub const CONDITION_SCALES: [f64; 4] = [30.0, 5.0, 0.2, 0.1];

impl Condition {
    /// The network's condition inputs: each magnitude over its scale, clamped
    /// to 3 so that a wild sensor value cannot saturate the hidden layer.
    fn inputs(&self) -> [f64; 4] {
        let raw = [
            self.speed_mps,
            self.lateral_accel_mps2,
            self.roll_rate_radps,
            self.roughness_mps,
        ];
        let mut x = [0.0; 4];
        for i in 0..4 {
            let v = raw[i].abs() / CONDITION_SCALES[i];
            x[i] = if v.is_finite() { v.min(3.0) } else { 0.0 };
        }
        x
    }
}

/// One cycle's NN-PID output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NnPidOutput {
    /// Roll moment wanted on the body (N m).
    pub roll_moment_nm: f64,
    /// Heave force wanted on the body (N).
    pub heave_force_n: f64,
    /// The gains used: roll Kp, Ki, Kd, heave Kp, Ki, Kd.
    pub gains: [f64; OUTPUTS],
}

/// The NN-PID controller.
#[derive(Debug, Clone, Copy)]
pub struct NnPid {
    p: NnPidParams,
    net: Network,
    start: Network,
    roll: IncrementalPid,
    heave: IncrementalPid,
    last: Option<(Activations, [f64; OUTPUTS])>,
    last_n: [f64; 2],
    roll_lowpass: LowPass,
    roll_acted: bool,
}

impl NnPid {
    /// A controller with `net` (or seeded random weights).
    pub fn new(p: NnPidParams, net: Option<Network>) -> Self {
        let net = net.unwrap_or_else(|| Network::random(p.hidden, p.theta0, p.seed));
        NnPid {
            p,
            net,
            start: net,
            roll: IncrementalPid::new(p.dt_s, -p.roll_moment_max_nm, p.roll_moment_max_nm),
            heave: IncrementalPid::new(p.dt_s, -p.heave_force_max_n, p.heave_force_max_n),
            last: None,
            last_n: [0.0; 2],
            roll_lowpass: LowPass::new(p.roll_lowpass_hz, p.dt_s),
            roll_acted: true,
        }
    }

    /// The network as it stands (after any adaptation).
    pub fn network(&self) -> &Network {
        &self.net
    }

    /// New parameters from the next step on, the weights and the PIDs' states kept.
    /// Only what [`crate::tune`] changes (gain limits, learning rate) may differ.
    pub fn retune(&mut self, p: NnPidParams) {
        self.p = p;
    }

    /// Back to rest, keeping the weights.
    pub fn reset(&mut self) {
        self.roll.reset();
        self.heave.reset();
        self.last = None;
        self.last_n = [0.0; 2];
        self.roll_lowpass.reset();
        self.roll_acted = true;
    }

    /// Whether the last step's roll moment was asked of the dampers (the
    /// law may gate it): a cycle whose moment did not act on the car says
    /// nothing of the roll gains, so the next adaptation leaves them be.
    pub fn roll_acted(&mut self, acted: bool) {
        self.roll_acted = acted;
    }

    /// One cycle with the roll angle (rad) and heave acceleration (m/s^2)
    /// estimates, in the driving `condition`.
    pub fn step(
        &mut self,
        roll_rad: f64,
        heave_accel_mps2: f64,
        condition: &Condition,
    ) -> NnPidOutput {
        let roll_rad = self.roll_lowpass.step(roll_rad);
        let e_roll = -roll_rad;
        let e_heave = -heave_accel_mps2;
        let n = [
            e_roll / self.p.roll_error_scale_rad,
            e_heave / self.p.heave_error_scale_mps2,
        ];
        if let (true, Some((act, sens))) = (self.p.adapt, self.last) {
            let mut dloss = [0.0; OUTPUTS];
            let effort = [
                self.roll.output() / self.p.roll_moment_max_nm,
                self.heave.output() / self.p.heave_force_max_n,
            ];
            for l in 0..OUTPUTS {
                let (lp, u_scale) = if l < 3 {
                    (0, self.p.roll_moment_max_nm)
                } else {
                    (1, self.p.heave_force_max_n)
                };
                dloss[l] = (-n[lp] + self.p.effort_weight * effort[lp]) * sens[l] / u_scale;
            }
            if !self.roll_acted {
                dloss[..3].fill(0.0);
            }
            // The condition inputs seen as zero give their weights no gradient.
            let mut learn = act;
            if !self.p.adapt_condition {
                learn.x[crate::nn::ERROR_INPUTS..].fill(0.0);
            }
            self.net
                .descend(&learn, &dloss, &self.p.gain_max, self.p.learning_rate);
            if self.p.weight_leak_per_s > 0.0 {
                self.net
                    .relax_towards(&self.start, self.p.weight_leak_per_s * self.p.dt_s);
            }
        }
        let k = self.p.rate_scale_s / self.p.dt_s;
        let c = condition.inputs();
        let x = [
            n[0],
            (n[0] - self.last_n[0]) * k,
            1.0,
            n[1],
            (n[1] - self.last_n[1]) * k,
            1.0,
            c[0],
            c[1],
            c[2],
            c[3],
        ];
        let act = self.net.forward(x);
        let mut gains = [0.0; OUTPUTS];
        for l in 0..OUTPUTS {
            gains[l] = self.p.gain_max[l] * act.out[l];
        }
        let rs = self.roll.tuned_sensitivity(e_roll);
        let hs = self.heave.tuned_sensitivity(e_heave);
        let sens = [rs[0], rs[1], rs[2], hs[0], hs[1], hs[2]];
        let roll_moment_nm = self.roll.step_tuned(
            Gains {
                kp: gains[0],
                ki: gains[1],
                kd: gains[2],
            },
            e_roll,
        );
        let heave_force_n = self.heave.step_tuned(
            Gains {
                kp: gains[3],
                ki: gains[4],
                kd: gains[5],
            },
            e_heave,
        );
        self.last = Some((act, sens));
        self.last_n = n;
        NnPidOutput {
            roll_moment_nm,
            heave_force_n,
            gains,
        }
    }
}
