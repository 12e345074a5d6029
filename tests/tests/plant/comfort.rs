//! The Wk weighting against the factors published in ISO 2631-1:1997 Table 3.

use skyloop_plant::comfort::{wk_magnitude, wk_weighted_rms};

/// ISO 2631-1 Table 3, Wk column (factor x 1000) at the one-third-octave centres.
const ISO_2631_WK: [(f64, f64); 20] = [
    (0.5, 418.0),
    (0.63, 459.0),
    (0.8, 477.0),
    (1.0, 482.0),
    (1.25, 484.0),
    (1.6, 494.0),
    (2.0, 531.0),
    (2.5, 631.0),
    (3.15, 804.0),
    (4.0, 967.0),
    (5.0, 1039.0),
    (6.3, 1054.0),
    (8.0, 1036.0),
    (10.0, 988.0),
    (12.5, 902.0),
    (16.0, 768.0),
    (20.0, 636.0),
    (25.0, 513.0),
    (31.5, 405.0),
    (40.0, 314.0),
];

#[test]
fn wk_matches_the_published_weighting_factors() {
    for (f, factor) in ISO_2631_WK {
        let ours = wk_magnitude(f) * 1000.0;
        // The table rounds to three digits and uses nominal band centres: 2 %.
        assert!(
            (ours / factor - 1.0).abs() < 0.02,
            "{f} Hz: {ours:.1} vs {factor}"
        );
    }
}

#[test]
fn weighted_rms_of_a_sine_is_its_rms_times_the_factor() {
    // 5 Hz, 1 m/s^2 amplitude, an integer number of cycles: rms 0.7071 * 1.039.
    let dt = 1e-3;
    let x: Vec<f64> = (0..20000)
        .map(|k| (2.0 * std::f64::consts::PI * 5.0 * k as f64 * dt).sin())
        .collect();
    let rms = wk_weighted_rms(&x, dt);
    let expected = std::f64::consts::FRAC_1_SQRT_2 * wk_magnitude(5.0);
    assert!((rms - expected).abs() < 1e-9, "{rms} vs {expected}");
    assert!((wk_magnitude(5.0) - 1.039).abs() < 0.01);
}

/// The steady-state gain of the running filter at `f` Hz, from a long sine's output RMS.
fn filter_gain(f_hz: f64) -> f64 {
    use skyloop_plant::comfort::WkFilter;
    let dt = 1e-3;
    let mut wk = WkFilter::new(dt);
    let settle = (20.0 / 0.4 / dt) as usize; // twenty periods of the slowest corner
    let n = (200.0 / f_hz / dt).max(20000.0) as usize;
    let mut sum = 0.0;
    for k in 0..settle + n {
        let y = wk.push((2.0 * std::f64::consts::PI * f_hz * k as f64 * dt).sin());
        if k >= settle {
            sum += y * y;
        }
    }
    (sum / n as f64).sqrt() * std::f64::consts::SQRT_2
}

#[test]
fn running_filter_matches_the_published_weighting_factors() {
    for (f, factor) in ISO_2631_WK {
        let ours = filter_gain(f) * 1000.0;
        assert!(
            (ours / factor - 1.0).abs() < 0.02,
            "{f} Hz: {ours:.1} vs {factor}"
        );
        // And the exact analog magnitude, tighter: the digital sections' own error.
        assert!(
            (filter_gain(f) / wk_magnitude(f) - 1.0).abs() < 0.01,
            "{f} Hz: {} vs {}",
            filter_gain(f),
            wk_magnitude(f)
        );
    }
}

#[test]
fn running_rms_of_broadband_noise_matches_the_exact_frequency_weighting() {
    use skyloop_plant::comfort::WkFilter;
    // White noise from a fixed LCG, integrated once so that its spectrum falls off
    // like a body's: the whole Wk band carries energy.
    let dt = 1e-3;
    let mut seed = 12345u64;
    let mut level = 0.0;
    let x: Vec<f64> = (0..120_000)
        .map(|_| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            level = 0.995 * level + u;
            level
        })
        .collect();
    let exact = wk_weighted_rms(&x, dt);
    let mut wk = WkFilter::new(dt);
    x.iter().for_each(|&a| {
        wk.push(a);
    });
    assert!(
        (wk.rms() / exact - 1.0).abs() < 0.01,
        "running {} vs exact {exact}",
        wk.rms()
    );
}
