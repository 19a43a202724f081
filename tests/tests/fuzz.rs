//! Fuzzing by long proptest runs (issue 5, "Bad input"): the wire decoder and an agent fed
//! hostile messages, the map parsers, the measurement CSV and the TOML configs must never
//! panic or hang, and must refuse bad input with a typed error that says something.
//!
//! Inputs are mostly structure-aware mutations of valid inputs (encoded envelopes with bytes
//! flipped/truncated/extended, real map files with tokens and lines replaced, deleted or
//! duplicated, generated CSV/TOML with lines and words mutated), plus pure random bytes.
//!
//! Each `fuzz_*` test is one target. The default case counts keep this file fast in the normal
//! test suite; `SWARMRANK_FUZZ_CASES=N` runs N cases per target (see `scripts/fuzz.sh`) and
//! `SWARMRANK_FUZZ_SEED=N` replays a run (unset: a fixed seed; `clock`: one drawn from the
//! clock, as `scripts/fuzz.sh` does for long runs). Every target prints
//! `fuzz-target <name>: <n> executions in <t> s`. There are no wall-clock asserts: inputs are
//! size-bounded, and work per case is bounded by counters (GBP iterations per message), so a
//! hang shows as a test that does not finish. `regression_*` tests pin what the fuzzing found.

mod fuzz {
    pub mod config;
    pub mod csv;
    pub mod harness;
    pub mod maps;
    pub mod mutate;
    pub mod wire;
}

use fuzz::harness::fuzz;
use fuzz::{config, csv, harness, maps, wire};
use proptest::prelude::*;
use swarmrank_agent::estimate::plausible_reading;
use swarmrank_agent::machine::{Agent, EstimatorKind};
use swarmrank_agent::map::{
    GraphFormat, parse_graph, parse_initial_poses, parse_map_meta, parse_pgm,
};
use swarmrank_agent::wire::{
    DecodeError, Envelope, MAX_MESSAGE_BYTES, PROTOCOL_VERSION, Payload, decode, encode,
};
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::measurements::parse_measurements;
use swarmrank_coordinator::sweep::Experiment;
use wire::{Delivery, TEAM, deliver, entry_is_consistent, estimates_are_finite};

/// Upper bound of GBP iterations one peer message may cost an agent.
const GBP_BUDGET_PER_MESSAGE: u64 = 10_000;

fn fail(msg: impl Into<String>) -> TestCaseError {
    TestCaseError::fail(msg.into())
}

// ---------------------------------------------------------------- wire decoder

/// Re-encoding what was decoded gives bytes that decode to the same message.
fn check_decoded(env: &Envelope, run_id: u64) -> Result<(), TestCaseError> {
    let again =
        encode(env).map_err(|e| fail(format!("decoded message does not re-encode: {e}")))?;
    let back =
        decode(&again, run_id).map_err(|e| fail(format!("re-encoding does not decode: {e}")))?;
    prop_assert_eq!(encode(&back).ok(), Some(again));
    Ok(())
}

fn check_decode_error(e: &DecodeError, bytes: &[u8], run_id: u64) -> Result<(), TestCaseError> {
    prop_assert!(!e.to_string().trim().is_empty());
    match *e {
        DecodeError::TooLarge(n) => prop_assert!(n == bytes.len() && n > MAX_MESSAGE_BYTES),
        DecodeError::Malformed(ref m) => prop_assert!(!m.is_empty()),
        DecodeError::WrongVersion { found } => prop_assert_ne!(found, PROTOCOL_VERSION),
        DecodeError::WrongRun { found, expected } => {
            prop_assert_eq!(expected, run_id);
            prop_assert_ne!(found, run_id);
        }
    }
    if bytes.len() > MAX_MESSAGE_BYTES {
        prop_assert!(matches!(e, DecodeError::TooLarge(_)));
    }
    Ok(())
}

#[test]
fn fuzz_wire_decode() {
    const RUN: u64 = 0x5eed_f00d;
    fuzz("wire_decode", 4000, wire::delivery(), |d: Delivery| {
        let (env, clean) = match &d {
            Delivery::Decoded(env) => (Some(wire::for_run(env, RUN)), true),
            Delivery::Encoded(env, edits) => (Some(wire::for_run(env, RUN)), edits.is_empty()),
            Delivery::Raw(_) => (None, false),
        };
        let bytes = match (&d, &env) {
            (Delivery::Decoded(_), Some(env)) => match encode(env) {
                Ok(b) => b,
                Err(_) => return Ok(()),
            },
            _ => match wire::wire_bytes(&d, RUN) {
                Some(b) => b,
                None => return Ok(()),
            },
        };
        match decode(&bytes, RUN) {
            Ok(got) => {
                harness::accepted();
                check_decoded(&got, RUN)?;
                if clean && let Some(env) = &env {
                    // An intact encoding decodes to what was sent (compared as bytes: NaN ≠ NaN).
                    prop_assert_eq!(encode(&got).ok(), encode(env).ok());
                }
            }
            Err(e) => {
                check_decode_error(&e, &bytes, RUN)?;
                if clean && let Some(env) = &env {
                    let h = env.header;
                    prop_assert!(
                        h.version != PROTOCOL_VERSION || h.run_id != RUN,
                        "an intact encoding was refused: {e}"
                    );
                }
            }
        }
        Ok(())
    });
}

// ---------------------------------------------------------------- agent on hostile messages

#[derive(Debug, Clone)]
struct AgentCase {
    fixture: usize,
    id: usize,
    warm: Vec<f64>,
    msgs: Vec<Delivery>,
    last: f64,
}

fn agent_case(fixtures: usize) -> impl Strategy<Value = AgentCase> {
    (
        0..fixtures,
        0..TEAM,
        prop::collection::vec(0.0..1.0f64, 0..4),
        prop::collection::vec(wire::delivery(), 1..12),
        0.0..1.0f64,
    )
        .prop_map(|(fixture, id, warm, msgs, last)| AgentCase {
            fixture,
            id,
            warm,
            msgs,
            last,
        })
}

fn check_agent(fx: &wire::Fixture, case: &AgentCase) -> Result<(), TestCaseError> {
    let me = case.id;
    let params = fx.params[me].clone();
    let run_id = params.run_id;
    let mut agent = Agent::new(&fx.ctx, params).map_err(|e| fail(e.to_string()))?;
    let mut out = Vec::new();
    let mut step = 0;
    let mut target = agent.start(0, fx.starts[me], Some(0.5), &mut out);
    for &v in &case.warm {
        step += 1;
        target = agent.on_arrival(step, target, v, &mut out);
    }
    let own = agent.table().row(me).to_vec();
    let before = *agent.counters();

    for d in &case.msgs {
        step += 1;
        deliver(&mut agent, step, d, run_id);
    }

    let after = *agent.counters();
    let fed = case.msgs.len() as u64;
    if after.measurements_learned > before.measurements_learned {
        harness::accepted();
    }
    prop_assert_eq!(
        agent.table().row(me),
        &own[..],
        "{}: own row changed by foreign data",
        fx.label
    );
    prop_assert_eq!(after.measurements_taken, before.measurements_taken);
    let handled = (after.messages_received - before.messages_received)
        + (after.dropped.total() - before.dropped.total());
    prop_assert!(handled <= fed, "{handled} messages handled of {fed}");
    let gbp = after.gbp_iterations - before.gbp_iterations;
    prop_assert!(
        gbp <= fed * GBP_BUDGET_PER_MESSAGE,
        "{}: {gbp} GBP iterations for {fed} messages",
        fx.label
    );
    for r in 0..TEAM {
        for (node, e) in agent.table().row(r).iter().enumerate() {
            prop_assert!(entry_is_consistent(e), "table holds {e:?} at ({r}, {node})");
        }
    }
    estimates_are_finite(&agent).map_err(|m| fail(format!("{}: {m}", fx.label)))?;

    // The agent still works: it records, decides and talks as before.
    step += 1;
    out.clear();
    let had = agent.table().entry(me, target).count;
    let next = agent.on_arrival(step, target, case.last, &mut out);
    prop_assert!(next < fx.nodes);
    prop_assert_eq!(agent.table().entry(me, target).count, had + 1);
    prop_assert_eq!(
        agent.counters().measurements_taken,
        after.measurements_taken + 1
    );
    // GBP keeps working where the data is not absurd (sums far from overflow).
    let moderate = (0..fx.nodes).all(|i| {
        let t = agent.table().node_totals(i);
        t.prec_sum < 1e150 && t.weighted_sum.abs() < 1e150
    });
    if moderate {
        prop_assert!(
            agent.estimates(EstimatorKind::Gbp)[target].is_known(),
            "{}: GBP knows nothing at node {target} after measuring there",
            fx.label
        );
    }
    let [visit, stats] = out.as_slice() else {
        return Err(fail(format!("{} messages after an arrival", out.len())));
    };
    let is_visit = matches!(visit.payload, Payload::Visit { .. });
    prop_assert!(is_visit, "first message is not Visit");
    let Payload::Stats { entries } = &stats.payload else {
        return Err(fail("second message is not Stats"));
    };
    prop_assert_eq!(usize::from(entries[0].robot), me);
    prop_assert_eq!(usize::from(entries[0].node), target);
    prop_assert_eq!(entries[0].count, had + 1);
    for env in &out {
        prop_assert_eq!(env.header.run_id, run_id);
        prop_assert_eq!(usize::from(env.header.sender), me);
        let bytes = encode(env).map_err(|e| fail(format!("own message does not encode: {e}")))?;
        prop_assert!(decode(&bytes, run_id).is_ok());
    }
    estimates_are_finite(&agent).map_err(|m| fail(format!("{}: {m}", fx.label)))?;
    Ok(())
}

#[test]
fn fuzz_agent_messages() {
    let fixtures = wire::fixtures();
    fuzz(
        "agent_messages",
        500,
        agent_case(fixtures.len()),
        |case: AgentCase| check_agent(&fixtures[case.fixture], &case),
    );
}

// ---------------------------------------------------------------- map parsers

#[test]
fn fuzz_map_graph() {
    fuzz("map_graph", 2000, maps::graph_input(), |text: String| {
        let file = maps::GRAPH_FILE;
        let detect = parse_graph(&text, file, GraphFormat::Detect);
        let current = parse_graph(&text, file, GraphFormat::Current);
        let legacy = parse_graph(&text, file, GraphFormat::Legacy);
        if detect.is_ok() {
            harness::accepted();
        }
        for r in [&detect, &current, &legacy] {
            match r {
                Ok(p) => maps::check_graph(p, file).map_err(fail)?,
                Err(e) => maps::check_map_error(e, file).map_err(fail)?,
            }
        }
        // Detect accepts exactly when one format reads the file, and then reads it that way.
        match (&detect, &current, &legacy) {
            (Ok(d), Ok(c), Err(_)) | (Ok(d), Err(_), Ok(c)) => {
                prop_assert_eq!(d.format, c.format);
                prop_assert_eq!(&d.graph, &c.graph);
            }
            (Err(_), Ok(_), Ok(_)) | (Err(_), Err(_), Err(_)) => {}
            _ => return Err(fail("Detect disagrees with the two explicit formats")),
        }
        Ok(())
    });
}

#[test]
fn fuzz_map_meta() {
    fuzz("map_meta", 2000, maps::yaml_input(), |text: String| {
        match parse_map_meta(&text, maps::YAML_FILE) {
            Ok(m) => {
                harness::accepted();
                maps::check_meta(&m).map_err(fail)?
            }
            Err(e) => maps::check_map_error(&e, maps::YAML_FILE).map_err(fail)?,
        }
        Ok(())
    });
}

#[test]
fn fuzz_map_pgm() {
    fuzz("map_pgm", 2000, maps::pgm_input(), |bytes: Vec<u8>| {
        match parse_pgm(&bytes, maps::PGM_FILE) {
            Ok(img) => {
                harness::accepted();
                maps::check_image(&img, maps::PGM_FILE).map_err(fail)?
            }
            Err(e) => maps::check_map_error(&e, maps::PGM_FILE).map_err(fail)?,
        }
        Ok(())
    });
}

#[test]
fn fuzz_map_initial_poses() {
    let lobby = parse_graph(maps::LOBBY_GRAPH, "lobby.graph", GraphFormat::Current)
        .unwrap()
        .graph;
    fuzz(
        "map_initial_poses",
        1000,
        maps::poses_input(),
        |text: String| {
            match parse_initial_poses(&text, maps::POSES_FILE) {
                Ok(p) => {
                    harness::accepted();
                    for key in p.keys() {
                        prop_assert!(!key.trim().is_empty());
                        let pos = p.get(key).unwrap();
                        prop_assert!(pos.iter().flatten().all(|v| v.is_finite()));
                        let starts = p.start_vertices_for_key(key, &lobby).unwrap();
                        prop_assert_eq!(starts.len(), pos.len());
                        prop_assert!(starts.iter().all(|&v| v < lobby.node_count()));
                    }
                }
                Err(e) => maps::check_map_error(&e, maps::POSES_FILE).map_err(fail)?,
            }
            Ok(())
        },
    );
}

// ---------------------------------------------------------------- measurement CSV

#[test]
fn fuzz_measurements_csv() {
    fuzz(
        "measurements_csv",
        2000,
        csv::csv_input(),
        |(input, nodes): (csv::CsvInput, usize)| {
            let text = input.text();
            let got = parse_measurements(&text, csv::CSV_FILE, nodes);
            match &got {
                Ok(rows) => {
                    harness::accepted();
                    prop_assert!(
                        !csv::header_repeats_a_column(&text),
                        "a header naming a column twice was accepted:\n{}",
                        text
                    );
                    for w in rows.windows(2) {
                        prop_assert!(w[0].step.unwrap_or(0) <= w[1].step.unwrap_or(0));
                    }
                    for m in rows {
                        prop_assert!(m.node < nodes && plausible_reading(m.value));
                        prop_assert!(m.robot <= usize::from(u16::MAX));
                    }
                }
                Err(e) => {
                    let msg = format!("{e:#}");
                    prop_assert!(
                        msg.contains(csv::CSV_FILE),
                        "error without the source: {msg}"
                    );
                }
            }
            if let csv::CsvInput::Clean(c) = &input {
                let want = c.expected(nodes);
                prop_assert_eq!(got.ok(), want, "on\n{}", text);
            }
            Ok(())
        },
    );
}

// ---------------------------------------------------------------- TOML configs

#[test]
fn fuzz_run_config() {
    fuzz(
        "run_config",
        2000,
        config::run_config_input(),
        |text: String| {
            match RunConfig::from_toml_str(&text) {
                Ok(c) => match c.validate() {
                    Ok(()) => {
                        harness::accepted();
                        config::check_valid_run(&c).map_err(fail)?
                    }
                    Err(e) => {
                        config::check_message(&e).map_err(fail)?;
                        let msg = e.to_string();
                        prop_assert!(msg.contains('`'), "refusal names no field: {msg}");
                    }
                },
                Err(e) => config::check_message(&e).map_err(fail)?,
            }
            Ok(())
        },
    );
}

/// `--fault` flags: refused with a message quoting the flag, or accepted and then resolved
/// into a plan (or refused naming the entry) the same way twice.
#[test]
fn fuzz_fault_flag() {
    const SEEDS: &[&str] = &[
        "kill:1@300",
        "restart:1@600",
        "pause:2@100..400",
        "partition:0,1,2|3,4@10..900",
        "loss:0.5@20",
        "range:12.5@30",
        "range:global@40",
        "stuck:1=0.9@1..50",
        "stuck:3=1.0@0..900",
        "bias:2=-0.1@5..6",
        "noise:3=2.5@0..100",
        "stuck:1=1e300@0..300",
        "bias:2=1e308@5..6",
        "noise:3=1e300@0..100",
        "random-kill:3@500..1500+restart:300",
        "random-pause:2@100..900+200",
    ];
    let input = prop_oneof![
        2 => proptest::sample::select(SEEDS).prop_map(str::to_owned),
        6 => proptest::sample::select(SEEDS)
            .prop_flat_map(|s| fuzz::mutate::mutated_bytes(s.as_bytes().to_vec(), 4))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => fuzz::mutate::random_text(40),
    ];
    fuzz("fault_flag", 3000, input, |flag: String| {
        match swarmrank_sim_world::faults::parse_fault_flag(&flag) {
            Ok(spec) => {
                harness::accepted();
                let specs = [spec];
                let a = swarmrank_sim_world::faults::FaultPlan::resolve(&specs, 8, 2000, 1);
                let b = swarmrank_sim_world::faults::FaultPlan::resolve(&specs, 8, 2000, 1);
                prop_assert_eq!(&a, &b);
                match a {
                    // Step 0 is the start: only a sensor fault may begin there (the world
                    // core applies it before the start readings); everything else is refused.
                    Ok(plan) => {
                        for e in plan.events().iter().filter(|e| e.step == 0) {
                            prop_assert!(
                                matches!(
                                    e.action,
                                    swarmrank_sim_world::faults::FaultAction::SensorFault { .. }
                                ),
                                "{flag}: {:?} accepted at step 0",
                                e.action
                            );
                        }
                    }
                    Err(e) => {
                        prop_assert!(e.contains("faults[0]"), "refusal names no entry: {e}")
                    }
                }
            }
            Err(e) => prop_assert!(!e.trim().is_empty()),
        }
        Ok(())
    });
}

#[test]
fn fuzz_experiment() {
    fuzz(
        "experiment",
        1000,
        config::experiment_input(),
        |text: String| {
            match Experiment::from_toml_str(&text) {
                Ok(e) => {
                    harness::accepted();
                    prop_assert!(
                        !config::has_empty_axis(&text),
                        "an empty axis was accepted:\n{}",
                        text
                    );
                    config::check_experiment(&e).map_err(fail)?
                }
                Err(e) => config::check_message(&e).map_err(fail)?,
            }
            Ok(())
        },
    );
}

// ---------------------------------------------------------------- regressions

/// The generators start from valid inputs: otherwise the mutations test nothing deep.
#[test]
fn regression_bases_are_valid() {
    let c = RunConfig::from_toml_str(config::FULL_RUN).unwrap();
    c.validate().unwrap();
    config::check_valid_run(&c).unwrap();
    let e = Experiment::from_toml_str(config::ALL_AXES).unwrap();
    // Seven axes of two values, plus pose_sigma_m, attribution and scenario.
    assert_eq!(e.conditions().len(), 2 * 2 * 2 * 2 * 2 * 2 * 2 * 2 * 2 * 2);
    config::check_experiment(&e).unwrap();
    for g in [
        maps::LOBBY_GRAPH,
        maps::GRID_GRAPH,
        maps::EXAMPLE_GRAPH,
        maps::ARENA_GRAPH,
        maps::LEGACY_GRAPH,
    ] {
        let p = parse_graph(g, maps::GRAPH_FILE, GraphFormat::Detect).unwrap();
        maps::check_graph(&p, maps::GRAPH_FILE).unwrap();
    }
    maps::check_meta(&parse_map_meta(maps::LOBBY_YAML, maps::YAML_FILE).unwrap()).unwrap();
    maps::check_image(
        &parse_pgm(maps::LOBBY_PGM, maps::PGM_FILE).unwrap(),
        maps::PGM_FILE,
    )
    .unwrap();
}

/// A well-formed one-entry Stats message from robot 1 about its row at `node`.
fn stats_message(run_id: u64, node: u16, count: u32, prec_sum: f64, weighted_sum: f64) -> Envelope {
    use swarmrank_agent::wire::{Header, WireEntry};
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id,
            sender: 1,
            seq: 0,
            step: 1,
        },
        payload: Payload::Stats {
            entries: vec![WireEntry {
                pose_var_sum: 0.0,
                robot: 1,
                node,
                count,
                prec_sum,
                weighted_sum,
                sq_sum: 0.25,
                stamp: u64::from(count),
            }],
        },
    }
}

fn huge_count_message(run_id: u64, count: u32) -> Envelope {
    stats_message(run_id, 2, count, 1.0, 0.5)
}

/// Found by `fuzz_agent_messages`: one well-formed entry claiming `count = u32::MAX` made the
/// agent run k × 4 294 967 295 GBP iterations (about 18 minutes on the lobby map). The agent now
/// pays GBP for at most `GBP_MEASUREMENTS_PER_UPDATE` new measurements per update.
#[test]
fn regression_huge_count_costs_bounded_gbp_work() {
    use swarmrank_agent::estimate::Estimate;
    let fx = &wire::fixtures()[0];
    let p = &fx.params[0];
    let mut agent = Agent::new(&fx.ctx, p.clone()).unwrap();
    agent.on_message(1, &huge_count_message(p.run_id, u32::MAX));
    let c = agent.counters();
    assert_eq!(c.measurements_learned, u64::from(u32::MAX));
    assert!(
        c.gbp_iterations <= 3 * 1000,
        "{} GBP iterations",
        c.gbp_iterations
    );
    assert_eq!(
        agent.estimates(EstimatorKind::Simple)[2],
        Estimate::Known {
            mean: 0.5,
            var: 1.0
        }
    );
}

/// Found by `fuzz_agent_messages`: an entry with a finite but huge sum (weighted_sum =
/// f64::MAX) was accepted, overflowed in GBP's message passing and left NaN messages that no
/// later data could wash out: GBP knew nothing anywhere, for good. Peer sums above
/// `MAX_PEER_SUM` are now refused (and counted).
#[test]
fn regression_huge_peer_sum_is_refused_and_gbp_keeps_working() {
    let fx = &wire::fixtures()[0];
    let p = &fx.params[0];
    let mut agent = Agent::new(&fx.ctx, p.clone()).unwrap();
    let mut out = Vec::new();
    let start = fx.starts[0];
    let mut target = agent.start(0, start, Some(0.5), &mut out);
    agent.on_message(1, &stats_message(p.run_id, 3, 2, 45.0, f64::MAX));
    assert_eq!(agent.counters().entries_refused, 1);
    agent.on_message(2, &stats_message(p.run_id, 3, 2, 1e-300, 1e200));
    agent.on_message(3, &stats_message(p.run_id, 3, 3, 3.0, 1.5));
    for step in 4..20 {
        target = agent.on_arrival(step, target, 0.25, &mut out);
    }
    estimates_are_finite(&agent).unwrap();
    let gbp = agent.estimates(EstimatorKind::Gbp);
    assert!(gbp.iter().all(|e| e.is_known()), "{gbp:?}");
}

/// Found by `fuzz_agent_messages`: a peer entry with a tiny positive precision (5e-324) gave
/// the simple and weighted means a variance of +inf (and opposite huge means could give NaN).
/// A non-finite combination is now `Unknown`, as in `Estimate::from_information`.
#[test]
fn regression_subnormal_precision_gives_no_infinite_variance() {
    let fx = &wire::fixtures()[0];
    let p = &fx.params[0];
    let mut agent = Agent::new(&fx.ctx, p.clone()).unwrap();
    let mut out = Vec::new();
    agent.start(0, 0, Some(0.5), &mut out);
    agent.on_message(1, &stats_message(p.run_id, 0, u32::MAX, 5e-324, 0.0));
    estimates_are_finite(&agent).unwrap();
}

/// Found while writing the experiment target: the grid is the product of the axes and was
/// expanded eagerly, so a 600-byte file with 9 axes of 10 values asked for 10⁹ conditions
/// (1 s per 10⁶ here, and memory without bound). More than `MAX_CONDITIONS` is now refused.
#[test]
fn regression_experiment_grid_is_bounded() {
    use swarmrank_coordinator::sweep::experiment::MAX_CONDITIONS;
    let ten = |v: &str| format!("[{}]", [v; 10].join(", "));
    let text = format!(
        "name = \"x\"\n[axes]\npatrol = {}\nmisorder = {}\nagents = {}\nsmoothness_kappa = {}\n\
         epsilon = {}\ngbp_iterations = {}\nmeasurement_precision = {}\nmap = {}\n",
        ten("\"sebs\""),
        ten("0.1"),
        ten("4"),
        ten("1.0"),
        ten("0.01"),
        ten("3"),
        ten("1.0"),
        ten("\"lobby\""),
    );
    let err = format!("{:#}", Experiment::from_toml_str(&text).unwrap_err());
    assert!(err.contains("100000000 conditions"), "{err}");
    // The bound itself is accepted.
    let at_bound = format!(
        "name = \"x\"\n[axes]\nagents = [{}]\n",
        vec!["4"; MAX_CONDITIONS].join(",")
    );
    assert_eq!(
        Experiment::from_toml_str(&at_bound)
            .unwrap()
            .conditions()
            .len(),
        MAX_CONDITIONS
    );
}

/// Found while writing `fuzz_experiment`'s checks: `seed_base = u64::MAX` with `runs > 1`
/// was accepted and `Experiment::seeds` then overflowed (a panic in debug builds, seed 0 in
/// release). Refused now.
#[test]
fn regression_seed_range_overflow_is_refused() {
    let e = Experiment::from_toml_str("name = \"x\"\nruns = 2\nseed_base = 18446744073709551615\n");
    assert!(format!("{:#}", e.unwrap_err()).contains("seed_base"));
    let e = Experiment::from_toml_str("name = \"x\"\nruns = 1\nseed_base = 18446744073709551615\n");
    assert_eq!(e.unwrap().seeds().collect::<Vec<_>>(), vec![u64::MAX]);
}

/// Values that used to be accepted silently (issue 15) are refused, naming their field (and,
/// for a file, the line).
#[test]
fn regression_silently_accepted_config_values_are_refused_naming_their_field() {
    let cases = [
        ("[field]\ncentre = [1, 2, 3]\n", "line 2"),
        (
            "[estimators]\ngbp_tolerance = nan\n",
            "`estimators.gbp_tolerance`",
        ),
        (
            "[estimators]\ngbp_tolerance = -1e-9\n",
            "`estimators.gbp_tolerance`",
        ),
        (
            "[estimators]\ngbp_max_iterations = 0\n",
            "`estimators.gbp_max_iterations`",
        ),
        (
            "[estimators]\ngbp_iterations = 4294967295\n",
            "`estimators.gbp_iterations`",
        ),
        ("[consensus]\nepsilon = inf\n", "`consensus.epsilon`"),
    ];
    for (text, field) in cases {
        let refused = RunConfig::from_toml_str(text).and_then(|c| c.validate().map(|()| c));
        let msg = format!("{:#}", refused.expect_err(text));
        assert!(msg.contains(field), "{text}: {msg}");
    }
    // Above the map's node count: refused when the map is known.
    let c = RunConfig::from_toml_str("[consensus]\ntop_k = 41\n").unwrap();
    let msg = format!(
        "{:#}",
        swarmrank_coordinator::run::resolve(&c).err().unwrap()
    );
    assert!(
        msg.contains("`consensus.top_k` (41)") && msg.contains("40 nodes"),
        "{msg}"
    );
}

/// Values that broke the data silently or were refused without naming their field (issue 30,
/// items 8 and 10) are refused, naming it.
#[test]
fn regression_values_that_broke_data_silently_are_refused_naming_their_field() {
    let cases = [
        (
            "[estimators]\nsmoothness_kappa = 1e50\n",
            "`estimators.smoothness_kappa`",
        ),
        (
            "[estimators]\nsmoothness_kappa = 1e100\n",
            "`estimators.smoothness_kappa`",
        ),
        (
            "[estimators]\nsmoothness_kappa = \"variogram\"\n",
            "`estimators.smoothness_kappa`",
        ),
        (
            "[estimators]\ngbp_iterations = 0\n",
            "`estimators.gbp_iterations`",
        ),
        // A word where a number or `auto` goes: named, without serde's "untagged enum".
        (
            "[estimators]\nsmoothness_kappa = \"lots\"\n",
            "smoothness_kappa",
        ),
        (
            "[estimators]\ngbp_iterations = \"lots\"\n",
            "gbp_iterations",
        ),
        (
            "[estimators]\nmeasurement_precision = \"lots\"\n",
            "measurement_precision",
        ),
    ];
    for (text, field) in cases {
        let refused = RunConfig::from_toml_str(text).and_then(|c| c.validate().map(|()| c));
        let msg = format!("{:#}", refused.expect_err(text));
        assert!(msg.contains(field), "{text}: {msg}");
        assert!(!msg.contains("untagged"), "{text}: {msg}");
    }
    // Sensor faults whose readings every robot would refuse (and lose).
    for flag in [
        "stuck:1=1e300@0..300",
        "bias:1=1e308@0..300",
        "noise:1=1e300@0..300",
    ] {
        let spec = swarmrank_sim_world::faults::parse_fault_flag(flag).unwrap();
        let e = swarmrank_sim_world::faults::FaultPlan::resolve(&[spec], 8, 2000, 1).unwrap_err();
        assert!(
            e.contains("faults[0]") && e.contains("beyond"),
            "{flag}: {e}"
        );
    }
    // An empty sweep axis.
    let e = Experiment::from_toml_str("name = \"t\"\n[axes]\npatrol = []\n").unwrap_err();
    assert!(format!("{e:#}").contains("`axes.patrol`"), "{e:#}");
    // Known only once the map is: a pose error larger than the map, a cell too small for a
    // grid (the message once showed 18446744073709551615 cells).
    for (text, field) in [
        ("map = \"lobby\"\n[pose]\nsigma_m = 1e6\n", "`pose.sigma_m`"),
        ("map = \"lobby\"\ncell_size = 1e-300\n", "`cell_size`"),
    ] {
        let c = RunConfig::from_toml_str(text).unwrap();
        let msg = format!(
            "{:#}",
            swarmrank_coordinator::run::resolve(&c).err().expect(text)
        );
        assert!(msg.contains(field), "{text}: {msg}");
        assert!(!msg.contains("18446744073709551615"), "{text}: {msg}");
    }
}
