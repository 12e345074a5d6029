//! Writing one file that a command line named (`--out FILE` of `export-fmu`,
//! `a2l`, `candump`): whole or not at all, never through a link, never over
//! what is not a regular file.
//!
//! The bytes go to a temporary sibling made with `O_CREAT | O_EXCL` (a link
//! planted at its name is removed, never followed), then renamed over the
//! target: a link at the target is replaced, not written through, and a
//! reader never sees half a file. A device, FIFO, socket or folder at the
//! target is refused before anything is written.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A file being written to its target.
pub struct NewFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<std::fs::File>,
}

/// Why `target` cannot be written, if it cannot: it exists and is not a
/// regular file or a link (which is replaced).
pub fn refuse_target(target: &Path) -> Result<(), String> {
    use std::os::unix::fs::FileTypeExt;
    let Ok(meta) = std::fs::symlink_metadata(target) else {
        return Ok(());
    };
    let t = meta.file_type();
    if t.is_file() || t.is_symlink() {
        return Ok(());
    }
    let kind = match () {
        _ if t.is_dir() => "a folder",
        _ if t.is_fifo() => "a FIFO",
        _ if t.is_char_device() || t.is_block_device() => "a device",
        _ if t.is_socket() => "a socket",
        _ => "not a regular file",
    };
    Err(format!(
        "{}: is {kind}; give the path of a file to write",
        target.display()
    ))
}

impl NewFile {
    /// Starts writing `target`, refusing one that is not a regular file.
    pub fn create(target: &Path) -> Result<NewFile, String> {
        refuse_target(target)?;
        let name = target
            .file_name()
            .ok_or_else(|| format!("{}: names no file", target.display()))?
            .to_string_lossy()
            .into_owned();
        let tmp = target.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let open = || {
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
        };
        let file = match open() {
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                // Left by a killed writer of this pid, or planted: removed, never followed.
                std::fs::remove_file(&tmp).and_then(|_| open())
            }
            other => other,
        }
        .map_err(|e| format!("{}: cannot create: {e}", tmp.display()))?;
        Ok(NewFile {
            target: target.to_path_buf(),
            tmp,
            file: Some(file),
        })
    }

    /// The temporary file's path (for errors).
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The file to write into.
    pub fn file(&mut self) -> &mut std::fs::File {
        self.file.as_mut().expect("open until finished")
    }

    /// Renames the written file over the target.
    pub fn finish(mut self) -> Result<PathBuf, String> {
        let file = self.file.take().expect("open until finished");
        file.sync_all()
            .map_err(|e| format!("{}: cannot write: {e}", self.tmp.display()))?;
        drop(file);
        refuse_target(&self.target)?;
        std::fs::rename(&self.tmp, &self.target)
            .map_err(|e| format!("{}: cannot write: {e}", self.target.display()))?;
        Ok(self.target.clone())
    }
}

impl Drop for NewFile {
    fn drop(&mut self) {
        if self.file.is_some() || self.tmp.exists() {
            // Not finished: nothing is left behind.
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` as `target`, as [`NewFile`] does.
pub fn write_new(target: &Path, bytes: &[u8]) -> Result<PathBuf, String> {
    let mut f = NewFile::create(target)?;
    let tmp = f.path().display().to_string();
    f.file()
        .write_all(bytes)
        .map_err(|e| format!("{tmp}: cannot write: {e}"))?;
    f.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("skyloop-newfile-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn links_are_replaced_not_followed_and_devices_refused() {
        let d = scratch("links");
        let victim = d.join("victim");
        std::fs::write(&victim, "mine").unwrap();
        // A link at the target, and one at the temporary name.
        let out = d.join("out.fmu");
        std::os::unix::fs::symlink(&victim, &out).unwrap();
        std::os::unix::fs::symlink(
            &victim,
            d.join(format!(".out.fmu.{}.tmp", std::process::id())),
        )
        .unwrap();
        write_new(&out, b"zip").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "mine");
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "zip");
        assert!(!std::fs::symlink_metadata(&out)
            .unwrap()
            .file_type()
            .is_symlink());
        for bad in ["/dev/null", "/dev/full"] {
            let e = write_new(Path::new(bad), b"x").unwrap_err();
            assert!(e.contains("is a device"), "{e}");
        }
        let e = write_new(&d, b"x").unwrap_err();
        assert!(e.contains("is a folder"), "{e}");
        // Nothing left but the victim and the output.
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2);
        let _ = std::fs::remove_dir_all(&d);
    }
}
