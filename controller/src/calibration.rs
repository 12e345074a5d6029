//! The ECU's calibration: the vehicle and the dampers as the controller knows
//! them, read from its own file (`controller/params/*.toml`).
//!
//! A real ECU is flashed with a calibration measured on a car of the type, not
//! with the car under test; the two can differ (tolerances, wear, a damper from
//! another batch). Keeping the calibration apart from the plant's parameter files
//! lets a schedule give the controller a car that is not quite the one it drives.

use std::path::Path;

use serde::Deserialize;
use skyloop_core::corner::CORNERS;
use skyloop_core::params::{parse_toml, read_file, Checker, ParamError};

use crate::damper_map::DamperMap;

/// What the ECU knows of one axle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxleCalibration {
    /// Track width (m).
    pub track_m: f64,
    /// Suspension spring rate per corner, at the wheel (N/m).
    pub spring_rate_n_per_m: f64,
    /// Anti-roll bar rate, at the wheel, per corner of a pair (N/m).
    pub anti_roll_bar_rate_n_per_m: f64,
    /// Tyre vertical stiffness (N/m).
    pub tyre_stiffness_n_per_m: f64,
}

/// The ECU's calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Distance from the centre of gravity to the front axle (m).
    pub cg_to_front_axle_m: f64,
    /// Distance from the centre of gravity to the rear axle (m).
    pub cg_to_rear_axle_m: f64,
    /// The front axle.
    pub front: AxleCalibration,
    /// The rear axle.
    pub rear: AxleCalibration,
    /// The damper model the inverse runs.
    pub damper: DamperMap,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCalibration {
    name: Option<String>,
    source: Option<String>,
    cg_to_front_axle_m: f64,
    cg_to_rear_axle_m: f64,
    front: RawAxle,
    rear: RawAxle,
    damper: crate::damper_map::RawDamperMap,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxle {
    track_m: f64,
    spring_rate_n_per_m: f64,
    anti_roll_bar_rate_n_per_m: f64,
    tyre_stiffness_n_per_m: f64,
}

fn axle(c: &Checker<'_>, r: &RawAxle) -> Result<AxleCalibration, ParamError> {
    Ok(AxleCalibration {
        track_m: c.within("track_m", r.track_m, 0.5, 3.0)?,
        spring_rate_n_per_m: c.within("spring_rate_n_per_m", r.spring_rate_n_per_m, 1e3, 1e7)?,
        anti_roll_bar_rate_n_per_m: c.within(
            "anti_roll_bar_rate_n_per_m",
            r.anti_roll_bar_rate_n_per_m,
            0.0,
            1e7,
        )?,
        tyre_stiffness_n_per_m: c.within(
            "tyre_stiffness_n_per_m",
            r.tyre_stiffness_n_per_m,
            1e4,
            1e8,
        )?,
    })
}

impl Calibration {
    /// Loads and checks a calibration file.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        Self::parse(path, &read_file(path)?)
    }

    /// Parses and checks a calibration that came from `path` (named in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self, ParamError> {
        let raw: RawCalibration = parse_toml(path, text)?;
        let _ = (&raw.name, &raw.source);
        let c = Checker::with_text(path, text);
        Ok(Calibration {
            cg_to_front_axle_m: c.within(
                "cg_to_front_axle_m",
                raw.cg_to_front_axle_m,
                0.1,
                10.0,
            )?,
            cg_to_rear_axle_m: c.within("cg_to_rear_axle_m", raw.cg_to_rear_axle_m, 0.1, 10.0)?,
            front: axle(&c.table("front"), &raw.front)?,
            rear: axle(&c.table("rear"), &raw.rear)?,
            damper: DamperMap::check(&c.table("damper"), &raw.damper)?,
        })
    }

    /// The axle of corner `i` (fl, fr, rl, rr).
    pub fn axle(&self, i: usize) -> &AxleCalibration {
        if i < 2 {
            &self.front
        } else {
            &self.rear
        }
    }

    /// Longitudinal position of each corner from the centre of gravity, forward positive (m).
    pub fn corner_x_m(&self) -> [f64; CORNERS] {
        [
            self.cg_to_front_axle_m,
            self.cg_to_front_axle_m,
            -self.cg_to_rear_axle_m,
            -self.cg_to_rear_axle_m,
        ]
    }

    /// Lateral position of each corner, left positive (m).
    pub fn corner_y_m(&self) -> [f64; CORNERS] {
        let (f, r) = (0.5 * self.front.track_m, 0.5 * self.rear.track_m);
        [f, -f, r, -r]
    }

    /// The same calibration with every damper coefficient scaled by `factor`:
    /// an ECU whose damper map is off by `factor - 1`.
    pub fn with_damper_scaled(mut self, factor: f64) -> Self {
        self.damper = self.damper.scaled(factor);
        self
    }
}
