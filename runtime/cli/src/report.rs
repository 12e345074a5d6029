//! The HTML report of a `skyloop test` run: an index page (every case, its
//! verdict, its key figures, links) and one page per case with its verdicts,
//! its baseline comparison and its plots. Pictures are PNG files in the report
//! folder, drawn with plotters; the pages need no server and no network.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;
use skyloop_runtime::verdict::figure;

use crate::commands::test::{shown, Outcome};
use crate::figures::{self, Histories};
use crate::plot::{self, Panel, Series};
use crate::sweep_stats::{sig, Group};

/// Writes the report of `outcomes` into `dir`, with a statistics page for the
/// sweeps' seed groups. Cases of a sweep get no plots of their own: a sweep may
/// have thousands, and its histograms say more.
pub fn write(dir: &Path, outcomes: &[Outcome], groups: &[Group]) -> Result<()> {
    std::fs::create_dir_all(dir.join("img")).with_context(|| format!("{}: cannot create", dir.display()))?;
    std::fs::create_dir_all(dir.join("data")).with_context(|| format!("{}: cannot create", dir.display()))?;
    let mut rows = String::new();
    for o in outcomes {
        // Both names follow skyloop_runtime::names: the id is safe in a file name, a URL and an attribute.
        let id = format!("{}__{}", o.suite, o.name);
        let images = if !o.sweep.is_empty() { Ok(Vec::new()) } else { draw_case(dir, &id, o) };
        let images = images.unwrap_or_else(|e| {
            eprintln!("report: {id}: no plots: {e:#}");
            Vec::new()
        });
        for file in ["summary.json", "verdicts.json", "schedule.resolved.toml"] {
            let _ = std::fs::copy(o.folder.join(file), dir.join("data").join(format!("{id}.{file}")));
        }
        std::fs::write(dir.join(format!("{id}.html")), case_page(o, &id, &images)).with_context(|| format!("{}: cannot write", dir.display()))?;
        let s = o.summary.as_ref();
        let f = |p: &str| shown(s.and_then(|s| figure(s, p)));
        let _ = writeln!(
            rows,
            "<tr class=\"{cls}\"><td><a href=\"{id}.html\">{name}</a></td><td>{suite}</td><td>{mode}</td><td class=\"verdict\">{verdict}</td><td>{passed}/{total}</td><td>{wk}</td><td>{wake}</td><td>{e2e}</td><td>{misses}</td><td>{wall:.1}</td></tr>",
            cls = if o.passed() { "pass" } else { "fail" },
            name = esc(&o.name),
            suite = esc(&o.suite),
            mode = o.mode.name(),
            verdict = if o.passed() { "PASS" } else { "FAIL" },
            passed = o.verdicts.iter().filter(|v| v.pass).count(),
            total = o.verdicts.len(),
            wk = f("ride.body_accel_wk_rms_mps2"),
            wake = f("timing.wake_latency_us.p99"),
            e2e = f("timing.e2e_latency_us.p99"),
            misses = f("timing.deadline_misses"),
            wall = o.wall_s,
        );
    }
    let failed = outcomes.iter().filter(|o| !o.passed()).count();
    let stats_link = if groups.is_empty() {
        String::new()
    } else {
        write_stats(dir, groups)?;
        "<p><a href=\"stats.html\">Statistics over the sweeps' seeds</a></p>".to_string()
    };
    let index = format!(
        "{head}<h1>skyloop test</h1><p class=\"{cls}\">{} cases: {} passed, {failed} failed</p>{stats_link}\
         <table><tr><th>case</th><th>suite</th><th>mode</th><th>verdict</th><th>expectations held</th><th>ride Wk RMS (m/s^2)</th><th>wake-up p99 (us)</th><th>end-to-end p99 (us)</th><th>deadline misses</th><th>wall (s)</th></tr>{rows}</table></body></html>\n",
        outcomes.len(),
        outcomes.len() - failed,
        head = head("skyloop test"),
        cls = if failed == 0 { "pass" } else { "fail" },
    );
    std::fs::write(dir.join("index.html"), index).with_context(|| format!("{}: cannot write", dir.join("index.html").display()))
}

fn head(title: &str) -> String {
    format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{}</title><style>\
         body{{font-family:sans-serif;margin:2em;color:#222}} table{{border-collapse:collapse;margin:1em 0}}\
         td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left}} th{{background:#eee}}\
         tr.fail td.verdict,p.fail,td.fail{{color:#b00;font-weight:bold}} tr.pass td.verdict,p.pass,td.pass{{color:#070;font-weight:bold}}\
         img{{max-width:100%;border:1px solid #ddd;margin:0.5em 0}} .why{{color:#555}}</style></head><body>",
        esc(title)
    )
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn case_page(o: &Outcome, id: &str, images: &[(String, &'static str)]) -> String {
    let mut h = head(&format!("{} / {}", o.suite, o.name));
    let _ = write!(
        h,
        "<p><a href=\"index.html\">all cases</a></p><h1>{} / {}</h1><p class=\"{}\">{} &middot; {} mode &middot; {:.1} s</p>",
        esc(&o.suite),
        esc(&o.name),
        if o.passed() { "pass" } else { "fail" },
        if o.passed() { "PASS" } else { "FAIL" },
        o.mode.name(),
        o.wall_s
    );
    if let Some(e) = &o.error {
        let _ = write!(h, "<p class=\"fail\">The run failed: {}</p>", esc(e));
    }
    h.push_str("<h2>Expectations</h2><table><tr><th>expectation</th><th>metric</th><th>measured</th><th>bound</th><th>verdict</th><th>why</th></tr>");
    for v in &o.verdicts {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td><td class=\"why\">{}</td></tr>",
            esc(&v.name),
            esc(&v.metric),
            shown(v.measured),
            esc(&v.bound),
            if v.pass { "pass" } else { "fail" },
            if v.pass { "ok".to_string() } else { format!("FAIL: {}", esc(v.failure.as_deref().unwrap_or(""))) },
            esc(v.why.as_deref().unwrap_or(""))
        );
    }
    h.push_str("</table>");
    if let (Some(b), Some(s)) = (&o.baseline, &o.summary) {
        h.push_str("<h2>Against the baseline</h2><table><tr><th>figure</th><th>baseline</th><th>now</th><th>change</th></tr>");
        for path in ["ride.body_accel_wk_rms_mps2", "ride.roll_angle_peak_rad", "timing.wake_latency_us.p99", "timing.e2e_latency_us.p99", "timing.exec_us.plant.p99", "timing.deadline_misses", "recording.dropped"] {
            if let (Some(x), Some(y)) = (figure(b, path), figure(s, path)) {
                let change = if x != 0.0 { format!("{:+.1} %", 100.0 * (y / x - 1.0)) } else { "-".into() };
                let _ = write!(h, "<tr><td>{path}</td><td>{}</td><td>{}</td><td>{change}</td></tr>", shown(Some(x)), shown(Some(y)));
            }
        }
        h.push_str("</table>");
    }
    h.push_str("<h2>Plots</h2>");
    for (file, alt) in images {
        let _ = write!(h, "<p><img src=\"img/{file}\" alt=\"{alt}\"></p>");
    }
    let _ = writeln!(
        h,
        "<h2>Files</h2><ul><li><a href=\"data/{id}.summary.json\">summary.json</a></li><li><a href=\"data/{id}.verdicts.json\">verdicts.json</a></li>\
         <li><a href=\"data/{id}.schedule.resolved.toml\">schedule.resolved.toml</a></li></ul><p>Run folder: <code>{}</code></p></body></html>",
        esc(&o.folder.display().to_string())
    );
    h
}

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
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut r = Recorded::default();
    // A damaged recording gives the plots what stands before its first bad record.
    skyloop_io::mcap_read::for_each_message(&bytes, |m| r.take(m)).map_err(|why| anyhow::anyhow!("{}: {why}", path.display()))?;
    Ok(r)
}

impl Recorded {
    fn take(&mut self, m: &mcap::Message<'_>) {
        let r = self;
        let Some(v) = skyloop_io::proto::to_json(&m.channel.topic, &m.channel.message_encoding, &m.data, m.log_time) else { return };
        match m.channel.topic.as_str() {
            "/timing" => {
                let t = num(&v, "time_s");
                r.time_s.push(t);
                r.wake_us.push(num(&v, "wake_latency_us"));
                r.exec_us.push(num(&v, "exec_us"));
                r.miss.push(v["deadline_miss"].as_bool().unwrap_or(false) as u8 as f64);
                if let Some(e) = v["e2e_latency_us"].as_f64() {
                    r.e2e.push((t, e));
                }
            }
            "/plant/take_up" => {
                if let Some(e) = v["controller_exec_us"].as_f64() {
                    r.controller_exec.push((num(&v, "time_s"), e));
                }
            }
            "/plant/state" => {
                r.heave.push(num(&v, "heave_accel_mps2"));
                r.pitch.push(num(&v, "pitch_accel_radps2"));
                r.roll_accel.push(num(&v, "roll_accel_radps2"));
                r.roll.push(num(&v, "roll_rad"));
                r.yaw.push(num(&v, "yaw_rate_radps"));
            }
            "/controller/command" => {
                for (i, c) in r.current.iter_mut().enumerate() {
                    c.push(v["current_cmd_a"][i].as_f64().unwrap_or(f64::NAN));
                }
                r.plant_failsafe.push(v["plant_failsafe"].as_bool().unwrap_or(false) as u8 as f64);
                r.controller_failsafe.push((v["controller_failsafe"].as_u64().unwrap_or(0) > 0) as u8 as f64);
            }
            _ => {}
        }
    }
}

fn against_time(label: &str, t: &[f64], y: &[f64], every: usize) -> Series {
    Series { label: label.into(), points: t.iter().zip(y).step_by(every.max(1)).map(|(a, b)| (*a, *b)).collect() }
}

/// A histogram of `v` in 1 us bins (counts), for a log-count axis.
fn histogram(label: &str, v: &[f64]) -> Series {
    let top = v.iter().copied().filter(|x| x.is_finite()).fold(0.0f64, f64::max).min(20_000.0);
    let mut bins = vec![0u64; top as usize + 2];
    for x in v.iter().filter(|x| x.is_finite()) {
        let last = bins.len() - 1;
        bins[(x.max(0.0) as usize).min(last)] += 1;
    }
    Series { label: label.into(), points: bins.iter().enumerate().filter(|(_, c)| **c > 0).map(|(b, c)| (b as f64 + 0.5, *c as f64)).collect() }
}

fn draw_case(dir: &Path, id: &str, o: &Outcome) -> Result<Vec<(String, &'static str)>> {
    let mut images = Vec::new();
    let name = format!("{} / {}", o.suite, o.name);
    if let Some(t) = &o.trace {
        let h = [Histories::of_trace(&o.name, t)];
        figures::draw_psd(&h, 1e-3, &dir.join(format!("img/{id}_psd.png")), &name)?;
        images.push((format!("{id}_psd.png"), "body acceleration PSD"));
        figures::draw_roll_yaw(&h, &dir.join(format!("img/{id}_roll_yaw.png")), &name)?;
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
                hist.push(Series { label: format!("floor {q}"), points: vec![(f.max(0.5), 1.0), (f.max(0.5), peak)] });
            }
        }
    }
    let latency = [against_time("plant wake-up", &r.time_s, &r.wake_us, every), Series { label: "end-to-end".into(), points: r.e2e.iter().step_by(every).copied().collect() }];
    let exec = [against_time("plant", &r.time_s, &r.exec_us, every), Series { label: "controller".into(), points: r.controller_exec.iter().step_by(every).copied().collect() }];
    let offset = |v: &[f64], k: f64| -> Vec<f64> { v.iter().map(|x| x + k).collect() };
    let can = o.summary.as_ref().is_some_and(|s| s["transport"] == "can");
    let events = [
        against_time("deadline miss", &r.time_s, &r.miss, 1),
        against_time("plant fail-safe", &r.time_s, &offset(&r.plant_failsafe, 2.0), 1),
        against_time(if can { "controller fail-safe (link on CAN)" } else { "controller fail-safe" }, &r.time_s, &offset(&r.controller_failsafe, 4.0), 1),
    ];
    plot::grid(&dir.join(format!("img/{id}_timing.png")), &format!("{name}: timing"), &[
        Panel { title: "wake-up latency histogram, with the machine's floor", x_label: "latency (us)", y_label: "cycles", series: &hist, log_y: true, ..Default::default() },
        Panel { title: "latency against time", x_label: "time (s)", y_label: "latency (us)", series: &latency, ..Default::default() },
        Panel { title: "execution time per task", x_label: "time (s)", y_label: "execution (us)", series: &exec, ..Default::default() },
        Panel { title: "events: 1 above each baseline while it holds", x_label: "time (s)", y_label: "miss 0-1, plant 2-3, controller 4-5", series: &events, ..Default::default() },
    ], 2)?;
    images.push((format!("{id}_timing.png"), "timing"));
    let h = [Histories { label: o.name.clone(), time_s: &r.time_s, heave_accel_mps2: &r.heave, pitch_accel_radps2: &r.pitch, roll_accel_radps2: &r.roll_accel, roll_rad: &r.roll, yaw_rate_radps: &r.yaw }];
    if r.heave.len() == r.time_s.len() && r.heave.len() > 4096 {
        figures::draw_psd(&h, 1e-3, &dir.join(format!("img/{id}_psd.png")), &name)?;
        images.push((format!("{id}_psd.png"), "body acceleration PSD"));
    }
    if r.roll.len() == r.time_s.len() {
        figures::draw_roll_yaw(&h, &dir.join(format!("img/{id}_roll_yaw.png")), &name)?;
        images.push((format!("{id}_roll_yaw.png"), "roll angle and yaw rate"));
    }
    if r.current[0].len() == r.time_s.len() {
        // One second from the middle of the run: the currents switch too fast to read over more.
        let end = r.time_s.last().copied().unwrap_or(0.0);
        let (t0, t1) = if end > 1.0 { (end / 2.0 - 0.5, end / 2.0 + 0.5) } else { (0.0, end) };
        let currents: Vec<Series> = ["fl", "fr", "rl", "rr"]
            .iter()
            .enumerate()
            .map(|(i, c)| Series { label: (*c).into(), points: r.time_s.iter().zip(&r.current[i]).filter(|(t, _)| (t0..=t1).contains(*t)).map(|(t, v)| (*t, *v)).collect() })
            .collect();
        plot::panels(&dir.join(format!("img/{id}_currents.png")), &format!("{name}: damper currents applied"), &[Panel {
            title: "current commands by corner, one second from the middle of the run",
            x_label: "time (s)",
            y_label: "current (A)",
            series: &currents,
            ..Default::default()
        }])?;
        images.push((format!("{id}_currents.png"), "damper currents"));
    }
    Ok(images)
}

/// The figures the statistics page draws as histograms, with their units.
const HISTOGRAMS: [(&str, &str); 3] =
    [("ride.body_accel_wk_rms_mps2", "Wk RMS (m/s^2)"), ("ride.roll_angle_peak_rad", "roll peak (rad)"), ("ride.tire_load_rms_n", "tyre load RMS (N)")];

/// `stats.html`, `stats.json` and one histogram picture per swept case.
fn write_stats(dir: &Path, groups: &[Group]) -> Result<()> {
    std::fs::write(dir.join("stats.json"), serde_json::to_string_pretty(groups)? + "\n").with_context(|| format!("{}: cannot write", dir.display()))?;
    let mut h = head("skyloop test: statistics");
    h += "<h1>Statistics over the seeds</h1><p>Mean, sample standard deviation and the 95 % confidence interval of the mean (Student's t); \
          the change against passive is the mean of each seed's relative change, with its interval.</p>";
    let mut bases: Vec<(&str, &str)> = groups.iter().map(|g| (g.suite.as_str(), g.base.as_str())).collect();
    bases.dedup();
    for (suite, base) in bases {
        let members: Vec<&Group> = groups.iter().filter(|g| g.suite == suite && g.base == base).collect();
        let _ = write!(h, "<h2>{} / {}</h2><table><tr><th>group</th><th>seeds</th><th>figure</th><th>mean</th><th>sd</th><th>95 % interval</th><th>change against passive</th></tr>", esc(suite), esc(base));
        for g in &members {
            for f in &g.figures {
                let v = &f.value;
                let change = f.change_vs_passive.map(|c| format!("{:+.1} % [{:+.1}, {:+.1}]", c.mean * 100.0, c.low * 100.0, c.high * 100.0)).unwrap_or_else(|| "-".into());
                let _ = write!(h, "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>[{}, {}]</td><td>{change}</td></tr>", esc(&g.label), g.seeds, esc(&f.metric), sig(v.mean), sig(v.sd), sig(v.low), sig(v.high));
            }
        }
        h += "</table>";
        let file = format!("img/stats_{suite}__{base}.png");
        let series: Vec<Vec<Series>> = HISTOGRAMS
            .iter()
            .map(|(m, _)| {
                let found: Vec<(&str, &[f64])> = members.iter().filter_map(|g| g.figures.iter().find(|f| f.metric == *m).map(|f| (g.label.as_str(), f.values.as_slice()))).collect();
                // One set of bins for every group, so their spreads compare.
                let range = found.iter().flat_map(|(_, v)| v.iter()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
                found.iter().map(|(label, v)| binned(label, v, range)).collect()
            })
            .collect();
        let panels: Vec<Panel> = HISTOGRAMS
            .iter()
            .zip(&series)
            .map(|((_, unit), s)| Panel { title: "seeds per bin, one line per group", x_label: unit, y_label: "seeds", series: s, ..Default::default() })
            .collect();
        plot::grid(&dir.join(&file), &format!("{suite} / {base}: spread over the seeds"), &panels, 3)?;
        let _ = write!(h, "<img src=\"{file}\" alt=\"histograms\">");
    }
    h += "</body></html>\n";
    std::fs::write(dir.join("stats.html"), h).with_context(|| format!("{}: cannot write", dir.display()))
}

/// A histogram of `v` in 24 equal bins over `(lo, hi)`, as the outline of its bars.
fn binned(label: &str, v: &[f64], (lo, hi): (f64, f64)) -> Series {
    const BINS: usize = 24;
    let width = ((hi - lo) / BINS as f64).max(f64::MIN_POSITIVE);
    let mut counts = [0u32; BINS];
    for x in v {
        counts[(((x - lo) / width) as usize).min(BINS - 1)] += 1;
    }
    let mut points = vec![(lo, 0.0)];
    for (i, c) in counts.iter().enumerate() {
        let (a, b) = (lo + i as f64 * width, lo + (i + 1) as f64 * width);
        points.extend([(a, *c as f64), (b, *c as f64)]);
    }
    points.push((hi, 0.0));
    Series { label: label.into(), points }
}
