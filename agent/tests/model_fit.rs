//! The learned model (docs/model.md §13–§14): type-II ML recovers a known κ from a field drawn from
//! the GMRF itself, agents learn κ and the noise σ while patrolling, robust GBP equals plain
//! GBP bit for bit when no residual exceeds the threshold, a stuck robot is discounted and
//! reported, a robot with a noisier sensor gets its own noise scale, a retuned GBP state
//! converges to the exact solve of its new model, and the
//! estimate is unit-invariant (d → c·d with κ → c·κ).

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use swarmrank_agent::estimate::{
    Calibration, FitSettings, GbpParams, GbpState, RobustKernel, Schedule, exact_solve, ml_kappa,
};
use swarmrank_agent::machine::{Agent, AgentParams, EstimatorKind};
use swarmrank_agent::map::{Edge, PatrolGraph, embedded};
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};
use swarmrank_agent::wire::Envelope;

const RUN: u64 = 91;

fn graph(name: &str) -> PatrolGraph {
    embedded::load(name).expect("embedded map").graph
}

/// A draw from the intrinsic GMRF with precision κ L (inverse-distance weights), each
/// component's mean removed: sample with the Cholesky factor of κ L + ε I.
fn gmrf_field(g: &PatrolGraph, kappa: f64, rng: &mut StdRng) -> Vec<f64> {
    let n = g.node_count();
    let mut a = DMatrix::<f64>::identity(n, n) * (1e-6 * kappa);
    for e in g.edges().iter().filter(|e| e.a != e.b) {
        let w = kappa / e.length_m;
        a[(e.a, e.a)] += w;
        a[(e.b, e.b)] += w;
        a[(e.a, e.b)] -= w;
        a[(e.b, e.a)] -= w;
    }
    let l = a.cholesky().expect("positive definite").l();
    let std = Normal::new(0.0, 1.0).unwrap();
    let z = DVector::from_iterator(n, (0..n).map(|_| std.sample(rng)));
    let x = l
        .transpose()
        .solve_upper_triangular(&z)
        .expect("triangular");
    let label = g.components();
    let mut out: Vec<f64> = x.iter().copied().collect();
    for c in 0..=label.iter().copied().max().unwrap_or(0) {
        let members: Vec<usize> = (0..n).filter(|&i| label[i] == c).collect();
        let mean = members.iter().map(|&i| out[i]).sum::<f64>() / members.len() as f64;
        for &i in &members {
            out[i] -= mean;
        }
    }
    out
}

#[test]
fn type_ii_ml_recovers_a_known_kappa_from_a_gmrf_field() {
    let g = graph("broughton");
    let (kappa, sigma, reads) = (450.0f64, 0.05f64, 4.0f64);
    let mut rng = StdRng::seed_from_u64(3);
    let noise = Normal::new(0.0, sigma / reads.sqrt()).unwrap();
    let draws = 16;
    let mut log_err = 0.0;
    for _ in 0..draws {
        let x = gmrf_field(&g, kappa, &mut rng);
        let p = reads / (sigma * sigma);
        let unaries: Vec<(f64, f64)> = x
            .iter()
            .map(|&v| (p, p * (v + noise.sample(&mut rng))))
            .collect();
        let fit = ml_kappa(
            &g,
            &GbpParams::default(),
            &unaries,
            kappa / 1e3,
            kappa * 1e3,
        )
        .unwrap();
        assert!(!fit.at_bracket_edge, "{fit:?}");
        log_err += (fit.kappa / kappa).ln();
    }
    // 162 degrees of freedom per draw: sd of ln κ̂ ≈ √(2/162) = 0.11, of the mean of 16 ≈ 0.03.
    let mean = log_err / draws as f64;
    assert!(mean.abs() < 0.1, "mean ln(κ̂/κ) = {mean}");
}

/// `graph` with every edge length multiplied by `c`.
fn scaled(g: &PatrolGraph, c: f64) -> PatrolGraph {
    let edges: Vec<Edge> = g
        .edges()
        .iter()
        .map(|e| Edge {
            length_m: e.length_m * c,
            ..e.clone()
        })
        .collect();
    PatrolGraph::new(g.name(), g.frame().clone(), g.nodes().to_vec(), edges)
}

#[test]
fn ml_kappa_is_unit_invariant() {
    let g = graph("cumberland");
    let mut rng = StdRng::seed_from_u64(8);
    let x = gmrf_field(&g, 300.0, &mut rng);
    let unaries: Vec<(f64, f64)> = x.iter().map(|&v| (100.0, 100.0 * v)).collect();
    let p = GbpParams::default();
    let a = ml_kappa(&g, &p, &unaries, 1.0, 1e5).unwrap();
    let g10 = scaled(&g, 10.0);
    let b = ml_kappa(&g10, &p, &unaries, 10.0, 1e6).unwrap();
    assert!((b.kappa / a.kappa / 10.0 - 1.0).abs() < 0.02, "{a:?} {b:?}");
}

#[test]
fn a_retuned_gbp_state_converges_to_the_exact_solve_of_its_new_model() {
    let g = graph("cumberland");
    let unaries: Vec<(f64, f64)> = (0..g.node_count())
        .map(|i| {
            if i % 3 == 0 {
                (50.0, 50.0 * (i as f64 / 40.0))
            } else {
                (0.0, 0.0)
            }
        })
        .collect();
    let mut state = GbpState::new(&g, GbpParams::default()).unwrap();
    state.set_unaries(&unaries).unwrap();
    state.run_until_converged(1e-12, 100_000);
    let retuned = GbpParams {
        kappa: 450.0,
        ..GbpParams::default()
    };
    state.set_params(&g, retuned).unwrap();
    assert!(state.run_until_converged(1e-12, 100_000).converged());
    let exact = exact_solve(&g, &retuned, &unaries).unwrap();
    for (e, b) in exact.iter().zip(state.estimates()) {
        assert!((e.mean().unwrap() - b.mean().unwrap()).abs() < 1e-6);
    }
}

fn params(id: u16, team: usize, fit: FitSettings, kappa: f64, precision: f64) -> AgentParams {
    AgentParams {
        id,
        team_size: team,
        run_id: RUN,
        seed: 5,
        patrol: PatrolKind::Rand,
        patrol_params: PatrolParams::default(),
        measurement_precision: precision,
        gbp: GbpParams {
            kappa,
            ..GbpParams::default()
        },
        fit,
        schedule: Schedule::PerMeasurement(3),
        relay: true,
        relay_cap: 64,
        anti_entropy_every: 0,
        anti_entropy_cap: 0,
        fusion: Default::default(),
    }
}

/// A team on an ideal channel: robot r visits a fixed pseudo-random node each step and reads
/// `read(r, node, step)`; every envelope reaches every other robot within the step.
fn run_team(
    g: &PatrolGraph,
    team: usize,
    steps: u64,
    make: impl Fn(u16) -> AgentParams,
    read: impl Fn(usize, usize, u64) -> f64,
) -> Vec<Agent> {
    let ctx = PatrolContext::new(g, &vec![1.0; g.edge_count()], team).expect("context");
    let mut agents: Vec<Agent> = (0..team)
        .map(|r| Agent::new(&Arc::clone(&ctx), make(r as u16)).expect("agent"))
        .collect();
    let n = g.node_count() as u64;
    let mut out: Vec<Envelope> = Vec::new();
    for step in 1..=steps {
        for r in 0..team {
            let node = ((r as u64 * 7919 + step * 104_729) % n) as usize;
            out.clear();
            agents[r].on_arrival(step, node, read(r, node, step), &mut out);
            for env in &out {
                for (o, a) in agents.iter_mut().enumerate() {
                    if o != r {
                        a.on_message(step, env);
                    }
                }
            }
        }
    }
    agents
}

/// A smooth field in [0, 1] over the graph's nodes.
fn smooth_field(g: &PatrolGraph) -> Vec<f64> {
    let (x0, y0) = (g.nodes()[0].x, g.nodes()[0].y);
    g.nodes()
        .iter()
        .map(|p| 0.5 + 0.45 * (0.15 * (p.x - x0) + 0.1 * (p.y - y0)).sin())
        .collect()
}

#[test]
fn robust_gbp_equals_plain_gbp_when_no_residual_exceeds_the_threshold() {
    let g = graph("cumberland");
    let truth = smooth_field(&g);
    let run = |robust| {
        let fit = FitSettings {
            attribution: Default::default(),
            calibration: Calibration::Fixed,
            robust,
        };
        run_team(
            &g,
            4,
            200,
            |id| params(id, 4, fit, 1.0, 16.0),
            |_, i, _| truth[i],
        )
    };
    let plain = run(RobustKernel::None);
    for kernel in [
        RobustKernel::Huber { k: 1.345 },
        RobustKernel::Dcs { k: 1.345 },
    ] {
        let robust = run(kernel);
        for (p, r) in plain.iter().zip(&robust) {
            assert!(r.fit().refits() > 0, "{kernel:?} never reweighted");
            assert!(r.fit().reliability().iter().all(|&w| w == 1.0));
            assert_eq!(
                p.estimates(EstimatorKind::Gbp),
                r.estimates(EstimatorKind::Gbp)
            );
            assert_eq!(p.model_unaries(), r.model_unaries());
        }
    }
}

fn gbp_sse(a: &Agent, truth: &[f64]) -> f64 {
    a.estimates(EstimatorKind::Gbp)
        .iter()
        .zip(truth)
        .filter_map(|(e, t)| Some((e.mean()? - t).powi(2)))
        .sum()
}

#[test]
fn a_stuck_robot_is_discounted_and_reported() {
    let g = graph("cumberland");
    let truth = smooth_field(&g);
    let noise = |r: usize, i: usize, s: u64| {
        // Deterministic pseudo-noise, uniform of std 0.1 (the configured σ).
        (((r * 31 + i * 17) as u64 * 2_654_435_761 + s * 40_503) % 1000) as f64 / 1000.0 * 0.346
            - 0.173
    };
    let read = |r: usize, i: usize, s: u64| {
        if r == 2 {
            1.0
        } else {
            truth[i] + noise(r, i, s)
        }
    };
    let run = |robust| {
        let fit = FitSettings {
            attribution: Default::default(),
            calibration: Calibration::Fixed,
            robust,
        };
        run_team(&g, 6, 300, |id| params(id, 6, fit, 450.0, 100.0), read)
    };
    let plain = gbp_sse(&run(RobustKernel::None)[0], &truth);
    for kernel in [
        RobustKernel::Huber { k: 1.345 },
        RobustKernel::Dcs { k: 1.345 },
    ] {
        let team = run(kernel);
        let rel = team[0].fit().reliability();
        assert!(
            rel[2] < 0.3,
            "{kernel:?}: stuck robot's reliability {rel:?}"
        );
        assert!(
            rel.iter().enumerate().all(|(r, &w)| r == 2 || w > 0.8),
            "{rel:?}"
        );
        let robust = gbp_sse(&team[0], &truth);
        assert!(
            robust < 0.25 * plain,
            "{kernel:?}: {robust} vs plain {plain}"
        );
    }
}

#[test]
fn agents_learn_kappa_and_sigma_while_patrolling() {
    let g = graph("broughton");
    let kappa = 450.0;
    let mut rng = StdRng::seed_from_u64(21);
    let truth = gmrf_field(&g, kappa, &mut rng);
    // Configured σ = 0.05 (precision 400); the sensor's real σ is 0.1.
    let noise = Normal::new(0.0, 0.1).unwrap();
    let readings: Vec<Vec<f64>> = (0..4 * 400)
        .map(|_| {
            (0..g.node_count())
                .map(|_| noise.sample(&mut rng))
                .collect()
        })
        .collect();
    let fit = FitSettings {
        attribution: Default::default(),
        calibration: Calibration::Auto,
        robust: RobustKernel::None,
    };
    let team = run_team(
        &g,
        4,
        400,
        |id| params(id, 4, fit, 1.0, 400.0),
        |r, i, s| truth[i] + readings[r * 400 + (s as usize - 1)][i],
    );
    for a in &team {
        let (k, sigma) = (a.fit().params().kappa, a.sigma());
        assert!((sigma / 0.1 - 1.0).abs() < 0.1, "σ̂ = {sigma}");
        assert!((k / kappa).ln().abs() < 0.5, "κ̂ = {k}");
        assert!(a.fit().refits() >= 10, "{} refits", a.fit().refits());
    }
    // The model's unaries are the table's entries with each robot's learned variances, and
    // healthy robots learn about the same scale as the team's.
    let a = &team[0];
    let scales = a.fit().robot_noise_scales();
    for &s in scales {
        assert!((s / a.fit().noise_scale() - 1.0).abs() < 0.2, "{s}");
    }
    for (i, &(p, s)) in a.model_unaries().iter().enumerate() {
        let (mut want_p, mut want_s) = (0.0, 0.0);
        for (r, scale) in scales.iter().enumerate() {
            let e = a.table().entry(r, i);
            want_p += e.prec_sum / scale;
            want_s += e.weighted_sum / scale;
        }
        assert_eq!((p, s), (want_p, want_s));
    }
}

#[test]
fn a_robot_with_a_noisier_sensor_gets_its_own_noise_scale() {
    let g = graph("broughton");
    let mut rng = StdRng::seed_from_u64(8);
    let truth = gmrf_field(&g, 450.0, &mut rng);
    // σ = 0.05 as configured for every robot but robot 2, whose readings are 10× as noisy.
    let std = Normal::new(0.0, 1.0).unwrap();
    let z: Vec<f64> = (0..6 * 300 * g.node_count())
        .map(|_| std.sample(&mut rng))
        .collect();
    let fit = FitSettings {
        attribution: Default::default(),
        calibration: Calibration::Auto,
        robust: RobustKernel::None,
    };
    let n = g.node_count();
    let team = run_team(
        &g,
        6,
        300,
        |id| params(id, 6, fit, 1.0, 400.0),
        |r, i, s| {
            let sigma = if r == 2 { 0.5 } else { 0.05 };
            truth[i] + sigma * z[(r * 300 + s as usize - 1) * n + i]
        },
    );
    for a in &team {
        let scales = a.fit().robot_noise_scales();
        // Its variance is 100× the configured one; the others' are the configured ones.
        assert!(scales[2] > 30.0, "noisy robot's scale {}", scales[2]);
        for (r, &s) in scales.iter().enumerate().filter(|(r, _)| *r != 2) {
            assert!((s - 1.0).abs() < 0.3, "robot {r}'s scale {s}");
        }
        // The team's σ is the healthy robots' (the median is not pulled by robot 2).
        assert!((a.sigma() / 0.05 - 1.0).abs() < 0.15, "σ̂ = {}", a.sigma());
    }
}
