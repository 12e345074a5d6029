//! What the integration tests share: their scratch folders. Each test process
//! has one root under the system's temporary folder, removed when the process
//! exits, pass or fail (set `SKYLOOP_KEEP_SCRATCH` to keep it for a look).

use std::path::PathBuf;
use std::sync::OnceLock;

static ROOT: OnceLock<PathBuf> = OnceLock::new();

extern "C" fn remove_root() {
    if let Some(root) = ROOT.get() {
        if std::env::var_os("SKYLOOP_KEEP_SCRATCH").is_none() {
            let _ = std::fs::remove_dir_all(root);
        }
    }
}

/// This process's scratch root, `skyloop-KIND-PID`, made on first use.
pub fn scratch_root(kind: &str) -> PathBuf {
    ROOT.get_or_init(|| {
        // SAFETY: registers a plain function with no arguments, run once at exit.
        unsafe { libc::atexit(remove_root) };
        std::env::temp_dir().join(format!("skyloop-{kind}-{}", std::process::id()))
    })
    .clone()
}

/// A fresh, empty folder `name` under this process's root.
#[allow(dead_code)] // not every test file makes fresh folders
pub fn scratch_dir(kind: &str, name: &str) -> PathBuf {
    let dir = scratch_root(kind).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
