//! Round trips: the pinging side's one routine against an echo process
//! (`skyloop bench-echo`), and the echo's loop: a ready handshake (the first
//! trip resent until it is answered: the first frames under emulation are
//! slow), warm-up trips, then the timed ones; a trip that is not answered
//! fails with what came back instead.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::{fail, Result};
use skyloop_io::messages::{CommandMsg, SensorMsg};
use skyloop_runtime::rt::now_ns;
use skyloop_runtime::timing::Hist;

use super::{EchoKind, Setup};

/// What came back on the pinging side.
pub(super) enum Answer {
    /// The answer to this trip.
    Trip(u64),
    /// Something else, said as it would be in an error.
    Other(String),
}

/// The pinging end of one transport.
pub(super) trait Pinger {
    /// Sends trip `k`.
    fn send(&mut self, k: u64) -> Result<()>;
    /// Looks once for what came back.
    fn poll(&mut self) -> Option<Answer>;
}

/// How long the echo has to answer the first trip, resent every 100 ms.
pub(super) const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(30);
/// How long any later trip may take.
pub(super) const TRIP_TIMEOUT_NS: u64 = 1_000_000_000;

/// Waits for the answer to trip `k` until `deadline_ns`; the last other thing seen if none came.
pub(super) fn await_trip(
    p: &mut impl Pinger,
    k: u64,
    deadline_ns: u64,
) -> Result<(), Option<String>> {
    let mut other = None;
    loop {
        match p.poll() {
            Some(Answer::Trip(t)) if t == k => return Ok(()),
            Some(Answer::Trip(t)) => other = Some(format!("the answer to trip {t}")),
            Some(Answer::Other(what)) => other = Some(what),
            None => {}
        }
        if now_ns() > deadline_ns {
            return Err(other);
        }
        std::hint::spin_loop();
    }
}

/// `n` timed round trips after the handshake and `warmup` untimed ones.
pub(super) fn round_trips(
    name: &str,
    p: &mut impl Pinger,
    echo: &mut Child,
    n: u64,
    warmup: u64,
) -> Result<Hist> {
    let result = (|| {
        let give_up = Instant::now() + HANDSHAKE_TIMEOUT;
        let mut k = 0;
        loop {
            p.send(k)?;
            if await_trip(p, k, now_ns() + 100_000_000).is_ok() {
                break;
            }
            if let Ok(Some(status)) = echo.try_wait() {
                return Err(fail!(
                    "{name}: the echo process ended before answering: {status}"
                ));
            }
            if Instant::now() > give_up {
                return Err(fail!(
                    "{name}: the echo process did not answer within {HANDSHAKE_TIMEOUT:?}"
                ));
            }
            k += 1;
        }
        let mut h = Hist::new();
        for i in 1..=warmup + n {
            let trip = k + i;
            let t0 = now_ns();
            p.send(trip)?;
            if let Err(other) = await_trip(p, trip, t0 + TRIP_TIMEOUT_NS) {
                let what = other.unwrap_or_else(|| "nothing".into());
                return Err(fail!(
                    "{name}: no answer to trip {trip} within 1 s; {what} came back instead"
                ));
            }
            if i > warmup {
                h.record_ns((now_ns() - t0) as i64);
            }
        }
        Ok(h)
    })();
    let _ = echo.kill();
    let _ = echo.wait();
    result
}

/// Starts `skyloop bench-echo` serving `kind`.
pub(super) fn spawn_echo(kind: EchoKind, run_id: &str, setup: &Setup) -> Result<Child> {
    let exe = std::env::current_exe().map_err(|e| fail!("cannot find skyloop itself: {e}"))?;
    Command::new(exe)
        .args([
            "bench-echo",
            "--kind",
            kind.name(),
            "--run-id",
            run_id,
            "--can-iface",
            &setup.can_iface,
        ])
        .arg("--schedule")
        .arg(&setup.schedule)
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| fail!("cannot start the echo process: {e}"))
}

pub(super) const SENSOR_BYTES: usize = std::mem::size_of::<SensorMsg>();
pub(super) const COMMAND_BYTES: usize = std::mem::size_of::<CommandMsg>();

pub(super) fn sensor(k: u64) -> SensorMsg {
    SensorMsg {
        cycle: k,
        published_ns: 0,
        time_s: 0.0,
        values: [0.0; 14],
        valid: (1 << 14) - 1,
        alive_counter: k as u8,
        reserved: [0; 3],
    }
}

pub(super) fn command(cycle: u64) -> CommandMsg {
    CommandMsg::new(cycle, [0.5; 4], 0)
}

/// The answering end of one transport.
pub(super) trait Echo {
    /// Answers what has come in, if anything; true when it answered.
    fn answer(&mut self) -> Result<bool>;
}

/// Answers until idle for 5 s after the last answer (60 s before the first), or
/// until the bench that started it is gone.
pub(super) fn serve(e: &mut impl Echo) -> Result<()> {
    let parent = std::os::unix::process::parent_id();
    let mut last = Instant::now();
    let mut answered_any = false;
    let mut spins = 0u32;
    loop {
        if e.answer()? {
            last = Instant::now();
            answered_any = true;
        }
        spins = spins.wrapping_add(1);
        if spins % 65_536 == 0 {
            let idle = last.elapsed();
            if std::os::unix::process::parent_id() != parent
                || idle > Duration::from_secs(if answered_any { 5 } else { 60 })
            {
                return Ok(());
            }
        }
        std::hint::spin_loop();
    }
}

/// The echo side of the round-trip comparisons: serves `kind` for run `run_id`
/// (the CAN kinds on `setup`'s interface, laid out as its schedule says).
pub fn echo(kind: EchoKind, run_id: &str, setup: &Setup) -> Result<()> {
    match kind {
        EchoKind::Skyloop => super::ipc::echo_skyloop(run_id),
        EchoKind::Raw => super::ipc::echo_raw(run_id),
        EchoKind::Can => super::can::echo_skyloop(setup),
        EchoKind::CanRaw => super::can::echo_raw(setup),
    }
}
