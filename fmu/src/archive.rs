//! An FMU's zip archive unpacked within a budget: a bounded number of
//! members and of bytes, every member a plain file or folder inside the
//! unpacking folder, and `modelDescription.xml` read bounded.
//!
//! A member's declared size can lie, so the bytes are counted as they are
//! inflated; a link is refused (it could point out of the FMU, at `/dev/zero`
//! or at a file of the host), and the FMU's path must be a regular file, so a
//! FIFO or device is refused before it is opened and nothing blocks.

use std::io::Read;
use std::path::Path;

use crate::FmuError;

/// The most bytes an FMU may unpack to (256 MiB). The FMUs skyloop runs (a
/// car, an ECU, the reference FMUs) unpack to under 10 MB with binaries for
/// every platform; this leaves room for a model with large tables or
/// resources, and stops a zip bomb (10 MB of zip holding 10 GB of zeros)
/// long before it fills a disk or a `/tmp` kept in memory.
pub const MAX_UNPACKED_BYTES: u64 = 256 << 20;

/// The most members an FMU may have (4096). A reference FMU has under 100
/// (description, binaries per platform, sources, documentation); this
/// leaves room for generated sources and stops an archive of millions of
/// empty members, each of which costs a file and an inode.
pub const MAX_MEMBERS: usize = 4096;

/// The largest `modelDescription.xml` read (16 MiB). A description is about
/// 300 bytes per variable, so this holds some 50 000 variables, far more than
/// a vehicle or ECU model has; it is parsed a few times over, so the text must
/// stay small beside the memory a run may use.
pub const MAX_DESCRIPTION_BYTES: u64 = 16 << 20;

/// The description's member name, fixed by the FMI standard.
const DESCRIPTION: &str = "modelDescription.xml";

/// The archive at `path` unpacked into a new temporary folder (removed when
/// dropped), and the text of its `modelDescription.xml`.
pub fn unpack(path: &Path) -> Result<(tempfile::TempDir, String), FmuError> {
    let fail = |what: String| FmuError::new(path, what);
    let meta = std::fs::metadata(path).map_err(|e| fail(format!("cannot open: {e}")))?;
    if !meta.is_file() {
        return Err(fail(format!(
            "is not a regular file ({}); an FMU is a zip archive",
            kind_of(&meta)
        )));
    }
    if meta.len() > MAX_UNPACKED_BYTES {
        return Err(fail(format!(
            "is {} bytes, more than the {MAX_UNPACKED_BYTES} an FMU may unpack to",
            meta.len()
        )));
    }
    let file = std::fs::File::open(path).map_err(|e| fail(format!("cannot open: {e}")))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| fail(format!("not a zip archive: {e}")))?;
    if zip.len() > MAX_MEMBERS {
        return Err(fail(format!(
            "has {} members, more than the {MAX_MEMBERS} an FMU may have",
            zip.len()
        )));
    }
    let dir = tempfile::Builder::new()
        .prefix("skyloop-fmu-")
        .tempdir()
        .map_err(|e| fail(format!("cannot make a folder to unpack it: {e}")))?;
    let mut left = MAX_UNPACKED_BYTES;
    let mut xml = None;
    for i in 0..zip.len() {
        let mut member = zip
            .by_index(i)
            .map_err(|e| fail(format!("member {i}: {e}")))?;
        let name = member.name().to_string();
        let bad = |what: String| fail(format!("member `{}`: {what}", name.escape_debug()));
        let Some(relative) = member.enclosed_name() else {
            return Err(bad("its path leaves the archive".into()));
        };
        if member.is_symlink() {
            return Err(bad(
                "is a symbolic link; an FMU's members must be files".into()
            ));
        }
        let out = dir.path().join(&relative);
        if member.is_dir() {
            std::fs::create_dir_all(&out).map_err(|e| bad(format!("cannot unpack: {e}")))?;
            continue;
        }
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent).map_err(|e| bad(format!("cannot unpack: {e}")))?;
        }
        let is_description = relative == Path::new(DESCRIPTION);
        let limit = if is_description {
            left.min(MAX_DESCRIPTION_BYTES)
        } else {
            left
        };
        // create_new: a second member of the same name (or one under a
        // link's name) is refused, never written through.
        let mut target = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&out)
            .map_err(|e| bad(format!("cannot unpack: {e}")))?;
        let mut bytes = Vec::new();
        let mut counted = (&mut member).take(limit + 1);
        let copied = if is_description {
            counted
                .read_to_end(&mut bytes)
                .map(|n| n as u64)
                .and_then(|n| std::io::Write::write_all(&mut target, &bytes).map(|_| n))
        } else {
            std::io::copy(&mut counted, &mut target)
        }
        .map_err(|e| bad(format!("cannot unpack: {e}")))?;
        if copied > limit {
            return Err(bad(if is_description && limit == MAX_DESCRIPTION_BYTES {
                format!(
                    "is more than the {MAX_DESCRIPTION_BYTES} bytes a model description may have"
                )
            } else {
                format!(
                    "unpacks past the {MAX_UNPACKED_BYTES} bytes an FMU may unpack to (a zip bomb?)"
                )
            }));
        }
        left -= copied;
        if let Some(mode) = member.unix_mode() {
            // Read and execute bits only: no set-user-id from an archive.
            use std::os::unix::fs::PermissionsExt;
            let keep = (mode & 0o755) | 0o600;
            let _ = target.set_permissions(std::fs::Permissions::from_mode(keep));
        }
        if is_description {
            let text = String::from_utf8(bytes).map_err(|e| {
                bad(format!(
                    "is not UTF-8 text (byte {})",
                    e.utf8_error().valid_up_to()
                ))
            })?;
            xml = Some(text);
        }
    }
    let xml = xml.ok_or_else(|| fail(format!("has no {DESCRIPTION}")))?;
    Ok((dir, xml))
}

fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    match () {
        _ if t.is_dir() => "a folder",
        _ if t.is_fifo() => "a FIFO",
        _ if t.is_char_device() || t.is_block_device() => "a device",
        _ if t.is_socket() => "a socket",
        _ => "not a file",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use zip::write::SimpleFileOptions;

    const XML: &[u8] = br#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="x"><CoSimulation modelIdentifier="m"/><ModelVariables/><ModelStructure/></fmiModelDescription>"#;

    fn zip_at(path: &Path, build: impl FnOnce(&mut zip::ZipWriter<std::fs::File>)) {
        let mut zip = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
        build(&mut zip);
        zip.finish().unwrap();
    }

    fn deflated() -> SimpleFileOptions {
        SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .large_file(true)
    }

    #[test]
    fn a_plain_fmu_unpacks_with_its_description() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ok.fmu");
        zip_at(&path, |z| {
            z.start_file(DESCRIPTION, deflated()).unwrap();
            z.write_all(XML).unwrap();
            z.add_directory("binaries/x86_64-linux/", deflated())
                .unwrap();
            z.start_file("binaries/x86_64-linux/m.so", deflated())
                .unwrap();
            z.write_all(b"\x7fELF").unwrap();
        });
        let (out, xml) = unpack(&path).unwrap();
        assert_eq!(xml.as_bytes(), XML);
        assert_eq!(
            std::fs::read(out.path().join("binaries/x86_64-linux/m.so")).unwrap(),
            b"\x7fELF"
        );
    }

    #[test]
    fn a_bomb_of_zeros_stops_at_the_budget() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bomb.fmu");
        let zeros = vec![0u8; 1 << 20];
        zip_at(&path, |z| {
            z.start_file(DESCRIPTION, deflated()).unwrap();
            z.write_all(XML).unwrap();
            z.start_file("resources/zeros.bin", deflated()).unwrap();
            // One MiB past the budget.
            for _ in 0..(MAX_UNPACKED_BYTES >> 20) + 1 {
                z.write_all(&zeros).unwrap();
            }
        });
        // Deflate packs zeros about 1000 to 1: the archive is small.
        assert!(std::fs::metadata(&path).unwrap().len() < MAX_UNPACKED_BYTES / 100);
        let e = unpack(&path).unwrap_err().to_string();
        assert!(e.contains("bomb.fmu"), "{e}");
        assert!(e.contains("resources/zeros.bin"), "{e}");
        assert!(e.contains("unpacks past"), "{e}");
    }

    #[test]
    fn a_large_description_is_refused_before_it_is_parsed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("wordy.fmu");
        zip_at(&path, |z| {
            z.start_file(DESCRIPTION, deflated()).unwrap();
            z.write_all(XML).unwrap();
            let comment = vec![b' '; 1 << 20];
            for _ in 0..(MAX_DESCRIPTION_BYTES >> 20) {
                z.write_all(&comment).unwrap();
            }
        });
        let e = unpack(&path).unwrap_err().to_string();
        assert!(e.contains("wordy.fmu"), "{e}");
        assert!(e.contains("member `modelDescription.xml`"), "{e}");
        assert!(e.contains("model description may have"), "{e}");
    }

    #[test]
    fn too_many_members_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("many.fmu");
        zip_at(&path, |z| {
            z.start_file(DESCRIPTION, deflated()).unwrap();
            z.write_all(XML).unwrap();
            for i in 0..MAX_MEMBERS {
                z.start_file(format!("resources/{i}"), SimpleFileOptions::default())
                    .unwrap();
            }
        });
        let e = unpack(&path).unwrap_err().to_string();
        assert!(e.contains("many.fmu"), "{e}");
        assert!(e.contains("4097 members"), "{e}");
    }

    #[test]
    fn a_symlinked_member_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("linked.fmu");
        zip_at(&path, |z| {
            z.add_symlink(DESCRIPTION, "/etc/hostname", SimpleFileOptions::default())
                .unwrap();
        });
        let e = unpack(&path).unwrap_err().to_string();
        assert!(e.contains("linked.fmu"), "{e}");
        assert!(e.contains("member `modelDescription.xml`"), "{e}");
        assert!(e.contains("symbolic link"), "{e}");
    }

    #[test]
    fn a_member_leaving_the_archive_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("slip.fmu");
        zip_at(&path, |z| {
            z.start_file("../../evil", SimpleFileOptions::default())
                .unwrap();
            z.write_all(b"x").unwrap();
        });
        let e = unpack(&path).unwrap_err().to_string();
        assert!(e.contains("slip.fmu"), "{e}");
        assert!(e.contains("member `../../evil`"), "{e}");
    }

    #[test]
    fn a_fifo_or_folder_as_the_fmu_is_refused_without_opening_it() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe.fmu");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        // Opening a FIFO for reading with no writer blocks: refused before.
        let e = unpack(&fifo).unwrap_err().to_string();
        assert!(e.contains("pipe.fmu") && e.contains("a FIFO"), "{e}");
        let e = unpack(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a folder"), "{e}");
        let e = unpack(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.contains("a device"), "{e}");
    }
}
