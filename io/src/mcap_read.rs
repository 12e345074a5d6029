//! Reading a recording that may be damaged or hostile without aborting.
//!
//! The `mcap` crate's linear reader trusts the lengths a file states: a record
//! length of 2^64-1 or a chunk that claims exabytes uncompressed makes it
//! overflow or abort on allocation. So the record framing is walked first, and
//! only the prefix of whole, plausible records is handed to it: a damaged file
//! reads as a file cut at its first bad record, as a killed run's does. A panic
//! left inside the reader is caught and reported as that file's error.

use std::panic::{catch_unwind, AssertUnwindSafe};

/// The magic an MCAP file starts with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The largest recording skyloop reads whole (a day of a 1 kHz run is some GB).
pub const MAX_RECORDING_BYTES: u64 = 16 << 30;

/// The most one chunk may hold uncompressed: skyloop's are a few hundred kB.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

const OP_CHUNK: u8 = 0x06;
const OP_FOOTER: u8 = 0x02;

/// Whether `bytes` starts as an MCAP file.
pub fn is_mcap(bytes: &[u8]) -> bool {
    bytes.starts_with(MAGIC)
}

/// The whole recording at `path`, read bounded ([`MAX_RECORDING_BYTES`]);
/// or why not, naming the file: unreadable, too large, not a regular file,
/// or not an MCAP file at all.
pub fn read_recording(path: &std::path::Path) -> Result<Vec<u8>, String> {
    let bytes = skyloop_core::params::read_bounded_bytes(path, MAX_RECORDING_BYTES, "a recording")
        .map_err(|why| format!("{}: {why}", path.display()))?;
    if !is_mcap(&bytes) {
        return Err(format!(
            "{}: not an MCAP file (no MCAP magic at its start)",
            path.display()
        ));
    }
    Ok(bytes)
}

/// The length of the longest prefix of `bytes` made of the magic and whole,
/// plausible records (the footer and closing magic included when they are
/// there), and why it stops short of the end, if it does.
pub fn sound_prefix(bytes: &[u8]) -> (usize, Option<String>) {
    if !is_mcap(bytes) {
        return (0, Some("no MCAP magic at the start".into()));
    }
    let mut at = MAGIC.len();
    while at < bytes.len() {
        let rest = bytes.len() - at;
        if rest < 9 {
            return (at, Some(format!("a record header cut at byte {at}")));
        }
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
        if len > (rest - 9) as u64 {
            return (
                at,
                Some(format!(
                    "the record at byte {at} says {len} bytes, {} are left",
                    rest - 9
                )),
            );
        }
        let body = &bytes[at + 9..at + 9 + len as usize];
        if op == OP_CHUNK {
            if let Err(why) = check_chunk(body) {
                return (at, Some(format!("the chunk at byte {at}: {why}")));
            }
        }
        at += 9 + len as usize;
        if op == OP_FOOTER {
            // Only the closing magic may follow the footer.
            let tail = &bytes[at..];
            return if tail == MAGIC {
                (bytes.len(), None)
            } else {
                (
                    at - 9 - len as usize,
                    Some("the footer is not followed by the closing magic".into()),
                )
            };
        }
    }
    (at, None)
}

/// A chunk's own lengths: its compression name and records fit in it, it
/// claims no more than [`MAX_CHUNK_BYTES`] uncompressed, it decompresses to
/// that size with its CRC, and every record inside fits in it. (The `mcap`
/// reader allocates what an inner record's length says.)
fn check_chunk(body: &[u8]) -> Result<(), String> {
    let u64_at = |i: usize| {
        body.get(i..i + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    };
    let uncompressed = u64_at(16).ok_or("too short")?;
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(format!(
            "claims {uncompressed} bytes uncompressed, more than {MAX_CHUNK_BYTES}"
        ));
    }
    let name_len = body
        .get(28..32)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
        .ok_or("too short")?;
    let records_at = 32usize
        .checked_add(name_len)
        .ok_or("bad compression name")?;
    let records_len = u64_at(records_at).ok_or("compression name longer than the chunk")?;
    if records_len > (body.len() - records_at - 8) as u64 {
        return Err(format!(
            "its records say {records_len} bytes, the chunk holds fewer"
        ));
    }
    if name_len == 0 && records_len != uncompressed {
        return Err("uncompressed, yet its two sizes differ".into());
    }
    let records = &body[records_at + 8..records_at + 8 + records_len as usize];
    let plain = match &body[32..records_at] {
        b"" => std::borrow::Cow::Borrowed(records),
        b"zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, uncompressed as usize)
                .map_err(|e| format!("does not decompress: {e}"))?,
        ),
        other => {
            return Err(format!(
                "compression `{}` is not read here",
                String::from_utf8_lossy(other)
            ))
        }
    };
    if plain.len() as u64 != uncompressed {
        return Err(format!(
            "decompresses to {} bytes, not the {uncompressed} it claims",
            plain.len()
        ));
    }
    let crc = body
        .get(24..28)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
        .ok_or("too short")?;
    if crc != 0 && CRC32.checksum(&plain) != crc {
        return Err("its CRC does not match its records".into());
    }
    let mut at = 0;
    while at < plain.len() {
        let len = plain
            .get(at + 1..at + 9)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or("a record header cut inside")?;
        if len > (plain.len() - at - 9) as u64 {
            return Err(format!(
                "a record inside says {len} bytes, {} are left",
                plain.len() - at - 9
            ));
        }
        at += 9 + len as usize;
    }
    Ok(())
}

/// CRC-32 (ISO-HDLC), the checksum MCAP gives chunks.
const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Streams the messages of the sound prefix of `bytes` to `each`, and returns
/// how many it saw and why the file stopped short, if it did: the reader's own
/// error, the framing's, or a panic of the reader, caught.
pub fn for_each_message(
    bytes: &[u8],
    mut each: impl FnMut(&mcap::Message<'_>),
) -> Result<(u64, Option<String>), String> {
    let (sound, short) = sound_prefix(bytes);
    if sound == 0 {
        return Err(short.unwrap_or_else(|| "empty".into()));
    }
    let prefix = &bytes[..sound];
    let mut n = 0u64;
    let result = catch_unwind(AssertUnwindSafe(|| -> Option<String> {
        let stream = match mcap::MessageStream::new(prefix) {
            Ok(s) => s,
            Err(e) => return Some(e.to_string()),
        };
        for m in stream {
            match m {
                Ok(m) => {
                    each(&m);
                    n += 1;
                }
                Err(e) => return Some(e.to_string()),
            }
        }
        None
    }));
    match result {
        Ok(err) => Ok((n, short.or(err))),
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Ok((n, Some(format!("the mcap reader failed inside ({what})"))))
        }
    }
}

/// Whether the sound prefix of `bytes` has a channel on `topic`, messages or
/// none (its Channel record, where the recorder wrote it: in the first chunk).
pub fn has_topic(bytes: &[u8], topic: &str) -> bool {
    let (sound, _) = sound_prefix(bytes);
    if sound == 0 {
        return false;
    }
    let prefix = &bytes[..sound];
    catch_unwind(AssertUnwindSafe(|| {
        let Ok(records) = mcap::read::ChunkFlattener::new(prefix) else {
            return false;
        };
        for r in records {
            match r {
                Ok(mcap::records::Record::Channel(c)) if c.topic == topic => return true,
                Ok(_) => {}
                Err(_) => return false,
            }
        }
        false
    }))
    .unwrap_or(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_that_claims_more_than_the_file_ends_the_sound_prefix() {
        let mut f = MAGIC.to_vec();
        f.push(0x01); // a header record
        f.extend_from_slice(&u64::MAX.to_le_bytes());
        f.extend_from_slice(&[0; 20]);
        let (n, why) = sound_prefix(&f);
        assert_eq!(n, MAGIC.len());
        assert!(why.unwrap().contains("says 18446744073709551615 bytes"));
        assert!(for_each_message(b"not mcap", |_| {})
            .unwrap_err()
            .contains("no MCAP magic"));
        assert!(for_each_message(b"", |_| {}).is_err());
    }

    #[test]
    fn a_chunk_that_claims_exabytes_is_refused() {
        let mut body = vec![0u8; 40];
        body[16..24].copy_from_slice(&(1u64 << 62).to_le_bytes());
        assert!(check_chunk(&body).unwrap_err().contains("uncompressed"));
    }
}
