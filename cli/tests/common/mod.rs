//! What the integration tests share: the `skyloop` binary, the repository's
//! folders, a run's summary, and their scratch folders. Each test process has
//! one scratch root under the system's temporary folder, named after its test
//! binary, removed when the process exits, pass or fail (set
//! `SKYLOOP_KEEP_SCRATCH` to keep it for a look).
// Every test binary compiles this module on its own, and none uses all of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use serde_json::Value;

static ROOT: OnceLock<PathBuf> = OnceLock::new();

extern "C" fn remove_root() {
    if let Some(root) = ROOT.get() {
        if std::env::var_os("SKYLOOP_KEEP_SCRATCH").is_none() {
            let _ = std::fs::remove_dir_all(root);
        }
    }
}

/// The test binary's name without cargo's hash: `run` for `run-0123abcd`.
fn kind() -> String {
    let exe = std::env::current_exe().unwrap_or_default();
    let stem = exe.file_stem().and_then(|s| s.to_str()).unwrap_or("test");
    stem.rsplit_once('-').map_or(stem, |(k, _)| k).to_string()
}

/// This process's scratch root, `skyloop-KIND-PID`, made on first use.
pub fn scratch_root() -> PathBuf {
    ROOT.get_or_init(|| {
        // SAFETY: registers a plain function with no arguments, run once at exit.
        unsafe { libc::atexit(remove_root) };
        let root = std::env::temp_dir().join(format!("skyloop-{}-{}", kind(), std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        root
    })
    .clone()
}

/// A fresh, empty folder `name` under this process's root.
pub fn scratch(name: &str) -> PathBuf {
    let dir = scratch_root().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A folder `name` under this process's root, made if missing and otherwise
/// kept as it is: for a test that fills one folder in several steps.
pub fn scratch_kept(name: &str) -> PathBuf {
    let dir = scratch_root().join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A path `name` under this process's root that does not exist yet.
pub fn scratch_path(name: &str) -> PathBuf {
    let path = scratch_root().join(name);
    let _ = std::fs::remove_dir_all(&path);
    let _ = std::fs::remove_file(&path);
    path
}

/// The `skyloop` command with `args`, to be run.
pub fn skyloop_command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_skyloop"));
    c.args(args);
    c
}

/// Runs `skyloop` with `args` to its end.
pub fn skyloop(args: &[&str]) -> Output {
    skyloop_command(args).output().expect("skyloop runs")
}

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped schedules.
pub fn schedules() -> PathBuf {
    repo().join("schedules")
}

/// A run folder's `summary.json`.
pub fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json"))
        .unwrap()
}
