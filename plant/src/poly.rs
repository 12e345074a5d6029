//! Polynomials of small, fixed degree, evaluated without allocation.

use skyloop_core::params::{Checker, ParamError};

/// The most coefficients a parameter polynomial may have (degree 3).
pub const MAX_COEFFS: usize = 4;

/// `p0 + p1*x + p2*x^2 + ...`, coefficients in ascending powers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Poly {
    coeffs: [f64; MAX_COEFFS],
    len: usize,
}

impl Poly {
    /// A constant polynomial.
    pub const fn constant(c: f64) -> Self {
        Poly {
            coeffs: [c, 0.0, 0.0, 0.0],
            len: 1,
        }
    }

    /// Checks and builds a polynomial from a parameter file's array `key`.
    pub fn from_param(check: &Checker<'_>, key: &str, coeffs: &[f64]) -> Result<Self, ParamError> {
        if coeffs.is_empty() || coeffs.len() > MAX_COEFFS {
            return Err(check.error(
                key,
                format!(
                    "needs 1 to {MAX_COEFFS} coefficients [p0, p1, ...], got {}",
                    coeffs.len()
                ),
            ));
        }
        let mut p = Poly {
            coeffs: [0.0; MAX_COEFFS],
            len: coeffs.len(),
        };
        for (i, &c) in coeffs.iter().enumerate() {
            p.coeffs[i] = check.within(&format!("{key}[{i}]"), c, -1e9, 1e9)?;
        }
        Ok(p)
    }

    /// The value at `x` (Horner's rule).
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let mut acc = 0.0;
        for &c in self.coeffs[..self.len].iter().rev() {
            acc = acc * x + c;
        }
        acc
    }

    /// The coefficients, ascending powers.
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs[..self.len]
    }
}
