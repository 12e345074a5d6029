//! Dampers: the Spencer phenomenological MR damper and a passive baseline.
//!
//! # Spencer model (paper Eq. 7, Spencer et al. 1997)
//!
//! With damper displacement `x` (compression positive) and velocity `v = dx/dt`:
//!
//! ```text
//! F     = c1 * dy/dt + k1 * (x - x0)
//! dy/dt = (alpha * z + c0 * v + k0 * (x - y)) / (c0 + c1)
//! dz/dt = -gamma * |v - dy/dt| * z * |z|^(n-1) - beta * (v - dy/dt) * |z|^n + a * (v - dy/dt)
//! di_eff/dt = -eta * (i_eff - i_cmd),    i_cmd clamped to [0, current_max_a]
//! ```
//!
//! `alpha`, `c0` and `c1` are polynomials in the effective current `i_eff`.
//!
//! # Integration
//!
//! `z` relaxes at a rate of about `2 |v| sqrt(a (beta + gamma))`: near 1.9e5 1/s at
//! 2 m/s for the Spencer set, far too stiff for an explicit step of 100 us. Each
//! substep therefore takes `i_eff` exactly for a command held over the substep,
//! then `z` by backward Euler (a scalar root, closed form for `n = 2`; see
//! `implicit_z`) with `u = v - dy/dt` from the substep's start, then `y` by
//! implicit Euler (it is linear in `y`).

use std::path::Path;

use serde::Deserialize;

use crate::poly::Poly;
use skyloop_core::params::{parse_toml, read_file, Checker, ParamError};

/// A checked Spencer MR damper parameter set, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrParams {
    /// Bouc-Wen `A` (dimensionless).
    pub a: f64,
    /// Bouc-Wen `beta` (1/m^2).
    pub beta_per_m2: f64,
    /// Bouc-Wen `gamma` (1/m^2).
    pub gamma_per_m2: f64,
    /// Bouc-Wen exponent `n`.
    pub n: f64,
    /// Stiffness in series with the internal damper `c0` (N/m).
    pub k0_n_per_m: f64,
    /// Accumulator stiffness (N/m).
    pub k1_n_per_m: f64,
    /// Accumulator reference displacement (m).
    pub x0_m: f64,
    /// Coil and driver lag (1/s).
    pub eta_per_s: f64,
    /// Largest current the driver delivers (A).
    pub current_max_a: f64,
    /// Bouc-Wen force gain against effective current (N/m at `i` A).
    pub alpha_n_per_m: Poly,
    /// Post-yield viscous damping against effective current (N s/m).
    pub c0_ns_per_m: Poly,
    /// Low-velocity roll-off damping against effective current (N s/m).
    pub c1_ns_per_m: Poly,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMrParams {
    name: Option<String>,
    source: Option<String>,
    a: f64,
    beta_per_m2: f64,
    gamma_per_m2: f64,
    n: f64,
    k0_n_per_m: f64,
    k1_n_per_m: f64,
    x0_m: f64,
    eta_per_s: f64,
    current_max_a: f64,
    alpha_n_per_m: Vec<f64>,
    c0_ns_per_m: Vec<f64>,
    c1_ns_per_m: Vec<f64>,
}

impl MrParams {
    /// Loads and checks an MR damper parameter file.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        Self::parse(path, &read_file(path)?)
    }

    /// Parses and checks MR damper parameters that came from `path` (named in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self, ParamError> {
        let raw: RawMrParams = parse_toml(path, text)?;
        let _ = (&raw.name, &raw.source);
        let c = Checker::with_text(path, text);
        let p = MrParams {
            // Ranges that hold every published Spencer fit with margin (Table 1: a 31,
            // beta and gamma ~3e6 1/m^2; Spencer 1997: k0 4.7e3 N/m, eta 190 1/s).
            a: c.within("a", raw.a, 1e-3, 1e4)?,
            beta_per_m2: c.within("beta_per_m2", raw.beta_per_m2, -1e10, 1e10)?,
            gamma_per_m2: c.within("gamma_per_m2", raw.gamma_per_m2, 0.0, 1e10)?,
            n: c.within("n", raw.n, 1.0, 10.0)?,
            k0_n_per_m: c.within("k0_n_per_m", raw.k0_n_per_m, 0.0, 1e7)?,
            k1_n_per_m: c.within("k1_n_per_m", raw.k1_n_per_m, 0.0, 1e7)?,
            x0_m: c.within("x0_m", raw.x0_m, -1.0, 1.0)?,
            eta_per_s: c.within("eta_per_s", raw.eta_per_s, 1.0, 1e5)?,
            current_max_a: c.within("current_max_a", raw.current_max_a, 0.01, 20.0)?,
            alpha_n_per_m: Poly::from_param(&c, "alpha_n_per_m", &raw.alpha_n_per_m)?,
            c0_ns_per_m: Poly::from_param(&c, "c0_ns_per_m", &raw.c0_ns_per_m)?,
            c1_ns_per_m: Poly::from_param(&c, "c1_ns_per_m", &raw.c1_ns_per_m)?,
        };
        if p.gamma_per_m2 < p.beta_per_m2.abs() {
            // The implicit Bouc-Wen step needs it; both shipped sets have it.
            return Err(c.error(
                "gamma_per_m2",
                "must be at least |beta_per_m2| (a hardening or neutral Bouc-Wen loop)",
            ));
        }
        // The model is only physical where these stay positive over the current range.
        for k in 0..=20 {
            let i = p.current_max_a * k as f64 / 20.0;
            if p.alpha_n_per_m.eval(i) < 0.0 {
                return Err(c.error("alpha_n_per_m", format!("is negative at {i:.3} A")));
            }
            if p.c0_ns_per_m.eval(i) <= 0.0 {
                return Err(c.error("c0_ns_per_m", format!("is not positive at {i:.3} A")));
            }
            if p.c1_ns_per_m.eval(i) <= 0.0 {
                return Err(c.error("c1_ns_per_m", format!("is not positive at {i:.3} A")));
            }
        }
        Ok(p)
    }

    /// The saturated value of `z` at steady motion, `(a / (beta + gamma))^(1/n)` (m).
    pub fn z_max_m(&self) -> f64 {
        (self.a / (self.beta_per_m2 + self.gamma_per_m2)).powf(1.0 / self.n)
    }

    /// Clamps a command to what the driver can deliver; NaN becomes zero current.
    #[inline]
    pub fn clamp_current_a(&self, current_a: f64) -> f64 {
        if current_a.is_nan() {
            0.0
        } else {
            current_a.clamp(0.0, self.current_max_a)
        }
    }
}

/// The internal state of one MR damper.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MrState {
    /// Internal displacement `y` (m).
    pub y_m: f64,
    /// Bouc-Wen evolutionary variable `z` (m).
    pub z_m: f64,
    /// Effective (lagged) coil current (A).
    pub current_eff_a: f64,
}

impl MrState {
    /// At rest with the effective current already at `current_a`.
    pub fn at_rest(params: &MrParams, current_a: f64) -> Self {
        MrState {
            y_m: 0.0,
            z_m: 0.0,
            current_eff_a: params.clamp_current_a(current_a),
        }
    }
}

/// Per-substep constants, computed once for a step length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MrStepper {
    h_s: f64,
    current_decay: f64,
}

impl MrStepper {
    /// Constants for substeps of `h_s` seconds.
    pub fn new(params: &MrParams, h_s: f64) -> Self {
        MrStepper {
            h_s,
            current_decay: (-params.eta_per_s * h_s).exp(),
        }
    }

    /// The substep length (s).
    pub fn step_s(&self) -> f64 {
        self.h_s
    }

    /// Advances `state` by one substep with the damper at `x_m`, moving at `v_mps`,
    /// under command `current_cmd_a`, and returns the force (N, positive resisting compression).
    #[inline]
    pub fn advance(
        &self,
        p: &MrParams,
        s: &mut MrState,
        x_m: f64,
        v_mps: f64,
        current_cmd_a: f64,
    ) -> f64 {
        let h = self.h_s;
        let cmd = p.clamp_current_a(current_cmd_a);
        s.current_eff_a = cmd + (s.current_eff_a - cmd) * self.current_decay;
        let i = s.current_eff_a;
        let alpha = p.alpha_n_per_m.eval(i);
        let c0 = p.c0_ns_per_m.eval(i);
        let c1 = p.c1_ns_per_m.eval(i);
        let inv_c = 1.0 / (c0 + c1);

        let y_rate = (alpha * s.z_m + c0 * v_mps + p.k0_n_per_m * (x_m - s.y_m)) * inv_c;
        s.z_m = implicit_z(p, s.z_m, v_mps - y_rate, h);

        let k0h = p.k0_n_per_m * inv_c * h;
        s.y_m =
            (s.y_m + h * (alpha * s.z_m + c0 * v_mps + p.k0_n_per_m * x_m) * inv_c) / (1.0 + k0h);
        let y_rate = (alpha * s.z_m + c0 * v_mps + p.k0_n_per_m * (x_m - s.y_m)) * inv_c;
        c1 * y_rate + p.k1_n_per_m * (x_m - p.x0_m)
    }
}

/// One backward-Euler step of the Bouc-Wen equation for `z` with `u = v - dy/dt`
/// held over the step: the root of
/// `g(z') = z' - z - h (a u - gamma |u| z' |z'|^(n-1) - beta u |z'|^n) = 0`.
///
/// `g` rises monotonically while `gamma >= |beta|` (checked at load), so the root
/// is unique, has the sign of `z + h a u`, and never leaves the band
/// `[-max(|z|, z_max), max(|z|, z_max)]`, whatever `h`. For `n = 2` it is the root of
/// a quadratic; otherwise Newton's method on `|z'|` converges monotonically from `|c|`.
#[inline]
fn implicit_z(p: &MrParams, z: f64, u: f64, h: f64) -> f64 {
    let c = z + h * p.a * u;
    if c == 0.0 {
        return 0.0;
    }
    let sign = c.signum();
    let a2 = h * (p.gamma_per_m2 * u.abs() + p.beta_per_m2 * u * sign);
    if p.n == 2.0 {
        // a2 w^2 + w - |c| = 0 for w = |z'|, in the form that does not cancel.
        return sign * 2.0 * c.abs() / (1.0 + (1.0 + 4.0 * a2 * c.abs()).sqrt());
    }
    // w + a2 w^n = |c|: the residual is convex and rising in w, so Newton from w = |c| descends to the root.
    let target = c.abs();
    let mut w = target;
    for _ in 0..30 {
        let wn1 = w.powf(p.n - 1.0);
        let g = w + a2 * wn1 * w - target;
        let dg = 1.0 + p.n * a2 * wn1;
        let next = (w - g / dg).max(0.0);
        if (next - w).abs() <= 1e-15 * target.max(1e-12) {
            w = next;
            break;
        }
        w = next;
    }
    sign * w
}

/// A passive bilinear damper: one coefficient in compression, one in rebound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassiveDamper {
    /// Damping while compressing, `v > 0` (N s/m).
    pub compression_ns_per_m: f64,
    /// Damping while extending, `v < 0` (N s/m).
    pub rebound_ns_per_m: f64,
}

impl PassiveDamper {
    /// A linear damper with the same coefficient both ways.
    pub fn linear(damping_ns_per_m: f64) -> Self {
        PassiveDamper {
            compression_ns_per_m: damping_ns_per_m,
            rebound_ns_per_m: damping_ns_per_m,
        }
    }

    /// The force at velocity `v_mps` (N, positive resisting compression).
    #[inline]
    pub fn force_n(&self, v_mps: f64) -> f64 {
        if v_mps > 0.0 {
            self.compression_ns_per_m * v_mps
        } else {
            self.rebound_ns_per_m * v_mps
        }
    }
}

/// The damper fitted at one corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damper {
    /// A passive damper; it ignores the current command.
    Passive(PassiveDamper),
    /// A magneto-rheological damper driven by the current command.
    Mr(MrParams),
}

/// One row of a damper bench run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchSample {
    /// Time since the start (s).
    pub t_s: f64,
    /// Piston displacement (m).
    pub x_m: f64,
    /// Piston velocity (m/s).
    pub v_mps: f64,
    /// Damper force (N).
    pub force_n: f64,
}

/// A sine excitation `x = amplitude * sin(2 pi f t)` as on a damper test rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SineBench {
    /// Stroke amplitude (m).
    pub amplitude_m: f64,
    /// Excitation frequency (Hz).
    pub frequency_hz: f64,
    /// Number of full cycles.
    pub cycles: f64,
    /// Sample period of the output (s); the paper's bench and skyloop's loop use 1 ms.
    pub sample_period_s: f64,
    /// Internal substeps per sample.
    pub substeps: u32,
}

impl SineBench {
    /// Runs the bench at a constant current command from rest (`y = z = 0`,
    /// `i_eff` at the command) and calls `sink` with every sample, `t = 0` included.
    pub fn run(&self, p: &MrParams, current_a: f64, mut sink: impl FnMut(BenchSample)) {
        let w = 2.0 * std::f64::consts::PI * self.frequency_hz;
        let h = self.sample_period_s / self.substeps as f64;
        let stepper = MrStepper::new(p, h);
        let mut s = MrState::at_rest(p, current_a);
        let samples =
            (self.cycles / self.frequency_hz / self.sample_period_s + 1e-9).floor() as u64;
        let motion = |t: f64| {
            (
                self.amplitude_m * (w * t).sin(),
                self.amplitude_m * w * (w * t).cos(),
            )
        };
        // The force at t = 0 from the initial state, before any time has passed.
        let (x, v) = motion(0.0);
        let mut force_n = initial_force(p, &s, x, v);
        sink(BenchSample {
            t_s: 0.0,
            x_m: x,
            v_mps: v,
            force_n,
        });
        for k in 1..=samples {
            for j in 1..=self.substeps {
                let t = (k - 1) as f64 * self.sample_period_s + j as f64 * h;
                let (x, v) = motion(t);
                force_n = stepper.advance(p, &mut s, x, v, current_a);
            }
            let t = k as f64 * self.sample_period_s;
            let (x, v) = motion(t);
            sink(BenchSample {
                t_s: t,
                x_m: x,
                v_mps: v,
                force_n,
            });
        }
    }
}

/// The Spencer force for a state without advancing it.
pub fn initial_force(p: &MrParams, s: &MrState, x_m: f64, v_mps: f64) -> f64 {
    let i = s.current_eff_a;
    let (alpha, c0, c1) = (
        p.alpha_n_per_m.eval(i),
        p.c0_ns_per_m.eval(i),
        p.c1_ns_per_m.eval(i),
    );
    let y_rate = (alpha * s.z_m + c0 * v_mps + p.k0_n_per_m * (x_m - s.y_m)) / (c0 + c1);
    c1 * y_rate + p.k1_n_per_m * (x_m - p.x0_m)
}
