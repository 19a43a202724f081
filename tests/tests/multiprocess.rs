//! The swarm as real processes (`swarmrank launch`): the equivalence oracle, isolation of two
//! swarms, and malformed bytes from a peer. Fault tests are in `multiprocess_faults.rs`.

mod multiprocess_support;

use std::time::Duration;

use multiprocess_support::{
    Swarm, assert_same_files, comparable_run_json, leftover_shm, prefix, reference,
};
use swarmrank_agent::wire::{Envelope, Header, PROTOCOL_VERSION, Payload, encode};
use swarmrank_protocol::transport::Transport;
use swarmrank_protocol::transport::iox::{IoxEndpoint, SwarmQos, make_config, names};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::supervise::remove_shm_files;

const LIMIT: Duration = Duration::from_secs(120);

fn assert_same_as_reference(swarm: &Swarm, reference: &tempfile::TempDir, what: &str) {
    assert_same_files(swarm, reference, what);
    let rj = swarm.run_json();
    assert_eq!(rj["runtime"], "multi-process");
    assert_eq!(rj["launch"]["clock"], "lockstep");
    assert_eq!(rj["launch"]["records_missing"], 0);
    assert_eq!(rj["launch"]["world"]["summary"]["step_timeouts"], 0);
    assert_eq!(rj["launch"]["leftover_shm_files"], serde_json::json!([]));
    // Without faults nothing is lost, also when the run stopped at consensus (the world
    // stops at that step and settles what is still travelling).
    assert_eq!(
        rj["report"]["ledger"]["measurements_lost"], 0,
        "{what}: {}",
        rj["report"]["ledger"]
    );
    assert_eq!(rj["report"]["ledger"]["tables_identical"], true, "{what}");
}

#[test]
fn lockstep_launch_reproduces_the_in_process_run_byte_for_byte() {
    let conditions: [&[&str]; 4] = [
        // The default condition (cumberland, 8 agents, SEBS), to the step limit.
        &["--steps", "300", "--no-stop-at-consensus"],
        // Stopping at consensus (the world stops at the step `run` stops at).
        &["--steps", "600"],
        // Another strategy and team size.
        &[
            "--patrol",
            "cgg",
            "--agents",
            "5",
            "--steps",
            "250",
            "--no-stop-at-consensus",
        ],
        // Pose error (the world process reads the field off the nodes and sends the pose
        // variance with each visit) with the pose-aware, robust, learned model.
        &[
            "--pose-sigma-m",
            "0.5",
            "--robust",
            "huber",
            "--steps",
            "300",
            "--no-stop-at-consensus",
        ],
    ];
    for args in conditions {
        let want = reference(args);
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &[&["--lockstep"], args].concat());
        let status = swarm.wait(LIMIT);
        assert!(status.success(), "launch {args:?} failed: {status:?}");
        assert_same_as_reference(&swarm, &want, &format!("{args:?}"));
        assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
        assert_eq!(leftover_shm(&p), Vec::<String>::new());
    }
}

#[test]
fn two_swarms_at_once_do_not_see_each_other() {
    // Same configuration, so the same run id and service names: only the prefix separates
    // them. Any cross-talk would change the outputs (or fail the start-up).
    let args = ["--steps", "400", "--no-stop-at-consensus"];
    let want = reference(&args);
    let (pa, pb) = (prefix(), prefix());
    let mut a = Swarm::launch(&pa, &args);
    let mut b = Swarm::launch(&pb, &args);
    assert!(a.wait(LIMIT).success());
    assert!(b.wait(LIMIT).success());
    for (swarm, name) in [(&a, "swarm A"), (&b, "swarm B")] {
        assert_same_as_reference(swarm, &want, name);
        let rj = swarm.run_json();
        assert_eq!(
            rj["launch"]["world"]["summary"]["frames_dropped"], 0,
            "{name}"
        );
        assert_eq!(rj["report"]["messages_dropped"], 0, "{name}");
    }
    assert_ne!(
        a.run_json()["launch"]["iox_prefix"],
        b.run_json()["launch"]["iox_prefix"]
    );
}

/// A rogue process in the swarm's prefix publishes garbage on the agents' bus, the world's
/// input and agent 0's input while a realtime run goes on.
#[test]
fn malformed_bytes_from_a_peer_are_dropped_and_counted() {
    let p = prefix();
    let steps = 300;
    let mut swarm = Swarm::launch(
        &p,
        &[
            "--realtime",
            "100",
            "--steps",
            "300",
            "--no-stop-at-consensus",
        ],
    );
    // Join once the coordinator has created the services and the swarm runs: creating a
    // service while another process creates it is a race inside iceoryx2 (not under test).
    swarm.wait_for_children(9, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(300));
    {
        let cfg = make_config(&p).expect("config");
        let qos = SwarmQos::for_swarm(8, 40, 128);
        let mut ep = IoxEndpoint::new(&cfg, "rogue").expect("rogue node");
        let gbp = ep
            .add_link(names::GBP, LinkRole::Send, &qos.gbp)
            .expect("gbp");
        let up = ep.add_link(names::UP, LinkRole::Send, &qos.up).expect("up");
        let down0 = ep
            .add_link(&names::down(0), LinkRole::Send, &qos.down)
            .expect("down/0");
        let mut t = ep.transport().expect("transport");
        let foreign = encode(&Envelope {
            header: Header {
                version: PROTOCOL_VERSION,
                run_id: 0xdead,
                sender: 1,
                seq: 0,
                step: 0,
            },
            payload: Payload::Visit { node: 1, next: 2 },
        })
        .expect("encode");
        let mut i = 0u32;
        while swarm.child.try_wait().expect("try_wait").is_none() {
            let garbage = [0xffu8, 0x13, 0x37, (i % 251) as u8];
            for link in [gbp, up, down0] {
                t.send(link, &garbage, true).expect("rogue send");
            }
            t.send(gbp, &foreign, true).expect("rogue send");
            i += 1;
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let status = swarm.wait(LIMIT);
    assert!(status.success(), "launch failed: {status:?}");
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "step-limit");
    assert_eq!(rj["report"]["steps_run"], steps);
    let dropped = rj["report"]["messages_dropped"].as_u64().expect("count");
    assert!(dropped > 0, "agents counted no dropped messages");
    let agent0 = &rj["launch"]["agents"][0];
    assert!(agent0["counters"]["dropped"]["malformed"].as_u64() > Some(0));
    assert!(agent0["counters"]["dropped"]["wrong_run"].as_u64() > Some(0));
    assert!(
        agent0["stats"]["frames_dropped"].as_u64() > Some(0),
        "agent 0 counted no bad frames"
    );
    assert!(rj["launch"]["world"]["summary"]["frames_dropped"].as_u64() > Some(0));
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    // The rogue node (this test's own) was alive when the coordinator finished, so the
    // coordinator rightly left the prefix to it: exactly the prefix's management file remains,
    // nothing of the run's services, and this test removes what its node kept.
    let left = leftover_shm(&p);
    assert!(
        left.len() == 1 && left[0].ends_with(".global_mgmt"),
        "more than the prefix's management file is left: {left:?}"
    );
    remove_shm_files(&p);
}

/// `run` and `launch --lockstep` under fault plans combined with a lossy channel: the same
/// world core decides every step in both, so every output file and run.json (ledger check
/// included) must be the same bytes.
#[test]
fn lockstep_launch_reproduces_the_in_process_run_under_fault_plans() {
    let conditions: [&[&str]; 4] = [
        // Stopping at consensus (step 203 of 3 000) after a kill, a restart and a partition,
        // with loss: the world stops at the step `run` stops at, so the ledgers agree.
        &[
            "--seed",
            "3",
            "--loss",
            "0.3",
            "--fault",
            "kill:1@50",
            "--fault",
            "restart:1@120",
            "--fault",
            "partition:0,1,2,3|4,5,6,7@60..150",
            "--steps",
            "3000",
        ],
        // Kill two, restart both (in the other order), half the messages lost.
        &[
            "--seed",
            "11",
            "--loss",
            "0.5",
            "--fault",
            "kill:2@80",
            "--fault",
            "kill:5@80",
            "--fault",
            "restart:5@150",
            "--fault",
            "restart:2@260",
            "--steps",
            "400",
            "--no-stop-at-consensus",
        ],
        // A pause, a partition of the halves and a stuck sensor, with loss.
        &[
            "--seed",
            "4",
            "--loss",
            "0.3",
            "--fault",
            "pause:3@40..140",
            "--fault",
            "partition:0,1,2,3|4,5,6,7@60..200",
            "--fault",
            "stuck:6=0.9@20..300",
            "--steps",
            "350",
            "--no-stop-at-consensus",
        ],
        // Another map and team: random kills with restarts, a noisy sensor, loss.
        &[
            "--map",
            "lobby",
            "--agents",
            "4",
            "--seed",
            "2",
            "--loss",
            "0.2",
            "--fault",
            "random-kill:2@30..120+restart:60",
            "--fault",
            "noise:1=3@10..200",
            "--steps",
            "300",
            "--no-stop-at-consensus",
        ],
    ];
    for args in conditions {
        let want = reference(args);
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &[&["--lockstep"], args].concat());
        let status = swarm.wait(LIMIT);
        assert!(status.success(), "launch {args:?} failed: {status:?}");
        assert_same_files(&swarm, &want, &format!("{args:?}"));
        let a = comparable_run_json(&want.path().join("run.json"));
        let b = comparable_run_json(&swarm.out.path().join("run.json"));
        assert!(
            a["report"]["ledger"].is_object(),
            "{args:?}: no ledger check"
        );
        assert!(
            a["report"]["faults"]
                .as_array()
                .is_some_and(|f| !f.is_empty()),
            "{args:?}: no fault took effect"
        );
        // Every fault heals before the end: after settling nothing is lost.
        let l = &b["report"]["ledger"];
        assert_eq!(l["measurements_lost"], 0, "{args:?}: {l}");
        assert_eq!(l["tables_identical"], true, "{args:?}: {l}");
        assert!(l["settle_steps"].as_u64() > Some(0), "{args:?}: {l}");
        let rj = swarm.run_json();
        assert_eq!(rj["launch"]["records_missing"], 0, "{args:?}");
        if !args.contains(&"--no-stop-at-consensus") {
            assert!(
                b["report"]["steps_run"].as_u64() < b["config"]["steps"].as_u64(),
                "{args:?}: the run did not stop at consensus"
            );
            assert_eq!(rj["launch"]["stop"], "consensus", "{args:?}");
            assert_eq!(rj["launch"]["world"]["summary"]["reason"], "Consensus");
        }
        assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
        assert_eq!(leftover_shm(&p), Vec::<String>::new());
    }
}
