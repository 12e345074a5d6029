//! A first-order low-pass filter, discretised exactly for a held input:
//! `y(k+1) = y(k) + a (x(k) - y(k))` with `a = 1 - exp(-2 pi f_c dt)`.

/// First-order low-pass, starting at its first input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    a: f64,
    y: Option<f64>,
}

impl LowPass {
    /// A filter with corner `corner_hz` stepped every `dt_s`; a corner of 0 passes everything.
    pub fn new(corner_hz: f64, dt_s: f64) -> Self {
        let a = if corner_hz > 0.0 {
            1.0 - (-2.0 * std::f64::consts::PI * corner_hz * dt_s).exp()
        } else {
            1.0
        };
        LowPass { a, y: None }
    }

    /// One sample in, one out.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.y.map(|y| y + self.a * (x - y)).unwrap_or(x);
        self.y = Some(y);
        y
    }

    /// Forgets its state; the next input starts it again.
    pub fn reset(&mut self) {
        self.y = None;
    }
}
