//! The incremental (velocity-form) PID of the paper's Eq. 10:
//!
//! ```text
//! du(k) = Kp (e(k) - e(k-1)) + Ki dt e(k) + Kd (e(k) - 2 e(k-1) + e(k-2)) / dt
//! u(k)  = clamp(u(k-1) + du(k), u_min, u_max)
//! ```
//!
//! Clamping the accumulated output is the anti-windup: nothing integrates beyond
//! the limits, so the output leaves a limit as soon as the error changes sign.
//!
//! When the gains change every cycle (the NN-PID sets them), the pure velocity
//! form sums `Kp(k) (e(k) - e(k-1))` over changing `Kp` and drifts. [`IncrementalPid::step_tuned`]
//! therefore keeps only the integral incremental and rebuilds the output with
//! this cycle's gains,
//!
//! ```text
//! I(k) = clamp(I(k-1) + Ki dt e(k), u_min, u_max)
//! u(k) = clamp(Kp e(k) + Kd (e(k) - e(k-1)) / dt + I(k), u_min, u_max)
//! ```
//!
//! which is the same as Eq. 10 while the gains hold still.

/// The PID's three gains, in the loop's units (`Ki` per second, `Kd` times seconds).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Gains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain (1/s).
    pub ki: f64,
    /// Derivative gain (s).
    pub kd: f64,
}

/// An incremental PID.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IncrementalPid {
    /// Sample time (s).
    pub dt_s: f64,
    /// Lower output limit.
    pub u_min: f64,
    /// Upper output limit.
    pub u_max: f64,
    e1: f64,
    e2: f64,
    u: f64,
    integral: f64,
}

impl IncrementalPid {
    /// A PID at rest (zero output, zero error history).
    pub fn new(dt_s: f64, u_min: f64, u_max: f64) -> Self {
        IncrementalPid {
            dt_s,
            u_min,
            u_max,
            e1: 0.0,
            e2: 0.0,
            u: 0.0,
            integral: 0.0,
        }
    }

    /// The output's sensitivity to each gain for error `e` now: `d du / d(Kp, Ki, Kd)`.
    pub fn sensitivity(&self, e: f64) -> [f64; 3] {
        [
            e - self.e1,
            self.dt_s * e,
            (e - 2.0 * self.e1 + self.e2) / self.dt_s,
        ]
    }

    /// One sample with error `e`; returns the new output.
    pub fn step(&mut self, g: Gains, e: f64) -> f64 {
        let [dp, di, dd] = self.sensitivity(e);
        let du = g.kp * dp + g.ki * di + g.kd * dd;
        self.u = (self.u + du).clamp(self.u_min, self.u_max);
        self.e2 = self.e1;
        self.e1 = e;
        self.u
    }

    /// One sample with gains that may differ from the last sample's (see the module doc).
    pub fn step_tuned(&mut self, g: Gains, e: f64) -> f64 {
        self.integral = (self.integral + g.ki * self.dt_s * e).clamp(self.u_min, self.u_max);
        self.u = (g.kp * e + g.kd * (e - self.e1) / self.dt_s + self.integral)
            .clamp(self.u_min, self.u_max);
        self.e2 = self.e1;
        self.e1 = e;
        self.u
    }

    /// What `step_tuned` with error `e` would change per unit of each gain: `(e, dt e, (e - e1) / dt)`.
    pub fn tuned_sensitivity(&self, e: f64) -> [f64; 3] {
        [e, self.dt_s * e, (e - self.e1) / self.dt_s]
    }

    /// The current output.
    pub fn output(&self) -> f64 {
        self.u
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.e1 = 0.0;
        self.e2 = 0.0;
        self.u = 0.0;
        self.integral = 0.0;
    }
}
