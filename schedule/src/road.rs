//! `[road]`: the surface under the four wheels and the speed.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface, Tracks};
use skyloop_plant::vehicle_params::VehicleParams;

use super::limits::{ROAD_EVENT_MAX_M, ROAD_MAX_M, SPEED_MAX_KMH};

/// The `[road]` table, one shape per `kind`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum RawRoad {
    /// A flat road.
    Flat { speed_kmh: f64 },
    /// An ISO 8608 random road.
    Iso8608 {
        speed_kmh: f64,
        class: RoadClass,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        coherence_decay: Option<f64>,
    },
    /// A cosine bump.
    Bump {
        speed_kmh: f64,
        at_m: f64,
        length_m: f64,
        height_m: f64,
        #[serde(default)]
        tracks: Tracks,
    },
    /// A pothole with rounded edges.
    Pothole {
        speed_kmh: f64,
        at_m: f64,
        length_m: f64,
        depth_m: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        edge_m: Option<f64>,
        #[serde(default)]
        tracks: Tracks,
    },
    /// A sine road.
    Sine {
        speed_kmh: f64,
        amplitude_m: f64,
        wavelength_m: f64,
    },
}

/// Class, seed and coherence decay of an ISO 8608 road, to draw others of its kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomRoad {
    /// The class.
    pub class: RoadClass,
    /// The seed of its phases.
    pub seed: u64,
    /// Left/right coherence decay `k` of `exp(-k n track)`.
    pub coherence_decay: f64,
}

impl RandomRoad {
    /// The profile under a run of `duration_s` at `speed_mps`: from one wheelbase
    /// behind the start to beyond the end.
    pub fn profile(&self, v: &VehicleParams, speed_mps: f64, duration_s: f64) -> Profile {
        Profile::iso8608(
            self.class,
            self.seed,
            -v.wheelbase_m(),
            speed_mps * duration_s + v.wheelbase_m() + 10.0,
            v.front.track_m,
            self.coherence_decay,
        )
    }
}

/// The checked road: surface, speed, and the random road's recipe if it is one.
pub(crate) struct CheckedRoad {
    /// Under the wheels.
    pub road: Road,
    /// Speed (m/s).
    pub speed_mps: f64,
    /// The recipe of a random road.
    pub random: Option<RandomRoad>,
}

impl RawRoad {
    fn speed_kmh(&self) -> f64 {
        match self {
            RawRoad::Flat { speed_kmh }
            | RawRoad::Iso8608 { speed_kmh, .. }
            | RawRoad::Bump { speed_kmh, .. }
            | RawRoad::Pothole { speed_kmh, .. }
            | RawRoad::Sine { speed_kmh, .. } => *speed_kmh,
        }
    }

    /// Checks the table; `seed` is the schedule's, the default of a random road's.
    /// Without `profile`, a random road is checked but its profile not drawn
    /// (the surface is then flat): for checking only, never for running.
    pub fn check(
        &self,
        c: &Checker<'_>,
        vehicle: &VehicleParams,
        seed: u64,
        duration_s: f64,
        profile: bool,
    ) -> Result<CheckedRoad, ParamError> {
        let speed_mps = c.within("speed_kmh", self.speed_kmh(), 0.0, SPEED_MAX_KMH)? / 3.6;
        let at = |v: f64| c.within("at_m", v, 0.0, ROAD_MAX_M);
        let mut random = None;
        let surface = match *self {
            RawRoad::Flat { .. } => Surface::Flat,
            RawRoad::Iso8608 {
                class,
                seed: road_seed,
                coherence_decay,
                ..
            } => {
                let r = RandomRoad {
                    class,
                    seed: road_seed.unwrap_or(seed),
                    coherence_decay: c.within(
                        "coherence_decay",
                        coherence_decay.unwrap_or(1.0),
                        0.0,
                        100.0,
                    )?,
                };
                random = Some(r);
                if profile {
                    Surface::Random(r.profile(vehicle, speed_mps, duration_s))
                } else {
                    Surface::Flat
                }
            }
            RawRoad::Bump {
                at_m,
                length_m,
                height_m,
                tracks,
                ..
            } => Surface::Bump {
                at_m: at(at_m)?,
                length_m: c.within("length_m", length_m, 0.01, 1000.0)?,
                height_m: c.within("height_m", height_m, -ROAD_EVENT_MAX_M, ROAD_EVENT_MAX_M)?,
                tracks,
            },
            RawRoad::Pothole {
                at_m,
                length_m,
                depth_m,
                edge_m,
                tracks,
                ..
            } => Surface::Pothole {
                at_m: at(at_m)?,
                length_m: c.within("length_m", length_m, 0.01, 1000.0)?,
                depth_m: c.within("depth_m", depth_m, 1e-4, ROAD_EVENT_MAX_M)?,
                edge_m: c.within("edge_m", edge_m.unwrap_or(0.05), 1e-3, 10.0)?,
                tracks,
            },
            RawRoad::Sine {
                amplitude_m,
                wavelength_m,
                ..
            } => Surface::Sine {
                amplitude_m: c.within(
                    "amplitude_m",
                    amplitude_m,
                    -ROAD_EVENT_MAX_M,
                    ROAD_EVENT_MAX_M,
                )?,
                wavelength_m: c.within("wavelength_m", wavelength_m, 0.1, 10_000.0)?,
            },
        };
        Ok(CheckedRoad {
            road: Road {
                surface,
                wheelbase_m: vehicle.wheelbase_m(),
            },
            speed_mps,
            random,
        })
    }
}
