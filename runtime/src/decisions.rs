//! What timing decided in a run, kept so that the run can be replayed offline
//! bit for bit ([`crate::replay`]).
//!
//! Each node writes one fixed-size record per step into a memory-mapped file
//! in the run folder: the plant one per cycle (`plant.decisions`), the
//! controller one per frame it processed (`controller.decisions`). A write is
//! a copy into mapped memory: no system call, no allocation, no lock in the
//! loop. The record count in the header is written after each record, so a
//! node killed mid-run (SIGKILL) still leaves every record it wrote in the
//! page cache, and a reader sees a whole prefix.
//!
//! The files are kept whatever `record.mode` says: 40 bytes a cycle.
//!
//! Layout (little-endian): a 32-byte header, `magic` (8 bytes), `kind`
//! (u32), `record_bytes` (u32), `capacity` (u64), `count` (u64), then
//! `capacity` records of `record_bytes`, the first `count` of them written.

use std::fs::OpenOptions;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use memmap2::MmapMut;

use crate::error::{Result, RunError};

/// How many records a node wrote to its decision file, and how many did not fit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DecisionCount {
    /// Records written.
    pub written: u64,
    /// Records that did not fit: a run with any cannot be replayed.
    pub overflow: u64,
}

/// The plant's decisions in a run folder.
pub const PLANT_FILE: &str = "plant.decisions";
/// The controller's decisions in a run folder.
pub const CONTROLLER_FILE: &str = "controller.decisions";

const MAGIC: [u8; 8] = *b"SKYDEC02";
const HEADER_BYTES: usize = 32;
const COUNT_AT: usize = 24;

/// "None" in a `u64` field of a record.
pub const NONE: u64 = u64::MAX;

/// A fixed-size record of a decision file.
pub trait Record: Sized + Copy {
    /// Tells the two files apart.
    const KIND: u32;
    /// Bytes a record takes.
    const BYTES: usize;
    /// Writes the record into `out` (`BYTES` long).
    fn put(&self, out: &mut [u8]);
    /// Reads a record from `b` (`BYTES` long).
    fn get(b: &[u8]) -> Self;
}

/// The plant's record of cycle k.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantDecision {
    /// The last command latched before step k chose what acts: who sent it
    /// ([`command_tag`]), or [`NONE`] when no new command was latched.
    pub taken_tag: u64,
    /// The frame that command answers ([`NONE`] with no command).
    pub taken_answers: u64,
    /// [`hash_f64`] of the currents applied in step k.
    pub applied_hash: u64,
    /// [`hash_f64`] of the plant's state after step k.
    pub state_hash: u64,
    /// What the cycle found: [`PlantDecision::BAD_FRAMES`] and the others.
    pub flags: u32,
    /// Wall-clock periods skipped after this cycle (`overrun = "skip"`).
    pub skipped_periods: u32,
}

impl PlantDecision {
    /// The link refused command frames since the last choice.
    pub const BAD_FRAMES: u32 = 1;
    /// The frame due an answer was not answered in time.
    pub const DEADLINE_MISS: u32 = 2;
    /// The plant's fail-safe held the passive current.
    pub const PLANT_FAILSAFE: u32 = 4;
    /// The cycle's work ran past the next wake-up.
    pub const OVERRUN: u32 = 8;
    /// The state went non-finite: the run stopped here.
    pub const NON_FINITE: u32 = 16;

    /// A record with nothing taken yet.
    pub fn empty() -> Self {
        PlantDecision {
            taken_tag: NONE,
            taken_answers: NONE,
            ..Default::default()
        }
    }

    /// Whether flag `f` is set.
    pub fn has(&self, f: u32) -> bool {
        self.flags & f != 0
    }
}

impl Record for PlantDecision {
    const KIND: u32 = 1;
    const BYTES: usize = 40;
    fn put(&self, o: &mut [u8]) {
        o[0..8].copy_from_slice(&self.taken_tag.to_le_bytes());
        o[8..16].copy_from_slice(&self.taken_answers.to_le_bytes());
        o[16..24].copy_from_slice(&self.applied_hash.to_le_bytes());
        o[24..32].copy_from_slice(&self.state_hash.to_le_bytes());
        o[32..36].copy_from_slice(&self.flags.to_le_bytes());
        o[36..40].copy_from_slice(&self.skipped_periods.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        PlantDecision {
            taken_tag: u64_at(b, 0),
            taken_answers: u64_at(b, 8),
            applied_hash: u64_at(b, 16),
            state_hash: u64_at(b, 24),
            flags: u32_at(b, 32),
            skipped_periods: u32_at(b, 36),
        }
    }
}

/// The name of the taken-command file in a run folder (`law = "external"`).
pub const TAKEN_FILE: &str = "taken.decisions";

/// A command of an ECU on the bus that the plant took up: what replay applies
/// again, since the ECU itself cannot be replayed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TakenCommand {
    /// Its [`command_tag`], as the plant's decision names it.
    pub tag: u64,
    /// The cycle of the frame it answers.
    pub answers: u64,
    /// Its currents (A), fl, fr, rl, rr.
    pub current_a: [f64; 4],
    /// The ECU's fail-safe code.
    pub failsafe: u8,
}

impl Record for TakenCommand {
    const KIND: u32 = 3;
    const BYTES: usize = 56;
    fn put(&self, o: &mut [u8]) {
        o[0..8].copy_from_slice(&self.tag.to_le_bytes());
        o[8..16].copy_from_slice(&self.answers.to_le_bytes());
        for (k, c) in self.current_a.iter().enumerate() {
            o[16 + 8 * k..24 + 8 * k].copy_from_slice(&c.to_bits().to_le_bytes());
        }
        o[48] = self.failsafe;
        o[49..56].fill(0);
    }
    fn get(b: &[u8]) -> Self {
        TakenCommand {
            tag: u64_at(b, 0),
            answers: u64_at(b, 8),
            current_a: std::array::from_fn(|k| f64::from_bits(u64_at(b, 16 + 8 * k))),
            failsafe: b[48],
        }
    }
}

/// The controller's record of one activation that processed a frame.
/// Skipped periods show as gaps in `task_cycle`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ControllerDecision {
    /// The controller's period index (skipped periods counted).
    pub task_cycle: u64,
    /// The frame it processed, as the link names it (on classic CAN, modulo 65536).
    pub frame_cycle: u64,
    /// [`hash_f64`] of the input it processed (values, validity, counter, flags).
    pub input_hash: u64,
    /// [`hash_f64`] of the currents it commanded.
    pub command_hash: u64,
    /// On CAN, how many whole frames the link had assembled by then: which
    /// one it processed, where a garbled frame keeps the last one's cycle.
    pub arrival: u32,
    /// The frame was new (not processed before).
    pub fresh: bool,
    /// The link passed the frame's checks.
    pub link_ok: bool,
    /// It took a frame that was not due, having waited for the due one until its margin.
    pub made_do: bool,
    /// The command message's 4-bit E2E counter, on CAN.
    pub wire_counter: u8,
    /// When the activation was due on the monotonic clock (ns): its planned
    /// wake-up, or the frame's publication for a frame-triggered one.
    pub planned_ns: u64,
    /// When it woke (ns).
    pub woke_ns: u64,
    /// When it had its frame, or gave up waiting for it (ns).
    pub frame_ns: u64,
    /// When its command went out (ns); [`NONE`] before that.
    pub sent_ns: u64,
}

impl Record for ControllerDecision {
    const KIND: u32 = 2;
    const BYTES: usize = 72;
    fn put(&self, o: &mut [u8]) {
        o[0..8].copy_from_slice(&self.task_cycle.to_le_bytes());
        o[8..16].copy_from_slice(&self.frame_cycle.to_le_bytes());
        o[16..24].copy_from_slice(&self.input_hash.to_le_bytes());
        o[24..32].copy_from_slice(&self.command_hash.to_le_bytes());
        o[32..36].copy_from_slice(&self.arrival.to_le_bytes());
        o[36] = self.fresh as u8;
        o[37] = self.link_ok as u8;
        o[38] = self.made_do as u8;
        o[39] = self.wire_counter;
        o[40..48].copy_from_slice(&self.planned_ns.to_le_bytes());
        o[48..56].copy_from_slice(&self.woke_ns.to_le_bytes());
        o[56..64].copy_from_slice(&self.frame_ns.to_le_bytes());
        o[64..72].copy_from_slice(&self.sent_ns.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        ControllerDecision {
            task_cycle: u64_at(b, 0),
            frame_cycle: u64_at(b, 8),
            input_hash: u64_at(b, 16),
            command_hash: u64_at(b, 24),
            arrival: u32_at(b, 32),
            fresh: b[36] != 0,
            link_ok: b[37] != 0,
            made_do: b[38] != 0,
            wire_counter: b[39],
            planned_ns: u64_at(b, 40),
            woke_ns: u64_at(b, 48),
            frame_ns: u64_at(b, 56),
            sent_ns: u64_at(b, 64),
        }
    }
}

/// The controller's inputs in a run folder, over CAN (`controller.inputs`).
pub const INPUTS_FILE: &str = "controller.inputs";

/// What one controller activation took as input, as it took it: one record
/// per [`ControllerDecision`], in the same order, kept on CAN only.
///
/// Replay rebuilds each input from the plant's frames through the wire model,
/// which holds while every sensor message reached the controller. When its
/// socket lost messages (a receive queue that overflowed while the process
/// was stalled) the frame it assembled is one the model cannot know; replay
/// then feeds this record to the replayed controller, and still checks the
/// command it computes from it ([`crate::replay`]). Over shared memory the
/// frame the decision names is always the one taken, so no record is kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputRecord {
    /// The activation's period index, as its decision says.
    pub task_cycle: u64,
    /// The input it processed.
    pub input: skyloop_controller::failsafe::ControllerInput,
    /// Sensor-socket messages the kernel had dropped by then (SO_RXQ_OVFL,
    /// cumulative; 0 where the kernel does not say).
    pub dropped: u64,
}

// The layout of `InputRecord::put`: cycle, time, the channels, then 16 bytes.
const _: () = assert!(InputRecord::BYTES == 32 + 8 * skyloop_core::channel::CHANNELS);

impl Record for InputRecord {
    const KIND: u32 = 5;
    const BYTES: usize = 144;
    fn put(&self, o: &mut [u8]) {
        use skyloop_core::channel::CHANNELS;
        let i = &self.input;
        o[0..8].copy_from_slice(&self.task_cycle.to_le_bytes());
        o[8..16].copy_from_slice(&i.frame.time_s.to_bits().to_le_bytes());
        for (k, v) in i.frame.values.iter().enumerate() {
            o[16 + 8 * k..24 + 8 * k].copy_from_slice(&v.to_bits().to_le_bytes());
        }
        let at = 16 + 8 * CHANNELS;
        o[at..at + 4].copy_from_slice(&i.frame.valid.to_le_bytes());
        o[at + 4] = i.alive_counter;
        o[at + 5] = i.fresh as u8;
        o[at + 6] = i.link_ok as u8;
        o[at + 7] = 0;
        o[at + 8..at + 16].copy_from_slice(&self.dropped.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        use skyloop_core::channel::CHANNELS;
        let at = 16 + 8 * CHANNELS;
        InputRecord {
            task_cycle: u64_at(b, 0),
            input: skyloop_controller::failsafe::ControllerInput {
                frame: skyloop_core::channel::SensorFrame {
                    time_s: f64::from_bits(u64_at(b, 8)),
                    values: std::array::from_fn(|k| f64::from_bits(u64_at(b, 16 + 8 * k))),
                    valid: u32_at(b, at),
                },
                alive_counter: b[at + 4],
                fresh: b[at + 5] != 0,
                link_ok: b[at + 6] != 0,
            },
            dropped: u64_at(b, at + 8),
        }
    }
}

/// The plant's timing file in a run folder (`plant.timing`): one
/// [`PlantTiming`] a cycle, what [`crate::misses`] gives each deadline miss
/// its cause from.
pub const TIMING_FILE: &str = "plant.timing";

/// When the parts of plant cycle k happened, on the monotonic clock.
/// Offsets are from `planned_ns`, in ns, saturated to an `i32` (±2.1 s).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantTiming {
    /// The cycle's planned start (ns; the wake-up itself in lockstep).
    pub planned_ns: u64,
    /// It woke.
    pub woke: i32,
    /// Its frame was ready to publish: the step done (an injected delay included).
    pub ready: i32,
    /// Its frame was published.
    pub published: i32,
    /// Commands taken up in the cycle (at most [`PlantTiming::TAKE_UPS`] kept).
    pub take_ups: u8,
    /// The first two of them.
    pub taken: [TimedTakeUp; 2],
}

/// One command taken up, timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimedTakeUp {
    /// The frame it answers.
    pub answers: u64,
    /// It was taken up.
    pub taken: i32,
    /// The plant's look at the link before the one that found it: the
    /// command was not there yet, or still on its way.
    pub looked: i32,
    /// The controller sent it, as its message says ([`PlantTiming::UNKNOWN`] on CAN).
    pub sent: i32,
}

impl PlantTiming {
    /// Take-ups a record keeps.
    pub const TAKE_UPS: usize = 2;
    /// An offset that is not known.
    pub const UNKNOWN: i32 = i32::MIN;

    /// The offset of `t_ns` from the planned start, saturated; [`Self::UNKNOWN`] for 0.
    #[inline]
    pub fn offset(&self, t_ns: u64) -> i32 {
        if t_ns == 0 {
            return Self::UNKNOWN;
        }
        (t_ns as i64 - self.planned_ns as i64).clamp(i32::MIN as i64 + 1, i32::MAX as i64) as i32
    }

    /// Notes a take-up; past [`Self::TAKE_UPS`] it is only counted.
    #[inline]
    pub fn take_up(&mut self, answers: u64, taken_ns: u64, looked_ns: u64, sent_ns: u64) {
        let n = self.take_ups as usize;
        if n < Self::TAKE_UPS {
            self.taken[n] = TimedTakeUp {
                answers,
                taken: self.offset(taken_ns),
                looked: self.offset(looked_ns),
                sent: self.offset(sent_ns),
            };
        }
        self.take_ups = self.take_ups.saturating_add(1);
    }
}

impl Record for PlantTiming {
    const KIND: u32 = 4;
    const BYTES: usize = 72;
    fn put(&self, o: &mut [u8]) {
        o[0..8].copy_from_slice(&self.planned_ns.to_le_bytes());
        o[8..12].copy_from_slice(&self.woke.to_le_bytes());
        o[12..16].copy_from_slice(&self.ready.to_le_bytes());
        o[16..20].copy_from_slice(&self.published.to_le_bytes());
        o[20] = self.take_ups;
        o[21..24].fill(0);
        for (i, t) in self.taken.iter().enumerate() {
            let at = 24 + 24 * i;
            o[at..at + 8].copy_from_slice(&t.answers.to_le_bytes());
            o[at + 8..at + 12].copy_from_slice(&t.taken.to_le_bytes());
            o[at + 12..at + 16].copy_from_slice(&t.looked.to_le_bytes());
            o[at + 16..at + 20].copy_from_slice(&t.sent.to_le_bytes());
            o[at + 20..at + 24].fill(0);
        }
    }
    fn get(b: &[u8]) -> Self {
        let i32_at = |at: usize| u32_at(b, at) as i32;
        PlantTiming {
            planned_ns: u64_at(b, 0),
            woke: i32_at(8),
            ready: i32_at(12),
            published: i32_at(16),
            take_ups: b[20],
            taken: std::array::from_fn(|i| {
                let at = 24 + 24 * i;
                TimedTakeUp {
                    answers: u64_at(b, at),
                    taken: i32_at(at + 8),
                    looked: i32_at(at + 12),
                    sent: i32_at(at + 16),
                }
            }),
        }
    }
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// Who sent a command, as the plant sees it: the controller's task cycle over
/// shared memory; over CAN (high bit set) the message's 4-bit E2E counter in
/// bits 0 to 3 and which command message the plant received it as
/// ([`CommandMsg::wire_index`](skyloop_io::messages::CommandMsg), 0 in
/// recordings from before it was kept) in bits 4 to 35.
#[inline]
pub fn command_tag(c: &skyloop_io::messages::CommandMsg) -> u64 {
    if c.task_cycle == skyloop_io::messages::CommandMsg::NO_TASK_CYCLE {
        CAN_TAG | (c.wire_index as u64) << 4 | (c.wire_counter & 0x0F) as u64
    } else {
        c.task_cycle
    }
}

/// The parts of a CAN [`command_tag`]: (E2E counter, wire index).
#[inline]
pub fn can_tag_parts(tag: u64) -> (u8, u32) {
    ((tag & 0x0F) as u8, (tag >> 4) as u32)
}

/// Marks a [`command_tag`] made from a CAN counter.
pub const CAN_TAG: u64 = 1 << 63;

// Slice-by-16: a plant cycle hashes its state in well under a microsecond.
const HASH: crc::Crc<u64, crc::Table<16>> = crc::Crc::<u64, crc::Table<16>>::new(&crc::CRC_64_XZ);

/// A 64-bit digest (CRC-64/XZ) of the bits of `values`: equal digests, equal
/// bits, for telling where a replay leaves the run.
#[inline]
pub fn hash_f64(values: &[f64]) -> u64 {
    // In blocks of 16 values: one update a block lets slice-by-16 run at speed.
    let mut d = HASH.digest();
    let mut block = [0u8; 128];
    for chunk in values.chunks(16) {
        for (b, v) in block.chunks_exact_mut(8).zip(chunk) {
            b.copy_from_slice(&v.to_bits().to_le_bytes());
        }
        d.update(&block[..chunk.len() * 8]);
    }
    d.finalize()
}

/// A decision file being written.
pub struct DecisionLog<R: Record> {
    map: MmapMut,
    file: Option<std::fs::File>,
    capacity: u64,
    count: u64,
    overflow: u64,
    path: PathBuf,
    _record: PhantomData<R>,
}

impl<R: Record> DecisionLog<R> {
    /// Creates `path` with room for `capacity` records, its blocks allocated
    /// (a write to a mapped page the disk has no room for would be a SIGBUS)
    /// and its pages mapped, so that the loop's writes find them.
    pub fn create(path: &Path, capacity: u64) -> Result<Self> {
        let made = Self::make(path, capacity);
        if made.is_err() {
            let _ = std::fs::remove_file(path);
        }
        made
    }

    fn make(path: &Path, capacity: u64) -> Result<Self> {
        use std::os::fd::AsRawFd;
        let bytes = HEADER_BYTES as u64 + capacity * R::BYTES as u64;
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .map_err(RunError::io(path, "create"))?;
        // SAFETY: posix_fallocate on a file descriptor this function owns.
        let err = unsafe { libc::posix_fallocate(file.as_raw_fd(), 0, bytes as libc::off_t) };
        if err != 0 {
            return Err(RunError::io(path, "reserve room for")(
                std::io::Error::from_raw_os_error(err),
            ));
        }
        // SAFETY: the file was created just now by this process and is not
        // truncated while mapped; no other process writes it.
        let mut map = unsafe { memmap2::MmapOptions::new().populate().map_mut(&file) }
            .map_err(RunError::io(path, "map"))?;
        map[0..8].copy_from_slice(&MAGIC);
        map[8..12].copy_from_slice(&R::KIND.to_le_bytes());
        map[12..16].copy_from_slice(&(R::BYTES as u32).to_le_bytes());
        map[16..24].copy_from_slice(&capacity.to_le_bytes());
        map[COUNT_AT..COUNT_AT + 8].copy_from_slice(&0u64.to_le_bytes());
        Ok(DecisionLog {
            map,
            file: Some(file),
            capacity,
            count: 0,
            overflow: 0,
            path: path.to_path_buf(),
            _record: PhantomData,
        })
    }

    /// A log with no room: every record is counted as not kept (when the file
    /// could not be made; the run goes on, and replay says it cannot).
    pub fn none(path: &Path) -> Self {
        let map = MmapMut::map_anon(HEADER_BYTES).expect("a page of anonymous memory");
        DecisionLog {
            map,
            file: None,
            capacity: 0,
            count: 0,
            overflow: 0,
            path: path.to_path_buf(),
            _record: PhantomData,
        }
    }

    /// Whether records are kept at all (the digests that go in them need computing).
    #[inline]
    pub fn keeps(&self) -> bool {
        self.capacity > 0
    }

    /// Appends a record; past the capacity it is counted, not written.
    #[inline]
    pub fn push(&mut self, r: &R) {
        if self.count == self.capacity {
            self.overflow += 1;
            return;
        }
        let at = HEADER_BYTES + self.count as usize * R::BYTES;
        r.put(&mut self.map[at..at + R::BYTES]);
        self.count += 1;
        self.map[COUNT_AT..COUNT_AT + 8].copy_from_slice(&self.count.to_le_bytes());
    }

    /// Rewrites the last record (a field known only after it was pushed).
    #[inline]
    pub fn amend_last(&mut self, f: impl FnOnce(&mut R)) {
        if self.count == 0 {
            return;
        }
        let at = HEADER_BYTES + (self.count as usize - 1) * R::BYTES;
        let mut r = R::get(&self.map[at..at + R::BYTES]);
        f(&mut r);
        r.put(&mut self.map[at..at + R::BYTES]);
    }

    /// Records written.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Records that did not fit.
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// Writes the file out to disk, cut to the records written.
    pub fn finish(self) -> Result<u64> {
        let Some(file) = self.file else { return Ok(0) };
        self.map
            .flush()
            .map_err(RunError::io(&self.path, "write"))?;
        drop(self.map);
        file.set_len(HEADER_BYTES as u64 + self.count * R::BYTES as u64)
            .map_err(RunError::io(&self.path, "write"))?;
        Ok(self.count)
    }
}

/// Reads a decision file whole, naming the file in every error.
pub fn read<R: Record>(path: &Path) -> std::result::Result<Vec<R>, String> {
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("{shown}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("{shown}: not a regular file"));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{shown}: {e}"))?;
    if bytes.len() < HEADER_BYTES || bytes[0..8] != MAGIC {
        return Err(format!("{shown}: not a skyloop decision file"));
    }
    let (kind, size) = (u32_at(&bytes, 8), u32_at(&bytes, 12) as usize);
    if kind != R::KIND || size != R::BYTES {
        return Err(format!(
            "{shown}: holds records of kind {kind} and {size} bytes, not the {} expected",
            R::BYTES
        ));
    }
    let count = u64_at(&bytes, COUNT_AT);
    let room = (bytes.len() - HEADER_BYTES) / size;
    if count > room as u64 {
        return Err(format!(
            "{shown}: says {count} records but holds room for {room}"
        ));
    }
    Ok(bytes[HEADER_BYTES..]
        .chunks_exact(size)
        .take(count as usize)
        .map(R::get)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_read_back_as_written_and_a_killed_writer_leaves_a_prefix() {
        let dir = std::env::temp_dir().join(format!("skyloop-decisions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(PLANT_FILE);
        let mut log = DecisionLog::<PlantDecision>::create(&path, 3).unwrap();
        let recs: Vec<PlantDecision> = (0..4u64)
            .map(|k| PlantDecision {
                taken_tag: k,
                taken_answers: k + 7,
                applied_hash: k * 3,
                state_hash: !k,
                flags: k as u32,
                skipped_periods: 2,
            })
            .collect();
        log.push(&recs[0]);
        // Not finished: what a SIGKILL leaves is the mapped pages as written.
        assert_eq!(read::<PlantDecision>(&path).unwrap(), recs[..1]);
        for r in &recs[1..] {
            log.push(r);
        }
        log.amend_last(|r| r.skipped_periods = 9);
        assert_eq!(log.overflow(), 1);
        assert_eq!(log.finish().unwrap(), 3);
        let mut want = recs[..3].to_vec();
        want[2].skipped_periods = 9;
        assert_eq!(read::<PlantDecision>(&path).unwrap(), want);
        let e = read::<ControllerDecision>(&path).unwrap_err();
        assert!(e.contains("plant.decisions") && e.contains("kind 1"), "{e}");
        std::fs::write(&path, b"garbage").unwrap();
        assert!(read::<PlantDecision>(&path)
            .unwrap_err()
            .contains("not a skyloop decision file"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_input_reads_back_bit_for_bit() {
        use skyloop_core::channel::{SensorFrame, CHANNELS};
        let r = InputRecord {
            task_cycle: 417,
            input: skyloop_controller::failsafe::ControllerInput {
                frame: SensorFrame {
                    time_s: 0.394,
                    values: std::array::from_fn(|k| -0.0 + k as f64 * 1.5e-3 - 0.01),
                    valid: (1 << CHANNELS) - 2,
                },
                alive_counter: 11,
                fresh: true,
                link_ok: false,
            },
            dropped: 113,
        };
        let mut b = [0u8; InputRecord::BYTES];
        r.put(&mut b);
        let back = InputRecord::get(&b);
        assert_eq!(back, r);
        assert!(back
            .input
            .frame
            .values
            .iter()
            .zip(&r.input.frame.values)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn the_hash_tells_one_bit_apart() {
        assert_eq!(hash_f64(&[1.0, 2.0]), hash_f64(&[1.0, 2.0]));
        assert_ne!(
            hash_f64(&[1.0, 2.0]),
            hash_f64(&[1.0, f64::from_bits(2.0f64.to_bits() + 1)])
        );
        assert_ne!(hash_f64(&[0.0]), hash_f64(&[-0.0]));
    }
}
