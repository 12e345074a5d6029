//! Writing under an output root (`--out`, `--report`, `--save-baseline`): every
//! path is a relative one of plain components, joined and checked to lie under
//! the root; a symbolic link found in its place is replaced, never followed,
//! so a planted link cannot send a write or a removal outside the root.

use std::path::{Component, Path, PathBuf};

use serde::Serialize;

use skyloop_runtime::error::{Result, RunError};

/// A folder that output goes under.
#[derive(Debug, Clone)]
pub struct OutRoot {
    root: PathBuf,
}

/// `rel` has only plain components (no root, no `..`, no `.`).
fn plain(rel: &Path) -> bool {
    rel.components().all(|c| matches!(c, Component::Normal(_))) && rel.components().next().is_some()
}

fn not_under(root: &Path, rel: &Path) -> RunError {
    RunError::Io {
        path: root.join(rel),
        what: "write",
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path is not a plain relative one under its output folder",
        ),
    }
}

/// Makes `path` a real folder: a link or file in its place is removed first.
/// Cases running in parallel make their suite's folder at once: one that
/// another made meanwhile is as good.
fn real_dir(path: &Path) -> Result<()> {
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if m.is_dir() {
            return Ok(());
        }
        std::fs::remove_file(path).map_err(RunError::io(path, "replace"))?;
    }
    match std::fs::create_dir(path) {
        Err(e)
            if e.kind() == std::io::ErrorKind::AlreadyExists
                && std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir()) =>
        {
            Ok(())
        }
        other => other.map_err(RunError::io(path, "create")),
    }
}

impl OutRoot {
    /// The root, created if missing. The root itself is the user's: a link
    /// given as the root is followed, as any path on the command line is.
    pub fn new(root: &Path) -> Result<OutRoot> {
        if let Some(m) = std::fs::metadata(root).ok().filter(|m| !m.is_dir()) {
            use std::os::unix::fs::FileTypeExt;
            let t = m.file_type();
            let kind = match () {
                _ if t.is_char_device() || t.is_block_device() => "a device",
                _ if t.is_fifo() => "a FIFO",
                _ if t.is_socket() => "a socket",
                _ => "a file",
            };
            return Err(RunError::Write(format!(
                "{}: is {kind}, not a folder; give a folder to write into",
                root.display()
            )));
        }
        std::fs::create_dir_all(root).map_err(RunError::io(root, "create"))?;
        Ok(OutRoot {
            root: root.to_path_buf(),
        })
    }

    /// The root's path.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The folder `rel` under the root, each component made a real folder.
    pub fn dir(&self, rel: &Path) -> Result<PathBuf> {
        if !plain(rel) {
            return Err(not_under(&self.root, rel));
        }
        let mut at = self.root.clone();
        for c in rel.components() {
            at.push(c);
            real_dir(&at)?;
        }
        Ok(at)
    }

    /// An empty folder `rel`: whatever was there is removed (a link itself,
    /// never what it points to).
    pub fn fresh_dir(&self, rel: &Path) -> Result<PathBuf> {
        let parent = rel.parent().filter(|p| !p.as_os_str().is_empty());
        let base = match parent {
            Some(p) => self.dir(p)?,
            None if plain(rel) => self.root.clone(),
            None => return Err(not_under(&self.root, rel)),
        };
        let path = base.join(rel.file_name().ok_or_else(|| not_under(&self.root, rel))?);
        match std::fs::symlink_metadata(&path) {
            Ok(m) if m.is_dir() => {
                std::fs::remove_dir_all(&path).map_err(RunError::io(&path, "empty"))?
            }
            Ok(_) => std::fs::remove_file(&path).map_err(RunError::io(&path, "replace"))?,
            Err(_) => {}
        }
        std::fs::create_dir(&path).map_err(RunError::io(&path, "create"))?;
        Ok(path)
    }

    /// The path of file `rel`, its folders made real and any link at its own
    /// place removed, for a writer that opens the path itself (the plots).
    pub fn file(&self, rel: &Path) -> Result<PathBuf> {
        if !plain(rel) {
            return Err(not_under(&self.root, rel));
        }
        let dir = match rel.parent().filter(|p| !p.as_os_str().is_empty()) {
            Some(p) => self.dir(p)?,
            None => self.root.clone(),
        };
        let path = dir.join(rel.file_name().ok_or_else(|| not_under(&self.root, rel))?);
        if std::fs::symlink_metadata(&path).is_ok_and(|m| !m.is_dir()) {
            std::fs::remove_file(&path).map_err(RunError::io(&path, "replace"))?;
        }
        Ok(path)
    }

    /// Writes `bytes` as file `rel`, through a temporary file renamed over it,
    /// so a link in its place is replaced and a reader never sees half a file.
    pub fn write(&self, rel: &Path, bytes: &[u8]) -> Result<PathBuf> {
        let path = self.file(rel)?;
        write_replacing(&path, bytes)?;
        Ok(path)
    }

    /// Writes `value` as pretty JSON, as [`OutRoot::write`].
    pub fn write_json(&self, rel: &Path, value: &impl Serialize) -> Result<PathBuf> {
        let path = self.root.join(rel);
        let text = serde_json::to_string_pretty(value)
            .map_err(|source| RunError::Json { path, source })?;
        self.write(rel, (text + "\n").as_bytes())
    }
}

/// Writes `bytes` to `path` as [`skyloop_core::files::write_new`] does:
/// through a temporary sibling made afresh and renamed over it, so a link at
/// `path` is replaced, a reader never sees half a file, and a device, FIFO or
/// folder at `path` is refused.
pub fn write_replacing(path: &Path, bytes: &[u8]) -> Result<()> {
    skyloop_core::files::write_new(path, bytes)
        .map(|_| ())
        .map_err(RunError::Write)
}

/// Writes `value` as pretty JSON to `path` (its folder created), through a
/// temporary file renamed over it.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(RunError::io(dir, "create"))?;
    }
    let text = serde_json::to_string_pretty(value).map_err(|source| RunError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_replacing(path, (text + "\n").as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("skyloop-files-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn links_planted_under_the_root_are_replaced_not_followed() {
        let d = scratch("links");
        let (root, victim) = (d.join("out"), d.join("victim"));
        std::fs::create_dir_all(&root).unwrap();
        std::fs::create_dir_all(&victim).unwrap();
        std::fs::write(victim.join("keep"), "mine").unwrap();
        std::os::unix::fs::symlink(&victim, root.join("suite")).unwrap();
        std::os::unix::fs::symlink(victim.join("keep"), root.join("index.html")).unwrap();
        let out = OutRoot::new(&root).unwrap();
        out.write(Path::new("index.html"), b"report").unwrap();
        let case = out.fresh_dir(Path::new("suite/case")).unwrap();
        std::fs::write(case.join("x"), "run").unwrap();
        assert_eq!(
            std::fs::read_to_string(victim.join("keep")).unwrap(),
            "mine"
        );
        assert_eq!(std::fs::read_dir(&victim).unwrap().count(), 1);
        assert!(!std::fs::symlink_metadata(root.join("suite"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(
            std::fs::read_to_string(root.join("index.html")).unwrap(),
            "report"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn cases_making_their_suite_folder_at_once_all_get_it() {
        let d = scratch("race");
        let out = OutRoot::new(&d).unwrap();
        for round in 0..20 {
            let suite = format!("s{round}");
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..8)
                    .map(|k| {
                        let (out, suite) = (&out, &suite);
                        s.spawn(move || out.fresh_dir(&Path::new(suite).join(format!("c{k}"))))
                    })
                    .collect();
                for h in handles {
                    h.join().unwrap().unwrap();
                }
            });
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_device_or_folder_in_a_files_place_is_refused_naming_it() {
        let d = scratch("device");
        let e = write_replacing(Path::new("/dev/null"), b"x")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/dev/null") && e.contains("a device"), "{e}");
        let e = write_json(&d, &1).unwrap_err().to_string();
        assert!(e.contains("a folder"), "{e}");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            0,
            "nothing left behind"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_root_that_is_a_device_or_file_is_refused_naming_it() {
        let e = OutRoot::new(Path::new("/dev/full"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "/dev/full: is a device, not a folder; give a folder to write into"
        );
        let d = scratch("root-file");
        std::fs::write(d.join("f"), "x").unwrap();
        let e = OutRoot::new(&d.join("f")).unwrap_err().to_string();
        assert!(e.contains("is a file, not a folder"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn paths_that_leave_the_root_are_refused() {
        let d = scratch("leave");
        let out = OutRoot::new(&d).unwrap();
        for bad in ["../x", "/tmp/x", "a/../../x", "", "."] {
            assert!(out.write(Path::new(bad), b"x").is_err(), "{bad}");
            assert!(out.fresh_dir(Path::new(bad)).is_err(), "{bad}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}
