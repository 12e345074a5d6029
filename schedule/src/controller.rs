//! `[controller]`: the control law, its parameters, the ECU's calibration and
//! trained weights.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use skyloop_controller::calibration::Calibration;
use skyloop_controller::estimator::EstimatorParams;
use skyloop_controller::failsafe::FailsafeParams;
use skyloop_controller::nn::{Network, MAX_HIDDEN};
use skyloop_controller::nnpid::NnPidParams;
use skyloop_controller::skyhook::{Skyhook, SkyhookLaw};
use skyloop_controller::{ControllerParams, Law};
use skyloop_core::params::{Checker, ParamError};

use super::limits::{COUNTER_MAX_CYCLES, PLANT_STEP_S};

/// Which controller a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The vehicle's passive dampers, no controller.
    Passive,
    /// MR dampers under the sky-hook reference alone.
    Skyhook,
    /// MR dampers under the NN-PID over sky-hook.
    NnPid,
    /// MR dampers held at `[controller] currents_a`, whatever the frames say.
    Constant,
    /// MR dampers under a virtual-ECU FMU (`[controller] fmu`).
    Fmu,
    /// MR dampers under an ECU on the CAN bus, the device under test: its
    /// messages are the schedule's `[can] dbc`, and no controller process runs.
    External,
}

impl ControllerKind {
    /// Every kind, in the order `compare` shows them.
    pub const ALL: [ControllerKind; 6] = [
        ControllerKind::Passive,
        ControllerKind::Skyhook,
        ControllerKind::NnPid,
        ControllerKind::Constant,
        ControllerKind::Fmu,
        ControllerKind::External,
    ];

    /// The name used in schedules and summaries.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Passive => "passive",
            ControllerKind::Skyhook => "skyhook",
            ControllerKind::NnPid => "nnpid",
            ControllerKind::Constant => "constant",
            ControllerKind::Fmu => "fmu",
            ControllerKind::External => "external",
        }
    }

    /// Whether skyloop runs this controller itself (in a process of its own,
    /// or in one with the plant); not the passive car, not an ECU on the bus.
    pub fn runs_in_skyloop(self) -> bool {
        !matches!(self, ControllerKind::Passive | ControllerKind::External)
    }

    /// Why tunable `i` (`skyloop_controller::tune::TABLE`) cannot change in
    /// a run of this law over `transport`, or `None` where it can: the
    /// built-in laws have all of them, a constant law or a virtual ECU only
    /// the fail-safe's current (the plant's side of it); over CAN the
    /// controller may be a real ECU, tuned by its own tools, so none. What
    /// the XCP slave serves as writable and what a `tunable.*` stimulus may
    /// drive, both.
    pub fn tunable_refused(self, transport: crate::Transport, i: usize) -> Option<&'static str> {
        if transport == crate::Transport::Can {
            return Some("over CAN the controller may be a real ECU, tuned by its own tools: no tunable changes in the run");
        }
        match self {
            ControllerKind::Skyhook | ControllerKind::NnPid => None,
            ControllerKind::Constant | ControllerKind::Fmu => {
                (skyloop_controller::tune::TABLE[i].name != "failsafe.passive_current_a").then_some(
                    "a constant law or a virtual-ECU FMU has none of the built-in laws' parameters: only failsafe.passive_current_a changes",
                )
            }
            ControllerKind::Passive => Some("law = \"passive\" has no controller to tune"),
            ControllerKind::External => Some("law = \"external\" is an ECU on the bus, tuned by its own tools"),
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("`{s}`: use passive, skyhook, nnpid, constant, fmu or external"))
    }
}

/// Default sky-hook damping (N s/m); see `schedules/README.md`.
pub const DEFAULT_C_SKY_NS_PER_M: f64 = 6000.0;

/// The `[controller]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawController {
    law: ControllerKind,
    calibration: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    weights: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lag_compensation: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    currents_a: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fmu: Option<skyloop_fmu::Spec>,
    #[serde(default)]
    skyhook: RawSkyhook,
    #[serde(default)]
    nnpid: RawNnPid,
    #[serde(default)]
    failsafe: RawFailsafe,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum SkyhookLawName {
    OnOff,
    Continuous,
    Groundhook,
    Hybrid,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSkyhook {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    law: Option<SkyhookLawName>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    c_sky_ns_per_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    c_ground_ns_per_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hybrid_alpha: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNnPid {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hidden: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    theta0: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    learning_rate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    adapt: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_gain_max: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heave_gain_max: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_error_scale_rad: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heave_error_scale_mps2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_moment_max_nm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heave_force_max_n: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_lowpass_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    effort_weight: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    weight_leak_per_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_front_share: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    balanced_roll: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    skyhook_roll_share: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    skyhook_roll_share_ramp_mps2: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    roll_rate_gate_radps: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFailsafe {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    passive_current_a: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    timeout_cycles: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    frozen_cycles: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    recover_cycles: Option<u32>,
}

/// The checked controller section.
pub(crate) struct CheckedController {
    /// The law named.
    pub kind: ControllerKind,
    /// Its parameters.
    pub params: ControllerParams,
    /// The ECU's calibration.
    pub calibration: Calibration,
    /// Trained weights, when named.
    pub weights: Option<Network>,
    /// The currents of `law = "constant"` (A).
    pub constant_a: Option<[f64; 4]>,
    /// The virtual ECU of `law = "fmu"`, bound and checked.
    pub fmu: Option<skyloop_fmu::Spec>,
}

impl RawController {
    /// Paths of the files it names, made relative to `dir` (for a resolved schedule).
    pub fn anchor(&mut self, dir: &Path) {
        self.calibration = super::absolute(dir, &self.calibration);
        if let Some(w) = &mut self.weights {
            *w = super::absolute(dir, w);
        }
        if let Some(f) = &mut self.fmu {
            f.anchor(dir);
        }
    }

    /// Checks the table; `seed` is the schedule's (the network's initial weights).
    pub fn check(&self, c: &Checker<'_>, seed: u64) -> Result<CheckedController, ParamError> {
        let calibration = Calibration::load(&self.calibration)?;
        let skyhook = self.skyhook(&c.table("skyhook"))?;
        let nc = c.table("nnpid");
        let n = &self.nnpid;
        let d = NnPidParams::default();
        let gains =
            |key: &str, v: Option<[f64; 3]>, dflt: &[f64]| -> Result<[f64; 3], ParamError> {
                let g = v.unwrap_or([dflt[0], dflt[1], dflt[2]]);
                for (i, x) in g.iter().enumerate() {
                    nc.within(&format!("{key}[{i}]"), *x, 0.0, 1e7)?;
                }
                Ok(g)
            };
        let roll_g = gains("roll_gain_max", n.roll_gain_max, &d.gain_max[..3])?;
        let heave_g = gains("heave_gain_max", n.heave_gain_max, &d.gain_max[3..])?;
        let hidden = nc.count(
            "hidden",
            n.hidden.unwrap_or(d.hidden) as u64,
            1,
            MAX_HIDDEN as u64,
        )? as usize;
        let nnpid = NnPidParams {
            dt_s: PLANT_STEP_S,
            hidden,
            theta0: nc.within("theta0", n.theta0.unwrap_or(d.theta0), 1e-6, 100.0)?,
            learning_rate: nc.within(
                "learning_rate",
                n.learning_rate.unwrap_or(d.learning_rate),
                0.0,
                10.0,
            )?,
            adapt: n.adapt.unwrap_or(d.adapt),
            gain_max: [
                roll_g[0], roll_g[1], roll_g[2], heave_g[0], heave_g[1], heave_g[2],
            ],
            roll_error_scale_rad: nc.within(
                "roll_error_scale_rad",
                n.roll_error_scale_rad.unwrap_or(d.roll_error_scale_rad),
                1e-6,
                1.0,
            )?,
            heave_error_scale_mps2: nc.within(
                "heave_error_scale_mps2",
                n.heave_error_scale_mps2.unwrap_or(d.heave_error_scale_mps2),
                1e-6,
                100.0,
            )?,
            rate_scale_s: d.rate_scale_s,
            roll_moment_max_nm: nc.within(
                "roll_moment_max_nm",
                n.roll_moment_max_nm.unwrap_or(d.roll_moment_max_nm),
                1e-3,
                1e6,
            )?,
            heave_force_max_n: nc.within(
                "heave_force_max_n",
                n.heave_force_max_n.unwrap_or(d.heave_force_max_n),
                1e-3,
                1e6,
            )?,
            roll_lowpass_hz: nc.within(
                "roll_lowpass_hz",
                n.roll_lowpass_hz.unwrap_or(d.roll_lowpass_hz),
                0.0,
                100.0,
            )?,
            effort_weight: nc.within(
                "effort_weight",
                n.effort_weight.unwrap_or(d.effort_weight),
                0.0,
                1e3,
            )?,
            weight_leak_per_s: nc.within(
                "weight_leak_per_s",
                n.weight_leak_per_s.unwrap_or(d.weight_leak_per_s),
                0.0,
                100.0,
            )?,
            roll_front_share: nc.within(
                "roll_front_share",
                n.roll_front_share.unwrap_or(d.roll_front_share),
                0.0,
                2.0,
            )?,
            balanced_roll: n.balanced_roll.unwrap_or(d.balanced_roll),
            skyhook_roll_share: n.skyhook_roll_share.unwrap_or(d.skyhook_roll_share),
            skyhook_roll_share_ramp_mps2: {
                let [lo, hi] = n
                    .skyhook_roll_share_ramp_mps2
                    .unwrap_or(d.skyhook_roll_share_ramp_mps2);
                let lo = nc.within("skyhook_roll_share_ramp_mps2", lo, 0.0, 100.0)?;
                let hi = nc.within("skyhook_roll_share_ramp_mps2", hi, lo + 1e-3, 100.0)?;
                [lo, hi]
            },
            roll_rate_gate_radps: nc.within(
                "roll_rate_gate_radps",
                n.roll_rate_gate_radps.unwrap_or(d.roll_rate_gate_radps),
                0.0,
                10.0,
            )?,
            seed,
            // Only training adapts them (`skyloop train`).
            adapt_condition: false,
        };
        let fc = c.table("failsafe");
        let fd = FailsafeParams::default();
        let f = &self.failsafe;
        let max_a = calibration.damper.current_max_a;
        let cycles = |key: &str, v: Option<u32>, dflt: u32| -> Result<u32, ParamError> {
            Ok(fc.count(key, v.unwrap_or(dflt) as u64, 1, COUNTER_MAX_CYCLES)? as u32)
        };
        let failsafe = FailsafeParams {
            passive_current_a: fc.within(
                "passive_current_a",
                f.passive_current_a.unwrap_or(fd.passive_current_a),
                0.0,
                max_a,
            )?,
            timeout_cycles: cycles("timeout_cycles", f.timeout_cycles, fd.timeout_cycles)?,
            frozen_cycles: cycles("frozen_cycles", f.frozen_cycles, fd.frozen_cycles)?,
            recover_cycles: cycles("recover_cycles", f.recover_cycles, fd.recover_cycles)?,
        };
        let weights = match &self.weights {
            Some(w) => Some(Network::load(w).map_err(|problem| c.error("weights", problem))?),
            None => None,
        };
        if let (Some(w), Some(h)) = (&weights, n.hidden) {
            if w.hidden() != h {
                return Err(nc.error(
                    "hidden",
                    format!("the weights file has {} hidden units", w.hidden()),
                ));
            }
        }
        let constant_a = match (self.law, self.currents_a) {
            (ControllerKind::Constant, Some(a)) => {
                for (i, x) in a.iter().enumerate() {
                    c.within(&format!("currents_a[{i}]"), *x, 0.0, max_a)?;
                }
                Some(a)
            }
            (ControllerKind::Constant, None) => {
                return Err(c.error(
                    "currents_a",
                    "law = \"constant\" needs the four currents, fl, fr, rl, rr (A)",
                ))
            }
            (_, Some(_)) => return Err(c.error("currents_a", "is for law = \"constant\" only")),
            (_, None) => None,
        };
        let fmu = match (self.law, &self.fmu) {
            (ControllerKind::Fmu, Some(spec)) => {
                // The model description is read and every variable bound here, so that a
                // wrong FMU stops the run before it starts; its code loads in the node.
                let fmu = skyloop_fmu::Fmu::open(&spec.path).map_err(|e| c.error("fmu", e.to_string()))?;
                skyloop_fmu::LawBinding::of(&fmu, spec).map_err(|e| c.error("fmu", e.to_string()))?;
                Some(spec.clone())
            }
            (ControllerKind::Fmu, None) => return Err(c.error("fmu", "law = \"fmu\" needs the FMU: fmu = \"PATH\", or a [controller.fmu] table with path")),
            (_, Some(_)) => return Err(c.error("fmu", "is for law = \"fmu\" only")),
            (_, None) => None,
        };
        Ok(CheckedController {
            constant_a,
            fmu,
            kind: self.law,
            params: ControllerParams {
                law: if self.law == ControllerKind::NnPid {
                    Law::NnPid
                } else {
                    Law::Skyhook
                },
                dt_s: PLANT_STEP_S,
                skyhook,
                nnpid,
                failsafe,
                estimator: EstimatorParams::default(),
                lag_compensation: self.lag_compensation.unwrap_or(false),
            },
            calibration,
            weights,
        })
    }

    fn skyhook(&self, c: &Checker<'_>) -> Result<Skyhook, ParamError> {
        let s = &self.skyhook;
        let law = match s.law.unwrap_or(SkyhookLawName::Continuous) {
            SkyhookLawName::OnOff => SkyhookLaw::OnOff,
            SkyhookLawName::Continuous => SkyhookLaw::Continuous,
            SkyhookLawName::Groundhook => SkyhookLaw::Groundhook,
            SkyhookLawName::Hybrid => SkyhookLaw::Hybrid {
                alpha: c.within("hybrid_alpha", s.hybrid_alpha.unwrap_or(0.7), 0.0, 1.0)?,
            },
        };
        if s.hybrid_alpha.is_some() && !matches!(law, SkyhookLaw::Hybrid { .. }) {
            return Err(c.error("hybrid_alpha", "is for law = \"hybrid\" only"));
        }
        Ok(Skyhook {
            law,
            c_sky_ns_per_m: c.within(
                "c_sky_ns_per_m",
                s.c_sky_ns_per_m.unwrap_or(DEFAULT_C_SKY_NS_PER_M),
                0.0,
                1e6,
            )?,
            c_ground_ns_per_m: c.within(
                "c_ground_ns_per_m",
                s.c_ground_ns_per_m.unwrap_or(0.0),
                0.0,
                1e6,
            )?,
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::Schedule;
    use std::path::Path;

    /// The shipped snaking schedule with `extra` appended, as if read from its file.
    fn load(extra: &str) -> Result<Schedule, String> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/snaking_50kmh.toml");
        let text = std::fs::read_to_string(&path).unwrap() + extra;
        Schedule::resolve_text(&path, &text, &[], None)
            .map(|r| r.schedule)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn the_sky_hook_share_ramp_reads_and_must_rise() {
        let d = skyloop_controller::nnpid::NnPidParams::default();
        let s = load("").unwrap();
        assert_eq!(
            s.controller_params.nnpid.skyhook_roll_share_ramp_mps2,
            d.skyhook_roll_share_ramp_mps2
        );
        let s = load("\n[controller.nnpid]\nskyhook_roll_share_ramp_mps2 = [1.0, 3.0]\n").unwrap();
        assert_eq!(
            s.controller_params.nnpid.skyhook_roll_share_ramp_mps2,
            [1.0, 3.0]
        );
        let e =
            load("\n[controller.nnpid]\nskyhook_roll_share_ramp_mps2 = [3.0, 2.0]\n").unwrap_err();
        assert!(
            e.contains("snaking_50kmh.toml")
                && e.contains("skyhook_roll_share_ramp_mps2")
                && e.contains("got 2"),
            "{e}"
        );
    }
}
