//! What an FMU's library expects its host process to hold already. An FMU
//! built by pythonfmu or pythonfmu3 runs Python in the process that loads it:
//! its library leaves Python's C API (`Py_*`, `_Py*`) undefined, for the
//! interpreter's shared library to provide. So before such a library is
//! loaded, that one is loaded with `RTLD_NOW | RTLD_GLOBAL`, once per
//! process: the first found of a `libpython*.so*` in the FMU's `resources/`,
//! then the library of the `python3` on the path (its `sysconfig`'s `LIBDIR`
//! with `LDLIBRARY` or `INSTSONAME`). [`notes`] says what was loaded, for the
//! run's notes.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::FmuError;

/// The largest FMU library inspected for undefined symbols.
const MAX_LIBRARY_BYTES: u64 = 1 << 30;

/// What was loaded for FMUs in this process, each said once.
static NOTES: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Python's library, once loaded (or found in the process already), for every FMU after.
static PYTHON: Mutex<Option<PathBuf>> = Mutex::new(None);

/// What was loaded for the FMUs of this process so far, for the run's notes.
pub fn notes() -> Vec<String> {
    NOTES.lock().unwrap_or_else(|e| e.into_inner()).clone()
}

fn note(text: String) {
    let mut n = NOTES.lock().unwrap_or_else(|e| e.into_inner());
    if !n.contains(&text) {
        n.push(text);
    }
}

/// Whether the ELF library `bytes` leaves a symbol of Python's C API undefined.
fn leaves_python_undefined(bytes: &[u8]) -> bool {
    use object::{Object, ObjectSymbol};
    let Ok(file) = object::File::parse(bytes) else {
        return false;
    };
    file.dynamic_symbols().any(|s| {
        s.is_undefined()
            && s.name()
                .is_ok_and(|n| n.starts_with("Py") || n.starts_with("_Py"))
    })
}

/// The files under `dir`, `depth` folders down at most, whose name passes `keep`.
fn files_under(dir: &Path, depth: u32, keep: &dyn Fn(&str) -> bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let path = e.path();
        let Ok(t) = e.file_type() else { continue };
        if t.is_dir() && depth > 0 {
            files_under(&path, depth - 1, keep, out);
        } else if t.is_file() && keep(&e.file_name().to_string_lossy()) {
            out.push(path);
        }
    }
}

fn is_shared_library(name: &str) -> bool {
    name.ends_with(".so") || name.contains(".so.")
}

/// Whether a Linux library of the FMU unpacked in `unpacked` needs Python from its host.
pub(crate) fn needs_python(unpacked: &Path) -> bool {
    let mut libs = Vec::new();
    files_under(&unpacked.join("binaries"), 2, &is_shared_library, &mut libs);
    libs.iter()
        .filter(|p| p.to_string_lossy().contains("linux"))
        .any(|p| {
            std::fs::metadata(p).is_ok_and(|m| m.len() <= MAX_LIBRARY_BYTES)
                && std::fs::read(p).is_ok_and(|b| leaves_python_undefined(&b))
        })
}

/// The library `python3` says it was built with, as paths to try, or why there are none.
fn python3_libraries() -> Result<Vec<PathBuf>, String> {
    let script = "import sysconfig as s\nfor k in ('LIBDIR', 'LDLIBRARY', 'INSTSONAME'): print(s.get_config_var(k) or '')";
    let o = std::process::Command::new("python3")
        .args(["-c", script])
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "python3's sysconfig: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let mut lines = text.lines().map(str::trim);
    let (libdir, ldlibrary, soname) = (
        lines.next().unwrap_or(""),
        lines.next().unwrap_or(""),
        lines.next().unwrap_or(""),
    );
    let mut out = Vec::new();
    for name in [ldlibrary, soname] {
        if name.is_empty() || !is_shared_library(name) {
            continue;
        }
        if !libdir.is_empty() {
            out.push(Path::new(libdir).join(name));
        }
        // A bare name: the dynamic loader's own search.
        out.push(PathBuf::from(name));
    }
    if out.is_empty() {
        return Err(format!(
            "python3 has no shared library (LDLIBRARY = {ldlibrary:?}, built without --enable-shared)"
        ));
    }
    out.dedup();
    Ok(out)
}

/// Whether Python's C API is in the process already (skyloop inside a Python
/// process, or a library preloaded).
fn python_in_process() -> bool {
    let this = libloading::os::unix::Library::this();
    // SAFETY: the symbol is only looked up, never called.
    unsafe { this.get::<*const ()>(b"Py_IsInitialized\0").is_ok() }
}

/// Makes Python's library available to the FMU at `fmu` (unpacked in
/// `unpacked`), whose code needs it: loaded globally unless the process has
/// it. The error names the FMU and every library tried.
pub(crate) fn provide_python(fmu: &Path, unpacked: &Path) -> Result<(), FmuError> {
    let mut loaded = PYTHON.lock().unwrap_or_else(|e| e.into_inner());
    if loaded.is_some() {
        return Ok(());
    }
    if python_in_process() {
        note("Python's C API was in the process already: no libpython loaded".into());
        *loaded = Some(PathBuf::new());
        return Ok(());
    }
    let mut tried: Vec<String> = Vec::new();
    // (the library, how it is shown, where it was found)
    let mut candidates: Vec<(PathBuf, PathBuf, &str)> = Vec::new();
    let mut own = Vec::new();
    files_under(
        &unpacked.join("resources"),
        2,
        &|n| n.starts_with("libpython") && is_shared_library(n),
        &mut own,
    );
    for lib in own {
        let shown = lib.strip_prefix(unpacked).unwrap_or(&lib).to_path_buf();
        candidates.push((lib, shown, "the FMU's resources"));
    }
    match python3_libraries() {
        Ok(libs) => candidates.extend(
            libs.into_iter()
                .map(|p| (p.clone(), p, "python3's sysconfig")),
        ),
        Err(why) => tried.push(why),
    }
    for (lib, shown, from) in candidates {
        use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
        // SAFETY: libpython's initialisers only set up the interpreter's
        // globals; it is loaded as the FMU's own dependency would be.
        match unsafe { Library::open(Some(&lib), RTLD_NOW | RTLD_GLOBAL) } {
            Ok(l) => {
                // Kept for the life of the process: the FMU's code calls into it until exit.
                std::mem::forget(l);
                note(format!(
                    "FMU {}: loaded Python's library {} (from {from}) for its code",
                    fmu.display(),
                    shown.display()
                ));
                *loaded = Some(lib);
                return Ok(());
            }
            Err(e) => tried.push(format!("{} ({from}): {e}", shown.display())),
        }
    }
    let tried = if tried.is_empty() {
        "nothing to try".to_string()
    } else {
        tried.join("; ")
    };
    Err(FmuError::new(
        fmu,
        format!(
            "its code needs Python's shared library (libpython: it leaves Python's C API \
             undefined, as a pythonfmu FMU does), and none could be loaded; tried: {tried}. \
             Put python3 with a shared libpython on the path"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_library_without_python_symbols_needs_no_python() {
        // This test binary itself: an ELF that leaves no Py* symbol undefined.
        let me = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        assert!(!leaves_python_undefined(&me));
        assert!(!leaves_python_undefined(b"not an ELF file"));
        let dir = std::env::temp_dir().join(format!("skyloop-host-{}", std::process::id()));
        assert!(!needs_python(&dir));
    }

    #[test]
    fn shared_library_names_are_told_from_others() {
        assert!(is_shared_library("libpython3.11.so"));
        assert!(is_shared_library("libpython3.11.so.1.0"));
        assert!(!is_shared_library("libpython3.11.a"));
    }
}
