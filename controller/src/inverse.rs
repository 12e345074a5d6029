//! Force to current: an inverse of the MR damper model.
//!
//! The controller runs its own damper model ([`crate::damper_map`], on the ECU's
//! calibration), driven each cycle by the measured deflection, the estimated compression
//! rate and the current it commanded. For a desired force it then finds, by
//! bisection over `[0, current_max_a]`, the effective current whose one-cycle-ahead
//! force prediction equals it; force is monotonic in current (a property the plant
//! tests check), so bisection is exact to its tolerance. A force the damper cannot
//! give at this velocity (one that would need the damper to push, not resist)
//! gets the end of the range nearest to it, which is 0 A for a force of the wrong sign.

use crate::damper_map::{DamperMap, DamperModelState};

/// Bisection steps: 2 A / 2^16 = 30 uA, below any driver's resolution.
const BISECTION_STEPS: usize = 16;

/// The damper observer and inverse of one corner.
#[derive(Debug, Clone, Copy)]
pub struct InverseDamper {
    params: DamperMap,
    step_s: f64,
    state: DamperModelState,
}

impl InverseDamper {
    /// An inverse for `params` at a cycle of `dt_s`.
    pub fn new(params: DamperMap, dt_s: f64) -> Self {
        InverseDamper {
            params,
            step_s: dt_s,
            state: DamperModelState::default(),
        }
    }

    /// Advances the observer over the last cycle.
    pub fn observe(&mut self, deflection_m: f64, rate_mps: f64, current_cmd_a: f64) {
        self.params.advance(
            &mut self.state,
            self.step_s,
            deflection_m,
            rate_mps,
            current_cmd_a,
        );
    }

    /// The predicted force one cycle ahead at effective current `current_a`.
    pub fn predict_force_n(&self, deflection_m: f64, rate_mps: f64, current_a: f64) -> f64 {
        let mut s = self.state;
        s.current_eff_a = self.params.clamp_a(current_a);
        let x = deflection_m + rate_mps * self.step_s;
        self.params
            .advance(&mut s, self.step_s, x, rate_mps, current_a)
    }

    /// The current that gives `force_n` (N, positive resisting compression) next cycle.
    pub fn current_for_a(&self, force_n: f64, deflection_m: f64, rate_mps: f64) -> f64 {
        let max = self.params.current_max_a;
        let f_lo = self.predict_force_n(deflection_m, rate_mps, 0.0);
        let f_hi = self.predict_force_n(deflection_m, rate_mps, max);
        let rising = f_hi >= f_lo;
        let (lo_f, hi_f) = if rising { (f_lo, f_hi) } else { (f_hi, f_lo) };
        if force_n <= lo_f {
            return if rising { 0.0 } else { max };
        }
        if force_n >= hi_f {
            return if rising { max } else { 0.0 };
        }
        let (mut a, mut b) = (0.0, max);
        for _ in 0..BISECTION_STEPS {
            let mid = 0.5 * (a + b);
            let f = self.predict_force_n(deflection_m, rate_mps, mid);
            if (f < force_n) == rising {
                a = mid;
            } else {
                b = mid;
            }
        }
        0.5 * (a + b)
    }

    /// The command that brings the lagged coil current to `target_a` in one cycle
    /// of `dt_s` where the driver's range allows (inverts `di/dt = -eta (i - i_cmd)`).
    pub fn lead_command_a(&self, target_a: f64, dt_s: f64) -> f64 {
        let now = self.state.current_eff_a;
        let reach = 1.0 - (-self.params.eta_per_s * dt_s).exp();
        self.params.clamp_a(now + (target_a - now) / reach)
    }

    /// The damper parameters.
    pub fn params(&self) -> &DamperMap {
        &self.params
    }
}
