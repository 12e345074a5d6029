//! What a schedule says of an FMU: `fmu = "PATH"`, or a table with the path,
//! the renaming of skyloop's signal names to the FMU's variables, and start
//! values of its parameters.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The damper currents' names, fl, fr, rl, rr: a virtual ECU's outputs, a plant's inputs.
pub const CURRENT_OUTPUTS: [&str; 4] = [
    "current_fl_a",
    "current_fr_a",
    "current_rl_a",
    "current_rr_a",
];

/// The name of a virtual ECU's optional input that says whether every channel
/// it takes was valid in this frame.
pub const VALID_INPUT: &str = "valid";

/// An FMU as a schedule names it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spec {
    /// The FMU file (relative to the schedule until anchored).
    pub path: PathBuf,
    /// skyloop's input name -> the FMU's variable, where they differ.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub inputs: BTreeMap<String, String>,
    /// skyloop's output name -> the FMU's variable, where they differ.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub outputs: BTreeMap<String, String>,
    /// The FMU's parameter -> its value before initialisation.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub start: BTreeMap<String, f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Table {
    path: PathBuf,
    #[serde(default)]
    inputs: BTreeMap<String, String>,
    #[serde(default)]
    outputs: BTreeMap<String, String>,
    #[serde(default)]
    start: BTreeMap<String, f64>,
}

/// The two ways to write it: a path alone, or the table (whose own errors,
/// such as an unknown key, come through by name).
impl<'de> Deserialize<'de> for Spec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Spec, D::Error> {
        struct Form;
        impl<'de> serde::de::Visitor<'de> for Form {
            type Value = Spec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("the FMU's path, or a table with path, inputs, outputs and start")
            }
            fn visit_str<E: serde::de::Error>(self, path: &str) -> Result<Spec, E> {
                Ok(Spec {
                    path: path.into(),
                    inputs: BTreeMap::new(),
                    outputs: BTreeMap::new(),
                    start: BTreeMap::new(),
                })
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Spec, A::Error> {
                let t = Table::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(Spec {
                    path: t.path,
                    inputs: t.inputs,
                    outputs: t.outputs,
                    start: t.start,
                })
            }
        }
        d.deserialize_any(Form)
    }
}

impl Spec {
    /// The FMU's variable for skyloop's input `name`.
    pub fn input<'a>(&'a self, name: &'a str) -> &'a str {
        self.inputs.get(name).map_or(name, String::as_str)
    }

    /// The FMU's variable for skyloop's output `name`.
    pub fn output<'a>(&'a self, name: &'a str) -> &'a str {
        self.outputs.get(name).map_or(name, String::as_str)
    }

    /// The path made absolute from `dir`, the schedule's folder.
    pub fn anchor(&mut self, dir: &Path) {
        let joined = dir.join(&self.path);
        self.path = std::fs::canonicalize(&joined).unwrap_or(joined);
    }

    /// Every renamed name must be one skyloop has: `inputs` keys among
    /// `inputs`, `outputs` keys among `outputs`. The error names the table
    /// and the key.
    pub fn check_names(&self, inputs: &[&str], outputs: &[&str]) -> Result<(), (String, String)> {
        for (table, map, known) in [
            ("inputs", &self.inputs, inputs),
            ("outputs", &self.outputs, outputs),
        ] {
            if let Some(k) = map.keys().find(|k| !known.contains(&k.as_str())) {
                return Err((
                    format!("{table}.{k}"),
                    format!(
                        "skyloop has no {} named `{k}`: use one of {}",
                        &table[..table.len() - 1],
                        known.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct Doc {
        fmu: Spec,
    }

    #[test]
    fn a_path_alone_or_a_table_say_the_same() {
        let short: Doc = toml::from_str("fmu = \"law.fmu\"").unwrap();
        let long: Doc =
            toml::from_str("[fmu]\npath = \"law.fmu\"\ninputs = { roll_rate_radps = \"p\" }")
                .unwrap();
        assert_eq!(short.fmu.path, long.fmu.path);
        assert_eq!(
            (
                short.fmu.input("roll_rate_radps"),
                long.fmu.input("roll_rate_radps")
            ),
            ("roll_rate_radps", "p")
        );
        assert!(toml::from_str::<Doc>("[fmu]\npath = \"a\"\ninptus = {}").is_err());
    }

    #[test]
    fn a_renamed_name_skyloop_lacks_is_named() {
        let d: Doc =
            toml::from_str("[fmu]\npath = \"a\"\noutputs = { current_fx_a = \"i\" }").unwrap();
        let (key, why) = d
            .fmu
            .check_names(&["speed_mps"], &CURRENT_OUTPUTS)
            .unwrap_err();
        assert_eq!(key, "outputs.current_fx_a");
        assert!(why.contains("current_fl_a"), "{why}");
    }
}
