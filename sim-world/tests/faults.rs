//! Fault specs (TOML and flag syntax), their resolution into a seeded plan, and validation.

use swarmrank_sim_world::faults::{
    AgentAt, AgentWindow, FaultAction, FaultPlan, FaultSpec, LossSpec, PartitionSpec,
    RandomKillSpec, RandomPauseSpec, RangeSpec, SensorFault, SensorSpec, parse_fault_flag,
};

#[derive(serde::Deserialize)]
struct Run {
    faults: Vec<FaultSpec>,
}

fn toml_specs(text: &str) -> Result<Vec<FaultSpec>, String> {
    toml::from_str::<Run>(text)
        .map(|r| r.faults)
        .map_err(|e| e.to_string())
}

fn one(text: &str) -> FaultSpec {
    let v = toml_specs(&format!("[[faults]]\n{text}\n")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v.len(), 1);
    v.into_iter().next().unwrap()
}

fn sensor(agent: usize, from: u64, until: u64) -> SensorSpec {
    SensorSpec {
        agent,
        from,
        until,
        stuck: None,
        bias: None,
        noise_factor: None,
        outliers: None,
        outlier_sigmas: None,
    }
}

/// Every kind: TOML, the equivalent flag, and the spec both must give.
fn every_kind() -> Vec<(&'static str, &'static str, FaultSpec)> {
    vec![
        (
            "kind = \"kill\"\nagent = 3\nat = 500",
            "kill:3@500",
            FaultSpec::Kill(AgentAt { agent: 3, at: 500 }),
        ),
        (
            "kind = \"restart\"\nagent = 3\nat = 900",
            "restart:3@900",
            FaultSpec::Restart(AgentAt { agent: 3, at: 900 }),
        ),
        (
            "kind = \"pause\"\nagent = 2\nfrom = 100\nuntil = 400",
            "pause:2@100..400",
            FaultSpec::Pause(AgentWindow {
                agent: 2,
                from: 100,
                until: 400,
            }),
        ),
        (
            "kind = \"partition\"\ngroups = [[0,1,2],[3,4]]\nfrom = 10\nuntil = 20",
            "partition:0,1,2|3,4@10..20",
            FaultSpec::Partition(PartitionSpec {
                groups: vec![vec![0, 1, 2], vec![3, 4]],
                from: 10,
                until: 20,
            }),
        ),
        (
            "kind = \"loss\"\nat = 300\nvalue = 0.5",
            "loss:0.5@300",
            FaultSpec::Loss(LossSpec {
                at: 300,
                value: 0.5,
            }),
        ),
        (
            "kind = \"range\"\nat = 300\nvalue = 10",
            "range:10@300",
            FaultSpec::Range(RangeSpec {
                at: 300,
                range_m: Some(10.0),
            }),
        ),
        (
            "kind = \"range\"\nat = 301\nvalue = \"global\"",
            "range:global@301",
            FaultSpec::Range(RangeSpec {
                at: 301,
                range_m: None,
            }),
        ),
        (
            "kind = \"sensor\"\nagent = 1\nfrom = 0\nuntil = 500\nstuck = 0.9",
            "stuck:1=0.9@0..500",
            FaultSpec::Sensor(SensorSpec {
                stuck: Some(0.9),
                ..sensor(1, 0, 500)
            }),
        ),
        (
            "kind = \"sensor\"\nagent = 1\nfrom = 5\nuntil = 50\nbias = 0.2",
            "bias:1=0.2@5..50",
            FaultSpec::Sensor(SensorSpec {
                bias: Some(0.2),
                ..sensor(1, 5, 50)
            }),
        ),
        (
            "kind = \"sensor\"\nagent = 0\nfrom = 5\nuntil = 50\nnoise_factor = 3.0",
            "noise:0=3@5..50",
            FaultSpec::Sensor(SensorSpec {
                noise_factor: Some(3.0),
                ..sensor(0, 5, 50)
            }),
        ),
        (
            "kind = \"sensor\"\nagent = 2\nfrom = 5\nuntil = 50\noutliers = 0.1",
            "outliers:2=0.1@5..50",
            FaultSpec::Sensor(SensorSpec {
                outliers: Some(0.1),
                ..sensor(2, 5, 50)
            }),
        ),
        (
            "kind = \"random-kill\"\ncount = 3\nfrom = 500\nuntil = 1500",
            "random-kill:3@500..1500",
            FaultSpec::RandomKill(RandomKillSpec {
                count: 3,
                from: 500,
                until: 1500,
                restart_after: None,
            }),
        ),
        (
            "kind = \"random-kill\"\ncount = 3\nfrom = 500\nuntil = 1500\nrestart_after = 300",
            "random-kill:3@500..1500+restart:300",
            FaultSpec::RandomKill(RandomKillSpec {
                count: 3,
                from: 500,
                until: 1500,
                restart_after: Some(300),
            }),
        ),
        (
            "kind = \"random-pause\"\ncount = 2\nfrom = 100\nuntil = 900\nduration = 200",
            "random-pause:2@100..900+200",
            FaultSpec::RandomPause(RandomPauseSpec {
                count: 2,
                from: 100,
                until: 900,
                duration: 200,
            }),
        ),
    ]
}

#[test]
fn toml_and_flags_give_the_same_spec_for_every_kind() {
    for (toml, flag, want) in every_kind() {
        assert_eq!(one(toml), want, "TOML {toml:?}");
        assert_eq!(parse_fault_flag(flag), Ok(want.clone()), "flag {flag}");
        // The spec written back parses to itself (run.json / launch specs carry it).
        let written = toml::to_string(&Run2 {
            faults: vec![want.clone()],
        })
        .unwrap();
        assert_eq!(toml_specs(&written).unwrap(), vec![want], "{written}");
    }
}

#[derive(serde::Serialize)]
struct Run2 {
    faults: Vec<FaultSpec>,
}

#[test]
fn toml_typos_and_bad_values_are_refused_naming_the_field() {
    let e = toml_specs("[[faults]]\nkind = \"kill\"\nagnet = 3\nat = 5\n").unwrap_err();
    assert!(e.contains("agnet"), "{e}");
    let e = toml_specs("[[faults]]\nkind = \"kill\"\nat = 5\n").unwrap_err();
    assert!(e.contains("agent"), "{e}");
    let e = toml_specs("[[faults]]\nkind = \"explode\"\nat = 5\n").unwrap_err();
    assert!(e.contains("explode"), "{e}");
    let e = toml_specs("[[faults]]\nkind = \"range\"\nat = 5\nvalue = \"far\"\n").unwrap_err();
    assert!(e.contains("global"), "{e}");
    let e = toml_specs("[[faults]]\nkind = \"sensor\"\nagent = 1\nfrom = 0\nuntil = 9\nstuk = 1\n")
        .unwrap_err();
    assert!(e.contains("stuk"), "{e}");
}

#[test]
fn bad_flags_quote_the_flag_and_say_what_was_expected() {
    for (flag, expect) in [
        ("kill3@500", "KIND:"),
        ("melt:3@500", "unknown kind"),
        ("kill:x@500", "kill:AGENT@STEP"),
        ("kill:3", "`@`"),
        ("pause:2@100", "FROM..UNTIL"),
        ("stuck:1@0..5", "`=`"),
        ("random-pause:2@1..9", "+STEPS"),
        ("random-kill:2@1..9+again:3", "+restart:STEPS"),
        ("partition:0,a|1@1..2", "\"a\""),
        ("range:far@3", "range:global@STEP"),
    ] {
        let e = parse_fault_flag(flag).unwrap_err();
        assert!(e.contains(&format!("\"{flag}\"")), "{e}");
        assert!(e.contains(expect), "{flag}: {e}");
    }
}

fn resolve(specs: &[FaultSpec]) -> Result<FaultPlan, String> {
    FaultPlan::resolve(specs, 8, 2000, 1)
}

fn flags(fs: &[&str]) -> Vec<FaultSpec> {
    fs.iter().map(|f| parse_fault_flag(f).unwrap()).collect()
}

fn err(fs: &[&str]) -> String {
    resolve(&flags(fs)).unwrap_err()
}

#[test]
fn validation_errors_name_the_entry_and_the_field() {
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["loss:0.1@5", "kill:9@500"],
            &["faults[1]", "agent 9", "team of 8"],
        ),
        (&["kill:1@0"], &["faults[0]", "`at`", "step 0"]),
        (&["kill:1@2001"], &["faults[0]", "`at`", "2000"]),
        (&["pause:1@0..5"], &["faults[0]", "`from`"]),
        (&["pause:1@50..50"], &["faults[0]", "`until`", "`from`"]),
        (
            &["pause:1@50..2001"],
            &["faults[0]", "`until`", "last step"],
        ),
        (&["loss:1.5@5"], &["faults[0]", "loss `value`", "[0, 1]"]),
        (&["range:0@5"], &["faults[0]", "range `value`"]),
        (&["range:-3@5"], &["faults[0]", "range `value`"]),
        (&["noise:1=0@5..9"], &["faults[0]", "`noise_factor`"]),
        (
            &["outliers:1=1.5@5..9"],
            &["faults[0]", "`outliers`", "(0, 1]"],
        ),
        (&["stuck:1=inf@5..9"], &["faults[0]", "`stuck`", "finite"]),
        (
            &["partition:0,1|1,2@5..9"],
            &["faults[0]", "`groups`", "agent 1 twice"],
        ),
        (
            &["partition:0,1|8@5..9"],
            &["faults[0]", "`groups`", "agent 8"],
        ),
        (
            &["kill:1@5", "kill:1@9"],
            &["faults[1]", "already dead", "faults[0]"],
        ),
        (&["restart:1@5"], &["faults[0]", "alive"]),
        (
            &["kill:1@5", "restart:1@9", "restart:1@12"],
            &["faults[2]", "alive"],
        ),
        (
            &["kill:1@5", "pause:1@7..9"],
            &["faults[1]", "dead", "faults[0]"],
        ),
        (
            &["pause:1@5..10", "pause:1@9..12"],
            &["faults[1]", "overlaps", "faults[0]"],
        ),
        (
            &["pause:1@5..10", "kill:1@7"],
            &["faults[1]", "pause", "faults[0]"],
        ),
        (
            &["bias:1=1@5..10", "stuck:1=0@9..12"],
            &["faults[1]", "overlaps", "faults[0]"],
        ),
        (&["random-kill:0@5..9"], &["faults[0]", "`count`"]),
        (&["random-kill:9@5..9"], &["faults[0]", "`count`", "8 of 8"]),
        (
            &["kill:0@5", "pause:1@3..4", "random-kill:7@5..9"],
            &["faults[2]", "6 of 8"],
        ),
        (
            &["random-kill:5@5..9", "random-pause:4@5..9+1"],
            &["faults[1]", "3 of 8"],
        ),
        (
            &["random-kill:1@5..9+restart:0"],
            &["faults[0]", "`restart_after`"],
        ),
        (
            &["random-kill:1@5..1900+restart:200"],
            &["faults[0]", "`restart_after`", "2099"],
        ),
        (&["random-pause:1@5..9+0"], &["faults[0]", "`duration`"]),
        (&["random-pause:1@5..1990+20"], &["faults[0]", "`duration`"]),
        (&["random-pause:1@9..9+20"], &["faults[0]", "`until`"]),
    ];
    for (fs, needles) in cases {
        let e = err(fs);
        for n in *needles {
            assert!(e.contains(n), "{fs:?}: {e:?} lacks {n:?}");
        }
    }
    let s = FaultSpec::Sensor(sensor(1, 5, 9));
    let e = resolve(&[s]).unwrap_err();
    assert!(e.contains("faults[0]") && e.contains("exactly one"), "{e}");
    let s = FaultSpec::Sensor(SensorSpec {
        stuck: Some(1.0),
        bias: Some(0.5),
        ..sensor(1, 5, 9)
    });
    let e = resolve(&[s]).unwrap_err();
    assert!(e.contains("`stuck`, `bias`"), "{e}");
}

#[test]
fn consistent_sequences_are_accepted() {
    // Kill then restart then kill again; a pause after a restart; touching windows in order.
    let plan = resolve(&flags(&[
        "kill:1@5",
        "restart:1@9",
        "kill:1@20",
        "pause:2@5..10",
        "pause:2@10..12",
        "stuck:3=0@0..10",
        "bias:3=1@10..30",
        "partition:0,1|2,3@5..9",
        "partition:0|1@6..8",
        "restart:1@30",
        "pause:1@31..40",
        "loss:0@1",
        "range:global@2000",
    ]))
    .unwrap();
    assert_eq!(plan.dead_at_end(), Vec::<usize>::new());
    assert!(plan.heals_by(40));
    assert!(!plan.heals_by(39));
}

#[test]
fn events_are_sorted_by_step_with_ties_in_spec_order() {
    let plan = resolve(&flags(&[
        "loss:0.5@7",
        "pause:2@3..7",
        "kill:1@7",
        "stuck:0=1@0..3",
    ]))
    .unwrap();
    let got: Vec<(u64, usize, FaultAction)> = plan
        .events()
        .iter()
        .map(|e| (e.step, e.spec, e.action.clone()))
        .collect();
    assert_eq!(
        got,
        vec![
            (
                0,
                3,
                FaultAction::SensorFault {
                    agent: 0,
                    fault: SensorFault::Stuck(1.0)
                }
            ),
            (3, 1, FaultAction::Pause { agent: 2 }),
            (3, 3, FaultAction::SensorClear { agent: 0 }),
            (7, 0, FaultAction::SetLoss { loss: 0.5 }),
            (7, 1, FaultAction::Resume { agent: 2 }),
            (7, 2, FaultAction::Kill { agent: 1 }),
        ]
    );
    assert_eq!(plan.at(3).len(), 2);
    assert_eq!(plan.at(7).len(), 3);
    assert_eq!(plan.at(7)[2].action, FaultAction::Kill { agent: 1 });
    assert!(plan.at(4).is_empty() && plan.at(8).is_empty());
    assert_eq!(plan.dead_at_end(), vec![1]);
    assert!(!plan.heals_by(2000));
    assert!(!plan.is_empty() && FaultPlan::empty().is_empty());
    assert!(FaultPlan::empty().heals_by(0));
}

#[test]
fn partitions_get_distinct_ids_and_heal() {
    let plan = resolve(&flags(&["partition:0,1|2@5..9", "partition:3|4@6..8"])).unwrap();
    let ids: Vec<u32> = plan
        .events()
        .iter()
        .filter_map(|e| match e.action {
            FaultAction::PartitionStart { id, .. } => Some(id),
            _ => None,
        })
        .collect();
    assert_eq!(ids, vec![0, 1]);
    assert!(!plan.heals_by(8));
    assert!(plan.heals_by(9));
    assert!(plan.heals_by(4));
}

fn kills(plan: &FaultPlan) -> Vec<(u64, FaultAction)> {
    plan.events()
        .iter()
        .map(|e| (e.step, e.action.clone()))
        .collect()
}

#[test]
fn random_plans_are_fixed_by_the_seed() {
    let specs = flags(&[
        "random-kill:3@500..1500+restart:300",
        "random-pause:2@100..900+200",
    ]);
    let a = FaultPlan::resolve(&specs, 8, 2000, 7).unwrap();
    let b = FaultPlan::resolve(&specs, 8, 2000, 7).unwrap();
    assert_eq!(a, b);
    let differ = (8..20)
        .any(|seed| FaultPlan::resolve(&specs, 8, 2000, seed).unwrap().events() != a.events());
    assert!(differ, "12 other seeds all gave the same plan");

    for seed in 0..50 {
        let plan = FaultPlan::resolve(&specs, 8, 2000, seed).unwrap();
        let mut killed = Vec::new();
        let mut paused = Vec::new();
        for e in plan.events() {
            match e.action {
                FaultAction::Kill { agent } => {
                    assert!((500..1500).contains(&e.step), "kill at {}", e.step);
                    killed.push((agent, e.step));
                }
                FaultAction::Restart { agent } => {
                    assert!(killed.contains(&(agent, e.step - 300)), "seed {seed}");
                }
                FaultAction::Pause { agent } => {
                    assert!((100..900).contains(&e.step));
                    paused.push((agent, e.step));
                }
                FaultAction::Resume { agent } => {
                    assert!(paused.contains(&(agent, e.step - 200)));
                }
                ref other => panic!("unexpected {other:?}"),
            }
        }
        let mut agents: Vec<usize> = killed.iter().chain(&paused).map(|x| x.0).collect();
        agents.sort();
        agents.dedup();
        assert_eq!(
            (killed.len(), paused.len(), agents.len()),
            (3, 2, 5),
            "distinct agents"
        );
        assert!(plan.heals_by(1799) && plan.dead_at_end().is_empty());
        assert!(plan.events().windows(2).all(|w| w[0].step <= w[1].step));
    }
}

#[test]
fn random_families_avoid_agents_named_elsewhere() {
    for seed in 0..30 {
        let specs = flags(&["kill:0@5", "pause:1@5..9", "random-kill:6@2..100"]);
        let plan = FaultPlan::resolve(&specs, 8, 200, seed).unwrap();
        let mut drawn: Vec<usize> = plan
            .events()
            .iter()
            .filter(|e| e.spec == 2)
            .filter_map(|e| e.action.agent())
            .collect();
        drawn.sort();
        assert_eq!(drawn, vec![2, 3, 4, 5, 6, 7]);
        assert_eq!(plan.dead_at_end(), vec![0, 2, 3, 4, 5, 6, 7]);
    }
    // Agents are drawn uniformly: over many seeds every agent gets drawn.
    let mut seen = [false; 8];
    for seed in 0..100 {
        let plan = FaultPlan::resolve(&flags(&["random-kill:1@1..10"]), 8, 20, seed).unwrap();
        seen[plan.events()[0].action.agent().unwrap()] = true;
        let _ = kills(&plan);
    }
    assert!(seen.iter().all(|&s| s), "{seen:?}");
}

#[test]
fn actions_round_trip_through_serde() {
    let plan = resolve(&flags(&[
        "partition:0,1|2@5..9",
        "range:global@3",
        "range:5@4",
        "noise:1=2@0..9",
        "kill:2@7",
    ]))
    .unwrap();
    let text = toml::to_string(&plan).unwrap();
    let back: FaultPlan = toml::from_str(&text).unwrap();
    assert_eq!(back, plan);
}
