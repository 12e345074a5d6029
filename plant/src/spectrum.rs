//! Power spectral density by Welch's method (Hann window, 50 % overlap).
//!
//! One-sided and scaled so that the PSD integrates to the signal's variance, the
//! convention of ISO 8608 and of ride-comfort PSD plots.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// A one-sided PSD: `psd[k]` at `frequency[k]`, in signal units squared per frequency unit.
#[derive(Debug, Clone)]
pub struct Psd {
    /// Frequencies (cycles per sample unit: Hz for time, cycle/m for distance).
    pub frequency: Vec<f64>,
    /// Density at each frequency.
    pub psd: Vec<f64>,
}

/// Welch's estimate of `signal` sampled every `spacing` units, with segments of
/// `segment_len` samples (rounded down to a power of two, at least 16).
pub fn welch(signal: &[f64], spacing: f64, segment_len: usize) -> Psd {
    let mut n = 16usize;
    while n * 2 <= segment_len.min(signal.len()) {
        n *= 2;
    }
    let window: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        .collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let fft = FftPlanner::new().plan_fft_forward(n);
    let mut acc = vec![0.0; n / 2 + 1];
    let mut segments = 0usize;
    let mut buf = vec![Complex::new(0.0, 0.0); n];
    let mut start = 0;
    while start + n <= signal.len() {
        let seg = &signal[start..start + n];
        let mean = seg.iter().sum::<f64>() / n as f64;
        for i in 0..n {
            buf[i] = Complex::new((seg[i] - mean) * window[i], 0.0);
        }
        fft.process(&mut buf);
        for (k, a) in acc.iter_mut().enumerate() {
            *a += buf[k].norm_sqr();
        }
        segments += 1;
        start += n / 2;
    }
    let scale = spacing / (window_power * segments.max(1) as f64);
    let df = 1.0 / (n as f64 * spacing);
    let psd = acc
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let one_sided = if k == 0 || k == n / 2 { 1.0 } else { 2.0 };
            a * scale * one_sided
        })
        .collect();
    Psd {
        frequency: (0..=n / 2).map(|k| k as f64 * df).collect(),
        psd,
    }
}
