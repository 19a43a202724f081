//! The end of an emulated swarm run, judged from the trial folders alone: the bridges'
//! summaries are clean, every node was visited and measured, the ranking from the recording
//! correlates with the field's ground truth far better than a shuffled one, every agent
//! ended with the statistics table of all recorded measurements (nothing lost between them;
//! in fusion mode `gbp`, where measurement factors go to a node's owner only, every owner
//! with all of its nodes'), and every agent ranks every node.

use std::path::{Path, PathBuf};

use swarmrank_agent::estimate::distributed::Ownership;
use swarmrank_agent::estimate::{
    Estimate, GbpParams, StatsTable, exact_solve, visit_weighted_means,
};
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::metrics::ranking::spearman;
use swarmrank_hardware::trial::{TrialMeta, TrialReader, read_agent_estimates};

use super::{KAPPA, ROVERS, SIGMA_DB};

/// How the rovers' agents fuse what they measured (`[agent] fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fusion {
    /// Every agent replicates every agent's statistics table.
    Replica,
    /// GBP messages; a node's measurement factors go to its owner only.
    Gbp,
}

impl Fusion {
    pub fn name(self) -> &'static str {
        match self {
            Fusion::Replica => "replica",
            Fusion::Gbp => "gbp",
        }
    }
}

/// A deterministic permutation (xorshift Fisher-Yates).
fn shuffled(v: &[f64], seed: u64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut out = v.to_vec();
    for i in (1..out.len()).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        out.swap(i, (s % (i as u64 + 1)) as usize);
    }
    out
}

fn means(e: &[Estimate]) -> Vec<f64> {
    e.iter()
        .map(|x| match x {
            Estimate::Known { mean, .. } => *mean,
            Estimate::Unknown => f64::NAN,
        })
        .collect()
}

/// Every bridge's summary: its agent sent its final account, never restarted, no frame
/// dropped.
pub fn check_summaries(summaries: &[serde_json::Value]) {
    for (r, s) in summaries.iter().enumerate() {
        println!("rover {r}: {s}");
        assert_eq!(
            s["agent_final"], true,
            "rover {r} agent sent its final account"
        );
        assert_eq!(s["agent_restarts"], 0, "rover {r}");
        assert_eq!(s["frames_dropped"], 0, "rover {r}");
    }
}

/// Every rover ran zenoh TLS with server names checked and signing on (the defaults), its
/// summary carries the agent's refusal counts (the rows of its
/// `agent-<robot>.refusals.csv`), and no swarm-key, access-control or provenance refusal
/// happened between genuine rovers (a relayed entry, factor, belief or heartbeat of one
/// refused by another would be one).
pub fn check_tls_summaries(summaries: &[serde_json::Value]) {
    for (r, s) in summaries.iter().enumerate() {
        assert_eq!(s["peers"]["security"], "tls", "rover {r}: {s}");
        assert_eq!(s["peers"]["signing"], "on", "rover {r}: {s}");
        let rows = s["peers"]["refusals"]["rows"]
            .as_array()
            .unwrap_or_else(|| panic!("rover {r} has no refusal counts: {s}"));
        for row in rows {
            let kind = row["kind"].as_str().unwrap_or("");
            assert!(
                kind.starts_with("tls-"),
                "rover {r}: a genuine rover was refused: {row}"
            );
        }
    }
}

/// Every trial folder's `trial.toml` records TLS and signing on.
pub fn check_trial_protection(trials: &Path) {
    let mut seen = 0;
    for dir in std::fs::read_dir(trials).unwrap().flatten() {
        let path = dir.path().join("trial.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let meta = TrialMeta::from_toml_str(&text, &path.display().to_string()).unwrap();
        let peers = meta.peers.expect("a [peers] table");
        assert_eq!(
            (peers.security.as_str(), peers.signing.as_str()),
            ("tls", "on"),
            "{}",
            path.display()
        );
        assert!(peers.warnings.is_empty(), "{:?}", peers.warnings);
        seen += 1;
    }
    assert_eq!(seen, ROVERS);
}

/// The recording and every agent's final table (see the module header); `patrol_s` only
/// goes into the printed line.
pub fn check_outcome(
    trials: &Path,
    graph: &PatrolGraph,
    truth: &[f64],
    patrol_s: f64,
    fusion: Fusion,
) {
    let n = graph.node_count();
    let folders: Vec<PathBuf> = {
        let mut v: Vec<PathBuf> = std::fs::read_dir(trials)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        v.sort();
        v
    };
    assert_eq!(folders.len(), ROVERS);
    let reader = TrialReader::new().node_count(n);
    let trial = reader.load_any(trials).expect("merged trial");
    let mut visited = vec![false; n];
    for a in &trial.arrivals {
        visited[a.node] = true;
    }
    assert!(visited.iter().all(|v| *v), "unvisited nodes: {visited:?}");
    // The localiser's covariance went through rosbridge and the arrival detector into the
    // recording (the mock publishes 0.01 m² on the x and y diagonal).
    for m in &trial.measurements {
        let v = m.pose_var.expect("a pose variance column");
        assert!((v - 0.01).abs() < 1e-12, "line {}: {v}", m.line);
    }
    let mut table = StatsTable::new(ROVERS, n);
    let precision = 1.0 / (SIGMA_DB * SIGMA_DB);
    // Per robot in time order, as each agent recorded its own row.
    for robot in 0..ROVERS as u32 {
        for m in trial.measurements.iter().filter(|m| m.robot == robot) {
            table
                .record_own(robot as usize, m.node, m.value, precision)
                .expect("valid measurement");
        }
    }
    let measured: Vec<usize> = (0..n)
        .map(|i| table.node_totals(i).count as usize)
        .collect();
    assert!(
        measured.iter().all(|&c| c >= 1),
        "measurements per node {measured:?}"
    );

    // The ranking from the recording.
    let weighted = means(&visit_weighted_means(&table));
    let params = GbpParams {
        kappa: KAPPA,
        ..GbpParams::default()
    };
    let exact = means(&exact_solve(graph, &params, &table.unaries()).expect("exact solve"));
    let rho_w = spearman(truth, &weighted).expect("rho weighted");
    let rho_gbp = spearman(truth, &exact).expect("rho gbp");
    let shuffles: Vec<f64> = (1..=200)
        .filter_map(|k| spearman(truth, &shuffled(&exact, k)))
        .collect();
    let rho_random = shuffles.iter().sum::<f64>() / shuffles.len() as f64;
    let mut sorted = shuffles.clone();
    sorted.sort_by(f64::total_cmp);
    let rho_random_p95 = sorted[(sorted.len() * 95) / 100];
    println!(
        "patrol {patrol_s:.1} s, {} measurements (per node {measured:?}); Spearman vs truth: \
         weighted {rho_w:.3}, GBP/exact {rho_gbp:.3}; shuffled: mean {rho_random:.3}, 95th \
         percentile {rho_random_p95:.3}",
        trial.measurements.len()
    );
    assert!(rho_gbp > 0.5 && rho_w > 0.5, "{rho_gbp} {rho_w}");
    assert!(
        rho_gbp > rho_random_p95 + 0.2,
        "{rho_gbp} vs {rho_random_p95}"
    );
    assert!(rho_random.abs() < 0.2, "{rho_random}");

    // Every agent ended with the whole swarm's table (in mode gbp: at the nodes it owns).
    let want = table.unaries();
    let owners = Ownership::new(graph, ROVERS);
    for (robot, dir) in folders.iter().enumerate() {
        let rows = read_agent_estimates(dir).expect("agent_estimates.csv");
        assert_eq!(rows.len(), n, "{}", dir.display());
        let holds_all = |node: usize| {
            fusion == Fusion::Replica || usize::from(owners.owner_of_node(node)) == robot
        };
        for (row, &(p, s)) in rows.iter().zip(&want).filter(|(r, _)| holds_all(r.node)) {
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
            assert!(
                close(row.unary_prec, p) && close(row.unary_sum, s),
                "{}: node {} has ({}, {}), the recording ({p}, {s})",
                dir.display(),
                row.node,
                row.unary_prec,
                row.unary_sum
            );
        }
        // The agent's own GBP ranks every node (in mode gbp from the beliefs it heard), as
        // well as the replay.
        assert!(
            rows.iter().all(|r| r.gbp_mean.is_some()),
            "{}: a node without an estimate",
            dir.display()
        );
        let gbp: Vec<f64> = rows
            .iter()
            .map(|r| r.gbp_mean.unwrap_or(f64::NAN))
            .collect();
        let rho_agent = spearman(truth, &gbp).expect("agent rho");
        assert!(rho_agent > 0.5, "{}: {rho_agent}", dir.display());
    }
}
