//! The ECU's model of an MR damper: Spencer's phenomenological model (the
//! paper's Eq. 7) with its coefficients polynomial in the coil current, stepped
//! once per control cycle.
//!
//! This is the controller's own code, separate from the plant's damper: it runs
//! on the ECU's calibration and its one step per cycle (the plant integrates with
//! substeps). The Bouc-Wen variable `z` is advanced by backward Euler, whose
//! root lies in the band `|z| <= max(|z|, z_max)` at any step, so the model stays
//! bounded at the ECU's coarse 1 ms step.

use serde::Deserialize;
use skyloop_core::params::{Checker, ParamError};

/// The most coefficients of a current polynomial (degree 3).
const MAX_COEFFS: usize = 4;

/// A polynomial in the effective current, coefficients ascending.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentPoly {
    coeffs: [f64; MAX_COEFFS],
}

impl CurrentPoly {
    fn check(c: &Checker<'_>, key: &str, v: &[f64]) -> Result<Self, ParamError> {
        if v.is_empty() || v.len() > MAX_COEFFS {
            return Err(c.error(
                key,
                format!("needs 1 to {MAX_COEFFS} coefficients, got {}", v.len()),
            ));
        }
        let mut coeffs = [0.0; MAX_COEFFS];
        for (i, &x) in v.iter().enumerate() {
            coeffs[i] = c.within(&format!("{key}[{i}]"), x, -1e9, 1e9)?;
        }
        Ok(CurrentPoly { coeffs })
    }

    /// The value at `current_a` (Horner's rule).
    #[inline]
    pub fn at(&self, current_a: f64) -> f64 {
        self.coeffs
            .iter()
            .rev()
            .fold(0.0, |acc, &c| acc * current_a + c)
    }
}

/// The ECU's damper parameters, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DamperMap {
    /// Bouc-Wen `A` (dimensionless).
    pub a: f64,
    /// Bouc-Wen `beta` (1/m^2).
    pub beta_per_m2: f64,
    /// Bouc-Wen `gamma` (1/m^2).
    pub gamma_per_m2: f64,
    /// Accumulator stiffness `k1` (N/m).
    pub k1_n_per_m: f64,
    /// Internal stiffness `k0` (N/m).
    pub k0_n_per_m: f64,
    /// Coil lag `eta` (1/s).
    pub eta_per_s: f64,
    /// The driver's largest current (A).
    pub current_max_a: f64,
    /// `alpha(i)` (N/m).
    pub alpha_n_per_m: CurrentPoly,
    /// `c0(i)` (N s/m).
    pub c0_ns_per_m: CurrentPoly,
    /// `c1(i)` (N s/m).
    pub c1_ns_per_m: CurrentPoly,
}

/// The `[damper]` table of a calibration file (exponent `n` fixed at 2).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawDamperMap {
    a: f64,
    beta_per_m2: f64,
    gamma_per_m2: f64,
    k0_n_per_m: f64,
    k1_n_per_m: f64,
    eta_per_s: f64,
    current_max_a: f64,
    alpha_n_per_m: Vec<f64>,
    c0_ns_per_m: Vec<f64>,
    c1_ns_per_m: Vec<f64>,
}

impl DamperMap {
    pub(crate) fn check(c: &Checker<'_>, r: &RawDamperMap) -> Result<Self, ParamError> {
        let m = DamperMap {
            a: c.within("a", r.a, 1e-3, 1e4)?,
            beta_per_m2: c.within("beta_per_m2", r.beta_per_m2, -1e12, 1e12)?,
            gamma_per_m2: c.within("gamma_per_m2", r.gamma_per_m2, 0.0, 1e12)?,
            k0_n_per_m: c.within("k0_n_per_m", r.k0_n_per_m, 0.0, 1e8)?,
            k1_n_per_m: c.within("k1_n_per_m", r.k1_n_per_m, 0.0, 1e8)?,
            eta_per_s: c.within("eta_per_s", r.eta_per_s, 1.0, 1e5)?,
            current_max_a: c.within("current_max_a", r.current_max_a, 0.01, 20.0)?,
            alpha_n_per_m: CurrentPoly::check(c, "alpha_n_per_m", &r.alpha_n_per_m)?,
            c0_ns_per_m: CurrentPoly::check(c, "c0_ns_per_m", &r.c0_ns_per_m)?,
            c1_ns_per_m: CurrentPoly::check(c, "c1_ns_per_m", &r.c1_ns_per_m)?,
        };
        if m.gamma_per_m2 < m.beta_per_m2.abs() {
            return Err(c.error(
                "gamma_per_m2",
                "must be at least |beta_per_m2| (the backward-Euler step needs a unique root)",
            ));
        }
        for k in 0..=20 {
            let i = m.current_max_a * k as f64 / 20.0;
            if m.alpha_n_per_m.at(i) < 0.0
                || m.c0_ns_per_m.at(i) <= 0.0
                || m.c1_ns_per_m.at(i) <= 0.0
            {
                return Err(c.error("alpha_n_per_m", format!("alpha must be >= 0 and c0, c1 > 0 over [0, current_max_a]; not at {i:.3} A")));
            }
        }
        Ok(m)
    }

    /// Clamps a current to the driver's range; NaN reads as 0 A.
    #[inline]
    pub fn clamp_a(&self, current_a: f64) -> f64 {
        if current_a.is_nan() {
            0.0
        } else {
            current_a.clamp(0.0, self.current_max_a)
        }
    }

    /// Every force coefficient (`alpha`, `c0`, `c1`, `k0`, `k1`) times `factor`.
    pub fn scaled(mut self, factor: f64) -> Self {
        for p in [
            &mut self.alpha_n_per_m,
            &mut self.c0_ns_per_m,
            &mut self.c1_ns_per_m,
        ] {
            for c in p.coeffs.iter_mut() {
                *c *= factor;
            }
        }
        self.k0_n_per_m *= factor;
        self.k1_n_per_m *= factor;
        self
    }
}

/// The model's internal state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DamperModelState {
    /// Internal displacement `y` (m).
    pub y_m: f64,
    /// Bouc-Wen `z` (m).
    pub z_m: f64,
    /// Effective coil current (A).
    pub current_eff_a: f64,
}

impl DamperMap {
    /// Advances `s` by `h_s` with the damper at deflection `x_m` moving at `v_mps`
    /// under command `current_cmd_a`; returns the force without the accumulator
    /// preload (N, positive resisting compression).
    #[inline]
    pub fn advance(
        &self,
        s: &mut DamperModelState,
        h_s: f64,
        x_m: f64,
        v_mps: f64,
        current_cmd_a: f64,
    ) -> f64 {
        let cmd = self.clamp_a(current_cmd_a);
        // The inverse's predictions start at the commanded current: no lag to advance.
        if s.current_eff_a != cmd {
            s.current_eff_a = cmd + (s.current_eff_a - cmd) * (-self.eta_per_s * h_s).exp();
        }
        let i = s.current_eff_a;
        let (alpha, c0, c1) = (
            self.alpha_n_per_m.at(i),
            self.c0_ns_per_m.at(i),
            self.c1_ns_per_m.at(i),
        );
        let y_rate =
            |z: f64, y: f64| (alpha * z + c0 * v_mps + self.k0_n_per_m * (x_m - y)) / (c0 + c1);
        // Backward Euler for z with u = v - dy/dt held over the step: for n = 2,
        // |z'| is the positive root of a quadratic, taken in the form that does not cancel.
        let u = v_mps - y_rate(s.z_m, s.y_m);
        let c = s.z_m + h_s * self.a * u;
        s.z_m = if c == 0.0 {
            0.0
        } else {
            let q = h_s * (self.gamma_per_m2 * u.abs() + self.beta_per_m2 * u * c.signum());
            c.signum() * 2.0 * c.abs() / (1.0 + (1.0 + 4.0 * q * c.abs()).sqrt())
        };
        // Implicit Euler for y, linear in y'.
        let k = self.k0_n_per_m / (c0 + c1);
        s.y_m = (s.y_m + h_s * (alpha * s.z_m + c0 * v_mps + self.k0_n_per_m * x_m) / (c0 + c1))
            / (1.0 + k * h_s);
        c1 * y_rate(s.z_m, s.y_m) + self.k1_n_per_m * x_m
    }
}
