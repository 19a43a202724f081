//! Behaviour of the signal field, the sensor model and the mis-ordering calibration, through
//! the public API only.

use rand::RngExt;
use swarmrank_agent::map::{MapFrame, Node, PatrolGraph};
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::field::{
    BetaField, BetaFieldParams, Calibration, CalibrationError, Centre, GaussianSensor,
    MisorderDefinition, PAPER_LEVELS, SignalField, Units, normal_cdf, true_ranking,
};

/// 40 nodes scattered over a 30 m × 20 m area (positions from a fixed seed, no edges: the
/// field only looks at positions).
fn scattered(n: usize) -> PatrolGraph {
    let mut rng = rng_for(1234, Stream::Movement);
    let nodes = (0..n)
        .map(|id| Node {
            id,
            x: rng.random_range(0.0..30.0),
            y: rng.random_range(0.0..20.0),
        })
        .collect();
    let frame = MapFrame {
        image_width_px: 600,
        image_height_px: 400,
        resolution: 0.05,
        offset_x: 0.0,
        offset_y: 0.0,
    };
    PatrolGraph::new("scattered", frame, nodes, Vec::new())
}

fn field(seed: u64, params: &BetaFieldParams) -> BetaField {
    BetaField::new(&scattered(40), params, &mut rng_for(seed, Stream::Field)).unwrap()
}

#[test]
fn beta_values_lie_in_unit_interval_and_look_like_beta_5_5() {
    let mut all = Vec::new();
    for seed in 0..50 {
        let f = field(seed, &BetaFieldParams::default());
        assert_eq!(f.node_count(), 40);
        assert_eq!(f.units(), Units::Severity);
        assert!(f.values().iter().all(|&v| (0.0..=1.0).contains(&v)));
        all.extend_from_slice(f.values());
    }
    // Beta(5, 5): mean 0.5, variance 1/44 ≈ 0.0227. 2000 samples: se(mean) ≈ 0.0034.
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let var = all.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    assert!((mean - 0.5).abs() < 0.015, "mean {mean}");
    assert!((var - 1.0 / 44.0).abs() < 0.003, "variance {var}");
}

#[test]
fn closer_nodes_never_have_lower_values() {
    let g = scattered(40);
    for params in [
        BetaFieldParams::default(),
        BetaFieldParams {
            centre: Centre::RandomNode,
            ..Default::default()
        },
        BetaFieldParams {
            centre: Centre::At { x: 3.0, y: 17.0 },
            ..Default::default()
        },
    ] {
        for seed in 0..10 {
            let f = BetaField::new(&g, &params, &mut rng_for(seed, Stream::Field)).unwrap();
            let (cx, cy) = f.centre();
            let dist = |i: usize| (g.node(i).x - cx).hypot(g.node(i).y - cy);
            for i in 0..40 {
                for j in 0..40 {
                    if dist(i) < dist(j) {
                        assert!(f.true_value(i) >= f.true_value(j), "{params:?} seed {seed}");
                    }
                }
            }
            // The ranking's first node is the one nearest the centre.
            assert_eq!(true_ranking(&f)[0], g.nearest_node(cx, cy).unwrap());
        }
    }
}

#[test]
fn random_centres_land_where_documented() {
    let g = scattered(40);
    for seed in 0..20 {
        let f = field(seed, &BetaFieldParams::default());
        let (cx, cy) = f.centre();
        let xs = g.nodes().iter().map(|n| n.x);
        let ys = g.nodes().iter().map(|n| n.y);
        assert!(cx >= xs.clone().fold(f64::MAX, f64::min));
        assert!(cx <= xs.fold(f64::MIN, f64::max));
        assert!(cy >= ys.clone().fold(f64::MAX, f64::min));
        assert!(cy <= ys.fold(f64::MIN, f64::max));

        let on_node = field(
            seed,
            &BetaFieldParams {
                centre: Centre::RandomNode,
                ..Default::default()
            },
        );
        let (nx, ny) = on_node.centre();
        assert!(g.nodes().iter().any(|n| n.x == nx && n.y == ny));
    }
}

#[test]
fn same_seed_same_field_different_seed_different_field() {
    let p = BetaFieldParams::default();
    assert_eq!(field(7, &p), field(7, &p));
    assert_ne!(field(7, &p).values(), field(8, &p).values());
    assert_ne!(field(7, &p).centre(), field(8, &p).centre());
}

#[test]
fn sensor_noise_has_the_requested_mean_and_variance() {
    let sensor = GaussianSensor::new(0.2).unwrap();
    let mut rng = rng_for(99, Stream::SensorNoise);
    let n = 200_000;
    let xs: Vec<f64> = (0..n).map(|_| sensor.measure(0.6, &mut rng)).collect();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // se(mean) = 0.2/√2e5 ≈ 4.5e-4; se(var) ≈ 0.04·√(2/2e5) ≈ 1.3e-4.
    assert!((mean - 0.6).abs() < 2e-3, "mean {mean}");
    assert!((var - 0.04).abs() < 1e-3, "variance {var}");
    // Not clamped: with σ = 0.2 around 0.6 some readings leave [0, 1].
    assert!(xs.iter().any(|&x| x > 1.0));

    let exact = GaussianSensor::new(0.0).unwrap();
    assert_eq!(exact.measure(0.6, &mut rng), 0.6);
}

#[test]
fn normal_cdf_known_values() {
    assert_eq!(normal_cdf(0.0), 0.5);
    assert!((normal_cdf(-1.0) - 0.158655254).abs() < 1e-9);
    assert!((normal_cdf(-2.0) - 0.022750132).abs() < 1e-9);
    assert!((normal_cdf(-3.0) - 0.001349898).abs() < 1e-9);
}

fn calibration(def: MisorderDefinition) -> Calibration {
    // Fewer draws than the default keeps the debug-build test quick; the properties tested
    // hold for any number of draws.
    Calibration::new(40, 5.0, 5.0, 100, def, &mut rng_for(5, Stream::Calibration)).unwrap()
}

#[test]
fn calibration_curve_starts_at_zero_rises_and_approaches_half() {
    let c = calibration(MisorderDefinition::BayesError);
    assert_eq!(c.misorder_at(0.0), 0.0);
    let sigmas: Vec<f64> = (0..40).map(|i| 1e-3 * 1.3_f64.powi(i)).collect();
    let curve = c.curve(&sigmas);
    assert!(curve.windows(2).all(|w| w[1].1 > w[0].1), "not increasing");
    assert!(curve.iter().all(|&(_, p)| (0.0..0.5).contains(&p)));
    assert!(c.misorder_at(1e-4) < 1e-3);
    assert!(c.misorder_at(100.0) > 0.499);
}

#[test]
fn sigma_for_inverts_misorder_at() {
    let c = calibration(MisorderDefinition::BayesError);
    for sigma in [0.005, 0.02, 0.05, 0.1, 0.3, 1.0, 5.0] {
        let back = c.sigma_for(c.misorder_at(sigma)).unwrap();
        assert!((back - sigma).abs() < 1e-9 * sigma, "{sigma} -> {back}");
    }
    assert_eq!(c.sigma_for(0.0), Ok(0.0));
    assert_eq!(
        c.sigma_for(0.5),
        Err(CalibrationError::LevelOutOfRange(0.5))
    );
}

#[test]
fn table_is_increasing_and_swap_needs_sqrt2_more_noise() {
    let bayes = calibration(MisorderDefinition::BayesError);
    let swap = bayes
        .clone()
        .with_definition(MisorderDefinition::ReadingSwap);
    let tb = bayes.table(&PAPER_LEVELS).unwrap();
    let ts = swap.table(&PAPER_LEVELS).unwrap();
    assert_eq!(tb[0], (0.0, 0.0));
    assert!(tb.windows(2).all(|w| w[1].1 > w[0].1));
    for ((p, sb), (q, ss)) in tb.iter().zip(&ts).skip(1) {
        assert_eq!(p, q);
        assert!((bayes.misorder_at(*sb) - p).abs() < 1e-12);
        assert!(
            (ss / sb - std::f64::consts::SQRT_2).abs() < 1e-8,
            "{p}: {ss} / {sb}"
        );
    }
}

#[test]
fn calibration_is_reproducible_per_seed() {
    let a = calibration(MisorderDefinition::BayesError);
    let b = calibration(MisorderDefinition::BayesError);
    let c = Calibration::new(
        40,
        5.0,
        5.0,
        100,
        MisorderDefinition::BayesError,
        &mut rng_for(6, Stream::Calibration),
    )
    .unwrap();
    assert_eq!(a.misorder_at(0.05), b.misorder_at(0.05));
    assert_ne!(a.misorder_at(0.05), c.misorder_at(0.05));
    // ...but Monte Carlo noise between seeds is small.
    assert!((a.misorder_at(0.05) - c.misorder_at(0.05)).abs() < 0.01);
}
