//! The controller's tunable parameters: what a calibration tool may change
//! while the loop runs (skyloop's XCP slave), with the bounds a schedule's
//! parameter file is held to.
//!
//! A change is applied by [`Controller::tune`](crate::Controller::tune)
//! between two activations, never within one: the law sees the new value
//! from its next frame on. Changing a gain limit or the learning rate keeps the
//! network's weights and the PIDs' states as they are.

use crate::ControllerParams;

/// How a tunable's number is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TunableKind {
    /// Any value within the bounds.
    Real,
    /// 0 (off) or 1 (on).
    Switch,
}

/// One tunable parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tunable {
    /// Its name, as in the schedule's `[controller]` tables, with the table.
    pub name: &'static str,
    /// Its unit (SI), "" for a pure number.
    pub unit: &'static str,
    /// What it is.
    pub doc: &'static str,
    /// The smallest value taken.
    pub min: f64,
    /// The largest value taken; [`CURRENT_MAX`] for the damper's largest current.
    pub max: f64,
    /// Real or switch.
    pub kind: TunableKind,
}

/// Stands for the calibrated damper's `current_max_a` in [`Tunable::max`].
pub const CURRENT_MAX: f64 = f64::INFINITY;

const fn real(
    name: &'static str,
    unit: &'static str,
    doc: &'static str,
    min: f64,
    max: f64,
) -> Tunable {
    Tunable {
        name,
        unit,
        doc,
        min,
        max,
        kind: TunableKind::Real,
    }
}

const fn switch(name: &'static str, doc: &'static str) -> Tunable {
    Tunable {
        name,
        unit: "",
        doc,
        min: 0.0,
        max: 1.0,
        kind: TunableKind::Switch,
    }
}

/// How many tunables there are.
pub const TUNABLES: usize = 13;

/// Every tunable, in a fixed order: an index into this table names one.
/// The bounds are those `schedule/src/controller.rs` checks a schedule against.
pub const TABLE: [Tunable; TUNABLES] = [
    real(
        "skyhook.c_sky_ns_per_m",
        "N s/m",
        "sky-hook damping",
        0.0,
        1e6,
    ),
    real(
        "nnpid.roll_gain_max_kp",
        "N m/rad",
        "largest roll Kp the network may set",
        0.0,
        1e7,
    ),
    real(
        "nnpid.roll_gain_max_ki",
        "N m/(rad s)",
        "largest roll Ki",
        0.0,
        1e7,
    ),
    real(
        "nnpid.roll_gain_max_kd",
        "N m s/rad",
        "largest roll Kd",
        0.0,
        1e7,
    ),
    real(
        "nnpid.heave_gain_max_kp",
        "N s2/m",
        "largest heave Kp",
        0.0,
        1e7,
    ),
    real(
        "nnpid.heave_gain_max_ki",
        "N s/m",
        "largest heave Ki",
        0.0,
        1e7,
    ),
    real(
        "nnpid.heave_gain_max_kd",
        "N s3/m",
        "largest heave Kd",
        0.0,
        1e7,
    ),
    real(
        "nnpid.roll_front_share",
        "",
        "share of the roll moment asked of the front axle",
        0.0,
        2.0,
    ),
    real(
        "nnpid.roll_rate_gate_radps",
        "rad/s",
        "roll rate below which no roll moment is asked (0: always)",
        0.0,
        10.0,
    ),
    switch(
        "nnpid.skyhook_roll_share",
        "sky-hook's roll part shared between the axles as the NN-PID's is (1: on)",
    ),
    switch(
        "nnpid.balanced_roll",
        "an axle's roll pair asked only when both its dampers can give their half (1: on)",
    ),
    real(
        "failsafe.passive_current_a",
        "A",
        "the fail-safe's passive current",
        0.0,
        CURRENT_MAX,
    ),
    real(
        "nnpid.learning_rate",
        "",
        "the network's learning rate",
        0.0,
        10.0,
    ),
];

/// The index of the tunable named `name`.
pub fn index(name: &str) -> Option<usize> {
    TABLE.iter().position(|t| t.name == name)
}

/// Each tunable's value in `p`, in [`TABLE`] order.
pub fn values(p: &ControllerParams) -> [f64; TUNABLES] {
    let g = p.nnpid.gain_max;
    let on = |b: bool| if b { 1.0 } else { 0.0 };
    [
        p.skyhook.c_sky_ns_per_m,
        g[0],
        g[1],
        g[2],
        g[3],
        g[4],
        g[5],
        p.nnpid.roll_front_share,
        p.nnpid.roll_rate_gate_radps,
        on(p.nnpid.skyhook_roll_share),
        on(p.nnpid.balanced_roll),
        p.failsafe.passive_current_a,
        p.nnpid.learning_rate,
    ]
}

/// Sets tunable `i` of `p` to `value`, which the caller has checked with [`check`].
pub fn set(p: &mut ControllerParams, i: usize, value: f64) {
    let on = value >= 0.5;
    match i {
        0 => p.skyhook.c_sky_ns_per_m = value,
        1..=6 => p.nnpid.gain_max[i - 1] = value,
        7 => p.nnpid.roll_front_share = value,
        8 => p.nnpid.roll_rate_gate_radps = value,
        9 => p.nnpid.skyhook_roll_share = on,
        10 => p.nnpid.balanced_roll = on,
        11 => p.failsafe.passive_current_a = value,
        12 => p.nnpid.learning_rate = value,
        _ => {}
    }
}

/// Why a value was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfRange {
    /// The tunable.
    pub name: &'static str,
    /// The value refused.
    pub value: f64,
    /// The bounds.
    pub min: f64,
    /// The bounds.
    pub max: f64,
}

impl std::fmt::Display for OutOfRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} = {} is outside [{}, {}]",
            self.name, self.value, self.min, self.max
        )
    }
}

/// Tunable `i`'s bounds, the damper's largest current standing for [`CURRENT_MAX`].
pub fn bounds(i: usize, current_max_a: f64) -> (f64, f64) {
    let t = &TABLE[i];
    (
        t.min,
        if t.max == CURRENT_MAX {
            current_max_a
        } else {
            t.max
        },
    )
}

/// Whether `value` may be given to tunable `i`: finite, within its bounds, and
/// 0 or 1 for a switch.
pub fn check(i: usize, value: f64, current_max_a: f64) -> Result<(), OutOfRange> {
    let t = &TABLE[i];
    let (min, max) = bounds(i, current_max_a);
    let switch_ok = t.kind == TunableKind::Real || value == 0.0 || value == 1.0;
    if value.is_finite() && value >= min && value <= max && switch_ok {
        Ok(())
    } else {
        Err(OutOfRange {
            name: t.name,
            value,
            min,
            max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nnpid::NnPidParams;
    use crate::skyhook::{Skyhook, SkyhookLaw};

    fn params() -> ControllerParams {
        ControllerParams {
            law: crate::Law::NnPid,
            dt_s: 1e-3,
            skyhook: Skyhook {
                law: SkyhookLaw::OnOff,
                c_sky_ns_per_m: 2500.0,
                c_ground_ns_per_m: 0.0,
            },
            nnpid: NnPidParams::default(),
            failsafe: crate::failsafe::FailsafeParams::default(),
            estimator: crate::estimator::EstimatorParams::default(),
            lag_compensation: false,
        }
    }

    #[test]
    fn every_tunable_sets_the_value_it_reads() {
        for i in 0..TUNABLES {
            let mut p = params();
            let (min, max) = bounds(i, 2.0);
            let v = if TABLE[i].kind == TunableKind::Switch {
                1.0 - values(&p)[i]
            } else {
                min + 0.37 * (max - min)
            };
            set(&mut p, i, v);
            let after = values(&p);
            assert_eq!(after[i], v, "{}", TABLE[i].name);
            let before = values(&params());
            for j in (0..TUNABLES).filter(|&j| j != i) {
                assert_eq!(
                    after[j], before[j],
                    "setting {} changed {}",
                    TABLE[i].name, TABLE[j].name
                );
            }
        }
    }

    #[test]
    fn values_outside_the_bounds_are_refused() {
        let sky = index("skyhook.c_sky_ns_per_m").unwrap();
        assert!(check(sky, 3000.0, 2.0).is_ok());
        assert!(check(sky, -1.0, 2.0).is_err());
        assert!(check(sky, f64::NAN, 2.0).is_err());
        let current = index("failsafe.passive_current_a").unwrap();
        assert!(check(current, 2.0, 2.0).is_ok());
        assert_eq!(check(current, 2.5, 2.0).unwrap_err().max, 2.0);
        let switch = index("nnpid.balanced_roll").unwrap();
        assert!(check(switch, 0.5, 2.0).is_err());
        assert!(check(switch, 1.0, 2.0).is_ok());
    }
}
