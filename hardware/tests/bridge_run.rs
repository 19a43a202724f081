//! `swarmrank-bridge run` on one emulated rover: the bridge restarts an agent that was killed
//! (SIGKILL) and the patrol goes on; it publishes the agent's ranking and estimates back to
//! ROS (`[ros_out]`) at its bounded rate; a bad configuration is refused naming its key; the
//! example configuration is accepted; the run's MCAP recording holds the trial's
//! measurements, the rover's pose and its agent's estimates; `[agent] fusion = "gbp"` starts
//! the agent in that mode. Every process is reaped and the rover's iceoryx2 prefix leaves
//! nothing in `/dev/shm` but its management file. Helpers in `bridge_support/`.
//!
//! Needs `swarmrank-agent` next to `swarmrank-bridge` (see rover_swarm.rs).

use std::process::Command;
use std::time::{Duration, Instant};

use swarmrank_protocol::transport::supervise::{
    is_management_file, process_running as alive, running_children as children_of, shm_files,
};

mod bridge_support;

use bridge_support::*;

#[test]
fn a_killed_agent_is_restarted_and_the_patrol_goes_on() {
    let Rover {
        root,
        trials,
        cfg,
        prefix,
        graph,
        mock,
        fake,
        slave,
    } = emulated_rover(
        "restart",
        "",
        "restart_initial_s = 0.2\n",
        "flush_s = 0.3\n",
    );
    let (mut procs, bridge_pid) = spawn_bridge(root.path(), &cfg, &prefix);
    assert!(
        wait_until(Duration::from_secs(60), || measurements(&trials) >= 2),
        "no measurements"
    );
    let first = children_of(bridge_pid);
    assert_eq!(first.len(), 1, "one agent child: {first:?}");
    procs.agents.extend(&first);
    signal(first[0], 9);
    let before = measurements(&trials);
    let mut second = Vec::new();
    assert!(
        wait_until(Duration::from_secs(30), || {
            second = children_of(bridge_pid)
                .into_iter()
                .filter(|p| !first.contains(p))
                .collect();
            !second.is_empty()
        }),
        "the agent was not restarted"
    );
    procs.agents.extend(&second);
    assert!(
        wait_until(Duration::from_secs(60), || measurements(&trials)
            >= before + 2),
        "the patrol stopped after the restart"
    );
    // A Ctrl-C to the whole process group: the agent and the bridge get SIGINT together. The
    // agent stops, and the bridge must not restart it while it shuts down.
    signal(second[0], 2);
    signal(bridge_pid, 2);
    let mut b = procs.bridge.take().unwrap();
    let status = b.wait().unwrap();
    let mut out = String::new();
    if let Some(mut so) = b.stdout.take() {
        use std::io::Read;
        let _ = so.read_to_string(&mut out);
    }
    assert!(status.success(), "{status}");
    let s: serde_json::Value = serde_json::from_str(out.trim()).expect(&out);
    assert_eq!(
        s["agent_restarts"], 1,
        "no restart during the shutdown: {s}"
    );
    assert!(procs.agents.iter().all(|&p| !alive(p)));
    // The summary says what the files hold.
    let rows = s["rows"].clone();
    assert_eq!(s["measurements"], rows["measurements"], "{s}");
    assert_eq!(s["arrivals"], rows["arrivals"], "{s}");
    assert_eq!(s["measurements"], measurements(&trials) as u64, "{s}");
    check_recording(&trials, graph.node_count(), &s);
    // The restart is in the recording's log, as a process event.
    let dir = std::fs::read_dir(&trials)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let rec = swarmrank_record::read_recording(&dir.join("recording.mcap")).unwrap();
    assert!(
        rec.frames
            .iter()
            .flat_map(|f| &f.events)
            .any(|e| e.source == "process" && e.text.contains("restarting")),
        "no restart event"
    );
    fake.stop();
    mock.stop();
    drop(slave);
    let left: Vec<String> = shm_files(&prefix)
        .into_iter()
        .filter(|f| !is_management_file(f))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// `[agent] fusion = "gbp"`: the bridge hands the mode to its agent (the launch spec it
/// writes says so), the agent runs it and the patrol and the recording go on as in the
/// replica.
#[test]
fn a_rover_in_fusion_mode_gbp_starts_its_agent_in_that_mode() {
    let Rover {
        root,
        trials,
        cfg,
        prefix,
        graph,
        mock,
        fake,
        slave,
    } = emulated_rover(
        "gbp",
        "",
        "fusion = \"gbp\"\nkappa = 0.001\nattribution = \"naive\"\n",
        "flush_s = 0.3\n",
    );
    let (mut procs, bridge_pid) = spawn_bridge(root.path(), &cfg, &prefix);
    assert!(
        wait_until(Duration::from_secs(60), || measurements(&trials) >= 3),
        "no measurements"
    );
    procs.agents.extend(children_of(bridge_pid));
    let spec = swarmrank_protocol::launch_spec::LaunchSpec::read(
        &root.path().join("swarmrank-state").join("launch-r0.spec"),
    )
    .unwrap();
    assert!(
        spec.agent_params
            .iter()
            .all(|p| p.fusion == swarmrank_agent::estimate::FusionMode::Gbp),
        "the agent was not started in mode gbp"
    );
    signal(bridge_pid, 2);
    let mut b = procs.bridge.take().unwrap();
    let status = b.wait().unwrap();
    let mut out = String::new();
    if let Some(mut so) = b.stdout.take() {
        use std::io::Read;
        let _ = so.read_to_string(&mut out);
    }
    assert!(status.success(), "{status}");
    assert!(procs.agents.iter().all(|&p| !alive(p)));
    let s: serde_json::Value = serde_json::from_str(out.trim()).expect(&out);
    check_recording(&trials, graph.node_count(), &s);
    fake.stop();
    mock.stop();
    drop(slave);
    let left: Vec<String> = shm_files(&prefix)
        .into_iter()
        .filter(|f| !is_management_file(f))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// The rover's ros_out end to end: the real bridge, its agent and the emulated rover; the
/// mock rosbridge records what arrives on the two topics.
#[test]
fn the_bridge_publishes_the_agents_ranking_and_markers_to_ros() {
    let Rover {
        root,
        trials,
        cfg,
        prefix,
        graph,
        mock,
        fake,
        slave,
    } = emulated_rover("rosout", "[ros_out]\nrate_hz = 2.0\n\n", "", "");
    let n = graph.node_count();
    let started = Instant::now();
    let (mut procs, bridge_pid) = spawn_bridge(root.path(), &cfg, &prefix);
    let ranking_topic = "/swarmrank/ranking";
    let ranked = |m: &serde_json::Value| {
        serde_json::from_str::<serde_json::Value>(m["data"].as_str().unwrap_or(""))
            .is_ok_and(|d| d["ranking"].as_array().is_some_and(|r| r.len() >= 2))
    };
    assert!(
        wait_until(Duration::from_secs(90), || mock
            .published(ranking_topic)
            .iter()
            .any(|p| ranked(&p.msg))),
        "no ranking with two known nodes was published"
    );
    procs.agents.extend(children_of(bridge_pid));
    signal(bridge_pid, 2);
    let mut b = procs.bridge.take().unwrap();
    let status = b.wait().unwrap();
    let ran_s = started.elapsed().as_secs_f64();
    let mut out = String::new();
    if let Some(mut so) = b.stdout.take() {
        use std::io::Read;
        let _ = so.read_to_string(&mut out);
    }
    assert!(status.success(), "{status}");
    let s: serde_json::Value = serde_json::from_str(out.trim()).expect(&out);
    let rounds = s["ros_out"]["rounds"].as_u64().unwrap();
    assert_eq!(s["ros_out"]["telemetry_dropped"], 0, "{s}");
    assert!(rounds >= 1, "{s}");
    assert!(
        rounds as f64 <= 2.0 * ran_s + 1.0,
        "{rounds} rounds in {ran_s} s"
    );

    let ads = mock.advertised();
    for (topic, ty) in [
        (ranking_topic, "std_msgs/msg/String"),
        (
            "/swarmrank/estimates_markers",
            "visualization_msgs/msg/MarkerArray",
        ),
    ] {
        assert!(ads.iter().any(|a| a.0 == topic && a.1 == ty), "{ads:?}");
    }
    let strings = mock.published(ranking_topic);
    let arrays = mock.published("/swarmrank/estimates_markers");
    assert!(!strings.is_empty() && strings.len() as u64 <= rounds, "{s}");
    assert!(!arrays.is_empty() && arrays.len() as u64 <= rounds, "{s}");
    let mut last_step = 0;
    for p in &strings {
        let doc: serde_json::Value = serde_json::from_str(p.msg["data"].as_str().unwrap()).unwrap();
        assert_eq!(doc["robot"], 0);
        assert_eq!(doc["estimator"], "gbp");
        let step = doc["step"].as_u64().unwrap();
        assert!(step >= last_step, "steps go forward");
        last_step = step;
        let ids = |k: &str| -> Vec<usize> { serde_json::from_value(doc[k].clone()).unwrap() };
        let (ranking, unknown) = (ids("ranking"), ids("unknown"));
        // Every node exactly once: ranked or Unknown, and a patrol node of the map.
        let mut all: Vec<usize> = ranking.iter().chain(&unknown).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..n).collect::<Vec<_>>(), "{doc}");
        let nodes = doc["nodes"].as_array().unwrap();
        let mean = |i: usize| nodes[i]["mean"].as_f64();
        assert!(
            ranking.windows(2).all(|w| mean(w[0]) >= mean(w[1])),
            "{doc}"
        );
        assert!(unknown.iter().all(|&i| mean(i).is_none()), "{doc}");
    }
    for a in &arrays {
        let markers = a.msg["markers"].as_array().unwrap();
        assert_eq!(markers.len(), 2 * n);
        assert!(markers.iter().all(|m| m["header"]["frame_id"] == "map"));
    }
    assert!(procs.agents.iter().all(|&p| !alive(p)));
    assert_eq!(s["recording"]["errors"], 0, "{s}");
    assert_eq!(s["recording"]["telemetry_refused"], 0, "{s}");
    assert_eq!(s["recording"]["frames_dropped"], 0, "{s}");
    check_recording(&trials, n, &s);
    fake.stop();
    mock.stop();
    drop(slave);
    let left: Vec<String> = shm_files(&prefix)
        .into_iter()
        .filter(|f| !is_management_file(f))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn bad_configs_are_refused_naming_the_key_and_the_example_is_valid() {
    let root = tempfile::tempdir().unwrap();
    let example = Command::new(bridge_bin())
        .arg("example-config")
        .output()
        .unwrap();
    assert!(example.status.success());
    let ex = root.path().join("example.toml");
    std::fs::write(&ex, &example.stdout).unwrap();
    let check = Command::new(bridge_bin())
        .arg("check-config")
        .arg(&ex)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let text = String::from_utf8_lossy(&example.stdout).into_owned();
    for (from, to, key) in [
        ("tick_hz = 10.0", "tick_hz = 0.0", "agent.tick_hz"),
        ("size = 1", "size = 0", "swarm.size"),
        ("robot = 0", "robot = 3", "patrol.robot"),
        // Mode gbp with the example's pose-aware attribution (a rover's readings carry a
        // pose covariance).
        ("fusion = \"replica\"", "fusion = \"gbp\"", "agent.fusion"),
    ] {
        assert!(text.contains(from), "{from} not in the example:\n{text}");
        let bad = root.path().join("bad.toml");
        std::fs::write(&bad, text.replace(from, to)).unwrap();
        let run = Command::new(bridge_bin())
            .args(["run", "--config"])
            .arg(&bad)
            .current_dir(root.path())
            .output()
            .unwrap();
        assert!(!run.status.success());
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains(key), "{key}: {err}");
    }
    // check-config also refuses what `run` would refuse at start (issue 15).
    for (from, to, said) in [
        (
            "restart_max_s = 30.0",
            "restart_max_s = 0.1",
            "agent.restart_max_s",
        ),
        (
            "binary = \"\"",
            "binary = \"/no/such/agent\"",
            "/no/such/agent not found",
        ),
        (
            "peers = \"\"",
            "peers = \"/no/such/peers.toml\"",
            "agent.peers",
        ),
    ] {
        assert!(text.contains(from), "{from} not in the example:\n{text}");
        let bad = root.path().join("bad.toml");
        std::fs::write(&bad, text.replace(from, to)).unwrap();
        let check = Command::new(bridge_bin())
            .arg("check-config")
            .arg(&bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&check.stderr);
        assert!(!check.status.success(), "{to} passed check-config");
        assert!(err.contains(said), "{to}: {err}");
    }
}

/// The bridge asks its agent binary what it supports (`--capabilities`): a binary that cannot
/// answer is refused at start with an error naming it, and so are zenoh peers for an agent
/// without the zenoh transport — never a restart loop.
#[test]
fn an_agent_that_cannot_say_what_it_supports_is_refused_at_start() {
    let caps = Command::new(agent_bin())
        .arg("--capabilities")
        .output()
        .unwrap();
    assert!(caps.status.success());
    let words = String::from_utf8_lossy(&caps.stdout).into_owned();
    assert!(words.lines().any(|l| l == "state-dir"), "{words}");
    let root = tempfile::tempdir().unwrap();
    let example = Command::new(bridge_bin())
        .arg("example-config")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&example.stdout).into_owned();
    // `true` answers nothing (no zenoh); `false` cannot answer at all.
    for (binary, peers, want) in [
        ("/bin/false", "", "does not answer --capabilities"),
        (
            "/bin/true",
            "peers.toml",
            "built without the zenoh transport",
        ),
    ] {
        let cfg = text
            .replace("binary = \"\"", &format!("binary = {binary:?}"))
            .replace("peers = \"\"", &format!("peers = {peers:?}"));
        let path = root.path().join("bridge.toml");
        std::fs::write(&path, cfg).unwrap();
        let run = Command::new(bridge_bin())
            .args(["run", "--config"])
            .arg(&path)
            .current_dir(root.path())
            .output()
            .unwrap();
        assert!(!run.status.success(), "{binary} was accepted");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            err.contains(want) && err.contains(binary),
            "{binary}: {err}"
        );
    }
}
