//! Dynamic DAQ lists: what the master allocates and fills (FREE_DAQ,
//! ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY, SET_DAQ_PTR, WRITE_DAQ), how each
//! list runs (SET_DAQ_LIST_MODE, START_STOP_DAQ_LIST, START_STOP_SYNCH), and
//! the data packets (DTOs) an event makes of them.
//!
//! ODTs are numbered absolutely across the lists (identification field
//! "absolute ODT number"): a DTO's first byte is its list's first PID plus
//! the ODT's index. The first ODT of a list in timestamp mode carries a 4-byte
//! timestamp after the PID.
//!
//! Sampling is split so that the slave's lock is held only for what is
//! shared: [`Daq::tick`] (under the lock) says which lists an event fires,
//! [`Daq::plan_into`] copies the lists into a [`Plan`] when they changed, and
//! [`Plan::sample`] makes the DTOs outside the lock from a copy of the memory.
//! None of them allocates.

use super::packet::XcpError;
use super::slave::Memory;

/// ODTs over all lists (each one DTO, one send, when its event fires).
/// The cost of a cycle's DAQ is its sends: about 10 us each on loopback on a
/// busy machine, so 252 ODTs of one event (what the PIDs could number) took
/// the recorder 2.5 ms a cycle, past the 1 ms period (`skyloop bench --only
/// xcp`). 32 DTOs carry up to 44 KB a cycle, some 70 times the whole
/// measurement map, and keep the worst cycle's sampling to about a third of
/// the period.
pub const MAX_ODTS: usize = 32;
/// Entries an ODT may hold.
pub const MAX_ENTRIES: usize = 0xFF;
/// The largest element one entry may name (bytes).
pub const MAX_ENTRY_BYTES: u8 = 0xFF;
/// DAQ lists a master may allocate.
pub const MAX_LISTS: u16 = 64;
/// Entries over all lists: what one cycle's sampling may cost has a ceiling
/// (an entry is a copy of at most [`MAX_ENTRY_BYTES`] bytes).
pub const MAX_TOTAL_ENTRIES: usize = 1024;

/// SET_DAQ_LIST_MODE's mode bits.
const MODE_ALTERNATING: u8 = 0x01;
const MODE_STIM: u8 = 0x02;
const MODE_TIMESTAMP: u8 = 0x10;
const MODE_PID_OFF: u8 = 0x20;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Entry {
    ext: u8,
    address: u32,
    size: u8,
}

#[derive(Debug, Clone, Default)]
struct List {
    odts: Vec<Vec<Entry>>,
    mode: u8,
    event: u16,
    prescaler: u8,
    ticks: u8,
    selected: bool,
    running: bool,
    first_pid: u8,
}

/// Where allocation stands: the standard orders FREE_DAQ, ALLOC_DAQ,
/// ALLOC_ODT, ALLOC_ODT_ENTRY, and refuses a step back without FREE_DAQ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Stage {
    Freed,
    Lists,
    Odts,
    Entries,
}

/// The DAQ lists of one session.
#[derive(Debug, Clone)]
pub struct Daq {
    lists: Vec<List>,
    stage: Stage,
    /// SET_DAQ_PTR's list, ODT and entry: where WRITE_DAQ writes next.
    ptr: Option<(usize, usize, usize)>,
    max_dto: usize,
    /// Counts every change to the lists, so that a [`Plan`] knows it is old.
    version: u64,
}

/// One ODT as a [`Plan`] keeps it: its PID, whether it starts with the
/// timestamp, and its entries' span in [`Plan::entries`].
#[derive(Debug, Clone, Copy)]
struct PlanOdt {
    pid: u8,
    timestamp: bool,
    first: u16,
    end: u16,
}

/// A copy of the DAQ lists for sampling outside the slave's lock: made with
/// room for the most lists, ODTs and entries a session may have, so that
/// refreshing it never allocates.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Each list's ODTs' span in `odts`, by list number.
    lists: Vec<(u16, u16)>,
    odts: Vec<PlanOdt>,
    entries: Vec<Entry>,
    /// The [`Daq`] version copied (`u64::MAX`: none yet).
    version: u64,
}

impl Default for Plan {
    fn default() -> Self {
        Plan {
            lists: Vec::with_capacity(MAX_LISTS as usize),
            odts: Vec::with_capacity(MAX_ODTS),
            entries: Vec::with_capacity(MAX_TOTAL_ENTRIES),
            version: u64::MAX,
        }
    }
}

impl Plan {
    /// The DTOs the lists in `fired` (bit `i`: list `i`) make.
    pub fn dtos(&self, fired: u64) -> u64 {
        self.lists
            .iter()
            .enumerate()
            .filter(|(i, _)| fired >> i & 1 == 1)
            .map(|(_, (a, b))| (b - a) as u64)
            .sum()
    }

    /// The DTOs of the lists in `fired`, at `timestamp`, read from `mem`,
    /// each given to `send`; `dto` has room for the largest.
    pub fn sample(
        &self,
        fired: u64,
        timestamp: u32,
        mem: &dyn Memory,
        dto: &mut Vec<u8>,
        send: &mut dyn FnMut(&[u8]),
    ) {
        for (i, &(a, b)) in self.lists.iter().enumerate() {
            if fired >> i & 1 == 0 {
                continue;
            }
            for odt in &self.odts[a as usize..b as usize] {
                dto.clear();
                dto.push(odt.pid);
                if odt.timestamp {
                    dto.extend_from_slice(&timestamp.to_le_bytes());
                }
                for e in &self.entries[odt.first as usize..odt.end as usize] {
                    let at = dto.len();
                    dto.resize(at + e.size as usize, 0);
                    // Checked readable when written; a map never shrinks.
                    let _ = mem.read(e.ext, e.address, &mut dto[at..]);
                }
                send(dto);
            }
        }
    }
}

fn err<T>(e: XcpError) -> Result<T, XcpError> {
    Err(e)
}

impl Daq {
    /// No lists, DTOs of at most `max_dto` bytes.
    pub fn new(max_dto: usize) -> Self {
        Daq {
            lists: Vec::new(),
            stage: Stage::Freed,
            ptr: None,
            max_dto,
            version: 0,
        }
    }

    /// Whether any list runs.
    pub fn running(&self) -> bool {
        self.lists.iter().any(|l| l.running)
    }

    fn refuse_while_running(&self) -> Result<(), XcpError> {
        if self.running() {
            err(XcpError::DaqActive)
        } else {
            Ok(())
        }
    }

    /// FREE_DAQ: every list gone, DAQ stopped.
    pub fn free(&mut self) {
        self.version += 1;
        self.lists.clear();
        self.stage = Stage::Freed;
        self.ptr = None;
    }

    /// ALLOC_DAQ.
    pub fn alloc_lists(&mut self, count: u16) -> Result<(), XcpError> {
        self.version += 1;
        self.refuse_while_running()?;
        if self.stage != Stage::Freed {
            return err(XcpError::Sequence);
        }
        if count > MAX_LISTS {
            return err(XcpError::MemoryOverflow);
        }
        self.lists = vec![
            List {
                prescaler: 1,
                ..List::default()
            };
            count as usize
        ];
        self.stage = Stage::Lists;
        Ok(())
    }

    /// ALLOC_ODT.
    pub fn alloc_odts(&mut self, list: u16, count: u8) -> Result<(), XcpError> {
        self.version += 1;
        if !(Stage::Lists..=Stage::Odts).contains(&self.stage) {
            return err(XcpError::Sequence);
        }
        let total: usize = self.lists.iter().map(|l| l.odts.len()).sum();
        let l = self
            .lists
            .get_mut(list as usize)
            .ok_or(XcpError::OutOfRange)?;
        if total - l.odts.len() + count as usize > MAX_ODTS {
            return err(XcpError::MemoryOverflow);
        }
        l.odts = vec![Vec::new(); count as usize];
        self.stage = Stage::Odts;
        self.number_pids();
        Ok(())
    }

    /// ALLOC_ODT_ENTRY.
    pub fn alloc_entries(&mut self, list: u16, odt: u8, count: u8) -> Result<(), XcpError> {
        self.version += 1;
        if !(Stage::Odts..=Stage::Entries).contains(&self.stage) {
            return err(XcpError::Sequence);
        }
        if self
            .lists
            .get(list as usize)
            .and_then(|l| l.odts.get(odt as usize))
            .is_none()
        {
            return err(XcpError::OutOfRange);
        }
        let others = self
            .lists
            .iter()
            .flat_map(|l| &l.odts)
            .map(Vec::len)
            .sum::<usize>()
            - self.lists[list as usize].odts[odt as usize].len();
        if others + count as usize > MAX_TOTAL_ENTRIES {
            return err(XcpError::MemoryOverflow);
        }
        let o = &mut self.lists[list as usize].odts[odt as usize];
        *o = vec![Entry::default(); count as usize];
        self.stage = Stage::Entries;
        Ok(())
    }

    fn number_pids(&mut self) {
        let mut pid = 0usize;
        for l in &mut self.lists {
            l.first_pid = pid as u8;
            pid += l.odts.len();
        }
    }

    /// SET_DAQ_PTR.
    pub fn set_ptr(&mut self, list: u16, odt: u8, entry: u8) -> Result<(), XcpError> {
        self.refuse_while_running()?;
        let ok = self
            .lists
            .get(list as usize)
            .and_then(|l| l.odts.get(odt as usize))
            .is_some_and(|o| (entry as usize) < o.len());
        if !ok {
            return err(XcpError::OutOfRange);
        }
        self.ptr = Some((list as usize, odt as usize, entry as usize));
        Ok(())
    }

    /// WRITE_DAQ: the entry at the pointer names `size` bytes at `ext:address`; the pointer moves on.
    pub fn write(
        &mut self,
        bit_offset: u8,
        size: u8,
        ext: u8,
        address: u32,
        mem: &dyn Memory,
    ) -> Result<(), XcpError> {
        self.version += 1;
        self.refuse_while_running()?;
        let (l, o, e) = self.ptr.ok_or(XcpError::Sequence)?;
        if bit_offset != 0xFF || size == 0 {
            // Bit-wise entries are not supported; a zero size is no element.
            return err(XcpError::OutOfRange);
        }
        if !mem.readable(ext, address, size as usize) {
            return err(XcpError::AccessDenied);
        }
        let odt = &mut self.lists[l].odts[o];
        if e >= odt.len() {
            return err(XcpError::OutOfRange);
        }
        odt[e] = Entry { ext, address, size };
        let payload: usize = odt.iter().map(|x| x.size as usize).sum();
        // The worst case: the first ODT with its timestamp.
        if 1 + 4 + payload > self.max_dto {
            odt[e] = Entry::default();
            return err(XcpError::DaqConfig);
        }
        self.ptr = Some((l, o, e + 1));
        Ok(())
    }

    /// SET_DAQ_LIST_MODE.
    pub fn set_mode(
        &mut self,
        mode: u8,
        list: u16,
        event: u16,
        prescaler: u8,
        events: u16,
    ) -> Result<(), XcpError> {
        self.version += 1;
        self.refuse_while_running()?;
        if mode & (MODE_ALTERNATING | MODE_STIM | MODE_PID_OFF) != 0 {
            return err(XcpError::ModeNotValid);
        }
        if event >= events || prescaler == 0 {
            return err(XcpError::OutOfRange);
        }
        let l = self
            .lists
            .get_mut(list as usize)
            .ok_or(XcpError::OutOfRange)?;
        l.mode = mode;
        l.event = event;
        l.prescaler = prescaler;
        Ok(())
    }

    /// START_STOP_DAQ_LIST: 0 stop, 1 start, 2 select; the list's first PID.
    pub fn start_stop_list(&mut self, mode: u8, list: u16) -> Result<u8, XcpError> {
        self.version += 1;
        let l = self
            .lists
            .get_mut(list as usize)
            .ok_or(XcpError::OutOfRange)?;
        if l.odts.is_empty() || l.odts.iter().any(|o| o.iter().any(|e| e.size == 0)) {
            return err(XcpError::DaqConfig);
        }
        match mode {
            0 => l.running = false,
            1 => {
                l.running = true;
                l.ticks = 0;
            }
            2 => l.selected = true,
            _ => return err(XcpError::ModeNotValid),
        }
        Ok(l.first_pid)
    }

    /// START_STOP_SYNCH: 0 stop all, 1 start the selected, 2 stop the selected.
    pub fn start_stop_synch(&mut self, mode: u8) -> Result<(), XcpError> {
        self.version += 1;
        match mode {
            0 => self.lists.iter_mut().for_each(|l| l.running = false),
            1 | 2 => {
                for l in self.lists.iter_mut().filter(|l| l.selected) {
                    l.running = mode == 1;
                    l.ticks = 0;
                    l.selected = false;
                }
            }
            _ => return err(XcpError::ModeNotValid),
        }
        Ok(())
    }

    /// Event `event` happened: the running lists on it whose prescaler is
    /// due, as bits (list `i`: bit `i`; there are at most [`MAX_LISTS`]).
    pub fn tick(&mut self, event: u16) -> u64 {
        let mut fired = 0;
        for (i, l) in self.lists.iter_mut().enumerate() {
            if !(l.running && l.event == event) {
                continue;
            }
            l.ticks += 1;
            if l.ticks >= l.prescaler {
                l.ticks = 0;
                fired |= 1 << i;
            }
        }
        fired
    }

    /// Makes `plan` a copy of the lists, unless it already is one.
    pub fn plan_into(&self, plan: &mut Plan) {
        if plan.version == self.version {
            return;
        }
        plan.lists.clear();
        plan.odts.clear();
        plan.entries.clear();
        for l in &self.lists {
            let first = plan.odts.len() as u16;
            for (j, odt) in l.odts.iter().enumerate() {
                let start = plan.entries.len() as u16;
                plan.entries.extend_from_slice(odt);
                plan.odts.push(PlanOdt {
                    pid: l.first_pid + j as u8,
                    timestamp: j == 0 && l.mode & MODE_TIMESTAMP != 0,
                    first: start,
                    end: plan.entries.len() as u16,
                });
            }
            plan.lists.push((first, plan.odts.len() as u16));
        }
        plan.version = self.version;
    }

    /// Event `event` happened at `timestamp`: the DTOs of every list it
    /// fires, sampled at once from `mem` (the slave's tests; the server
    /// samples outside its lock with [`Daq::tick`] and a [`Plan`]).
    #[cfg(test)]
    pub(crate) fn sample(
        &mut self,
        event: u16,
        timestamp: u32,
        mem: &dyn Memory,
        dto: &mut Vec<u8>,
        send: &mut dyn FnMut(&[u8]),
    ) {
        let fired = self.tick(event);
        let mut plan = Plan::default();
        self.plan_into(&mut plan);
        plan.sample(fired, timestamp, mem, dto, send);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odts_and_entries_over_all_lists_stop_at_their_ceilings() {
        let mut d = Daq::new(1400);
        d.alloc_lists(MAX_LISTS).unwrap();
        // 16 lists of 2 ODTs take all 32; one more ODT in another list does not fit.
        for l in 0..16 {
            d.alloc_odts(l, 2).unwrap();
        }
        assert_eq!(d.alloc_odts(16, 1), Err(XcpError::MemoryOverflow));
        // 40 entries an ODT: 25 ODTs take 1000, the 26th would pass 1024.
        let mut taken = 0;
        let mut refused = None;
        'all: for l in 0..16 {
            for o in 0..2 {
                match d.alloc_entries(l, o, 40) {
                    Ok(()) => taken += 40,
                    Err(e) => {
                        refused = Some((taken, e));
                        break 'all;
                    }
                }
            }
        }
        assert_eq!(refused, Some((1000, XcpError::MemoryOverflow)));
        assert!(taken <= MAX_TOTAL_ENTRIES);
    }
}
