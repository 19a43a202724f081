//! `shard.json`: what a finished shard folder holds, so that a merge can check it.
//!
//! A shard writes it (whole) after its last run, so a folder with `shard.json` is a complete
//! shard and one without is not. It names the experiment twice over: by name for people, and
//! by the SHA-256 of the experiment file's text for the merge, which refuses shards of
//! different files (an edit between two shards' runs — even one that only changes a comment —
//! counts as a different experiment: the merge cannot tell a harmless edit from a changed
//! value). The file's text is kept too, so the merge rebuilds the sweep's enumeration without
//! the experiment file at hand (it may live only on the cluster's login node).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

use super::shard::Shard;
use crate::output::write_whole;

/// The manifest's file name in a shard folder.
pub const MANIFEST_FILE: &str = "shard.json";

/// The layout of `shard.json` this build writes and reads.
pub const MANIFEST_FORMAT: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardManifest {
    pub format: u32,
    /// The `swarmrank` version that ran the shard (shards of different versions are refused).
    pub swarmrank: String,
    /// The experiment's `name`.
    pub experiment: String,
    /// SHA-256 of the experiment file's text, hex.
    pub experiment_sha256: String,
    /// K of `--shard K/N` (0-based).
    pub shard: usize,
    /// N of `--shard K/N`.
    pub shards: usize,
    /// The condition-seed keys this shard ran (its part files' names), in the sweep's order.
    pub runs: Vec<String>,
    /// The experiment file's text.
    pub experiment_toml: String,
}

/// Hex SHA-256 of an experiment file's text.
pub fn experiment_sha256(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl ShardManifest {
    pub fn new(name: &str, text: &str, shard: Shard, runs: Vec<String>) -> Self {
        ShardManifest {
            format: MANIFEST_FORMAT,
            swarmrank: env!("CARGO_PKG_VERSION").to_string(),
            experiment: name.to_string(),
            experiment_sha256: experiment_sha256(text),
            shard: shard.index,
            shards: shard.count,
            runs,
            experiment_toml: text.to_string(),
        }
    }

    pub fn shard(&self) -> Shard {
        Shard {
            index: self.shard,
            count: self.shards,
        }
    }

    /// Writes `dir/shard.json` whole.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(MANIFEST_FILE);
        write_whole(&path, |tmp| {
            let text = serde_json::to_string_pretty(self)?;
            std::fs::write(tmp, text + "\n").with_context(|| format!("writing {}", tmp.display()))
        })
    }

    /// Reads `dir/shard.json`; `None` when the folder has none (not a finished shard).
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        let m: ShardManifest =
            serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?;
        if m.format != MANIFEST_FORMAT {
            anyhow::bail!(
                "{}: format {} (this swarmrank reads format {MANIFEST_FORMAT})",
                path.display(),
                m.format
            );
        }
        if experiment_sha256(&m.experiment_toml) != m.experiment_sha256 {
            anyhow::bail!(
                "{}: `experiment_sha256` does not match `experiment_toml` (the file was edited)",
                path.display()
            );
        }
        Ok(Some(m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_a_known_text() {
        // `printf abc | sha256sum`
        assert_eq!(
            experiment_sha256("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn a_manifest_reads_back_and_an_edited_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(ShardManifest::read(dir.path()).unwrap(), None);
        let m = ShardManifest::new(
            "t",
            "name = \"t\"\n",
            Shard { index: 1, count: 3 },
            vec!["seed=2".into()],
        );
        m.write(dir.path()).unwrap();
        assert_eq!(ShardManifest::read(dir.path()).unwrap(), Some(m.clone()));
        let path = dir.path().join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("name = ", "name= ")).unwrap();
        let err = format!("{:#}", ShardManifest::read(dir.path()).unwrap_err());
        assert!(
            err.contains("shard.json") && err.contains("edited"),
            "{err}"
        );
    }
}
