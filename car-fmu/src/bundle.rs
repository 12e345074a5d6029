//! `skyloop export-fmu`: writes the car of a schedule as an FMU.
//!
//! The archive holds `modelDescription.xml` (written here, with each
//! variable's unit and the value references the model's derive gave),
//! the model's library as `binaries/x86_64-linux/skyloop_car.so`, and under
//! `resources/` the schedule with every parameter file it names, so that the
//! FMU carries all it needs. In the FMU the schedule's controller is replaced
//! by `law = "constant"`: the currents are the FMU's inputs.

use std::io::Write;
use std::path::{Path, PathBuf};

use fmi_export::fmi3::Model;
use skyloop_schedule::Schedule;

use crate::model::{SkyloopCar, SCHEDULE_FILE};
use crate::signals::OUTPUTS;

/// The model identifier: the library's name in `binaries/`.
pub const MODEL_IDENTIFIER: &str = "skyloop_car";

/// The library's file name as cargo builds it.
pub const LIBRARY_FILE: &str = "libskyloop_car.so";

/// The current inputs: name and description.
const INPUTS: [(&str, &str); 4] = [
    ("current_fl_a", "Damper current command front-left"),
    ("current_fr_a", "Damper current command front-right"),
    ("current_rl_a", "Damper current command rear-left"),
    ("current_rr_a", "Damper current command rear-right"),
];

/// The units the variables use, with their SI base-unit exponents (kg, m, s, A, rad).
const UNITS: [(&str, [i32; 5]); 9] = [
    ("s", [0, 0, 1, 0, 0]),
    ("m", [0, 1, 0, 0, 0]),
    ("m/s", [0, 1, -1, 0, 0]),
    ("m/s2", [0, 1, -2, 0, 0]),
    ("rad", [0, 0, 0, 0, 1]),
    ("rad/s", [0, 0, -1, 0, 1]),
    ("rad/s2", [0, 0, -2, 0, 1]),
    ("N", [1, 1, -2, 0, 0]),
    ("A", [0, 0, 0, 1, 0]),
];

/// What export-fmu writes: the schedule's car into `out`, with the model's
/// library `library`. Errors name the file.
pub fn export(schedule: &Path, out: &Path, library: &Path) -> Result<(), String> {
    let resolved = Schedule::resolve(schedule, &[], None).map_err(|e| e.to_string())?;
    let s = &resolved.schedule;
    let (doc, files) = fmu_schedule(
        resolved.text(),
        s.controller_params.failsafe.passive_current_a,
    )?;
    let seed = s.random_road.map(|r| r.seed);
    if seed.is_some_and(|n| n >= crate::model::SCHEDULE_SEED as u64) {
        return Err(format!(
            "{}: the road seed must be below 2^32 - 1 for the FMU's UInt32 road_seed",
            schedule.display()
        ));
    }
    let xml = model_description(s, seed)?;
    let lib =
        skyloop_core::params::read_bounded_bytes(library, MAX_LIBRARY_BYTES, "the car library")
            .map_err(|e| {
                format!(
                    "{}: {e} (build it with `cargo build --release -p skyloop-car-fmu`)",
                    library.display()
                )
            })?;
    // Whole or not at all, never through a link, never over a device.
    let mut target = skyloop_core::files::NewFile::create(out)?;
    let tmp = target.path().to_path_buf();
    let mut zip = zip::ZipWriter::new(target.file());
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let mut add = |name: &str, bytes: &[u8]| -> Result<(), String> {
        zip.start_file(name, opts)
            .and_then(|_| zip.write_all(bytes).map_err(Into::into))
            .map_err(|e| format!("{}: {name}: {e}", tmp.display()))
    };
    add("modelDescription.xml", xml.as_bytes())?;
    add(
        &format!("binaries/x86_64-linux/{MODEL_IDENTIFIER}.so"),
        &lib,
    )?;
    add(&format!("resources/{SCHEDULE_FILE}"), doc.as_bytes())?;
    for (name, path) in &files {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        add(&format!("resources/{name}"), &bytes)?;
    }
    zip.finish()
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    target.finish().map(|_| ())
}

/// The largest car library `export-fmu` packs (the release build is about 20 MB).
const MAX_LIBRARY_BYTES: u64 = 512 << 20;

/// The FMU's own schedule from a resolved one: each file it names renamed
/// into the resources folder (returned with its source), the controller made
/// the constant passive current (the inputs drive the dampers).
fn fmu_schedule(
    resolved: &str,
    passive_a: f64,
) -> Result<(String, Vec<(String, PathBuf)>), String> {
    let mut doc: toml::Table =
        toml::from_str(resolved).map_err(|e| format!("the resolved schedule: {e}"))?;
    let mut files = Vec::new();
    let mut rename = |table: &str, key: &str, name: &str, doc: &mut toml::Table| {
        if let Some(toml::Value::String(p)) = doc
            .get_mut(table)
            .and_then(|t| t.as_table_mut())
            .and_then(|t| t.get_mut(key))
        {
            files.push((name.to_string(), PathBuf::from(p.as_str())));
            *p = name.to_string();
        }
    };
    rename("vehicle", "params", "vehicle.toml", &mut doc);
    rename("vehicle", "mr_damper", "mr_damper.toml", &mut doc);
    rename("sensors", "params", "sensors.toml", &mut doc);
    rename("controller", "calibration", "calibration.toml", &mut doc);
    if let Some(v) = doc.get_mut("vehicle").and_then(|t| t.as_table_mut()) {
        v.remove("fmu");
    }
    if let Some(c) = doc.get_mut("controller").and_then(|t| t.as_table_mut()) {
        for key in ["weights", "fmu", "currents_a"] {
            c.remove(key);
        }
        c.insert("law".into(), "constant".into());
        c.insert(
            "currents_a".into(),
            toml::Value::Array(vec![passive_a.into(); 4]),
        );
    }
    let text = toml::to_string(&doc).map_err(|e| format!("the FMU's schedule: {e}"))?;
    Ok((
        format!("# The car of a skyloop schedule, as its FMU runs it.\n{text}"),
        files,
    ))
}

/// `modelDescription.xml` for the schedule `s` (its road seed, if it has an ISO 8608 road).
pub fn model_description(s: &Schedule, seed: Option<u64>) -> Result<String, String> {
    let meta = crate::model_metadata();
    let vr = |name: &str| -> Result<u32, String> {
        meta.model_variables
            .find_by_name(name)
            .map(|v| v.value_reference())
            .ok_or_else(|| format!("the car model has no variable `{name}`"))
    };
    let esc = |t: &str| {
        t.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
            .replace('"', "&quot;")
    };
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{}\" instantiationToken=\"{}\" description=\"skyloop's full car with four MR dampers on the road and manoeuvre of {}\" generationTool=\"skyloop {}\" variableNamingConvention=\"flat\">\n",
        esc(&s.name),
        esc(SkyloopCar::INSTANTIATION_TOKEN),
        esc(&s.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()),
        env!("CARGO_PKG_VERSION"),
    ));
    x.push_str(&format!("  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\" fixedInternalStepSize=\"{}\" canBeInstantiatedOnlyOncePerProcess=\"false\"/>\n", skyloop_schedule::limits::PLANT_STEP_S));
    x.push_str("  <UnitDefinitions>\n");
    for (name, [kg, m, sec, a, rad]) in UNITS {
        let mut base = String::new();
        for (k, v) in [("kg", kg), ("m", m), ("s", sec), ("A", a), ("rad", rad)] {
            if v != 0 {
                base.push_str(&format!(" {k}=\"{v}\""));
            }
        }
        if a != 0 {
            // The fmi crate's schema spells BaseUnit's ampere `a`, the standard `A`: the
            // ampere is named without its base unit, which both read.
            x.push_str(&format!("    <Unit name=\"{}\"/>\n", esc(name)));
        } else {
            x.push_str(&format!(
                "    <Unit name=\"{}\"><BaseUnit{base}/></Unit>\n",
                esc(name)
            ));
        }
    }
    x.push_str("  </UnitDefinitions>\n");
    x.push_str(&format!(
        "  <DefaultExperiment startTime=\"0\" stopTime=\"{}\" stepSize=\"{}\"/>\n",
        s.duration_s,
        skyloop_schedule::limits::PLANT_STEP_S
    ));
    x.push_str("  <ModelVariables>\n");
    x.push_str("    <Float64 name=\"time\" valueReference=\"");
    // `time` is the independent variable; the derive does not make one, so it takes a reference none uses.
    let max_vr = meta
        .model_variables
        .iter_abstract()
        .map(|v| v.value_reference())
        .max()
        .unwrap_or(0);
    x.push_str(&format!("{}\" causality=\"independent\" variability=\"continuous\" description=\"Simulation time\" unit=\"s\"/>\n", max_vr + 1));
    let seed_text = match seed {
        Some(n) => format!("Seed of the ISO 8608 road's phases (the schedule's: {n})"),
        None => "Seed of an ISO 8608 road's phases (this schedule's road is not one: no effect)"
            .to_string(),
    };
    x.push_str(&format!(
        "    <UInt32 name=\"road_seed\" valueReference=\"{}\" causality=\"parameter\" variability=\"fixed\" start=\"{}\" description=\"{}\"/>\n",
        vr("road_seed")?,
        seed.unwrap_or(0),
        esc(&seed_text)
    ));
    let passive_a = s.controller_params.failsafe.passive_current_a;
    for (name, what) in INPUTS {
        x.push_str(&format!(
            "    <Float64 name=\"{name}\" valueReference=\"{}\" causality=\"input\" variability=\"continuous\" start=\"{passive_a}\" unit=\"A\" min=\"0\" max=\"{}\" description=\"{what}\"/>\n",
            vr(name)?,
            s.calibration.damper.current_max_a
        ));
    }
    let mut outputs = Vec::new();
    for (name, unit, what) in OUTPUTS {
        let r = vr(name)?;
        outputs.push(r);
        x.push_str(&format!("    <Float64 name=\"{name}\" valueReference=\"{r}\" causality=\"output\" variability=\"continuous\" initial=\"calculated\" unit=\"{}\" description=\"{}\"/>\n", esc(unit), esc(what)));
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    for r in &outputs {
        x.push_str(&format!("    <Output valueReference=\"{r}\"/>\n"));
    }
    // Calculated at initialisation: the car settled at static equilibrium.
    for r in &outputs {
        x.push_str(&format!("    <InitialUnknown valueReference=\"{r}\"/>\n"));
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    Ok(x)
}
