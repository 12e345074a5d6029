//! Why a run, a node or its set-up failed: one enum for the executor, each
//! variant naming the file, process or interface concerned. Only the `skyloop`
//! binary turns errors into text for people (and exit codes).

use std::path::PathBuf;

use skyloop_core::params::ParamError;
use skyloop_io::can::codec::DbcError;
use skyloop_io::can::socket::CanError;
use skyloop_io::record::RecordError;
use skyloop_io::shm::ShmError;

/// A failure of the executor.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A schedule or parameter file was refused.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// An iceoryx2 service could not be opened.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// A CAN interface could not be used.
    #[error(transparent)]
    Can(#[from] CanError),
    /// The DBC file does not describe skyloop's frames.
    #[error(transparent)]
    Dbc(#[from] DbcError),
    /// The recording failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A file or folder could not be written.
    #[error("{path}: cannot {what}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// `create` or `write`.
        what: &'static str,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// A result file could not be serialised.
    #[error("{path}: cannot serialise: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde_json said.
        source: serde_json::Error,
    },
    /// A node process could not be started.
    #[error("cannot start the {role} process: {source}")]
    Spawn {
        /// `plant-node` or `controller-node`.
        role: &'static str,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// A node ended before the run started.
    #[error("the {role} process ended before the start: {status}")]
    EndedBeforeStart {
        /// `plant` or `controller`.
        role: &'static str,
        /// Its exit status.
        status: String,
    },
    /// The nodes did not report ready in time.
    #[error("the nodes were not ready within {} s (plant ready: {plant}, controller ready: {controller})", skyloop_schedule::limits::START_TIMEOUT_NS / 1_000_000_000)]
    NotReady {
        /// The plant reported ready.
        plant: bool,
        /// The controller reported ready.
        controller: bool,
    },
    /// A node saw no start from the supervisor.
    #[error("no start from the supervisor within {} s", skyloop_schedule::limits::START_TIMEOUT_NS / 1_000_000_000)]
    NoStart,
    /// The supervisor stopped the run before it started.
    #[error("stopped by the supervisor before the start")]
    StoppedBeforeStart,
    /// Another run holds the output folder.
    #[error("{}: in use by run {pid} (skyloop run's pid); give another --out", path.display())]
    OutInUse {
        /// The folder.
        path: PathBuf,
        /// The pid written in its lock file.
        pid: String,
    },
    /// The plant ended without writing its result.
    #[error("the plant process ended ({status}) without results in {}; summary.json says what is known", path.display())]
    NoPlantResult {
        /// Its exit status.
        status: String,
        /// The result file it should have written.
        path: PathBuf,
    },
    /// The plant process failed (its result and the summary are written).
    #[error("the plant process failed: {status}")]
    PlantFailed {
        /// Its exit status.
        status: String,
    },
    /// A lockstep run could not go on without changing its result: a node
    /// ended or fell silent. The summary is written and says what happened.
    #[error(
        "lockstep stopped: {why}; a lockstep run waits for its peer and never goes on without it"
    )]
    LockstepAborted {
        /// Which node, and what became of it.
        why: String,
    },
    /// A file could not be written (the message names it and says why).
    #[error("{0}")]
    Write(String),
    /// A result file (a manifest, a record) cannot be read.
    #[error("{}: {why}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// Why, naming the field.
        why: String,
    },
    /// The plant's state went non-finite: the run stopped there.
    #[error("{}: the plant's state went non-finite at {why}; the run stopped there", path.display())]
    NonFinite {
        /// The schedule.
        path: PathBuf,
        /// Cycle, field and value.
        why: String,
    },
    /// An FMU could not be opened, bound or loaded.
    #[error(transparent)]
    Fmu(#[from] skyloop_fmu::FmuError),
    /// A model (an FMU) failed in the loop: its node stopped at that cycle.
    #[error("the {role}'s model failed at {why}; it stopped there")]
    ModelFailed {
        /// `plant` or `controller`.
        role: &'static str,
        /// The cycle and what the FMU returned.
        why: String,
    },
    /// The live view could not start: where, and why.
    #[error("{0}")]
    Live(String),
    /// The XCP slave could not start: where, and why.
    #[error("{0}")]
    Xcp(String),
    /// `SKYLOOP_TEST_REGRESSION` names no planted regression.
    #[error("{0}")]
    Planted(String),
    /// A benchmark could not measure: what failed.
    #[error("bench: {0}")]
    Bench(String),
    /// A run folder cannot be replayed: what is missing or unreadable, naming the file.
    #[error("replay: {0}")]
    Replay(String),
    /// The schedule asks for what a two-process run cannot do.
    #[error("{path}: {why}")]
    Unsupported {
        /// The schedule.
        path: PathBuf,
        /// What and what to do instead.
        why: &'static str,
    },
}

impl RunError {
    /// An I/O failure on `path`.
    pub fn io(
        path: impl Into<PathBuf>,
        what: &'static str,
    ) -> impl FnOnce(std::io::Error) -> RunError {
        let path = path.into();
        move |source| RunError::Io { path, what, source }
    }
}

/// The executor's result.
pub type Result<T, E = RunError> = std::result::Result<T, E>;
