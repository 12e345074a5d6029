//! A plant FMU as the vehicle (`[vehicle] fmu`): stepped every plant cycle
//! under the four damper currents; its outputs are the sensor channels' true
//! values (which skyloop's sensor model turns into frames) and whatever ride
//! and state signals it has, by the names of [`SIGNALS`].

use crate::law::starts;
use crate::model::{Causality, Fmu, Instance, Type};
use crate::spec::{Spec, CURRENT_OUTPUTS};
use crate::FmuError;
pub use skyloop_core::signals::{signal, SIGNALS, SIGNAL_COUNT};

/// A plant FMU stepped at the plant's period.
pub struct FmuPlant {
    instance: Instance,
    in_vrs: [u32; 4],
    /// (signal index, value reference) of each signal the FMU has.
    count: usize,
    signals: [usize; SIGNAL_COUNT],
    out_vrs: [u32; SIGNAL_COUNT],
    got: [f64; SIGNAL_COUNT],
    values: [f64; SIGNAL_COUNT],
    present: u64,
}

/// The variables a plant FMU is bound by: no code loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantBinding {
    inputs: [u32; 4],
    outputs: Vec<(usize, u32)>,
    start: Vec<(u32, f64)>,
}

impl PlantBinding {
    /// Binds `spec` to the FMU: the four currents must be Float64 inputs;
    /// each signal it has (renamed or by its own name) a Float64 output.
    pub fn of(fmu: &Fmu, spec: &Spec) -> Result<PlantBinding, FmuError> {
        let names: Vec<&str> = SIGNALS.iter().map(|s| s.0).collect();
        spec.check_names(&CURRENT_OUTPUTS, &names)
            .map_err(|(key, why)| {
                FmuError::new(fmu.path(), format!("[vehicle.fmu] {key}: {why}"))
            })?;
        let mut inputs = [0; 4];
        for (i, name) in CURRENT_OUTPUTS.iter().enumerate() {
            inputs[i] = fmu
                .require(
                    spec.input(name),
                    &[Causality::Input],
                    &[Type::Float64],
                    &format!("the damper current {name}"),
                )?
                .vr;
        }
        let mut outputs = Vec::new();
        for (i, (name, _, _)) in SIGNALS.iter().enumerate() {
            let var = spec.output(name);
            if fmu.variable(var).is_some() || spec.outputs.contains_key(*name) {
                outputs.push((
                    i,
                    fmu.require(
                        var,
                        &[Causality::Output],
                        &[Type::Float64],
                        &format!("the signal {name}"),
                    )?
                    .vr,
                ));
            }
        }
        if outputs.is_empty() {
            return Err(FmuError::new(fmu.path(), "gives none of skyloop's signals as an output (the sensor channels' names, such as accel_fl_mps2, or renamed in [vehicle.fmu] outputs)"));
        }
        Ok(PlantBinding {
            inputs,
            outputs,
            start: starts(fmu, spec)?,
        })
    }
}

impl FmuPlant {
    /// Opens, binds, loads and initialises the FMU of `spec`, to be stepped every `step_s`.
    pub fn open(spec: &Spec, step_s: f64) -> Result<FmuPlant, FmuError> {
        let fmu = Fmu::open(&spec.path)?;
        let b = PlantBinding::of(&fmu, spec)?;
        let instance = fmu.instantiate(&b.start, step_s)?;
        let mut p = FmuPlant {
            instance,
            in_vrs: b.inputs,
            count: b.outputs.len(),
            signals: [0; SIGNAL_COUNT],
            out_vrs: [0; SIGNAL_COUNT],
            got: [0.0; SIGNAL_COUNT],
            values: [0.0; SIGNAL_COUNT],
            present: 0,
        };
        for (k, (i, vr)) in b.outputs.into_iter().enumerate() {
            (p.signals[k], p.out_vrs[k]) = (i, vr);
            p.present |= 1 << i;
        }
        p.read()?;
        Ok(p)
    }

    /// Bit `i` set when the FMU gives signal `i` of [`SIGNALS`].
    pub fn present(&self) -> u64 {
        self.present
    }

    /// Every signal after the last step (0 for those the FMU lacks).
    pub fn values(&self) -> &[f64; SIGNAL_COUNT] {
        &self.values
    }

    /// The FMU's time (s).
    pub fn time_s(&self) -> f64 {
        self.instance.time_s()
    }

    /// One step under `current_a` (fl, fr, rl, rr).
    #[inline]
    pub fn step(&mut self, current_a: [f64; 4]) -> Result<(), FmuError> {
        self.instance.set_f64(&self.in_vrs, &current_a)?;
        self.instance.step()?;
        self.read()
    }

    fn read(&mut self) -> Result<(), FmuError> {
        let n = self.count;
        self.instance
            .get_f64(&self.out_vrs[..n], &mut self.got[..n])?;
        for k in 0..n {
            self.values[self.signals[k]] = self.got[k];
        }
        Ok(())
    }
}
