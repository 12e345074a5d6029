//! Real-time plumbing: the monotonic clock, absolute-time sleeps, scheduling
//! policy, CPU affinity, locked memory and a pre-faulted stack.

use std::sync::atomic::{AtomicBool, Ordering};

use thread_priority::unix::{
    set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
    ThreadSchedulePolicy,
};
use thread_priority::ThreadPriority;

/// `CLOCK_MONOTONIC` now (ns). Served by the vDSO: no system call.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec to write into.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (`clock_nanosleep` with
/// `TIMER_ABSTIME`), resuming after signals.
#[inline]
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Busy-waits until `deadline_ns`: for injected execution delays, which must take
/// CPU time as a slow task would.
#[inline]
pub fn spin_until(deadline_ns: u64) {
    while now_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

/// The scheduling policy a node's loop ran under, as summaries say it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum SchedPolicy {
    /// Real-time, first in first out.
    #[serde(rename = "SCHED_FIFO")]
    Fifo,
    /// The default time-sharing policy (no privilege for SCHED_FIFO).
    #[serde(rename = "SCHED_OTHER")]
    Other,
    /// No real-time set-up: a lockstep run is not judged by time.
    #[default]
    #[serde(rename = "none (lockstep)")]
    Lockstep,
}

impl SchedPolicy {
    /// The policy of a node that made itself real-time (`setup`) or did not.
    pub fn of(setup: Option<&RtSetup>) -> SchedPolicy {
        setup.map_or(SchedPolicy::Lockstep, |s| s.policy)
    }

    /// Its name in summaries.
    pub fn name(self) -> &'static str {
        match self {
            SchedPolicy::Fifo => "SCHED_FIFO",
            SchedPolicy::Other => "SCHED_OTHER",
            SchedPolicy::Lockstep => "none (lockstep)",
        }
    }
}

/// What real-time set-up achieved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSetup {
    /// `SCHED_FIFO`, or `SCHED_OTHER` without the privilege.
    pub policy: SchedPolicy,
    /// The priority used (0 for SCHED_OTHER).
    pub priority: u8,
    /// The CPU the thread is pinned to, if pinning worked.
    pub cpu: Option<usize>,
    /// `mlockall` succeeded.
    pub memory_locked: bool,
    /// Problems met, each said once.
    pub notes: Vec<String>,
}

/// Makes the calling thread real-time: `mlockall`, a pre-faulted stack, CPU
/// affinity and `SCHED_FIFO` at `priority`. Without the privilege it says so and
/// stays at `SCHED_OTHER`, recording the policy actually used.
pub fn make_realtime(priority: u8, cpu: Option<usize>) -> RtSetup {
    let mut notes = Vec::new();
    // SAFETY: plain system call with flags.
    let memory_locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    if !memory_locked {
        notes.push(format!(
            "mlockall failed ({}); page faults may add latency",
            std::io::Error::last_os_error()
        ));
    }
    prefault_stack();
    if let Err(e) = hold_cpu_dma_latency_zero() {
        notes.push(format!(
            "cannot hold /dev/cpu_dma_latency at 0 ({e}); idle CPUs may sleep deeply and wake late"
        ));
    }
    let mut pinned = None;
    if let Some(c) = cpu {
        match pin_thread(c) {
            Ok(()) => pinned = Some(c),
            Err(e) => notes.push(format!("cannot pin to CPU {c} ({e})")),
        }
    }
    let fifo = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    let prio = ThreadPriority::Crossplatform(priority.clamp(1, 99).try_into().unwrap_or_default());
    match set_thread_priority_and_policy(thread_native_id(), prio, fifo) {
        Ok(()) => RtSetup {
            policy: SchedPolicy::Fifo,
            priority,
            cpu: pinned,
            memory_locked,
            notes,
        },
        Err(e) => {
            notes.push(format!(
                "no privilege for SCHED_FIFO ({e:?}); running under SCHED_OTHER"
            ));
            RtSetup {
                policy: SchedPolicy::Other,
                priority: 0,
                cpu: pinned,
                memory_locked,
                notes,
            }
        }
    }
}

/// Pins the calling thread (only it; threads it started before keep their CPUs) to `cpu`.
pub fn pin_thread(cpu: usize) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes within it.
    let ok = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    };
    if ok {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The CPUs the calling thread may run on, in ascending order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is valid; sched_getaffinity fills it, CPU_ISSET reads within it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// The highest-numbered CPU the calling thread may run on.
pub fn last_allowed_cpu() -> Option<usize> {
    allowed_cpus().last().copied()
}

/// Asks the kernel's PM QoS to keep every CPU out of deep idle states for the
/// life of the process (as cyclictest does): writing 0 to `/dev/cpu_dma_latency`
/// holds while the file stays open. Deep C-states cost tens of microseconds of
/// wake-up latency on each period.
fn hold_cpu_dma_latency_zero() -> std::io::Result<()> {
    use std::io::Write;
    static HELD: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();
    if HELD.get().is_some() {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    f.write_all(&0i32.to_ne_bytes())?;
    let _ = HELD.set(f);
    Ok(())
}

/// Touches 512 KiB of stack so the loop never faults a stack page in.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 512 * 1024];
    for i in (0..buf.len()).step_by(4096) {
        // SAFETY: i is in bounds; volatile keeps the write.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

/// The machine's own wake-up latency floor: `duration_s` of absolute sleeps
/// every `period_ns` on a thread with the task's real-time set-up, before a run.
pub fn wake_floor(
    period_ns: u64,
    priority: u8,
    cpu: Option<usize>,
    duration_s: f64,
) -> crate::timing::Hist {
    let cycles = (duration_s * 1e9 / period_ns as f64) as u64;
    std::thread::spawn(move || {
        let _ = make_realtime(priority, cpu);
        let mut h = crate::timing::Hist::new();
        let mut planned = now_ns() + 10 * period_ns;
        for _ in 0..cycles {
            sleep_until(planned);
            h.record_ns(now_ns() as i64 - planned as i64);
            planned += period_ns;
        }
        h
    })
    .join()
    .unwrap_or_default()
}

static PARENT: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// Makes the kernel send SIGTERM to this process when its parent (the
/// supervisor) dies, so that no node outlives its run; if the parent is already
/// gone, asks for the stop at once.
pub fn die_with_parent() {
    // SAFETY: plain system calls with constant arguments.
    unsafe {
        PARENT.store(libc::getppid(), Ordering::Relaxed);
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
        if libc::getppid() != PARENT.load(Ordering::Relaxed) {
            STOP.store(true, Ordering::Relaxed);
        }
    }
}

/// Whether the parent noted by [`die_with_parent`] has died (not for the hot loop: a system call).
pub fn parent_gone() -> bool {
    let p = PARENT.load(Ordering::Relaxed);
    // SAFETY: getppid has no preconditions.
    p != 0 && unsafe { libc::getppid() } != p
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs SIGINT and SIGTERM handlers that ask the loop to stop, so that a
/// run interrupted with Ctrl-C still closes its recording.
pub fn handle_stop_signals() {
    // SAFETY: on_signal only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// Forgets a stop a signal requested: for a process that outlives its runs
/// (the Python package's interpreter), whose next run must not stop at once.
pub fn clear_stop_request() {
    STOP.store(false, Ordering::Relaxed);
}

/// Whether a stop was requested by a signal.
#[inline]
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// CPU time this process has used, user and system, all threads (s).
pub fn cpu_time_s() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}
