//! A sweep run as three shards and merged writes the same folder as the sweep run whole, byte
//! for byte (runs.csv, summary.csv, the part files and the figures); a missing or a duplicated
//! shard is refused, naming the folders, and nothing is written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use swarmrank_coordinator::commands::sweep::{SweepArgs, run};

/// 2 mis-ordering levels × 2 loss levels × 2 seeds: 8 condition-seeds, so the shards hold 3,
/// 3 and 2, and both the Figure 3 and the loss figure are drawn.
const EXP: &str = r#"
name = "shards"
runs = 2
seed_base = 7
[base]
map = "lobby"
agents = 4
steps = 300
patrol = "cgg"
[axes]
misorder = [0.1, 0.3]
loss = [0.0, 0.5]
"#;

fn args(experiment: Option<&Path>, out: &Path) -> SweepArgs {
    SweepArgs {
        experiment: experiment.map(Path::to_path_buf),
        out: Some(out.to_path_buf()),
        jobs: Some(1),
        no_exact: false,
        shard: None,
        merge: Vec::new(),
        fusion_rule: None,
    }
}

fn sweep_shard(exp: &Path, out: &Path, shard: &str) {
    let mut a = args(Some(exp), out);
    a.shard = Some(shard.parse().expect("shard"));
    run(a).expect("shard run");
}

/// Merges `dirs` into `out`; the error as the command prints it.
fn merge(dirs: &[&PathBuf], out: &Path) -> Result<(), String> {
    let mut a = args(None, out);
    a.merge = dirs.iter().map(|d| d.to_path_buf()).collect();
    run(a).map_err(|e| format!("{e:#}"))
}

/// Every file under `dir`, by path relative to it.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("under dir");
                out.insert(rel.display().to_string(), std::fs::read(&p).expect("read"));
            }
        }
    }
    out
}

fn shard_json(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("shard.json")).expect("shard.json");
    serde_json::from_str(&text).expect("json")
}

#[test]
fn three_shards_merge_into_the_unsharded_sweep_and_bad_sets_are_refused() {
    let root = tempfile::tempdir().expect("temp dir");
    let exp = root.path().join("shards.toml");
    std::fs::write(&exp, EXP).expect("write experiment");
    let whole = root.path().join("whole");
    run(args(Some(&exp), &whole)).expect("unsharded sweep");

    let shard = |k: usize| root.path().join(format!("s{k}"));
    for k in 0..3 {
        sweep_shard(&exp, &shard(k), &format!("{k}/3"));
    }
    let m = shard_json(&shard(1));
    assert_eq!(
        (m["experiment"].as_str(), m["shard"].as_u64()),
        (Some("shards"), Some(1))
    );
    assert_eq!(m["shards"].as_u64(), Some(3));
    // Positions 1, 4 and 7 of the enumeration (conditions in axis order, then seeds).
    assert_eq!(
        m["runs"],
        serde_json::json!([
            "misorder=0.1,loss=0,seed=8",
            "misorder=0.3,loss=0,seed=7",
            "misorder=0.3,loss=0.5,seed=8",
        ])
    );
    // Runs per shard: one part each (its `.fusion.csv` beside it is not counted).
    let parts = |d: &Path| {
        std::fs::read_dir(d.join("parts"))
            .expect("parts")
            .filter(|e| {
                !e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".fusion.csv"))
            })
            .count()
    };
    assert_eq!(
        [parts(&shard(0)), parts(&shard(1)), parts(&shard(2))],
        [3, 3, 2]
    );

    let merged = root.path().join("merged");
    merge(&[&shard(2), &shard(0), &shard(1)], &merged).expect("merge");
    let (a, b) = (files(&whole), files(&merged));
    let names: Vec<&str> = a
        .keys()
        .map(String::as_str)
        .filter(|n| !n.starts_with("parts/"))
        .collect();
    assert_eq!(
        names,
        ["comms-loss.png", "figure3.png", "runs.csv", "summary.csv"]
    );
    assert_eq!(
        a.len(),
        4 + 2 * 8,
        "four outputs and eight runs' part and fusion files"
    );
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(
            b[name] == *bytes,
            "{name} differs between the sweep and the merge"
        );
    }
    let runs = String::from_utf8(a["runs.csv"].clone()).expect("utf-8");
    assert_eq!(
        runs.lines().count(),
        1 + 8 * 4,
        "a row per run and estimator"
    );

    // A shard left out: refused, naming what was given, and nothing written.
    let refused = root.path().join("refused");
    let e = merge(&[&shard(0), &shard(2)], &refused).unwrap_err();
    assert_eq!(
        e,
        format!(
            "shard 1 of 3 (numbered from 0) missing: the folders given ({}, {}) hold shards 0, 2",
            shard(0).display(),
            shard(2).display()
        )
    );
    // A shard twice (a copy of its folder beside it).
    let copy = root.path().join("s1-copy");
    std::fs::create_dir_all(copy.join("parts")).expect("mkdir");
    for (name, bytes) in files(&shard(1)) {
        std::fs::write(copy.join(name), bytes).expect("copy");
    }
    let e = merge(&[&shard(0), &shard(1), &copy, &shard(2)], &refused).unwrap_err();
    assert_eq!(
        e,
        format!(
            "shard 1/3 is given twice: {} and {}",
            shard(1).display(),
            copy.display()
        )
    );
    // A folder that is no finished shard.
    let e = merge(&[&shard(0), &whole], &refused).unwrap_err();
    assert!(
        e.starts_with(&format!(
            "{} is not a finished shard: it has no shard.json",
            whole.display()
        )),
        "{e}"
    );
    assert!(!refused.exists(), "a refused merge writes nothing");
}
