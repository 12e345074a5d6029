//! Ride comfort: the ISO 2631-1 frequency weighting Wk for vertical whole-body
//! vibration, with the filter parameters of ISO 8041 (band limits 0.4 and
//! 100 Hz with Q = 1/sqrt(2); a-v transition f3 = f4 = 12.5 Hz, Q4 = 0.63; upward
//! step f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91; gain 1).
//!
//! A recorded signal can be weighted in the frequency domain, by the exact
//! magnitude `|Wk(j 2 pi f)|` at each FFT bin ([`wk_weighted_rms`]): no
//! discretisation error and no filter start-up transient, but the whole record
//! in memory. A run's summary uses [`WkFilter`] instead, the same four sections
//! as digital biquads, so its memory does not grow with the run's duration.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// `|Wk(j 2 pi f)|`.
pub fn wk_magnitude(f_hz: f64) -> f64 {
    use std::f64::consts::{FRAC_1_SQRT_2, PI};
    if f_hz <= 0.0 {
        return 0.0;
    }
    let s = Complex::new(0.0, 2.0 * PI * f_hz);
    let w = |f: f64| 2.0 * PI * f;
    let (w1, w2, w3, w4, w5, w6) = (w(0.4), w(100.0), w(12.5), w(12.5), w(2.37), w(3.35));
    let (q1, q2, q4, q5, q6) = (FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.63, 0.91, 0.91);
    let high = s * s / (s * s + s * w1 / q1 + w1 * w1);
    let low = Complex::new(w2 * w2, 0.0) / (s * s + s * w2 / q2 + w2 * w2);
    let transition = (1.0 + s / w3) / (1.0 + s / (q4 * w4) + s * s / (w4 * w4));
    let step = (1.0 + s / (q5 * w5) + s * s / (w5 * w5))
        / (1.0 + s / (q6 * w6) + s * s / (w6 * w6))
        * (w5 * w5 / (w6 * w6));
    (high * low * transition * step).norm()
}

/// The Wk-weighted RMS of an acceleration record sampled every `dt_s` (m/s^2).
pub fn wk_weighted_rms(accel_mps2: &[f64], dt_s: f64) -> f64 {
    let n = accel_mps2.len();
    if n < 2 {
        return 0.0;
    }
    let mut buf: Vec<Complex<f64>> = accel_mps2.iter().map(|&a| Complex::new(a, 0.0)).collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = 1.0 / (n as f64 * dt_s);
    let mut power = 0.0;
    for (k, x) in buf.iter().enumerate() {
        // Bin k and bin n - k are the same |f|.
        let f = k.min(n - k) as f64 * df;
        power += x.norm_sqr() * wk_magnitude(f).powi(2);
    }
    (power / (n as f64 * n as f64)).sqrt()
}

/// One second-order section `(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`,
/// in transposed direct form II.
#[derive(Debug, Clone, Copy, Default)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// The bilinear transform of the analog section `(n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0)`,
    /// prewarped so that the digital response equals the analog one at `w_rad` exactly.
    fn bilinear(n: [f64; 3], d: [f64; 3], w_rad: f64, dt_s: f64) -> Self {
        let k = w_rad / (w_rad * dt_s / 2.0).tan();
        let k2 = k * k;
        let at = |c: [f64; 3]| {
            [
                c[2] * k2 + c[1] * k + c[0],
                2.0 * (c[0] - c[2] * k2),
                c[2] * k2 - c[1] * k + c[0],
            ]
        };
        let (nb, da) = (at(n), at(d));
        Biquad {
            b: [nb[0] / da[0], nb[1] / da[0], nb[2] / da[0]],
            a: [da[1] / da[0], da[2] / da[0]],
            z: [0.0; 2],
        }
    }

    #[inline]
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// The Wk weighting as a running filter: one sample in, one weighted sample out,
/// and the running weighted RMS. Each section is prewarped at its own corner, so
/// the band limits sit where ISO 8041 puts them; at a 1 kHz rate the response is
/// within 1 % of `|Wk|` up to 40 Hz, where nearly all of a car body's energy lies.
#[derive(Debug, Clone, Copy)]
pub struct WkFilter {
    sections: [Biquad; 4],
    sum_sq: f64,
    samples: u64,
}

impl WkFilter {
    /// A filter for samples every `dt_s`, at rest.
    pub fn new(dt_s: f64) -> Self {
        use std::f64::consts::{FRAC_1_SQRT_2, PI};
        let w = |f: f64| 2.0 * PI * f;
        let (w1, w2, w3, w4, w5, w6) = (w(0.4), w(100.0), w(12.5), w(12.5), w(2.37), w(3.35));
        let (q1, q2, q4, q5, q6) = (FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.63, 0.91, 0.91);
        // Coefficients as [s^0, s^1, s^2].
        let high = Biquad::bilinear([0.0, 0.0, 1.0], [w1 * w1, w1 / q1, 1.0], w1, dt_s);
        let low = Biquad::bilinear([w2 * w2, 0.0, 0.0], [w2 * w2, w2 / q2, 1.0], w2, dt_s);
        let transition = Biquad::bilinear(
            [1.0, 1.0 / w3, 0.0],
            [1.0, 1.0 / (q4 * w4), 1.0 / (w4 * w4)],
            w4,
            dt_s,
        );
        let g = w5 * w5 / (w6 * w6);
        let step = Biquad::bilinear(
            [g, g / (q5 * w5), g / (w5 * w5)],
            [1.0, 1.0 / (q6 * w6), 1.0 / (w6 * w6)],
            (w5 * w6).sqrt(),
            dt_s,
        );
        WkFilter {
            sections: [high, low, transition, step],
            sum_sq: 0.0,
            samples: 0,
        }
    }

    /// Weights one sample and adds it to the running RMS; returns the weighted sample.
    #[inline]
    pub fn push(&mut self, accel_mps2: f64) -> f64 {
        let y = self.sections.iter_mut().fold(accel_mps2, |x, s| s.step(x));
        self.sum_sq += y * y;
        self.samples += 1;
        y
    }

    /// The weighted RMS of every sample so far (m/s^2); 0 before the first.
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.samples.max(1) as f64).sqrt()
    }
}
