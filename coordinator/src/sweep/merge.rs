//! `swarmrank sweep --merge DIR...`: joins finished shard folders into the folder an
//! unsharded sweep of the same experiment writes.
//!
//! Everything is checked before anything is written ([`plan_merge`], no I/O): one experiment
//! file (by SHA-256) and one swarmrank version, one shard count, each shard exactly once, and
//! every condition-seed of the sweep's enumeration in exactly one shard, nothing else; then
//! that each listed run's part file is there. Only then are the parts copied into
//! `--out/parts` and collected by the same code as an unsharded sweep
//! ([`super::runner::collect`]), so `runs.csv` has the same bytes, and the summary and figures
//! come from the sweep command's one writer. The merged folder is an ordinary sweep folder: a
//! `swarmrank sweep EXPERIMENT.toml --out` on it finds every run done.

use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::experiment::{Condition, Experiment};
use super::runner::{
    SweepOutcome, collect, fusion_part_path, job_keys, jobs, part_path, parts_dir,
};
use super::shard::Shard;
use super::shard_manifest::{MANIFEST_FILE, ShardManifest};

/// A shard folder and its `shard.json`.
#[derive(Debug, Clone)]
pub struct ShardFolder {
    pub dir: PathBuf,
    pub manifest: ShardManifest,
}

/// Why shards cannot be merged; every variant names the folder(s) concerned. Returned boxed:
/// it is large, and a refusal is rare.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("no shard folders to merge")]
    NoShards,
    #[error(
        "{0} is not a finished shard: it has no {MANIFEST_FILE} (a shard writes it after its last \
         run; run or resume it with `swarmrank sweep EXPERIMENT.toml --shard K/N --out {0}`)"
    )]
    NotAShard(PathBuf),
    #[error(
        "{dir} is a shard of experiment `{name}` (sha256 {sha}) but {first} is of `{first_name}` \
         (sha256 {first_sha}): shards of different experiment files are not merged"
    )]
    DifferentExperiment {
        dir: PathBuf,
        name: String,
        sha: String,
        first: PathBuf,
        first_name: String,
        first_sha: String,
    },
    #[error(
        "{dir} was run by swarmrank {version} but {first} by {first_version}: shards of \
         different versions are not merged"
    )]
    DifferentVersion {
        dir: PathBuf,
        version: String,
        first: PathBuf,
        first_version: String,
    },
    #[error("{dir} is shard {shard} but {first} is shard {first_shard}: different shard counts")]
    DifferentCount {
        dir: PathBuf,
        shard: Shard,
        first: PathBuf,
        first_shard: Shard,
    },
    #[error("shard {shard} is given twice: {first} and {second}")]
    DuplicateShard {
        shard: Shard,
        first: PathBuf,
        second: PathBuf,
    },
    #[error(
        "shard {missing} of {count} (numbered from 0) missing: the folders given ({given}) hold \
         shards {present}"
    )]
    MissingShards {
        missing: String,
        count: usize,
        given: String,
        present: String,
    },
    #[error("{dir}/{MANIFEST_FILE}: its experiment does not load: {message}")]
    BadExperiment { dir: PathBuf, message: String },
    #[error("condition-seed {key} is in both {first} and {second}")]
    OverlappingRun {
        key: String,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("{dir} holds condition-seed {key}, which experiment `{name}` does not have")]
    UnknownRun {
        key: String,
        dir: PathBuf,
        name: String,
    },
    #[error("condition-seed {key} is in no shard ({dir}, shard {shard}, should hold it)")]
    MissingRun {
        key: String,
        shard: Shard,
        dir: PathBuf,
    },
    #[error("{dir} lists condition-seed {key} in {MANIFEST_FILE} but has no part file {path}")]
    MissingPart {
        key: String,
        dir: PathBuf,
        path: PathBuf,
    },
}

/// The checked shards: the experiment, its enumeration, and where each run's part file is.
#[derive(Debug)]
pub struct MergePlan {
    pub experiment: Experiment,
    pub conditions: Vec<Condition>,
    pub jobs: Vec<(usize, u64)>,
    /// The shard folder holding each job's part, in the order of `jobs`.
    pub sources: Vec<PathBuf>,
}

fn list(items: impl IntoIterator<Item = String>) -> String {
    items.into_iter().collect::<Vec<_>>().join(", ")
}

/// The shards agree with the first on experiment, version and count, and each is given once.
fn check_shards(shards: &[ShardFolder]) -> Result<&ShardFolder, Box<MergeError>> {
    let first = shards.first().ok_or(MergeError::NoShards)?;
    let f = &first.manifest;
    let mut by_index: BTreeMap<usize, &Path> = BTreeMap::new();
    for s in shards {
        let m = &s.manifest;
        if m.experiment_sha256 != f.experiment_sha256 {
            return Err(MergeError::DifferentExperiment {
                dir: s.dir.clone(),
                name: m.experiment.clone(),
                sha: m.experiment_sha256.clone(),
                first: first.dir.clone(),
                first_name: f.experiment.clone(),
                first_sha: f.experiment_sha256.clone(),
            }
            .into());
        }
        if m.swarmrank != f.swarmrank {
            return Err(MergeError::DifferentVersion {
                dir: s.dir.clone(),
                version: m.swarmrank.clone(),
                first: first.dir.clone(),
                first_version: f.swarmrank.clone(),
            }
            .into());
        }
        if m.shards != f.shards {
            return Err(MergeError::DifferentCount {
                dir: s.dir.clone(),
                shard: m.shard(),
                first: first.dir.clone(),
                first_shard: f.shard(),
            }
            .into());
        }
        if let Some(prev) = by_index.insert(m.shard, &s.dir) {
            return Err(MergeError::DuplicateShard {
                shard: m.shard(),
                first: prev.to_path_buf(),
                second: s.dir.clone(),
            }
            .into());
        }
    }
    let missing: Vec<usize> = (0..f.shards)
        .filter(|k| !by_index.contains_key(k))
        .collect();
    if !missing.is_empty() {
        return Err(MergeError::MissingShards {
            missing: list(missing.iter().map(usize::to_string)),
            count: f.shards,
            given: list(shards.iter().map(|s| s.dir.display().to_string())),
            present: list(by_index.keys().map(usize::to_string)),
        }
        .into());
    }
    Ok(first)
}

/// Checks the shards against each other and against the sweep's enumeration (module docs).
pub fn plan_merge(shards: &[ShardFolder]) -> Result<MergePlan, Box<MergeError>> {
    let first = check_shards(shards)?;
    let experiment = Experiment::from_toml_str(&first.manifest.experiment_toml).map_err(|e| {
        Box::new(MergeError::BadExperiment {
            dir: first.dir.clone(),
            message: format!("{e:#}"),
        })
    })?;
    let conditions = experiment.conditions();
    let jobs = jobs(&experiment, conditions.len());
    let mut holder: BTreeMap<&str, &Path> = BTreeMap::new();
    for s in shards {
        for key in &s.manifest.runs {
            if let Some(prev) = holder.insert(key, &s.dir) {
                return Err(MergeError::OverlappingRun {
                    key: key.clone(),
                    first: prev.to_path_buf(),
                    second: s.dir.clone(),
                }
                .into());
            }
        }
    }
    let keys = job_keys(&conditions, &jobs);
    let count = first.manifest.shards;
    let mut sources = Vec::with_capacity(keys.len());
    for (i, key) in keys.iter().enumerate() {
        let Some(dir) = holder.remove(key.as_str()) else {
            let index = i % count;
            let shard = Shard { index, count };
            let dir = shards
                .iter()
                .find(|s| s.manifest.shard == index)
                .map_or_else(PathBuf::new, |s| s.dir.clone());
            return Err(MergeError::MissingRun {
                key: key.clone(),
                shard,
                dir,
            }
            .into());
        };
        sources.push(dir.to_path_buf());
    }
    if let Some((key, dir)) = holder.into_iter().next() {
        return Err(MergeError::UnknownRun {
            key: key.to_string(),
            dir: dir.to_path_buf(),
            name: experiment.name.clone(),
        }
        .into());
    }
    Ok(MergePlan {
        experiment,
        conditions,
        jobs,
        sources,
    })
}

/// Reads each folder's `shard.json`; a folder without one is refused, naming it.
pub fn read_shards(dirs: &[PathBuf]) -> Result<Vec<ShardFolder>> {
    dirs.iter()
        .map(|dir| {
            let manifest =
                ShardManifest::read(dir)?.ok_or_else(|| MergeError::NotAShard(dir.clone()))?;
            Ok(ShardFolder {
                dir: dir.clone(),
                manifest,
            })
        })
        .collect()
}

/// Checks the shards, copies their parts into `out/parts` and writes `out/runs.csv` (module
/// docs). `out` must not be one of the shards.
pub fn merge_shards(dirs: &[PathBuf], out: &Path) -> Result<(Experiment, SweepOutcome)> {
    let same = |d: &Path| match (std::fs::canonicalize(d), std::fs::canonicalize(out)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if let Some(d) = dirs.iter().find(|d| same(d)) {
        anyhow::bail!(
            "--out {} is the shard folder {}: merge into another folder",
            out.display(),
            d.display()
        );
    }
    let plan = plan_merge(&read_shards(dirs)?)?;
    let keys = job_keys(&plan.conditions, &plan.jobs);
    let from: Vec<PathBuf> = keys
        .iter()
        .zip(&plan.sources)
        .map(|(key, dir)| {
            let path = part_path(&parts_dir(dir), key);
            if path.is_file() {
                Ok(path)
            } else {
                Err(Box::new(MergeError::MissingPart {
                    key: key.clone(),
                    dir: dir.clone(),
                    path,
                }))
            }
        })
        .collect::<Result<_, _>>()?;
    let parts = parts_dir(out);
    std::fs::create_dir_all(&parts).with_context(|| format!("creating {}", parts.display()))?;
    for ((key, src), dir) in keys.iter().zip(&from).zip(&plan.sources) {
        // The fusion figures first, as a sweep writes them: a part implies its fusion file.
        let fusion = fusion_part_path(&parts_dir(dir), key);
        if fusion.is_file() {
            copy_whole(&fusion, &fusion_part_path(&parts, key))?;
        }
        copy_whole(src, &part_path(&parts, key))?;
    }
    let rows = collect(&plan.conditions, &plan.jobs, &parts, out)?;
    let outcome = SweepOutcome {
        rows,
        ran: 0,
        skipped: plan.jobs.len(),
    };
    Ok((plan.experiment, outcome))
}

/// Copies `src` to `dest` whole, like a sweep's own parts: a killed merge leaves no half file.
fn copy_whole(src: &Path, dest: &Path) -> Result<()> {
    let tmp = dest.with_extension("csv.tmp");
    std::fs::copy(src, &tmp)
        .with_context(|| format!("copying {} to {}", src.display(), tmp.display()))?;
    std::fs::rename(&tmp, dest).with_context(|| format!("saving {}", dest.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXP: &str = "name = \"t\"\nruns = 4\n";

    /// Shard `k` of `n` of `text` in folder `dir`, holding the runs its shard holds.
    fn shard(dir: &str, text: &str, k: usize, n: usize) -> ShardFolder {
        let s = Shard { index: k, count: n };
        let keys: Vec<String> = (1..=4).map(|seed| format!("seed={seed}")).collect();
        ShardFolder {
            dir: dir.into(),
            manifest: ShardManifest::new("t", text, s, s.select(&keys)),
        }
    }

    fn err(shards: &[ShardFolder]) -> String {
        plan_merge(shards).unwrap_err().to_string()
    }

    #[test]
    fn complete_shards_plan_every_run_from_its_shard() {
        let plan = plan_merge(&[shard("b", EXP, 1, 2), shard("a", EXP, 0, 2)]).unwrap();
        assert_eq!(plan.jobs, [(0, 1), (0, 2), (0, 3), (0, 4)]);
        let sources: Vec<&str> = plan.sources.iter().map(|p| p.to_str().unwrap()).collect();
        assert_eq!(sources, ["a", "b", "a", "b"]);
    }

    #[test]
    fn missing_duplicated_and_foreign_shards_are_refused_naming_the_folders() {
        assert_eq!(
            err(&[shard("a", EXP, 0, 3), shard("c", EXP, 2, 3)]),
            "shard 1 of 3 (numbered from 0) missing: the folders given (a, c) hold shards 0, 2"
        );
        assert_eq!(
            err(&[
                shard("a", EXP, 0, 2),
                shard("b", EXP, 1, 2),
                shard("b2", EXP, 1, 2)
            ]),
            "shard 1/2 is given twice: b and b2"
        );
        assert_eq!(
            err(&[shard("a", EXP, 0, 2), shard("b", EXP, 1, 3)]),
            "b is shard 1/3 but a is shard 0/2: different shard counts"
        );
        let other = format!("{EXP}# edited\n");
        let e = err(&[shard("a", EXP, 0, 2), shard("b", &other, 1, 2)]);
        assert!(
            e.starts_with("b is a shard of experiment `t` (sha256 ")
                && e.contains("but a is of `t`")
                && e.ends_with("shards of different experiment files are not merged"),
            "{e}"
        );
        assert_eq!(err(&[]), "no shard folders to merge");
    }

    #[test]
    fn overlapping_missing_and_unknown_condition_seeds_are_refused() {
        let (a, mut b) = (shard("a", EXP, 0, 2), shard("b", EXP, 1, 2));
        b.manifest.runs.push("seed=1".into());
        assert_eq!(
            err(&[a.clone(), b]),
            "condition-seed seed=1 is in both a and b"
        );
        let mut b = shard("b", EXP, 1, 2);
        b.manifest.runs.retain(|k| k != "seed=4");
        assert_eq!(
            err(&[a.clone(), b]),
            "condition-seed seed=4 is in no shard (b, shard 1/2, should hold it)"
        );
        let mut b = shard("b", EXP, 1, 2);
        b.manifest.runs.push("seed=9".into());
        assert_eq!(
            err(&[a, b]),
            "b holds condition-seed seed=9, which experiment `t` does not have"
        );
    }
}
