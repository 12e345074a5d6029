//! `cargo bench -p skyloop-plant`: the cost of one 1 ms plant step with four MR
//! dampers and all substeps, and the real-time factor it implies on one core.
//!
//! Printed beside it, measured in the same run: the same step with passive
//! dampers (the mechanics alone) and the scenario's input (road lookup and driver).

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use skyloop_plant::damper::{Damper, MrParams};
use skyloop_plant::manoeuvre::{Manoeuvre, Scenario};
use skyloop_plant::road::{Profile, Road, RoadClass, Surface};
use skyloop_plant::vehicle::{Input, IntegrationParams, Plant};
use skyloop_plant::vehicle_params::VehicleParams;

const BATCH: usize = 2_000;
const BATCHES: usize = 200;
const GOAL_NS: f64 = 5_000.0;

fn params(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("params")
        .join(name)
}

/// Median and 99th percentile of per-step nanoseconds over `BATCHES` batches.
fn measure(mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..BATCH * 5 {
        f();
    }
    let mut per_step: Vec<f64> = (0..BATCHES)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..BATCH {
                f();
            }
            t.elapsed().as_nanos() as f64 / BATCH as f64
        })
        .collect();
    per_step.sort_by(f64::total_cmp);
    (per_step[BATCHES / 2], per_step[BATCHES * 99 / 100])
}

fn main() {
    let v = VehicleParams::load(&params("light_bus.toml")).expect("vehicle");
    let mr = MrParams::load(&params("mr_damper_paper_table1.toml")).expect("damper");
    let integration = IntegrationParams::default();
    let profile = Profile::iso8608(
        RoadClass::C,
        1,
        -v.wheelbase_m(),
        2000.0,
        v.front.track_m,
        1.0,
    );
    let sc = Scenario {
        road: Road {
            surface: Surface::Random(profile),
            wheelbase_m: v.wheelbase_m(),
        },
        speed_mps: 80.0 / 3.6,
        manoeuvre: Manoeuvre::paper_snaking(),
    };
    // Inputs of a real drive, precomputed so that only the step is timed.
    let inputs: Vec<Input> = {
        let plant = Plant::new(v, [Damper::Mr(mr); 4], integration);
        let mut s = plant.static_equilibrium(1.0);
        (0..60_000)
            .map(|k| {
                let i = 1.0 + (k as f64 * 0.003).sin();
                let input = sc.input(s.time_s, 1e-3, &s, [i, i, 2.0 - i, 2.0 - i]);
                plant.step(&mut s, &input);
                input
            })
            .collect()
    };

    println!(
        "skyloop-plant step, {} substeps of {} us, {BATCHES} batches of {BATCH} steps",
        integration.substeps,
        integration.step_s / integration.substeps as f64 * 1e6
    );
    println!(
        "{:<44} {:>10} {:>10} {:>14}",
        "", "p50 ns", "p99 ns", "x real time"
    );
    let row = |name: &str, (p50, p99): (f64, f64)| {
        println!("{name:<44} {p50:>10.0} {p99:>10.0} {:>14.0}", 1e6 / p50);
    };

    let mr_plant = Plant::new(v, [Damper::Mr(mr); 4], integration);
    let mut s = mr_plant.static_equilibrium(1.0);
    let mut k = 0;
    let mr_step = measure(|| {
        mr_plant.step(&mut s, black_box(&inputs[k % inputs.len()]));
        k += 1;
        if k % inputs.len() == 0 {
            s = mr_plant.static_equilibrium(1.0);
        }
    });
    black_box(s);
    row("plant step, four MR dampers (Table 1)", mr_step);

    let passive = Plant::passive(v, integration);
    let mut s = passive.static_equilibrium(0.0);
    let mut k = 0;
    let passive_step = measure(|| {
        passive.step(&mut s, black_box(&inputs[k % inputs.len()]));
        k += 1;
        if k % inputs.len() == 0 {
            s = passive.static_equilibrium(0.0);
        }
    });
    black_box(s);
    row("baseline: plant step, passive dampers", passive_step);

    let s = mr_plant.static_equilibrium(1.0);
    let mut t = 0.0;
    let input_cost = measure(|| {
        black_box(sc.input(t, 1e-3, &s, [1.0; 4]));
        t = (t + 1e-3) % 50.0;
    });
    row("scenario input (road lookup, driver)", input_cost);

    let verdict = if mr_step.0 <= GOAL_NS {
        "meets"
    } else {
        "misses"
    };
    println!(
        "MR step p50 {:.2} us: {verdict} the goal of {:.1} us ({:.0}x real time on one core)",
        mr_step.0 / 1e3,
        GOAL_NS / 1e3,
        1e6 / GOAL_NS
    );
}
