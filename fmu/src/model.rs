//! An FMU opened ([`Fmu`]: its archive unpacked, its variables read) and one
//! instance of it ([`Instance`]), for FMI 3.0 and 2.0: co-simulation, or
//! model exchange with skyloop's fixed-step solver (`exchange.rs`) where an
//! FMU has no co-simulation.

use std::path::{Path, PathBuf};

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi3::import::Fmi3Import;
use fmi::schema::traits::FmiModelDescription;
use fmi::schema::MajorVersion;
use fmi::traits::FmiImport;

use crate::archive::unpack;
use crate::exchange::{Exchange, Solver};
use crate::FmuError;

/// A variable's causality, as skyloop uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set by the importer each step.
    Input,
    /// Computed by the FMU.
    Output,
    /// Fixed or tunable before the run (`start = {..}`).
    Parameter,
    /// Anything else (local, independent, calculated parameter, ...).
    Other,
}

impl Causality {
    /// The name `modelDescription.xml` uses.
    pub fn name(self) -> &'static str {
        match self {
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Parameter => "parameter",
            Causality::Other => "local or independent",
        }
    }
}

/// A variable's type, as skyloop uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// FMI 3.0 Float64, FMI 2.0 Real.
    Float64,
    /// FMI 3.0 Boolean, FMI 2.0 Boolean.
    Boolean,
    /// Any other type (named for errors).
    Other(&'static str),
}

impl Type {
    /// The name `modelDescription.xml` uses.
    pub fn name(self) -> &'static str {
        match self {
            Type::Float64 => "Float64",
            Type::Boolean => "Boolean",
            Type::Other(n) => n,
        }
    }
}

/// One scalar variable of the FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Its name.
    pub name: String,
    /// Its value reference.
    pub vr: u32,
    /// Its causality.
    pub causality: Causality,
    /// Its type.
    pub ty: Type,
}

enum Import {
    V3(Fmi3Import),
    V2(Fmi2Import),
}

/// An FMU unpacked and described.
pub struct Fmu {
    path: PathBuf,
    import: Import,
    /// Model exchange (integrated here) rather than co-simulation.
    exchange: bool,
    /// FMI 2.0's number of continuous states (FMI 3.0 asks the instance).
    states: usize,
    model_name: String,
    variables: Vec<Variable>,
    /// Where it is unpacked, when its code needs Python from its host.
    python: Option<PathBuf>,
}

impl std::fmt::Debug for Fmu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fmu")
            .field("path", &self.path)
            .field("model_name", &self.model_name)
            .finish()
    }
}

impl Fmu {
    /// Opens the FMU at `path`: unpacks it and reads its model description.
    /// Loads no code. A panic of the fmi crates (an fmiVersion they do not
    /// know) is an error naming the FMU, never the end of the process.
    pub fn open(path: &Path) -> Result<Fmu, FmuError> {
        contained(path, "reading its model description", || {
            Fmu::open_inner(path)
        })
    }

    fn open_inner(path: &Path) -> Result<Fmu, FmuError> {
        let fail = |what: String| FmuError::new(path, what);
        let (dir, xml) = unpack(path)?;
        let peek = fmi::schema::minimal::MinModelDescription::deserialize(&xml)
            .map_err(|e| fail(format!("cannot read its modelDescription.xml: {e}")))?;
        let version = peek
            .major_version()
            .map_err(|e| fail(format!("its fmiVersion: {e}")))?;
        let python = crate::host::needs_python(dir.path()).then(|| dir.path().to_path_buf());
        let (import, model_name, variables, exchange, states) = match version {
            MajorVersion::FMI3 => {
                let xml = readable::<fmi::fmi3::schema::Fmi3ModelDescription>(&xml)
                    .map_err(|e| fail(format!("its modelDescription.xml: {e}")))?;
                let import = Fmi3Import::new(dir, &xml)
                    .map_err(|e| fail(format!("its modelDescription.xml: {e}")))?;
                let md = import.model_description();
                if md.co_simulation.is_none() && md.model_exchange.is_none() {
                    return Err(fail(
                        "has neither a co-simulation nor a model-exchange interface".into(),
                    ));
                }
                let variables = md.model_variables.variables.iter().map(variable3).collect();
                let name = md.model_name().to_string();
                let exchange = md.co_simulation.is_none();
                (Import::V3(import), name, variables, exchange, 0)
            }
            MajorVersion::FMI2 => {
                let xml = readable::<fmi::fmi2::schema::Fmi2ModelDescription>(&xml)
                    .map_err(|e| fail(format!("its modelDescription.xml: {e}")))?;
                let import = Fmi2Import::new(dir, &xml)
                    .map_err(|e| fail(format!("its modelDescription.xml: {e}")))?;
                let md = import.model_description();
                if md.co_simulation.is_none() && md.model_exchange.is_none() {
                    return Err(fail(
                        "has neither a co-simulation nor a model-exchange interface".into(),
                    ));
                }
                let variables = md.get_model_variables().map(variable2).collect();
                let name = md.model_name().to_string();
                let (exchange, states) = (md.co_simulation.is_none(), md.num_states());
                (Import::V2(import), name, variables, exchange, states)
            }
            other => {
                return Err(fail(format!(
                    "FMI {other:?} is not supported (FMI 2.0 and 3.0 are)"
                )))
            }
        };
        Ok(Fmu {
            path: path.to_path_buf(),
            import,
            exchange,
            states,
            model_name,
            variables,
            python,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `modelName`.
    pub fn model_name(&self) -> &str {
        &self.model_name
    }

    /// 3 or 2.
    pub fn fmi_version(&self) -> u8 {
        match self.import {
            Import::V3(_) => 3,
            Import::V2(_) => 2,
        }
    }

    /// Whether it is run by model exchange, integrated by skyloop (it has no co-simulation).
    pub fn is_model_exchange(&self) -> bool {
        self.exchange
    }

    /// Its scalar variables.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }

    /// The variable named `name`.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The variable `name`, which must have `causality` and `ty`; `role` says
    /// what skyloop wants it for, in the error.
    pub fn require(
        &self,
        name: &str,
        causality: &[Causality],
        ty: &[Type],
        role: &str,
    ) -> Result<&Variable, FmuError> {
        let v = self.variable(name).ok_or_else(|| {
            FmuError::new(&self.path, format!("has no variable `{name}` ({role})"))
        })?;
        if !causality.contains(&v.causality) {
            let want: Vec<_> = causality.iter().map(|c| c.name()).collect();
            return Err(FmuError::new(
                &self.path,
                format!(
                    "variable `{name}` ({role}) has causality {}, not {}",
                    v.causality.name(),
                    want.join(" or ")
                ),
            ));
        }
        if !ty.contains(&v.ty) {
            let want: Vec<_> = ty.iter().map(|t| t.name()).collect();
            return Err(FmuError::new(
                &self.path,
                format!(
                    "variable `{name}` ({role}) is {}, not {}",
                    v.ty.name(),
                    want.join(" or ")
                ),
            ));
        }
        Ok(v)
    }

    /// Loads the FMU's code and makes one co-simulation instance, its
    /// parameters set from `start` and initialised at time 0, to be stepped
    /// by `step_s`.
    /// A panic of the fmi bindings (a library without a function the standard
    /// requires) is an error naming the FMU.
    pub fn instantiate(self, start: &[(u32, f64)], step_s: f64) -> Result<Instance, FmuError> {
        let path = self.path.clone();
        contained(&path, "loading its library", move || {
            self.instantiate_inner(start, step_s)
        })
    }

    fn instantiate_inner(self, start: &[(u32, f64)], step_s: f64) -> Result<Instance, FmuError> {
        use fmi::fmi3::Fmi3Model;
        let name = "skyloop";
        if let Some(unpacked) = &self.python {
            crate::host::provide_python(&self.path, unpacked)?;
        }
        let load = |e| load_error(&self.path, e);
        let mut inner = match (&self.import, self.exchange) {
            (Import::V3(i), false) => Inner::V3(
                i.instantiate_cs(name, false, false, false, false, &[])
                    .map_err(load)?,
            ),
            (Import::V2(i), false) => {
                Inner::V2(i.instantiate_cs(name, false, false).map_err(load)?)
            }
            (Import::V3(i), true) => Inner::Me3(
                i.instantiate_me(name, false, false).map_err(load)?,
                Solver::new(0, None),
            ),
            (Import::V2(i), true) => Inner::Me2(
                i.instantiate_me(name, false, false).map_err(load)?,
                Solver::new(0, None),
            ),
        };
        inner
            .calls()
            .initialise(start)
            .map_err(|(call, e)| self.status(call, e))?;
        // Model exchange: the initial event iteration, then a solver for the states.
        let events = |e| FmuError::new(&self.path, e);
        match &mut inner {
            Inner::Me3(me, solver) => {
                let next = me.events(true).map_err(events)?;
                let n = fmi::fmi3::ModelExchange::get_number_of_continuous_states(me)
                    .map_err(|e| self.status("fmi3GetNumberOfContinuousStates".into(), e))?;
                *solver = Solver::new(n, next);
            }
            Inner::Me2(me, solver) => {
                let next = me.events(true).map_err(events)?;
                *solver = Solver::new(self.states, next);
            }
            Inner::V3(_) | Inner::V2(_) => {}
        }
        Ok(Instance {
            inner,
            steps: 0,
            step_s,
            fmu: self,
        })
    }

    fn status(&self, call: String, e: impl std::fmt::Display) -> FmuError {
        FmuError::new(&self.path, format!("{call} returned {e}"))
    }
}

thread_local! {
    /// A panic on this thread is being made an error by [`contained`].
    static CONTAINING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, a panic in it made an error naming the FMU at `path` and what was being done.
fn contained<T>(
    path: &Path,
    doing: &str,
    f: impl FnOnce() -> Result<T, FmuError>,
) -> Result<T, FmuError> {
    // The panic is this error's, not the process's: its message is not printed.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| {
        let print = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !CONTAINING.with(std::cell::Cell::get) {
                print(info);
            }
        }));
    });
    CONTAINING.with(|c| c.set(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    CONTAINING.with(|c| c.set(false));
    match r {
        Ok(r) => r,
        Err(p) => {
            let why = p
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| p.downcast_ref::<&str>().copied())
                .unwrap_or("a panic");
            Err(FmuError::new(
                path,
                format!("the fmi crates failed {doing}: {why}"),
            ))
        }
    }
}

/// The model description as the fmi crate's schema reads it. That schema
/// refuses attributes it does not know, some of them standard (a Float64's
/// `unit`, `quantity` and `displayUnit`; BaseUnit's `A`): each one it names is
/// removed, as skyloop uses none of them, until the text parses.
fn readable<T: FmiModelDescription>(xml: &str) -> Result<String, String> {
    let mut text = xml.to_string();
    for _ in 0..32 {
        let e = match T::deserialize(&text) {
            Ok(_) => return Ok(text),
            Err(e) => e.to_string(),
        };
        let Some(name) = e
            .split("unknown field \"")
            .nth(1)
            .and_then(|r| r.split('"').next())
            .filter(|n| !n.is_empty())
        else {
            return Err(e);
        };
        let stripped = strip_attribute(&text, name);
        if stripped == text {
            return Err(e);
        }
        text = stripped;
    }
    Err("too many attributes the fmi crate's schema does not know".into())
}

/// `xml` without any attribute `name="..."`.
fn strip_attribute(xml: &str, name: &str) -> String {
    let pattern = format!(" {name}=\"");
    let mut out = String::with_capacity(xml.len());
    let mut rest = xml;
    while let Some(at) = rest.find(&pattern) {
        out.push_str(&rest[..at]);
        let after = &rest[at + pattern.len()..];
        rest = after.find('"').map_or("", |end| &after[end + 1..]);
    }
    out.push_str(rest);
    out
}

/// A failed load, naming what the loader could not find.
fn load_error(path: &Path, e: fmi::Error) -> FmuError {
    FmuError::new(path, format!("cannot load its code: {e}"))
}

fn variable3(v: &fmi::fmi3::schema::Variable) -> Variable {
    use fmi::fmi3::schema::{AbstractVariableTrait, Variable as V};
    let (a, ty): (&dyn AbstractVariableTrait, Type) = match v {
        V::Float64(x) => (x, Type::Float64),
        V::Boolean(x) => (x, Type::Boolean),
        V::Float32(x) => (x, Type::Other("Float32")),
        V::Int8(x) => (x, Type::Other("Int8")),
        V::UInt8(x) => (x, Type::Other("UInt8")),
        V::Int16(x) => (x, Type::Other("Int16")),
        V::UInt16(x) => (x, Type::Other("UInt16")),
        V::Int32(x) => (x, Type::Other("Int32")),
        V::UInt32(x) => (x, Type::Other("UInt32")),
        V::Int64(x) => (x, Type::Other("Int64")),
        V::UInt64(x) => (x, Type::Other("UInt64")),
        V::String(x) => (x, Type::Other("String")),
        V::Binary(x) => (x, Type::Other("Binary")),
        V::Clock(x) => (x, Type::Other("Clock")),
    };
    use fmi::fmi3::schema::Causality as C;
    let causality = match a.causality() {
        C::Input => Causality::Input,
        C::Output => Causality::Output,
        C::Parameter | C::StructuralParameter => Causality::Parameter,
        _ => Causality::Other,
    };
    Variable {
        name: a.name().to_string(),
        vr: a.value_reference(),
        causality,
        ty,
    }
}

fn variable2(v: &fmi::fmi2::schema::ScalarVariable) -> Variable {
    use fmi::fmi2::schema::{Causality as C, ScalarVariableElement as E};
    let ty = match v.elem {
        E::Real(_) => Type::Float64,
        E::Boolean(_) => Type::Boolean,
        E::Integer(_) => Type::Other("Integer"),
        E::String => Type::Other("String"),
        E::Enumeration => Type::Other("Enumeration"),
    };
    let causality = match v.causality {
        C::Input => Causality::Input,
        C::Output => Causality::Output,
        C::Parameter => Causality::Parameter,
        _ => Causality::Other,
    };
    Variable {
        name: v.name.clone(),
        vr: v.value_reference,
        causality,
        ty,
    }
}

// One per run, made before the loop: the size of the larger is no cost.
#[allow(clippy::large_enum_variant)]
enum Inner {
    V3(fmi::fmi3::instance::InstanceCS),
    V2(fmi::fmi2::instance::InstanceCS),
    Me3(fmi::fmi3::instance::InstanceME, Solver),
    Me2(fmi::fmi2::instance::InstanceME, Solver),
}

impl Inner {
    /// The instance, whatever its version and interface.
    fn calls(&mut self) -> &mut dyn Calls {
        match self {
            Inner::V3(cs) => cs,
            Inner::V2(cs) => cs,
            Inner::Me3(me, _) => me,
            Inner::Me2(me, _) => me,
        }
    }
}

/// The calls skyloop makes on an instance, written once per FMI version for
/// both interfaces (co-simulation and model exchange). An error is the
/// FMU's status as text.
trait Calls {
    /// The set-up (FMI 2.0's experiment), the start values, and
    /// initialisation at time 0; a failure names its call.
    fn initialise(&mut self, start: &[(u32, f64)]) -> Result<(), (String, String)>;
    /// Sets Float64 (FMI 2.0: Real) variables.
    fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String>;
    /// Sets one Boolean variable.
    fn set_bool(&mut self, vr: u32, value: bool) -> Result<(), String>;
    /// Reads Float64 (FMI 2.0: Real) variables.
    fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String>;
}

impl<Tag> Calls for fmi::fmi3::instance::Instance<Tag>
where
    Self: fmi::fmi3::Common,
{
    fn initialise(&mut self, start: &[(u32, f64)]) -> Result<(), (String, String)> {
        use fmi::fmi3::Common;
        for &(vr, v) in start {
            self.set_f64(&[vr], &[v]).map_err(|e| {
                (
                    format!("fmi3SetFloat64 of start value {v} (value reference {vr})"),
                    e,
                )
            })?;
        }
        Common::enter_initialization_mode(self, None, 0.0, None)
            .map_err(|e| ("fmi3EnterInitializationMode".into(), e.to_string()))?;
        Common::exit_initialization_mode(self)
            .map_err(|e| ("fmi3ExitInitializationMode".into(), e.to_string()))?;
        Ok(())
    }

    #[inline]
    fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        fmi::fmi3::GetSet::set_float64(self, vrs, values)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    #[inline]
    fn set_bool(&mut self, vr: u32, value: bool) -> Result<(), String> {
        fmi::fmi3::GetSet::set_boolean(self, &[vr], &[value])
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    #[inline]
    fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        fmi::fmi3::GetSet::get_float64(self, vrs, out)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

impl<Tag> Calls for fmi::fmi2::instance::Instance<Tag>
where
    Self: fmi::fmi2::instance::Common,
{
    fn initialise(&mut self, start: &[(u32, f64)]) -> Result<(), (String, String)> {
        use fmi::fmi2::instance::Common;
        Common::setup_experiment(self, None, 0.0, None)
            .map_err(|e| ("fmi2SetupExperiment".into(), e.to_string()))?;
        for &(vr, v) in start {
            self.set_f64(&[vr], &[v]).map_err(|e| {
                (
                    format!("fmi2SetReal of start value {v} (value reference {vr})"),
                    e,
                )
            })?;
        }
        Common::enter_initialization_mode(self)
            .map_err(|e| ("fmi2EnterInitializationMode".into(), e.to_string()))?;
        Common::exit_initialization_mode(self)
            .map_err(|e| ("fmi2ExitInitializationMode".into(), e.to_string()))?;
        Ok(())
    }

    #[inline]
    fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        fmi::fmi2::instance::Common::set_real(self, vrs, values)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    #[inline]
    fn set_bool(&mut self, vr: u32, value: bool) -> Result<(), String> {
        fmi::fmi2::instance::Common::set_boolean(self, &[vr], &[value as i32])
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    #[inline]
    fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        fmi::fmi2::instance::Common::get_real(self, vrs, out)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

/// One co-simulation instance, stepped from time 0 by a fixed communication step.
/// Its calls allocate nothing on skyloop's side; what the FMU's own code does
/// is the FMU's.
pub struct Instance {
    // Declared before `fmu`: the instance is freed before its unpacked archive goes.
    inner: Inner,
    steps: u64,
    step_s: f64,
    fmu: Fmu,
}

impl Instance {
    /// The FMU.
    pub fn fmu(&self) -> &Fmu {
        &self.fmu
    }

    /// The FMU's time: the steps taken so far (s), a count times the step
    /// rather than a running sum, so that it does not drift.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.step_s
    }

    /// Sets Float64 inputs.
    #[inline]
    pub fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), FmuError> {
        let r = self.inner.calls().set_f64(vrs, values);
        r.map_err(|e| self.call_error("SetFloat64", "SetReal", vrs, e))
    }

    /// Sets one Boolean input.
    #[inline]
    pub fn set_bool(&mut self, vr: u32, value: bool) -> Result<(), FmuError> {
        let r = self.inner.calls().set_bool(vr, value);
        r.map_err(|e| self.call_error("SetBoolean", "SetBoolean", &[vr], e))
    }

    /// Reads Float64 outputs into `out`.
    #[inline]
    pub fn get_f64(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), FmuError> {
        let r = self.inner.calls().get_f64(vrs, out);
        r.map_err(|e| self.call_error("GetFloat64", "GetReal", vrs, e))
    }

    /// One communication step from the FMU's time.
    #[inline]
    pub fn step(&mut self) -> Result<(), FmuError> {
        let (t, step_s) = (self.time_s(), self.step_s);
        let r = match &mut self.inner {
            Inner::V3(cs) => {
                let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
                match fmi::fmi3::CoSimulation::do_step(
                    cs,
                    t,
                    step_s,
                    true,
                    &mut event,
                    &mut terminate,
                    &mut early,
                    &mut last,
                ) {
                    Ok(_) if terminate => Err("a request to terminate".to_string()),
                    Ok(_) => Ok(()),
                    Err(e) => Err(e.to_string()),
                }
            }
            Inner::V2(cs) => fmi::fmi2::instance::CoSimulation::do_step(cs, t, step_s, true)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            Inner::Me3(me, solver) => solver.step(me, t, step_s),
            Inner::Me2(me, solver) => solver.step(me, t, step_s),
        };
        let call = match (self.fmu.exchange, self.fmu.fmi_version()) {
            (true, _) => "the model-exchange step",
            (false, 3) => "fmi3DoStep",
            (false, _) => "fmi2DoStep",
        };
        // A co-simulation step's error is its status; a model-exchange step's names its call.
        r.map_err(|e| {
            FmuError::new(
                &self.fmu.path,
                if self.fmu.exchange {
                    format!("{call} at t = {t} s: {e}")
                } else {
                    format!("{call} at t = {t} s returned {e}")
                },
            )
        })?;
        self.steps += 1;
        Ok(())
    }

    fn call_error(&self, v3: &str, v2: &str, vrs: &[u32], e: String) -> FmuError {
        let names: Vec<&str> = vrs
            .iter()
            .filter_map(|vr| {
                self.fmu
                    .variables
                    .iter()
                    .find(|v| v.vr == *vr)
                    .map(|v| v.name.as_str())
            })
            .collect();
        let call = if self.fmu.fmi_version() == 3 {
            format!("fmi3{v3}")
        } else {
            format!("fmi2{v2}")
        };
        FmuError::new(
            &self.fmu.path,
            format!("{call} of {} returned {e}", names.join(", ")),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn an_fmi_version_the_crates_do_not_know_is_an_error_naming_the_fmu() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("future.fmu");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        zip.start_file(
            "modelDescription.xml",
            zip::write::SimpleFileOptions::default(),
        )
        .unwrap();
        zip.write_all(
            br#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="99.1" modelName="m" instantiationToken="x"><CoSimulation modelIdentifier="m"/><ModelVariables/><ModelStructure/></fmiModelDescription>"#,
        )
        .unwrap();
        zip.finish().unwrap();
        let e = Fmu::open(&path).unwrap_err().to_string();
        assert!(e.contains("future.fmu"), "{e}");
    }
}
