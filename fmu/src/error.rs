//! One error type, naming the FMU.

use std::path::PathBuf;

/// What went wrong with an FMU, in one line: the file, then the variable or
/// the call and its FMI status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("FMU {}: {what}", fmu.display())]
pub struct FmuError {
    /// The FMU file.
    pub fmu: PathBuf,
    /// What went wrong.
    pub what: String,
}

impl FmuError {
    /// An error of the FMU at `fmu`.
    pub fn new(fmu: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        FmuError {
            fmu: fmu.into(),
            what: what.into(),
        }
    }
}
