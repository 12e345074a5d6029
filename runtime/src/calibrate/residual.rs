//! The residual bus over XCP: each residual signal of a device under test's
//! bus (`skyloop_io::can::plan::BusPlan::residuals`) is a calibration
//! parameter named `MESSAGE.SIGNAL`, after the controller's tunables. The
//! slave's thread stores every new set in a [`Residuals`] table; the plant's
//! end of the bus reads it once a cycle, without a lock, and applies each
//! value that changed before the cycle's frames go out.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use skyloop_io::can::plan::{BusPlan, Source};
use skyloop_io::xcp::map::Param;

/// The residual signals' values as the XCP slave last set them.
#[derive(Debug)]
pub struct Residuals {
    /// The slave's number of the newest set stored (0: none yet).
    seq: AtomicU32,
    /// Each residual signal's value (`f64` bits), in `BusPlan::residuals` order.
    values: Vec<AtomicU64>,
}

impl Residuals {
    /// The table of `plan`'s residual signals at their starting values.
    pub fn of(plan: &BusPlan) -> Self {
        Residuals {
            seq: AtomicU32::new(0),
            values: params(plan)
                .iter()
                .map(|p| AtomicU64::new(p.value.to_bits()))
                .collect(),
        }
    }

    /// How many residual signals there are.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Stores set `seq` (the slave's thread): the values first, then its number.
    pub fn store(&self, seq: u32, values: &[f64]) {
        for (a, v) in self.values.iter().zip(values) {
            a.store(v.to_bits(), Ordering::Relaxed);
        }
        self.seq.store(seq, Ordering::Release);
    }

    /// The number of the newest set stored.
    #[inline]
    pub fn seq(&self) -> u32 {
        self.seq.load(Ordering::Acquire)
    }

    /// Residual signal `k`'s value in the newest set.
    #[inline]
    pub fn value(&self, k: usize) -> f64 {
        f64::from_bits(self.values[k].load(Ordering::Relaxed))
    }
}

/// The calibration parameters of `plan`'s residual signals, in
/// `BusPlan::residuals` order: each writable within the values its signal
/// can go out with, starting from its schedule or DBC start value.
pub fn params(plan: &BusPlan) -> Vec<Param> {
    plan.residuals()
        .into_iter()
        .map(|(i, k)| {
            let m = &plan.messages[i];
            let s = &m.codec.signals[k];
            let (min, max) = s.range();
            let value = match m.sources[k] {
                Source::Set(v) | Source::Start(v) => v,
                _ => 0.0,
            };
            Param {
                name: format!("{}.{}", m.codec.name, s.name),
                unit: s.unit.clone(),
                doc: format!(
                    "residual signal {} of message {} ({:#x}), sent by the bench",
                    s.name, m.codec.name, m.codec.id
                ),
                min,
                max,
                switch: false,
                writable: true,
                value,
            }
        })
        .collect()
}

/// One change of a residual signal over XCP, as the bench applied it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResidualChange {
    /// The slave's number of the change.
    pub seq: u32,
    /// The plant cycle whose frames first carried it.
    pub cycle: u64,
    /// `MESSAGE.SIGNAL`.
    pub signal: String,
    /// Its value before, in the signal's unit.
    pub old: f64,
    /// Its value after.
    pub new: f64,
}

/// What XCP did to the residual bus, for the plant's result.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResidualChanges {
    /// Each change applied, in order (the first 4096).
    pub applied: Vec<ResidualChange>,
    /// Changes applied beyond those listed.
    pub overflow: u64,
    /// Values the signal refused (outside what it can carry).
    pub refused: u64,
}
