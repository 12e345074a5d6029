//! Roads: ISO 8608 random profiles and discrete events, under four wheel tracks.
//!
//! # ISO 8608 profiles
//!
//! The displacement PSD is `Gd(n) = Gd(n0) (n / n0)^-2` with `n0 = 0.1` cycle/m and
//! `Gd(n0)` the geometric mean of the class (A: 16e-6 m^3, each class 4x the one
//! before). A profile is the sum of sinusoids `sum sqrt(2 Gd(n_k) dn) cos(2 pi n_k x + phi_k)`
//! at the FFT's frequencies `n_k = k dn` with phases drawn from a ChaCha8 generator
//! seeded by the user, so the same seed gives the same road on every machine. The
//! band is 0.01 to 10 cycle/m: longer waves are gradients, not roughness, and a tyre's
//! contact patch filters shorter ones.
//!
//! # Tracks
//!
//! The rear tyres follow the front ones at a distance of one wheelbase, so the rear
//! input is the front one delayed by `wheelbase / speed`. Left and right share the
//! long waves and not the short ones: the right track is
//! `coh(n) * left + sqrt(1 - coh(n)^2) * independent`, with the coherence model
//! `coh(n) = exp(-coherence_decay * n * track_width)` (default decay 1.0: coherence
//! 0.84 at 0.1 cycle/m and 0.18 at 1 cycle/m for a 1.7 m track), a stated
//! assumption in the spirit of the isotropic road models that make coherence a
//! function of `n * track_width` alone.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// ISO 8608 reference spatial frequency (cycle/m).
pub const N0_CYCLES_PER_M: f64 = 0.1;
/// Lowest spatial frequency generated (cycle/m).
pub const N_MIN_CYCLES_PER_M: f64 = 0.01;
/// Highest spatial frequency generated (cycle/m).
pub const N_MAX_CYCLES_PER_M: f64 = 10.0;
/// Grid spacing of generated profiles (m): 2 cm, finer than the 2.2 cm a wheel covers
/// in 1 ms at 80 km/h.
pub const GRID_SPACING_M: f64 = 0.02;

/// An ISO 8608 road class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub enum RoadClass {
    /// Very good.
    A,
    /// Good.
    B,
    /// Average.
    C,
    /// Poor.
    D,
    /// Very poor.
    E,
    /// F.
    F,
    /// G.
    G,
    /// H.
    H,
}

impl RoadClass {
    /// All classes, best first.
    pub const ALL: [RoadClass; 8] = [
        RoadClass::A,
        RoadClass::B,
        RoadClass::C,
        RoadClass::D,
        RoadClass::E,
        RoadClass::F,
        RoadClass::G,
        RoadClass::H,
    ];

    /// Parses `A` to `H` (either case).
    pub fn parse(s: &str) -> Option<Self> {
        let i = match s.trim().to_ascii_uppercase().as_str() {
            "A" => 0,
            "B" => 1,
            "C" => 2,
            "D" => 3,
            "E" => 4,
            "F" => 5,
            "G" => 6,
            "H" => 7,
            _ => return None,
        };
        Some(Self::ALL[i])
    }

    fn index(self) -> i32 {
        Self::ALL.iter().position(|&c| c == self).unwrap_or(0) as i32
    }

    /// The class's geometric mean `Gd(n0)` (m^3).
    pub fn gd_n0_m3(self) -> f64 {
        16e-6 * 4f64.powi(self.index())
    }
}

/// Left and right tracks of a road, sampled on a regular grid.
#[derive(Debug, Clone)]
pub struct Profile {
    start_m: f64,
    spacing_m: f64,
    left_m: Vec<f64>,
    right_m: Vec<f64>,
}

impl Profile {
    /// An ISO 8608 profile covering `[start_m, start_m + length_m]`.
    pub fn iso8608(
        class: RoadClass,
        seed: u64,
        start_m: f64,
        length_m: f64,
        track_m: f64,
        coherence_decay: f64,
    ) -> Self {
        let spacing = GRID_SPACING_M;
        let needed = (length_m / spacing).ceil() as usize + 2;
        let n = needed.max(1024).next_power_of_two();
        let dn = 1.0 / (n as f64 * spacing);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut left = vec![Complex::new(0.0, 0.0); n];
        let mut right = vec![Complex::new(0.0, 0.0); n];
        let two_pi = 2.0 * std::f64::consts::PI;
        for k in 1..n / 2 {
            let phase_left = two_pi * rng.random::<f64>();
            let phase_other = two_pi * rng.random::<f64>();
            let nk = k as f64 * dn;
            if !(N_MIN_CYCLES_PER_M..=N_MAX_CYCLES_PER_M).contains(&nk) {
                continue;
            }
            let gd = class.gd_n0_m3() * (nk / N0_CYCLES_PER_M).powi(-2);
            let half_amplitude = 0.5 * (2.0 * gd * dn).sqrt();
            let coh = (-coherence_decay * nk * track_m).exp();
            let a = Complex::from_polar(half_amplitude, phase_left);
            let b = Complex::from_polar(half_amplitude, phase_other);
            left[k] = a;
            right[k] = a * coh + b * (1.0 - coh * coh).sqrt();
            left[n - k] = left[k].conj();
            right[n - k] = right[k].conj();
        }
        let ifft = FftPlanner::new().plan_fft_inverse(n);
        ifft.process(&mut left);
        ifft.process(&mut right);
        Profile {
            start_m,
            spacing_m: spacing,
            left_m: left[..needed].iter().map(|c| c.re).collect(),
            right_m: right[..needed].iter().map(|c| c.re).collect(),
        }
    }

    /// Grid spacing (m).
    pub fn spacing_m(&self) -> f64 {
        self.spacing_m
    }

    /// The left track's samples.
    pub fn left_m(&self) -> &[f64] {
        &self.left_m
    }

    /// The right track's samples.
    pub fn right_m(&self) -> &[f64] {
        &self.right_m
    }

    /// Height at distance `x_m` on the left (`right == false`) or right track,
    /// linearly interpolated; the end values hold beyond the grid.
    #[inline]
    pub fn height_m(&self, x_m: f64, right: bool) -> f64 {
        let track = if right { &self.right_m } else { &self.left_m };
        let pos = ((x_m - self.start_m) / self.spacing_m).max(0.0);
        let i = pos.floor() as usize;
        if i + 1 >= track.len() {
            return track[track.len() - 1];
        }
        let frac = pos - i as f64;
        track[i] + frac * (track[i + 1] - track[i])
    }
}

/// Which tracks a discrete event lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Tracks {
    /// Both tracks.
    #[default]
    Both,
    /// Left track only.
    Left,
    /// Right track only.
    Right,
}

impl Tracks {
    fn covers(self, right: bool) -> bool {
        match self {
            Tracks::Both => true,
            Tracks::Left => !right,
            Tracks::Right => right,
        }
    }
}

/// What the road is made of.
#[derive(Debug, Clone)]
pub enum Surface {
    /// A flat road.
    Flat,
    /// An ISO 8608 random profile.
    Random(Profile),
    /// A (1 - cos) bump of `height_m` and `length_m` starting at `at_m`.
    Bump {
        /// Start of the bump along the road (m).
        at_m: f64,
        /// Its length (m).
        length_m: f64,
        /// Its height (m).
        height_m: f64,
        /// The tracks it lies on.
        tracks: Tracks,
    },
    /// A pothole: flat bottom of `depth_m`, edges of `edge_m` with a half-cosine.
    Pothole {
        /// Start of the hole along the road (m).
        at_m: f64,
        /// Its length, edges included (m).
        length_m: f64,
        /// Its depth (m).
        depth_m: f64,
        /// Length of each edge (m).
        edge_m: f64,
        /// The tracks it lies on.
        tracks: Tracks,
    },
    /// A sine road, in phase on both tracks.
    Sine {
        /// Amplitude (m).
        amplitude_m: f64,
        /// Wavelength (m).
        wavelength_m: f64,
    },
}

/// A road under a car: a surface and the wheelbase that delays the rear tracks.
#[derive(Debug, Clone)]
pub struct Road {
    /// The surface.
    pub surface: Surface,
    /// Wheelbase (m).
    pub wheelbase_m: f64,
}

impl Road {
    /// The road height at distance `x_m` on one track.
    pub fn track_height_m(&self, x_m: f64, right: bool) -> f64 {
        use std::f64::consts::PI;
        match &self.surface {
            Surface::Flat => 0.0,
            Surface::Random(p) => p.height_m(x_m, right),
            Surface::Bump {
                at_m,
                length_m,
                height_m,
                tracks,
            } => {
                let s = x_m - at_m;
                if tracks.covers(right) && (0.0..=*length_m).contains(&s) {
                    0.5 * height_m * (1.0 - (2.0 * PI * s / length_m).cos())
                } else {
                    0.0
                }
            }
            Surface::Pothole {
                at_m,
                length_m,
                depth_m,
                edge_m,
                tracks,
            } => {
                let s = x_m - at_m;
                if !tracks.covers(right) || !(0.0..=*length_m).contains(&s) {
                    return 0.0;
                }
                let edge = edge_m.min(0.5 * length_m);
                let from_edge = s.min(length_m - s);
                if from_edge >= edge {
                    -depth_m
                } else {
                    -0.5 * depth_m * (1.0 - (PI * from_edge / edge).cos())
                }
            }
            Surface::Sine {
                amplitude_m,
                wavelength_m,
            } => amplitude_m * (2.0 * PI * x_m / wavelength_m).sin(),
        }
    }

    /// Heights under the four tyres (fl, fr, rl, rr) with the front axle at `x_front_m`.
    pub fn heights_m(&self, x_front_m: f64) -> [f64; 4] {
        let x_rear = x_front_m - self.wheelbase_m;
        [
            self.track_height_m(x_front_m, false),
            self.track_height_m(x_front_m, true),
            self.track_height_m(x_rear, false),
            self.track_height_m(x_rear, true),
        ]
    }
}
