//! The plots of one case's page: from a simulate case's trace, or from the
//! run's MCAP (timing, ride, currents).

use std::path::Path;

use anyhow::Result;
use serde_json::Value;
use skyloop_io::record::topic;
use skyloop_schedule::limits::PLANT_STEP_S;
use skyloop_suite::verdict::figure;
use skyloop_suite::{OutRoot, Outcome};

use crate::figures::{self, Histories};
use crate::plot::{self, Panel, Series};

/// Every topic's time histories of a run's MCAP, as the report plots them.
#[derive(Default)]
struct Recorded {
    time_s: Vec<f64>,
    wake_us: Vec<f64>,
    exec_us: Vec<f64>,
    e2e: Vec<(f64, f64)>,
    controller_exec: Vec<(f64, f64)>,
    miss: Vec<f64>,
    heave: Vec<f64>,
    pitch: Vec<f64>,
    roll_accel: Vec<f64>,
    roll: Vec<f64>,
    yaw: Vec<f64>,
    current: [Vec<f64>; 4],
    plant_failsafe: Vec<f64>,
    controller_failsafe: Vec<f64>,
}

fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

fn read_mcap(path: &Path) -> Result<Recorded> {
    let bytes = skyloop_core::params::read_bounded_bytes(
        path,
        skyloop_io::mcap_read::MAX_RECORDING_BYTES,
        "a recording",
    )
    .map_err(|why| anyhow::anyhow!("{}: {why}", path.display()))?;
    let mut r = Recorded::default();
    // A damaged recording gives the plots what stands before its first bad record.
    skyloop_io::mcap_read::for_each_message(&bytes, |m| r.take(m))
        .map_err(|why| anyhow::anyhow!("{}: {why}", path.display()))?;
    Ok(r)
}

impl Recorded {
    fn take(&mut self, m: &mcap::Message<'_>) {
        let r = self;
        let Some(v) = skyloop_io::proto::to_json(
            &m.channel.topic,
            &m.channel.message_encoding,
            &m.data,
            m.log_time,
        ) else {
            return;
        };
        match m.channel.topic.as_str() {
            topic::TIMING => {
                let t = num(&v, "time_s");
                r.time_s.push(t);
                r.wake_us.push(num(&v, "wake_latency_us"));
                r.exec_us.push(num(&v, "exec_us"));
                r.miss
                    .push(v["deadline_miss"].as_bool().unwrap_or(false) as u8 as f64);
                if let Some(e) = v["e2e_latency_us"].as_f64() {
                    r.e2e.push((t, e));
                }
            }
            topic::PLANT_TAKE_UP => {
                if let Some(e) = v["controller_exec_us"].as_f64() {
                    r.controller_exec.push((num(&v, "time_s"), e));
                }
            }
            topic::PLANT_STATE => {
                r.heave.push(num(&v, "heave_accel_mps2"));
                r.pitch.push(num(&v, "pitch_accel_radps2"));
                r.roll_accel.push(num(&v, "roll_accel_radps2"));
                r.roll.push(num(&v, "roll_rad"));
                r.yaw.push(num(&v, "yaw_rate_radps"));
            }
            topic::CONTROLLER_COMMAND => {
                for (i, c) in r.current.iter_mut().enumerate() {
                    c.push(v["current_cmd_a"][i].as_f64().unwrap_or(f64::NAN));
                }
                r.plant_failsafe
                    .push(v["plant_failsafe"].as_bool().unwrap_or(false) as u8 as f64);
                r.controller_failsafe
                    .push((v["controller_failsafe"].as_u64().unwrap_or(0) > 0) as u8 as f64);
            }
            _ => {}
        }
    }
}

fn against_time(label: &str, t: &[f64], y: &[f64], every: usize) -> Series {
    Series {
        label: label.into(),
        points: t
            .iter()
            .zip(y)
            .step_by(every.max(1))
            .map(|(a, b)| (*a, *b))
            .collect(),
    }
}

/// A histogram of `v` in 1 us bins (counts), for a log-count axis.
fn histogram(label: &str, v: &[f64]) -> Series {
    let top = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max)
        .min(20_000.0);
    let mut bins = vec![0u64; top as usize + 2];
    for x in v.iter().filter(|x| x.is_finite()) {
        let last = bins.len() - 1;
        bins[(x.max(0.0) as usize).min(last)] += 1;
    }
    Series {
        label: label.into(),
        points: bins
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(b, c)| (b as f64 + 0.5, *c as f64))
            .collect(),
    }
}

/// One 0-1 line per cause of the run's misses (`misses.json`), each cycle of
/// `time_s`; none when the run left no such file or it cannot be read.
fn miss_by_cause(folder: &Path, time_s: &[f64]) -> Option<Vec<Series>> {
    let text = skyloop_core::params::read_bounded(
        &folder.join(skyloop_runtime::misses::MISSES_FILE),
        64 << 20,
        "a result",
    )
    .ok()?;
    let v: Value = serde_json::from_str(&text).ok()?;
    let mut by_cause: std::collections::BTreeMap<String, Vec<usize>> = Default::default();
    for m in v["misses"].as_array()? {
        let (Some(cycle), Some(cause)) = (m["cycle"].as_u64(), m["cause"].as_str()) else {
            continue;
        };
        by_cause
            .entry(cause.to_string())
            .or_default()
            .push(cycle as usize);
    }
    if by_cause.is_empty() {
        return None;
    }
    Some(
        by_cause
            .into_iter()
            .map(|(cause, cycles)| {
                let mut y = vec![0.0; time_s.len()];
                for c in &cycles {
                    if let Some(v) = y.get_mut(*c) {
                        *v = 1.0;
                    }
                }
                against_time(&format!("miss: {cause} ({})", cycles.len()), time_s, &y, 1)
            })
            .collect(),
    )
}

pub(super) fn draw_case(
    root: &OutRoot,
    id: &str,
    o: &Outcome,
) -> Result<Vec<(String, &'static str)>> {
    let mut images = Vec::new();
    let name = format!("{} / {}", o.suite, o.name);
    if let Some(t) = &o.trace {
        let h = [Histories::of_trace(&o.name, t)];
        figures::draw_psd(
            &h,
            PLANT_STEP_S,
            &root.file(Path::new(&format!("img/{id}_psd.png")))?,
            &name,
        )?;
        images.push((format!("{id}_psd.png"), "body acceleration PSD"));
        figures::draw_roll_yaw(
            &h,
            &root.file(Path::new(&format!("img/{id}_roll_yaw.png")))?,
            &name,
        )?;
        images.push((format!("{id}_roll_yaw.png"), "roll angle and yaw rate"));
        return Ok(images);
    }
    let mcap = o.folder.join("run.mcap");
    if !mcap.exists() {
        return Ok(images);
    }
    let r = read_mcap(&mcap)?;
    let every = (r.time_s.len() / 4000).max(1);
    // Timing: the histogram with the floor over it, latencies and execution against time.
    let mut hist = vec![histogram("plant wake-up", &r.wake_us)];
    let peak = hist[0].points.iter().map(|p| p.1).fold(1.0, f64::max);
    if let Some(s) = &o.summary {
        for q in ["p50", "p99"] {
            if let Some(f) = figure(s, &format!("floor.wake_latency_us.{q}")) {
                hist.push(Series {
                    label: format!("floor {q}"),
                    points: vec![(f.max(0.5), 1.0), (f.max(0.5), peak)],
                });
            }
        }
    }
    let latency = [
        against_time("plant wake-up", &r.time_s, &r.wake_us, every),
        Series {
            label: "end-to-end".into(),
            points: r.e2e.iter().step_by(every).copied().collect(),
        },
    ];
    let exec = [
        against_time("plant", &r.time_s, &r.exec_us, every),
        Series {
            label: "controller".into(),
            points: r.controller_exec.iter().step_by(every).copied().collect(),
        },
    ];
    let offset = |v: &[f64], k: f64| -> Vec<f64> { v.iter().map(|x| x + k).collect() };
    let can = o.summary.as_ref().is_some_and(|s| s["transport"] == "can");
    // Misses coloured by cause where the run attributed them (misses.json), else one line.
    let mut events = miss_by_cause(&o.folder, &r.time_s)
        .unwrap_or_else(|| vec![against_time("deadline miss", &r.time_s, &r.miss, 1)]);
    events.extend([
        against_time(
            "plant fail-safe",
            &r.time_s,
            &offset(&r.plant_failsafe, 2.0),
            1,
        ),
        against_time(
            if can {
                "controller fail-safe (link on CAN)"
            } else {
                "controller fail-safe"
            },
            &r.time_s,
            &offset(&r.controller_failsafe, 4.0),
            1,
        ),
    ]);
    plot::grid(
        &root.file(Path::new(&format!("img/{id}_timing.png")))?,
        &format!("{name}: timing"),
        &[
            Panel {
                title: "wake-up latency histogram, with the machine's floor",
                x_label: "latency (us)",
                y_label: "cycles",
                series: &hist,
                log_y: true,
                ..Default::default()
            },
            Panel {
                title: "latency against time",
                x_label: "time (s)",
                y_label: "latency (us)",
                series: &latency,
                ..Default::default()
            },
            Panel {
                title: "execution time per task",
                x_label: "time (s)",
                y_label: "execution (us)",
                series: &exec,
                ..Default::default()
            },
            Panel {
                title: "events: 1 above each baseline while it holds",
                x_label: "time (s)",
                y_label: "miss 0-1, plant 2-3, controller 4-5",
                series: &events,
                ..Default::default()
            },
        ],
        2,
    )?;
    images.push((format!("{id}_timing.png"), "timing"));
    let h = [Histories {
        label: o.name.clone(),
        time_s: &r.time_s,
        heave_accel_mps2: &r.heave,
        pitch_accel_radps2: &r.pitch,
        roll_accel_radps2: &r.roll_accel,
        roll_rad: &r.roll,
        yaw_rate_radps: &r.yaw,
    }];
    if r.heave.len() == r.time_s.len() && r.heave.len() > 4096 {
        figures::draw_psd(
            &h,
            PLANT_STEP_S,
            &root.file(Path::new(&format!("img/{id}_psd.png")))?,
            &name,
        )?;
        images.push((format!("{id}_psd.png"), "body acceleration PSD"));
    }
    if r.roll.len() == r.time_s.len() {
        figures::draw_roll_yaw(
            &h,
            &root.file(Path::new(&format!("img/{id}_roll_yaw.png")))?,
            &name,
        )?;
        images.push((format!("{id}_roll_yaw.png"), "roll angle and yaw rate"));
    }
    if r.current[0].len() == r.time_s.len() {
        // One second from the middle of the run: the currents switch too fast to read over more.
        let end = r.time_s.last().copied().unwrap_or(0.0);
        let (t0, t1) = if end > 1.0 {
            (end / 2.0 - 0.5, end / 2.0 + 0.5)
        } else {
            (0.0, end)
        };
        let currents: Vec<Series> = ["fl", "fr", "rl", "rr"]
            .iter()
            .enumerate()
            .map(|(i, c)| Series {
                label: (*c).into(),
                points: r
                    .time_s
                    .iter()
                    .zip(&r.current[i])
                    .filter(|(t, _)| (t0..=t1).contains(*t))
                    .map(|(t, v)| (*t, *v))
                    .collect(),
            })
            .collect();
        plot::panels(
            &root.file(Path::new(&format!("img/{id}_currents.png")))?,
            &format!("{name}: damper currents applied"),
            &[Panel {
                title: "current commands by corner, one second from the middle of the run",
                x_label: "time (s)",
                y_label: "current (A)",
                series: &currents,
                ..Default::default()
            }],
        )?;
        images.push((format!("{id}_currents.png"), "damper currents"));
    }
    Ok(images)
}
