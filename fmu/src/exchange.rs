//! Model exchange: an FMU without co-simulation, integrated here at the
//! communication step by the classic fourth-order Runge-Kutta method, its
//! inputs held over the step. Time events are handled at the first
//! communication point at or after them, and an event the FMU asks for
//! after a step at that point; state events (event indicators) are not
//! located. The solver's scratch is allocated once, at initialisation.

/// What the solver needs of an instance, FMI 3.0 or 2.0, in continuous-time mode.
pub(crate) trait Exchange {
    /// The continuous states.
    fn states(&mut self, x: &mut [f64]) -> Result<(), String>;
    /// Their derivatives at the time and states set last.
    fn derivatives(&mut self, dx: &mut [f64]) -> Result<(), String>;
    /// Sets the time.
    fn time(&mut self, t: f64) -> Result<(), String>;
    /// Sets the states.
    fn set_states(&mut self, x: &[f64]) -> Result<(), String>;
    /// Says a step was completed; true when the FMU asks for an event.
    fn completed(&mut self) -> Result<bool, String>;
    /// Enters event mode (unless `entered`), iterates the discrete states to
    /// a fixed point and goes back to continuous time; the next time event.
    fn events(&mut self, entered: bool) -> Result<Option<f64>, String>;
}

/// The Runge-Kutta solver of one instance.
pub(crate) struct Solver {
    x: Vec<f64>,
    xt: Vec<f64>,
    k: [Vec<f64>; 4],
    next_event_s: Option<f64>,
}

impl Solver {
    /// A solver for `n` states, after the initial event iteration gave `next_event_s`.
    pub fn new(n: usize, next_event_s: Option<f64>) -> Solver {
        Solver {
            x: vec![0.0; n],
            xt: vec![0.0; n],
            k: std::array::from_fn(|_| vec![0.0; n]),
            next_event_s,
        }
    }

    /// One step of `h` from `t`.
    pub fn step(&mut self, fmu: &mut impl Exchange, t: f64, h: f64) -> Result<(), String> {
        if !self.x.is_empty() {
            fmu.states(&mut self.x)?;
            fmu.derivatives(&mut self.k[0])?;
            // Stages 2 to 4: from the state moved along the stage before, at the half step, the half step, the step.
            for (stage, dt) in [(1, 0.5), (2, 0.5), (3, 1.0)] {
                let (before, after) = self.k.split_at_mut(stage);
                let kin = &before[stage - 1];
                for i in 0..self.x.len() {
                    self.xt[i] = self.x[i] + dt * h * kin[i];
                }
                if stage != 2 {
                    fmu.time(t + dt * h)?;
                }
                fmu.set_states(&self.xt)?;
                fmu.derivatives(&mut after[0])?;
            }
            let [k1, k2, k3, k4] = &self.k;
            for i in 0..self.x.len() {
                self.x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            fmu.set_states(&self.x)?;
        } else {
            fmu.time(t + h)?;
        }
        let asked = fmu.completed()?;
        let due = self
            .next_event_s
            .is_some_and(|te| te <= t + h * (1.0 + 1e-9));
        if asked || due {
            self.next_event_s = fmu.events(false)?;
        }
        Ok(())
    }
}

impl Exchange for fmi::fmi3::instance::InstanceME {
    fn states(&mut self, x: &mut [f64]) -> Result<(), String> {
        fmi::fmi3::ModelExchange::get_continuous_states(self, x)
            .map(|_| ())
            .map_err(|e| format!("fmi3GetContinuousStates returned {e}"))
    }
    fn derivatives(&mut self, dx: &mut [f64]) -> Result<(), String> {
        fmi::fmi3::ModelExchange::get_continuous_state_derivatives(self, dx)
            .map(|_| ())
            .map_err(|e| format!("fmi3GetContinuousStateDerivatives returned {e}"))
    }
    fn time(&mut self, t: f64) -> Result<(), String> {
        fmi::fmi3::ModelExchange::set_time(self, t)
            .map(|_| ())
            .map_err(|e| format!("fmi3SetTime({t}) returned {e}"))
    }
    fn set_states(&mut self, x: &[f64]) -> Result<(), String> {
        fmi::fmi3::ModelExchange::set_continuous_states(self, x)
            .map(|_| ())
            .map_err(|e| format!("fmi3SetContinuousStates returned {e}"))
    }
    fn completed(&mut self) -> Result<bool, String> {
        let (mut enter, mut terminate) = (false, false);
        fmi::fmi3::ModelExchange::completed_integrator_step(self, true, &mut enter, &mut terminate)
            .map_err(|e| format!("fmi3CompletedIntegratorStep returned {e}"))?;
        if terminate {
            return Err("fmi3CompletedIntegratorStep asked to terminate".into());
        }
        Ok(enter)
    }
    fn events(&mut self, entered: bool) -> Result<Option<f64>, String> {
        use fmi::fmi3::Common;
        if !entered {
            self.enter_event_mode()
                .map_err(|e| format!("fmi3EnterEventMode returned {e}"))?;
        }
        let mut flags = fmi::EventFlags::default();
        for _ in 0..1000 {
            flags = fmi::EventFlags::default();
            self.update_discrete_states(&mut flags)
                .map_err(|e| format!("fmi3UpdateDiscreteStates returned {e}"))?;
            if flags.terminate_simulation {
                return Err("fmi3UpdateDiscreteStates asked to terminate".into());
            }
            if !flags.discrete_states_need_update {
                break;
            }
        }
        fmi::fmi3::ModelExchange::enter_continuous_time_mode(self)
            .map_err(|e| format!("fmi3EnterContinuousTimeMode returned {e}"))?;
        Ok(flags.next_event_time)
    }
}

impl Exchange for fmi::fmi2::instance::InstanceME {
    fn states(&mut self, x: &mut [f64]) -> Result<(), String> {
        fmi::fmi2::instance::ModelExchange::get_continuous_states(self, x)
            .map(|_| ())
            .map_err(|e| format!("fmi2GetContinuousStates returned {e}"))
    }
    fn derivatives(&mut self, dx: &mut [f64]) -> Result<(), String> {
        fmi::fmi2::instance::ModelExchange::get_derivatives(self, dx)
            .map(|_| ())
            .map_err(|e| format!("fmi2GetDerivatives returned {e}"))
    }
    fn time(&mut self, t: f64) -> Result<(), String> {
        fmi::fmi2::instance::ModelExchange::set_time(self, t)
            .map(|_| ())
            .map_err(|e| format!("fmi2SetTime({t}) returned {e}"))
    }
    fn set_states(&mut self, x: &[f64]) -> Result<(), String> {
        fmi::fmi2::instance::ModelExchange::set_continuous_states(self, x)
            .map(|_| ())
            .map_err(|e| format!("fmi2SetContinuousStates returned {e}"))
    }
    fn completed(&mut self) -> Result<bool, String> {
        let (mut enter, mut terminate) = (false, false);
        fmi::fmi2::instance::ModelExchange::completed_integrator_step(
            self,
            true,
            &mut enter,
            &mut terminate,
        )
        .map_err(|e| format!("fmi2CompletedIntegratorStep returned {e}"))?;
        if terminate {
            return Err("fmi2CompletedIntegratorStep asked to terminate".into());
        }
        Ok(enter)
    }
    fn events(&mut self, entered: bool) -> Result<Option<f64>, String> {
        use fmi::fmi2::instance::ModelExchange;
        if !entered {
            self.enter_event_mode()
                .map_err(|e| format!("fmi2EnterEventMode returned {e}"))?;
        }
        let mut flags = fmi::EventFlags::default();
        for _ in 0..1000 {
            flags = fmi::EventFlags::default();
            self.new_discrete_states(&mut flags)
                .map_err(|e| format!("fmi2NewDiscreteStates returned {e}"))?;
            if flags.terminate_simulation {
                return Err("fmi2NewDiscreteStates asked to terminate".into());
            }
            if !flags.discrete_states_need_update {
                break;
            }
        }
        self.enter_continuous_time_mode()
            .map_err(|e| format!("fmi2EnterContinuousTimeMode returned {e}"))?;
        Ok(flags.next_event_time)
    }
}
