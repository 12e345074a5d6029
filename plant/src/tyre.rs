//! The lateral tyre: Pacejka's Magic Formula (the PAC2002 form, pure side slip)
//! with its load dependence, and the relaxation length of its transient.
//!
//! With `Fz0` the nominal load (FNOMIN times LFZO) and `dfz = (Fz - Fz0) / Fz0`:
//!
//! ```text
//! Ky    = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0)))     cornering stiffness (N/rad)
//! mu_y  = PDY1 + PDY2 dfz                           peak friction
//! D     = mu_y Fz,  C = PCY1,  B = Ky / (C D)
//! E     = PEY1 + PEY2 dfz  (at most 1)
//! Fy    = D sin(C atan(B a - E (B a - atan(B a))))
//! sigma = PTY1 R0 Fz0/FNOMIN sin(2 atan(Fz / (PTY2 Fz0)))   relaxation length (m)
//! ```
//!
//! Left out, because skyloop's car runs on a level road without camber or
//! braking: camber (PKY3, PDY3, PEY3/4), the shifts SHy and SVy (conicity and
//! ply steer, a few tens of newtons), and combined slip.
//!
//! Sign: the slip angle `a` is positive when the wheel points left of the way
//! its contact patch moves, and then the force is to the left (ISO 8855 y). The
//! .tir files' PKY1 is negative because their slip angle is measured the other
//! way round; the magnitude is what is kept here. A tyre carrying no load has
//! no grip.

use serde::Deserialize;

use skyloop_core::params::{Checker, ParamError};

/// Below this load (N) a tyre is taken as lifted: no lateral force.
pub const LIFTED_LOAD_N: f64 = 1.0;

/// A Magic Formula lateral tyre, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagicFormula {
    /// Nominal load Fz0, FNOMIN scaled by LFZO (N).
    pub nominal_load_n: f64,
    /// Free tyre radius R0 (m).
    pub unloaded_radius_m: f64,
    /// Shape factor C.
    pub pcy1: f64,
    /// Peak friction at the nominal load.
    pub pdy1: f64,
    /// Change of peak friction with load.
    pub pdy2: f64,
    /// Curvature at the nominal load.
    pub pey1: f64,
    /// Change of curvature with load.
    pub pey2: f64,
    /// Peak of cornering stiffness over nominal load (its magnitude).
    pub pky1: f64,
    /// Load, over nominal, at which the cornering stiffness peaks.
    pub pky2: f64,
    /// Peak relaxation length over R0.
    pub pty1: f64,
    /// Load, over nominal, at which the relaxation length peaks.
    pub pty2: f64,
    /// LFZO: the relaxation length scales with it as the nominal load does.
    pub lfzo: f64,
}

/// `sin(2 atan(x))` without trigonometry.
fn sin_2atan(x: f64) -> f64 {
    2.0 * x / (1.0 + x * x)
}

impl MagicFormula {
    /// Cornering stiffness at load `fz_n` (N/rad): the slope of the force at zero slip.
    pub fn cornering_stiffness_n_per_rad(&self, fz_n: f64) -> f64 {
        if fz_n < LIFTED_LOAD_N {
            return 0.0;
        }
        self.pky1 * self.nominal_load_n * sin_2atan(fz_n / (self.pky2 * self.nominal_load_n))
    }

    /// Peak friction coefficient at load `fz_n`.
    pub fn peak_friction(&self, fz_n: f64) -> f64 {
        let dfz = (fz_n - self.nominal_load_n) / self.nominal_load_n;
        (self.pdy1 + self.pdy2 * dfz).max(0.0)
    }

    /// Relaxation length at load `fz_n` (m): the distance rolled over which the
    /// force builds up to about 63 % of a step in slip.
    pub fn relaxation_length_m(&self, fz_n: f64) -> f64 {
        let x = fz_n.max(LIFTED_LOAD_N) / (self.pty2 * self.nominal_load_n);
        self.pty1 * self.unloaded_radius_m * self.lfzo * sin_2atan(x)
    }

    /// Steady-state lateral force (N) at slip angle `slip_rad` and load `fz_n`.
    pub fn lateral_force_n(&self, slip_rad: f64, fz_n: f64) -> f64 {
        if fz_n < LIFTED_LOAD_N {
            return 0.0;
        }
        let dfz = (fz_n - self.nominal_load_n) / self.nominal_load_n;
        let d = self.peak_friction(fz_n) * fz_n;
        if d <= 0.0 {
            return 0.0;
        }
        let c = self.pcy1;
        let b = self.cornering_stiffness_n_per_rad(fz_n) / (c * d);
        let e = (self.pey1 + self.pey2 * dfz).min(1.0);
        let x = b * slip_rad;
        d * (c * (x - e * (x - x.atan())).atan()).sin()
    }
}

/// The tyre table of a vehicle file, as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTyre {
    size: Option<String>,
    source: Option<String>,
    fnomin_n: f64,
    lfzo: f64,
    unloaded_radius_m: f64,
    pcy1: f64,
    pdy1: f64,
    pdy2: f64,
    pey1: f64,
    pey2: f64,
    pky1: f64,
    pky2: f64,
    pty1: f64,
    pty2: f64,
}

impl RawTyre {
    pub(crate) fn check(&self, c: &Checker<'_>) -> Result<MagicFormula, ParamError> {
        let _ = (&self.size, &self.source);
        let lfzo = c.within("lfzo", self.lfzo, 0.1, 10.0)?;
        let fnomin = c.within("fnomin_n", self.fnomin_n, 500.0, 100_000.0)?;
        let mf = MagicFormula {
            nominal_load_n: fnomin * lfzo,
            unloaded_radius_m: c.within("unloaded_radius_m", self.unloaded_radius_m, 0.1, 1.5)?,
            pcy1: c.within("pcy1", self.pcy1, 0.5, 2.0)?,
            pdy1: c.within("pdy1", self.pdy1, 0.1, 3.0)?,
            pdy2: c.within("pdy2", self.pdy2, -1.0, 1.0)?,
            pey1: c.within("pey1", self.pey1, -10.0, 1.0)?,
            pey2: c.within("pey2", self.pey2, -10.0, 10.0)?,
            // Magnitudes: the sign of a .tir file's PKY1 is its slip convention.
            pky1: c.within("pky1", self.pky1.abs(), 1.0, 100.0)?,
            pky2: c.within("pky2", self.pky2, 0.1, 10.0)?,
            pty1: c.within("pty1", self.pty1, 0.1, 10.0)?,
            pty2: c.within("pty2", self.pty2, 0.1, 10.0)?,
            lfzo,
        };
        Ok(mf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 225/75 R16 set of `plant/params/light_bus.toml`.
    fn tyre() -> MagicFormula {
        MagicFormula {
            nominal_load_n: 4000.0 * 1.449275362,
            unloaded_radius_m: 0.379,
            pcy1: 1.3223,
            pdy1: 1.0141,
            pdy2: -0.12274,
            pey1: -0.63772,
            pey2: -0.050782,
            pky1: 19.797,
            pky2: 1.7999,
            pty1: 1.9,
            pty2: 2.25,
            lfzo: 1.449275362,
        }
    }

    #[test]
    fn slope_at_zero_slip_is_the_cornering_stiffness() {
        let t = tyre();
        for fz in [1000.0, 4000.0, 7000.0, 10000.0] {
            let h = 1e-6;
            let slope = (t.lateral_force_n(h, fz) - t.lateral_force_n(-h, fz)) / (2.0 * h);
            let ky = t.cornering_stiffness_n_per_rad(fz);
            assert!(
                (slope - ky).abs() < 1e-4 * ky,
                "{fz} N: slope {slope} vs Ky {ky}"
            );
        }
    }

    #[test]
    fn force_peaks_at_the_friction_limit_and_is_odd() {
        let t = tyre();
        let fz = 7000.0;
        let peak = (0..2000)
            .map(|k| t.lateral_force_n(k as f64 * 1e-3, fz))
            .fold(0.0, f64::max);
        let d = t.peak_friction(fz) * fz;
        assert!((peak - d).abs() < 1e-3 * d, "peak {peak} vs D {d}");
        assert_eq!(t.lateral_force_n(-0.05, fz), -t.lateral_force_n(0.05, fz));
        assert_eq!(t.lateral_force_n(0.05, 0.0), 0.0);
    }

    #[test]
    fn stiffness_is_degressive_in_load() {
        // Why load transfer costs an axle grip: two tyres at Fz +/- dF give less
        // than two at Fz.
        let t = tyre();
        let (fz, df) = (7000.0, 2000.0);
        let pair =
            t.cornering_stiffness_n_per_rad(fz + df) + t.cornering_stiffness_n_per_rad(fz - df);
        assert!(pair < 2.0 * t.cornering_stiffness_n_per_rad(fz));
    }
}
