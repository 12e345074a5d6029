//! Roads against ISO 8608: the generated profile's PSD, estimated by Welch's
//! method, must follow its class over 0.05 to 2 cycle/m.

use skyloop_plant::road::{Profile, Road, RoadClass, Surface, Tracks};
use skyloop_plant::spectrum::welch;
use skyloop_tests::fit_line;

/// ISO 8608 Table 1: lower limit, geometric mean and upper limit of Gd(n0), 1e-6 m^3.
const ISO_8608_CLASSES: [(char, f64, f64, f64); 8] = [
    ('A', 0.0, 16.0, 32.0),
    ('B', 32.0, 64.0, 128.0),
    ('C', 128.0, 256.0, 512.0),
    ('D', 512.0, 1024.0, 2048.0),
    ('E', 2048.0, 4096.0, 8192.0),
    ('F', 8192.0, 16384.0, 32768.0),
    ('G', 32768.0, 65536.0, 131072.0),
    ('H', 131072.0, 262144.0, 524288.0),
];

/// Fits `log Gd = a + b log n` over 0.05 to 2 cycle/m; returns (slope, Gd(0.1)).
fn fit(track: &[f64], spacing_m: f64) -> (f64, f64) {
    let psd = welch(track, spacing_m, 8192);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for (n, g) in psd.frequency.iter().zip(&psd.psd) {
        if (0.05..=2.0).contains(n) {
            x.push(n.log10());
            y.push(g.log10());
        }
    }
    let (a, b) = fit_line(&x, &y);
    (b, 10f64.powf(a + b * 0.1f64.log10()))
}

#[test]
fn profiles_follow_their_iso_8608_class() {
    for (name, lo, mean, hi) in ISO_8608_CLASSES {
        let class = RoadClass::parse(&name.to_string()).unwrap();
        assert_eq!(class.gd_n0_m3(), mean * 1e-6);
        let p = Profile::iso8608(class, 42, 0.0, 4000.0, 1.7, 1.0);
        for (side, track) in [("left", p.left_m()), ("right", p.right_m())] {
            let (slope, gd) = fit(track, p.spacing_m());
            eprintln!(
                "class {name} {side}: slope {slope:.3}, Gd(n0) {:.1}e-6 m^3 (class mean {mean})",
                gd * 1e6
            );
            assert!(
                (slope + 2.0).abs() < 0.1,
                "class {name} {side}: slope {slope}"
            );
            assert!(
                gd > lo * 1e-6 && gd < hi * 1e-6,
                "class {name} {side}: Gd(n0) {gd}"
            );
            // Tighter than the band: the generator aims at the class mean.
            assert!(
                (gd / (mean * 1e-6)).log2().abs() < 0.25,
                "class {name} {side}: Gd(n0) {gd}"
            );
        }
    }
}

#[test]
fn same_seed_same_road_other_seed_other_road() {
    let a = Profile::iso8608(RoadClass::C, 7, 0.0, 500.0, 1.7, 1.0);
    let b = Profile::iso8608(RoadClass::C, 7, 0.0, 500.0, 1.7, 1.0);
    let c = Profile::iso8608(RoadClass::C, 8, 0.0, 500.0, 1.7, 1.0);
    assert_eq!(a.left_m(), b.left_m());
    assert_ne!(a.left_m(), c.left_m());
}

#[test]
fn left_and_right_share_long_waves_not_short_ones() {
    let p = Profile::iso8608(RoadClass::C, 3, 0.0, 4000.0, 1.7, 1.0);
    // Correlation after a band split by moving averages: long (> 20 m) and short (< 1 m).
    let smooth = |x: &[f64], w: usize| -> Vec<f64> {
        x.windows(w)
            .map(|s| s.iter().sum::<f64>() / w as f64)
            .collect()
    };
    let corr = |a: &[f64], b: &[f64]| {
        let n = a.len().min(b.len());
        let (a, b) = (&a[..n], &b[..n]);
        let ma = a.iter().sum::<f64>() / n as f64;
        let mb = b.iter().sum::<f64>() / n as f64;
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    let long_l = smooth(p.left_m(), 1000);
    let long_r = smooth(p.right_m(), 1000);
    let high = |x: &[f64]| -> Vec<f64> {
        let s = smooth(x, 25);
        x[12..12 + s.len()]
            .iter()
            .zip(&s)
            .map(|(a, b)| a - b)
            .collect()
    };
    let c_long = corr(&long_l, &long_r);
    let c_short = corr(&high(p.left_m()), &high(p.right_m()));
    eprintln!("left/right correlation: long waves {c_long:.3}, short waves {c_short:.3}");
    assert!(c_long > 0.7, "{c_long}");
    assert!(c_short.abs() < 0.3, "{c_short}");
}

#[test]
fn rear_tracks_are_the_front_ones_one_wheelbase_later() {
    let p = Profile::iso8608(RoadClass::B, 5, -3.3, 300.0, 1.7, 1.0);
    let road = Road {
        surface: Surface::Random(p),
        wheelbase_m: 3.3,
    };
    for k in 0..1000 {
        let x = 0.137 * k as f64;
        let now = road.heights_m(x);
        let later = road.heights_m(x + 3.3);
        assert_eq!(now[0], later[2]);
        assert_eq!(now[1], later[3]);
    }
}

#[test]
fn bump_pothole_and_sine_have_their_stated_shapes() {
    let bump = Road {
        surface: Surface::Bump {
            at_m: 10.0,
            length_m: 0.5,
            height_m: 0.08,
            tracks: Tracks::Both,
        },
        wheelbase_m: 3.0,
    };
    assert!((bump.track_height_m(10.25, false) - 0.08).abs() < 1e-12);
    assert_eq!(bump.track_height_m(9.99, true), 0.0);
    assert_eq!(bump.track_height_m(10.51, true), 0.0);
    let hole = Road {
        surface: Surface::Pothole {
            at_m: 5.0,
            length_m: 0.6,
            depth_m: 0.05,
            edge_m: 0.05,
            tracks: Tracks::Left,
        },
        wheelbase_m: 3.0,
    };
    assert!((hole.track_height_m(5.3, false) + 0.05).abs() < 1e-12);
    assert_eq!(
        hole.track_height_m(5.3, true),
        0.0,
        "right track misses a left-track hole"
    );
    assert!(
        (hole.track_height_m(5.025, false) + 0.025).abs() < 1e-12,
        "half depth mid-edge"
    );
    let sine = Road {
        surface: Surface::Sine {
            amplitude_m: 0.01,
            wavelength_m: 4.0,
        },
        wheelbase_m: 3.0,
    };
    assert!((sine.track_height_m(1.0, false) - 0.01).abs() < 1e-12);
    assert!((sine.track_height_m(3.0, true) + 0.01).abs() < 1e-12);
}
