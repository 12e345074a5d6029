//! The sky-hook reference model (paper Eq. 8) and its relatives.
//!
//! Signs follow skyloop's convention: a damper force is positive when it resists
//! compression (it pushes the body up), and compression rate is
//! `wheel velocity - body corner velocity`. A semi-active damper can only
//! dissipate: its force must have the sign of the compression rate.
//!
//! - Ideal sky-hook wants an upward body force `-c_sky * body_velocity`; the damper
//!   can give it when `body_velocity * (body_velocity - wheel_velocity) > 0` (Eq. 8's
//!   condition).
//!   - `OnOff`: there the damper acts as a plain damper of coefficient `c_sky`
//!     (force `c_sky * compression rate`, Eq. 8's `C_sky (z_s' - z_u')`), otherwise zero.
//!   - `Continuous`: there the force is the ideal `-c_sky * body_velocity`, otherwise zero.
//! - `Groundhook` wants a force on the wheel of `-c_ground * wheel_velocity`: a damper
//!   force of `c_ground * wheel_velocity` where the damper can give it.
//! - `Hybrid` blends continuous sky-hook and groundhook: `alpha * sky + (1 - alpha) * ground`.

/// Which reference law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SkyhookLaw {
    /// Eq. 8: relative damping switched between `c_sky` and zero.
    OnOff,
    /// The ideal sky-hook force where the damper can give it.
    Continuous,
    /// Groundhook: damping of the wheel's absolute motion.
    Groundhook,
    /// `alpha` sky-hook plus `1 - alpha` groundhook.
    Hybrid {
        /// Weight of sky-hook, in [0, 1].
        alpha: f64,
    },
}

/// A sky-hook reference: law and coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skyhook {
    /// The law.
    pub law: SkyhookLaw,
    /// Sky-hook damping (N s/m).
    pub c_sky_ns_per_m: f64,
    /// Groundhook damping (N s/m).
    pub c_ground_ns_per_m: f64,
}

impl Skyhook {
    /// The desired damper force at one corner (N, positive resisting compression)
    /// from the body corner's and the wheel's vertical velocities (m/s, up positive).
    pub fn force_n(&self, body_velocity_mps: f64, wheel_velocity_mps: f64) -> f64 {
        let relative = body_velocity_mps - wheel_velocity_mps;
        let sky_ok = body_velocity_mps * relative > 0.0;
        let sky = if sky_ok {
            -self.c_sky_ns_per_m * body_velocity_mps
        } else {
            0.0
        };
        // Compression rate is -relative; the damper force must share its sign.
        let ground_wanted = self.c_ground_ns_per_m * wheel_velocity_mps;
        let ground = if ground_wanted * -relative > 0.0 {
            ground_wanted
        } else {
            0.0
        };
        match self.law {
            SkyhookLaw::OnOff => {
                if sky_ok {
                    -self.c_sky_ns_per_m * relative
                } else {
                    0.0
                }
            }
            SkyhookLaw::Continuous => sky,
            SkyhookLaw::Groundhook => ground,
            SkyhookLaw::Hybrid { alpha } => alpha * sky + (1.0 - alpha) * ground,
        }
    }
}
