//! `swarmrank-bridge run --config bridge.toml`: one rover's bridge and agent, wired.
//!
//! 1. Reads and validates the config, loads the patrol map, writes the agent's launch spec to
//!    `agent.state_dir`, and creates the trial folder (every raw RSSI reading, pose, arrival
//!    and measurement goes in; `agent_estimates.csv` at the end).
//! 2. Opens this rover's iceoryx2 links *before* starting the agent (`down/<robot>` to send,
//!    `up` to receive, with room for every rover's bridge and agent on a shared prefix), so
//!    the services exist with QoS that fits the whole swarm whatever starts first.
//! 3. Opens the XBee and the rosbridge client on one clock, starts the agent child, and loops:
//!    readings and poses into the [`ArrivalDetector`] and the recorder, observations into
//!    the [`WorldLink`] (the world's realtime role), its frames to the agent and its goals to
//!    rosbridge, supervising the agent (restart with backoff, dead-node cleanup), and
//!    publishing the agent's ranking and estimates back to ROS at `ros_out.rate_hz`
//!    ([`RosOut`]).
//! 4. On SIGTERM/SIGINT: stops feeding (and recording) visits and restarting the agent (a
//!    Ctrl-C to the process group stops it too), keeps ticking for `STOP_GRACE` so the agent
//!    absorbs its peers' last messages (and reports them in its telemetry), sends `Stop`,
//!    waits for its exit (SIGTERM, then SIGKILL), cleans up its iceoryx2 node, finishes the
//!    trial folder and its MCAP recording (`recording.mcap`, or `--mcap FILE`; see
//!    [`swarmrank_hardware::bridge::recording`]) and prints a JSON summary line on stdout whose `arrivals` and
//!    `measurements` are the rows written.
//!
//! The wait is the iceoryx2 waitset with a timeout of at most [`POLL`] (readings and poses
//! arrive on channels from their reader threads): no busy loop.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use swarmrank_hardware::bridge::swarm_config::{iox_prefix, run_id};
use swarmrank_hardware::bridge::{
    ArrivalDetector, BridgeConfig, BridgeRecorder, FrameBuilder, Observation, Output,
    RECORDING_FILE, RestartPolicy, RosOut, WorldLink, bridge_scene, goal_for_node, launch_spec,
};
use swarmrank_hardware::rosbridge::{ClientEvent, RosTime, RosbridgeClient};
use swarmrank_hardware::serial::{LinkEvent, XbeeLink};
use swarmrank_hardware::trial::{
    FolderRecorder, PeerLinks, RecorderOptions, RssiOrigin, TrialMeta, create_trial_folder,
    utc_string, write_agent_estimates,
};
use swarmrank_protocol::transport::iox::{
    IoxEndpoint, LinkQos, SwarmQos, cleanup_dead_nodes, make_config, names, quiet_logs,
};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::{Transport, Wake, supervise};
use swarmrank_record::{EventLevel, TimeBase, TimeOrigin};

use crate::agent_child::{AgentChild, AgentCommand, ChildEvent, agent_setup};

/// Longest single wait of the loop.
const POLL: Duration = Duration::from_millis(50);
/// After a stop request: how long the agent keeps running (ticked, no new visits) so that
/// its peers' last messages reach it before it stops.
const STOP_GRACE: Duration = Duration::from_millis(1000);
/// How long the agent gets to exit after `Stop` (and again after SIGTERM).
const EXIT_GRACE: Duration = Duration::from_millis(1500);

/// `up` is shared by every agent of a prefix and read by every bridge of it: room for all.
fn up_qos(base: LinkQos, size: usize) -> LinkQos {
    let s = SwarmQos::SPARE;
    LinkQos {
        max_subscribers: base.max_subscribers.max(size + s),
        max_publishers: base.max_publishers.max(size + s),
        max_nodes: base.max_nodes.max(2 * size + 2 * s + 2),
        ..base
    }
}

/// `<trial.dir>/<swarm.name>-r<robot>-<UTC time>` (with `-2`, `-3`, ... if taken).
fn trial_dir(config: &BridgeConfig, start_unix_ms: u64) -> PathBuf {
    let stamp: String = utc_string(start_unix_ms)
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect();
    let name: String = config
        .swarm
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let base =
        Path::new(&config.trial.dir).join(format!("{name}-r{}-{stamp}", config.patrol.robot));
    let mut dir = base.clone();
    let mut n = 2;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{n}", base.display()));
        n += 1;
    }
    dir
}

struct Counters {
    readings: u64,
    poses: u64,
    goals: u64,
    record_errors: u64,
}

pub fn run(config_path: &Path, mcap: Option<PathBuf>, time_origin: TimeOrigin) -> Result<()> {
    let config = BridgeConfig::load(config_path)?;
    if let Some(m) = &mcap {
        swarmrank_record::check_replaceable(m).context("--mcap")?;
    }
    supervise::install_stop_handler().context("installing signal handlers")?;
    quiet_logs();
    let robot = config.patrol.robot;
    let bundle = config.load_map()?;
    let graph = &bundle.graph;
    for w in &bundle.warnings {
        eprintln!("swarmrank-bridge: map warning: {w}");
    }

    // The agent's launch spec.
    let spec = launch_spec(&config, graph)?;
    let state_dir = PathBuf::from(&config.agent.state_dir);
    std::fs::create_dir_all(&state_dir)
        .with_context(|| format!("creating agent.state_dir {}", state_dir.display()))?;
    let spec_path = state_dir.join(format!("launch-r{robot}.spec"));
    std::fs::write(&spec_path, spec.to_bytes()?)
        .with_context(|| format!("writing {}", spec_path.display()))?;
    let (agent_bin, options, peers) = agent_setup(&config)?;
    for w in peers.iter().flat_map(|p| &p.warnings) {
        eprintln!("swarmrank-bridge: WARNING: {w}");
    }

    // iceoryx2: this rover's links, created before the agent opens them.
    let prefix = iox_prefix(&config.swarm, robot);
    let iox_cfg = make_config(&prefix)?;
    let _ = cleanup_dead_nodes(&iox_cfg);
    let qos = SwarmQos::for_swarm(
        config.swarm.size,
        graph.node_count(),
        spec.report_window as usize,
    );
    let mut ep = IoxEndpoint::new(&iox_cfg, &format!("bridge-{robot}"))?;
    let down = ep.add_link(&names::down(robot as usize), LinkRole::Send, &qos.down)?;
    ep.add_link(
        names::UP,
        LinkRole::Receive,
        &up_qos(qos.up, config.swarm.size),
    )?;
    // The peers' bus (`gbp`) is the agents' own: they open it with identical QoS.
    let mut t = ep.transport()?;

    // One clock for readings, poses and the trial; the wall clock read once, at its epoch.
    let epoch = Instant::now();
    let start_wall = SystemTime::now();
    let start_unix_ms = start_wall
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    let dir = trial_dir(&config, start_unix_ms);
    let mut meta =
        TrialMeta::new(spec.map.clone(), vec![robot], start_unix_ms).with_bridge_config(&config)?;
    meta.name = config.swarm.name.clone();
    meta.notes = config.trial.notes.clone();
    let refusals_file = format!("agent-{robot}.refusals.csv");
    meta.peers = peers.as_ref().map(|p| PeerLinks {
        file: p.path.display().to_string(),
        security: p.security.clone(),
        signing: p.signing.clone(),
        warnings: p.warnings.clone(),
        refusals_file: if options.state_dir {
            refusals_file.clone()
        } else {
            String::new()
        },
    });
    let mut recorder = create_trial_folder(&dir, meta, RecorderOptions::default())?;
    // The agent's journal lives in the trial folder: replayed when the supervisor restarts
    // the agent during this run, never carried into the next trial.
    let journal_dir = options
        .state_dir
        .then(|| std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.clone()));
    let origin = RssiOrigin::from(config.serial.rssi);
    let mut scene = bridge_scene(&bundle, config.swarm.size, config.swarm.seed);
    // A recording step is a millisecond since `epoch`: on the wall clock, step 0 is then.
    scene.time_base = TimeBase::at(time_origin, start_wall);
    let mut recording =
        BridgeRecorder::start(&mcap.unwrap_or_else(|| dir.join(RECORDING_FILE)), &scene);
    let mut frames = FrameBuilder::new(robot, graph.node_count());
    warn_recording(&mut recording);

    let mut serial_cfg = config.serial_config();
    serial_cfg.epoch = Some(epoch);
    let link = XbeeLink::open(serial_cfg)?;
    let mut ros_out = RosOut::new(&config.ros_out, config.rosbridge.distro, graph, robot);
    let mut rb_cfg = config.rosbridge_config();
    rb_cfg.epoch = Some(epoch);
    rb_cfg.advertise = ros_out.advertisements();
    let client = RosbridgeClient::spawn(rb_cfg)?;
    let mut detector = ArrivalDetector::new(graph, config.arrival_params())?;
    let mut world = WorldLink::new(graph, robot as u16, run_id(&config.swarm));

    let mut agent = AgentChild::new(
        AgentCommand {
            binary: agent_bin.clone(),
            spec: spec_path.clone(),
            id: robot,
            prefix: prefix.clone(),
            state_dir: journal_dir.clone(),
            peers: peers.as_ref().map(|p| p.path.clone()),
        },
        RestartPolicy::new(config.agent.restart_initial_s, config.agent.restart_max_s),
    );
    eprintln!(
        "swarmrank-bridge: robot {robot} of {} in swarm {:?} (run {:#x}), map {} ({} nodes), \
         iceoryx2 prefix {prefix} ({}), agent {}{}{}, trial folder {}",
        config.swarm.size,
        config.swarm.name,
        spec.run_id,
        bundle.name,
        graph.node_count(),
        if config.swarm.prefix.is_empty() {
            "per rover"
        } else {
            "shared"
        },
        agent_bin.display(),
        if journal_dir.is_some() {
            " with --state-dir"
        } else {
            ""
        },
        peers
            .as_ref()
            .map(|p| format!(" and --peers ({}, signing {})", p.security, p.signing))
            .unwrap_or_default(),
        dir.display()
    );
    eprintln!("swarmrank-bridge: {}", crate::ros_out_summary(&config));

    let hz = config.agent.tick_hz;
    let goal_frame = config.rosbridge.goal_frame.clone();
    let flush_every = Duration::from_secs_f64(config.trial.flush_s);
    let mut last_flush = Instant::now();
    let mut last_pos: Option<(f64, f64)> = None;
    let mut outs: Vec<Output> = Vec::new();
    let mut obs = Vec::new();
    let mut counts = Counters {
        readings: 0,
        poses: 0,
        goals: 0,
        record_errors: 0,
    };
    let mut stopping_since: Option<Instant> = None;
    let mut fatal: Option<anyhow::Error> = None;
    let mut stale = false;

    loop {
        let now = Instant::now();
        if stopping_since.is_none() && supervise::stop_requested() {
            stopping_since = Some(now);
            // A Ctrl-C to the process group stops the agent as well: it must stay stopped.
            agent.hold_restarts();
        }
        if stopping_since.is_some_and(|s| now.duration_since(s) >= STOP_GRACE) {
            break;
        }
        // Sleep until the next tick (at most POLL) or an agent frame.
        let step_f = epoch.elapsed().as_secs_f64() * hz;
        let to_tick = Duration::from_secs_f64(((step_f.floor() + 1.0 - step_f) / hz).max(0.001));
        match t.wait(to_tick.min(POLL)) {
            Ok(Wake::Stop) => {
                // The stop flag is set: iceoryx2 waits return at once from now on.
                std::thread::sleep(Duration::from_millis(10));
            }
            Ok(_) => {}
            Err(e) => {
                fatal = Some(anyhow::Error::new(e).context("waiting on iceoryx2"));
                break;
            }
        }
        if let Err(e) = t.receive(&mut |r| world.on_agent_frame(r.bytes, &mut outs)) {
            fatal = Some(anyhow::Error::new(e).context("receiving from the agent"));
            break;
        }
        while let Ok(ev) = link.events().try_recv() {
            match ev {
                LinkEvent::Reading(r) => {
                    counts.readings += 1;
                    detector.on_rssi(r.t_ms, r.dbm);
                    let node = detector.at_node().or(detector.dwelling_at());
                    frames.on_reading(&r, node);
                    if recorder.reading(robot, &r, origin).is_err() {
                        counts.record_errors += 1;
                    }
                }
                LinkEvent::Radio(info) => eprintln!("swarmrank-bridge: radio {info:?}"),
                LinkEvent::Frame { .. } => {}
                LinkEvent::Fatal(e) => {
                    fatal = Some(anyhow::Error::new(e).context("the XBee serial link failed"));
                }
            }
        }
        if fatal.is_some() {
            break;
        }
        while let Ok(ev) = client.events().try_recv() {
            match ev {
                ClientEvent::Pose(p) => {
                    counts.poses += 1;
                    last_pos = Some((p.pose.x, p.pose.y));
                    obs.clear();
                    obs.extend(detector.on_pose_with_variance(
                        p.t_ms,
                        p.pose.x,
                        p.pose.y,
                        p.pose.yaw,
                        p.pose.pose_var,
                    ));
                    // After a stop request arrivals are neither sent nor recorded, so that
                    // measurements.csv holds exactly what the agents were given.
                    let stopping = stopping_since.is_some();
                    for o in &obs {
                        if stopping && !matches!(o, Observation::Position { .. }) {
                            continue;
                        }
                        frames.on_observations(std::slice::from_ref(o));
                        if recorder.observation(robot, o).is_err() {
                            counts.record_errors += 1;
                        }
                    }
                    if !stopping {
                        world.on_observations(&obs, &mut outs);
                    }
                }
                ClientEvent::PoseStale { age_ms } if !stale => {
                    stale = true;
                    eprintln!("swarmrank-bridge: pose stale ({age_ms} ms old)");
                }
                ClientEvent::PoseFresh => stale = false,
                ClientEvent::Connected { attempt } => {
                    let text = format!("rosbridge connected (attempt {attempt})");
                    eprintln!("swarmrank-bridge: {text}");
                    frames.event(EventLevel::Info, text);
                }
                ClientEvent::Disconnected { reason, retry_in } => {
                    let text = format!("rosbridge disconnected ({reason}), retry in {retry_in:?}");
                    eprintln!("swarmrank-bridge: {text}");
                    frames.event(EventLevel::Warning, text);
                }
                ClientEvent::Status { level, msg, .. } => {
                    eprintln!("swarmrank-bridge: rosbridge {level}: {msg}")
                }
                ClientEvent::BadMessage(_) | ClientEvent::PoseStale { .. } => {}
            }
        }
        let step = (epoch.elapsed().as_secs_f64() * hz).floor() as u64;
        world.poll(step, epoch.elapsed().as_millis() as u64, &mut outs);
        for o in outs.drain(..) {
            match o {
                Output::Frame(bytes) => {
                    if let Err(e) = t.send(down, &bytes, true) {
                        eprintln!("swarmrank-bridge: sending to the agent: {e}");
                    }
                }
                Output::Goal(node) => {
                    if let Some(goal) = goal_for_node(graph, node, &goal_frame, last_pos) {
                        counts.goals += 1;
                        client.send_goal(goal);
                    }
                }
            }
        }
        match agent.poll() {
            Ok(Some(ChildEvent::Started { pid })) => {
                world.expect_agent(pid);
                frames.event(EventLevel::Info, format!("agent started (pid {pid})"));
            }
            Ok(Some(ChildEvent::Died {
                pid,
                code,
                restart_in_ms,
            })) => {
                let text = match restart_in_ms {
                    Some(ms) => format!("agent {pid} exited ({code:?}); restarting in {ms} ms"),
                    None => format!("agent {pid} exited ({code:?}) during shutdown"),
                };
                eprintln!("swarmrank-bridge: {text}");
                frames.event(EventLevel::Warning, text);
                let _ = cleanup_dead_nodes(&iox_cfg);
            }
            Ok(None) => {}
            Err(e) => {
                fatal = Some(e);
                break;
            }
        }
        let now_ms = epoch.elapsed().as_millis() as u64;
        record_frame(&mut frames, &mut recording, &world, now_ms);
        for p in ros_out.poll(now_ms, RosTime::wall_now(), world.telemetry_bytes()) {
            client.publish(&p.topic, p.msg);
        }
        if last_flush.elapsed() >= flush_every {
            last_flush = Instant::now();
            finish_some(&mut recorder, &world, &mut counts);
        }
    }

    // Stop the agent: Stop frame, then wait for its exit and its final account.
    let stop = world.stop_frame();
    let _ = t.send(down, &stop, true);
    let deadline = Instant::now() + EXIT_GRACE;
    while world.final_stats().is_none() && Instant::now() < deadline && agent.pid().is_some() {
        std::thread::sleep(Duration::from_millis(10));
        let _ = t.receive(&mut |r| world.on_agent_frame(r.bytes, &mut outs));
    }
    let code = agent.stop(EXIT_GRACE);
    // The agent's last telemetry, then the file is whole: a stop by signal is a normal end.
    record_frame(
        &mut frames,
        &mut recording,
        &world,
        epoch.elapsed().as_millis() as u64,
    );
    drop(t);
    drop(ep);
    let _ = cleanup_dead_nodes(&iox_cfg);
    let serial = link.stop();
    let published = client.publish_stats();
    client.stop();
    finish_some(&mut recorder, &world, &mut counts);
    let trial_meta = recorder.finish()?;

    let s = world.stats();
    let mut summary = serde_json::json!({
        "robot": robot,
        "trial": dir.display().to_string(),
        "readings": counts.readings,
        "poses": counts.poses,
        "goals": counts.goals,
        // The rows written, not what the detector saw: after a stop request arrivals are
        // neither sent nor recorded, and the summary says what the files hold.
        "arrivals": trial_meta.counts.as_ref().map_or(0, |c| c.arrivals),
        "measurements": trial_meta.counts.as_ref().map_or(0, |c| c.measurements),
        "arrivals_without_rssi": detector.stats().arrivals_without_rssi,
        "steps_sent": s.steps_sent,
        "steps_resent": s.steps_resent,
        "ticks_sent": s.ticks_sent,
        "replies": s.replies,
        "agent_restarts": agent.restarts(),
        "agent_exit_code": code,
        "agent_final": world.final_stats().is_some(),
        "agent_journal": journal_dir.is_some(),
        "frames_dropped": s.frames_dropped,
        // Publish rounds (one message per topic each), refused telemetry, and the messages
        // rosbridge was given or that were dropped while it was unreachable.
        "ros_out": {
            "rounds": ros_out.stats().rounds,
            "telemetry_dropped": ros_out.stats().telemetry_dropped,
            "sent": published.sent,
            "dropped": published.dropped,
        },
        "record_errors": counts.record_errors,
        // The MCAP recording: an error there stopped it, never the robot.
        "recording": {
            "path": recording.path().display().to_string(),
            "errors": recording.errors,
            "frames_dropped": recording.frames_dropped,
            "telemetry_refused": frames.telemetry_refused,
        },
        "serial_frames": serial.decoder.frames,
        "rows": trial_meta.counts,
        "peers": peers.as_ref().map(|p| serde_json::json!({
            "security": p.security,
            "signing": p.signing,
            "refusals": read_refusals(&dir.join(&refusals_file)),
        })),
    });
    // The summary is the recording's report (as run.json is a run's); only the printed line
    // adds the message count, which the finished file alone knows.
    let recorded = recording.finish(Some(&summary));
    warn_recording(&mut recording);
    summary["recording"]["messages"] = recorded.map_or(0, |s| s.messages).into();
    summary["recording"]["errors"] = recording.errors.into();
    println!("{summary}");
    if let Some(e) = fatal {
        return Err(e);
    }
    if counts.record_errors > 0 {
        bail!(
            "{} rows could not be written to {}",
            counts.record_errors,
            dir.display()
        );
    }
    Ok(())
}

/// The agent's refusal counts (`kind,peer,reason,count` rows; see the agent's
/// `--state-dir`) as JSON: `{"total": n, "rows": [{kind, peer, reason, count}, ...]}`;
/// `null` when the agent wrote none. A refusal is also printed as a warning here.
fn read_refusals(path: &Path) -> serde_json::Value {
    let Ok(mut reader) = csv::Reader::from_path(path) else {
        return serde_json::Value::Null;
    };
    let mut rows = Vec::new();
    let mut total = 0u64;
    for rec in reader.records().flatten() {
        let count: u64 = rec.get(3).and_then(|c| c.parse().ok()).unwrap_or(0);
        total += count;
        let field = |i| rec.get(i).unwrap_or("").to_string();
        eprintln!(
            "swarmrank-bridge: refused {count}x: {} {} from {}",
            field(0),
            field(2),
            field(1)
        );
        rows.push(serde_json::json!({
            "kind": field(0), "peer": field(1), "reason": field(2), "count": count,
        }));
    }
    serde_json::json!({ "total": total, "rows": rows })
}

/// Flushes the CSVs and rewrites `agent_estimates.csv` from the latest telemetry.
fn finish_some(recorder: &mut FolderRecorder, world: &WorldLink, counts: &mut Counters) {
    if recorder.flush().is_err() {
        counts.record_errors += 1;
    }
    if let Some(tel) = world.telemetry()
        && write_agent_estimates(recorder.dir(), &tel).is_err()
    {
        counts.record_errors += 1;
    }
}

/// The frame of what happened since the last one, if anything did, into the recording.
fn record_frame(
    frames: &mut FrameBuilder,
    recording: &mut BridgeRecorder,
    world: &WorldLink,
    now_ms: u64,
) {
    if !recording.recording() {
        frames.discard();
        return;
    }
    frames.set_target(world.target());
    if let Some(f) = frames.frame(now_ms, world.telemetry_bytes()) {
        recording.step(f);
        warn_recording(recording);
    }
}

/// Says once that the recording stopped (the robot goes on).
fn warn_recording(recording: &mut BridgeRecorder) {
    if let Some(e) = recording.take_failure() {
        eprintln!(
            "swarmrank-bridge: warning: recording {} stopped, the run goes on: {e}",
            recording.path().display()
        );
    }
}
