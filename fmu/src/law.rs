//! A virtual-ECU FMU as a control law (`[controller] law = "fmu"`).
//!
//! Each controller period: the sensor channels the FMU has as inputs are set
//! (an invalid one as its last valid value, 0 before it had one), the
//! optional `valid` input says whether all of them were valid, the FMU steps
//! one period, and its four current outputs are the command. The fail-safe
//! around it is skyloop's: while it holds, the FMU still steps (on the last
//! valid values, `valid` false), so that its clock keeps the loop's, and its
//! outputs are not used. It watches the link (timeout, frozen alive counter,
//! link errors); the channels' validity is the ECU's to judge, as on a bench.

use skyloop_controller::{Command, ControlLaw};
use skyloop_core::channel::{Channel, SensorFrame, CHANNELS};

use crate::model::{Causality, Fmu, Instance, Type};
use crate::spec::{Spec, CURRENT_OUTPUTS, VALID_INPUT};
use crate::FmuError;

/// The variables a virtual ECU is bound by, found and checked in its model
/// description: no code loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct LawBinding {
    /// (channel index, value reference) of each channel the FMU takes.
    inputs: Vec<(usize, u32)>,
    /// The `valid` input and its type.
    valid: Option<(u32, Type)>,
    /// The four currents' value references.
    outputs: [u32; 4],
    /// Start values (value reference, value).
    start: Vec<(u32, f64)>,
}

impl LawBinding {
    /// Binds `spec` to the FMU's variables: every renamed one must exist, the
    /// currents must be Float64 outputs, the channels Float64 inputs.
    pub fn of(fmu: &Fmu, spec: &Spec) -> Result<LawBinding, FmuError> {
        let fail = |what: String| FmuError::new(fmu.path(), what);
        let mut names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
        names.push(VALID_INPUT);
        spec.check_names(&names, &CURRENT_OUTPUTS)
            .map_err(|(key, why)| fail(format!("[controller.fmu] {key}: {why}")))?;
        let mut inputs = Vec::new();
        for c in Channel::ALL {
            let var = spec.input(c.name());
            let renamed = spec.inputs.contains_key(c.name());
            if fmu.variable(var).is_some() || renamed {
                let v = fmu.require(
                    var,
                    &[Causality::Input],
                    &[Type::Float64],
                    &format!("the sensor channel {}", c.name()),
                )?;
                inputs.push((c as usize, v.vr));
            }
        }
        let valid_name = spec.input(VALID_INPUT);
        let valid =
            match fmu.variable(valid_name).is_some() || spec.inputs.contains_key(VALID_INPUT) {
                true => {
                    let v = fmu.require(
                        valid_name,
                        &[Causality::Input],
                        &[Type::Boolean, Type::Float64],
                        "whether the frame's channels are valid",
                    )?;
                    Some((v.vr, v.ty))
                }
                false => None,
            };
        let mut outputs = [0; 4];
        for (i, name) in CURRENT_OUTPUTS.iter().enumerate() {
            outputs[i] = fmu
                .require(
                    spec.output(name),
                    &[Causality::Output],
                    &[Type::Float64],
                    &format!("the damper current {name}"),
                )?
                .vr;
        }
        if inputs.is_empty() {
            return Err(fail(format!("takes none of the sensor channels as an input (named as /plant/sensors names them, such as {}, or renamed in [controller.fmu] inputs)", Channel::RollRate.name())));
        }
        let start = starts(fmu, spec)?;
        Ok(LawBinding {
            inputs,
            valid,
            outputs,
            start,
        })
    }
}

/// The `start` table as (value reference, value): each a Float64 parameter or input.
pub(crate) fn starts(fmu: &Fmu, spec: &Spec) -> Result<Vec<(u32, f64)>, FmuError> {
    spec.start
        .iter()
        .map(|(name, value)| {
            if !value.is_finite() {
                return Err(FmuError::new(
                    fmu.path(),
                    format!("start value of `{name}` is {value}"),
                ));
            }
            let v = fmu.require(
                name,
                &[Causality::Parameter, Causality::Input],
                &[Type::Float64],
                "a start value",
            )?;
            Ok((v.vr, *value))
        })
        .collect()
}

/// A virtual ECU stepped at the controller's period.
pub struct FmuLaw {
    instance: Instance,
    count: usize,
    channels: [usize; CHANNELS],
    in_vrs: [u32; CHANNELS],
    in_values: [f64; CHANNELS],
    valid: Option<(u32, Type)>,
    out_vrs: [u32; 4],
    last_valid: [f64; CHANNELS],
    last_a: [f64; 4],
    fault: Option<FmuError>,
}

impl FmuLaw {
    /// Opens the FMU of `spec`, binds it, loads its code and initialises it,
    /// to be stepped every `period_s`; `passive_current_a` is the command
    /// before its first answer.
    pub fn open(spec: &Spec, period_s: f64, passive_current_a: f64) -> Result<FmuLaw, FmuError> {
        let fmu = Fmu::open(&spec.path)?;
        let b = LawBinding::of(&fmu, spec)?;
        let instance = fmu.instantiate(&b.start, period_s)?;
        let mut law = FmuLaw {
            instance,
            count: b.inputs.len(),
            channels: [0; CHANNELS],
            in_vrs: [0; CHANNELS],
            in_values: [0.0; CHANNELS],
            valid: b.valid,
            out_vrs: b.outputs,
            last_valid: [0.0; CHANNELS],
            last_a: [passive_current_a; 4],
            fault: None,
        };
        for (i, (c, vr)) in b.inputs.into_iter().enumerate() {
            (law.channels[i], law.in_vrs[i]) = (c, vr);
        }
        Ok(law)
    }

    /// The first error the FMU returned, if it did: the run stops on it.
    pub fn fault(&self) -> Option<&FmuError> {
        self.fault.as_ref()
    }

    /// The FMU's time (s).
    pub fn time_s(&self) -> f64 {
        self.instance.time_s()
    }

    /// Sets the inputs from the last valid values, then steps.
    fn step(&mut self, all_valid: bool) -> Result<(), FmuError> {
        for i in 0..self.count {
            self.in_values[i] = self.last_valid[self.channels[i]];
        }
        self.instance
            .set_f64(&self.in_vrs[..self.count], &self.in_values[..self.count])?;
        match self.valid {
            Some((vr, Type::Boolean)) => self.instance.set_bool(vr, all_valid)?,
            Some((vr, _)) => self.instance.set_f64(&[vr], &[all_valid as u8 as f64])?,
            None => {}
        }
        self.instance.step()
    }

    fn answer(&mut self, frame: &SensorFrame) -> Result<[f64; 4], FmuError> {
        let mut all_valid = true;
        for i in 0..self.count {
            let c = self.channels[i];
            let v = frame.values[c];
            if frame.valid & (1 << c) != 0 && v.is_finite() {
                self.last_valid[c] = v;
            } else {
                all_valid = false;
            }
        }
        self.step(all_valid)?;
        let mut out = [0.0; 4];
        self.instance.get_f64(&self.out_vrs, &mut out)?;
        if let Some(i) = out.iter().position(|a| !a.is_finite()) {
            let t = self.instance.time_s();
            return Err(FmuError::new(
                self.instance.fmu().path(),
                format!("output {} is {} at t = {t} s", CURRENT_OUTPUTS[i], out[i]),
            ));
        }
        Ok(out)
    }

    fn keep(&mut self, r: Result<(), FmuError>) {
        if let (Err(e), None) = (r, &self.fault) {
            self.fault = Some(e);
        }
    }
}

impl ControlLaw for FmuLaw {
    #[inline]
    fn command(&mut self, frame: &SensorFrame) -> Command {
        if self.fault.is_none() {
            match self.answer(frame) {
                Ok(a) => self.last_a = a,
                Err(e) => self.fault = Some(e),
            }
        }
        Command {
            current_cmd_a: self.last_a,
            ..Command::default()
        }
    }

    fn held(&mut self, _current_a: f64) {
        if self.fault.is_none() {
            let r = self.step(false);
            self.keep(r);
        }
    }

    fn restart(&mut self) {}

    fn judges_channels(&self) -> bool {
        true
    }
}
