//! iceoryx2 prefixes of launches, and the cleanup of what dead launches left behind.
//!
//! Every launch gets its own `config.global.prefix`, `swarmrank_<pid>_<n>_` by default, so two
//! swarms on one machine never see each other. When a launch dies hard (everything SIGKILLed),
//! its nodes stay registered and its shared memory stays in `/dev/shm`. The next launch:
//! * in its own prefix (reused with `--iox-prefix`), removes the stale resources of dead nodes
//!   before creating its services;
//! * for every other `swarmrank_<pid>_…` prefix whose process is gone, does the same and then
//!   removes the rest of the prefix (its management file, and files no node owned) once no
//!   node of it is alive;
//! * removes the per-run folder (`<prefix>run` in the temporary directory: the spec and the
//!   world's plan) of every `swarmrank_<pid>_…` launch whose process is gone (SIGKILL
//!   or a crash give it no chance to remove its own), only the files a launch writes there.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use anyhow::Result;
use serde::Serialize;
use swarmrank_protocol::transport::iox::{
    IoxEndpoint, cleanup_dead_nodes, make_config, with_errors_only,
};
use swarmrank_protocol::transport::supervise::{
    is_management_file, process_exists, remove_shm_files, shm_files,
};

use super::world_plan;

pub const PREFIX_STEM: &str = "swarmrank_";

/// The per-run folder of the launch with `prefix`, in the temporary directory.
pub fn run_dir(temp: &Path, prefix: &str) -> PathBuf {
    temp.join(format!("{prefix}{RUN_DIR_SUFFIX}"))
}

const RUN_DIR_SUFFIX: &str = "run";
/// The launch spec in the per-run folder.
pub const SPEC_FILE: &str = "launch.spec";
/// Everything a launch writes into its per-run folder.
const RUN_DIR_FILES: [&str; 2] = [SPEC_FILE, world_plan::FILE_NAME];

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A prefix unique to this process and call.
pub fn fresh_prefix() -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("{PREFIX_STEM}{}_{n}_", std::process::id())
}

/// The owner pid of a `swarmrank_<pid>_<n>_…` file name or prefix, if it has that shape.
fn owner_pid(name: &str) -> Option<(u32, String)> {
    let rest = name.strip_prefix(PREFIX_STEM)?;
    let mut parts = rest.splitn(3, '_');
    let pid: u32 = parts.next()?.parse().ok()?;
    let n = parts.next()?;
    if n.is_empty() || !n.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return None;
    }
    Some((pid, format!("{PREFIX_STEM}{pid}_{n}_")))
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed in this launch's own prefix.
    pub own_dead_nodes_cleaned: usize,
    /// Prefixes of dead launches that were cleaned.
    pub stale_prefixes_cleaned: Vec<String>,
    pub stale_dead_nodes_cleaned: usize,
    /// Files of dead launches' prefixes that belonged to no node (removed).
    pub stale_orphans_removed: usize,
    /// Per-run folders of dead launches removed from the temporary directory.
    pub stale_run_dirs_removed: usize,
}

/// Cleans dead nodes in `own_prefix` and whatever dead launches left in other prefixes.
pub fn clean_stale(own_prefix: &str) -> Result<CleanupReport> {
    let mut report = CleanupReport::default();
    let own = cleanup_dead_nodes(&make_config(own_prefix)?)?;
    report.own_dead_nodes_cleaned = own.cleaned;
    let me = std::process::id();
    let mut prefixes: Vec<String> = shm_files(PREFIX_STEM)
        .iter()
        .filter_map(|f| owner_pid(f.rsplit('/').next().unwrap_or(f)))
        .filter(|(pid, p)| *pid != me && p != own_prefix && !process_exists(*pid))
        .map(|(_, p)| p)
        .collect();
    prefixes.sort();
    prefixes.dedup();
    for p in prefixes {
        let Ok(cfg) = make_config(&p) else { continue };
        let census = with_errors_only(|| cleanup_dead_nodes(&cfg))?;
        report.stale_dead_nodes_cleaned += census.cleaned;
        if census.alive > 0 {
            continue;
        }
        // No node of the prefix is alive and its owner is gone: what the dead-node cleanup
        // could not attribute to a node (a port half made or half dropped by a SIGKILLed
        // process) is nobody's either.
        let left = shm_files(&p);
        report.stale_orphans_removed += left.iter().filter(|f| !is_management_file(f)).count();
        remove_shm_files(&p);
        report.stale_prefixes_cleaned.push(p);
    }
    report.stale_run_dirs_removed = clean_stale_run_dirs(&std::env::temp_dir(), me);
    Ok(report)
}

/// Removes the per-run folders in `temp` of dead launches (not `me`'s): a folder named
/// `swarmrank_<pid>_<n>_run` whose pid is gone loses the files a launch writes there, then is
/// removed if that left it empty (anything else in it is kept). Returns how many went.
pub fn clean_stale_run_dirs(temp: &Path, me: u32) -> usize {
    let Ok(entries) = std::fs::read_dir(temp) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some((pid, prefix)) = owner_pid(name) else {
            continue;
        };
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if !is_dir || name != format!("{prefix}{RUN_DIR_SUFFIX}") || pid == me {
            continue;
        }
        if process_exists(pid) {
            continue;
        }
        let dir = e.path();
        for f in RUN_DIR_FILES {
            let _ = std::fs::remove_file(dir.join(f));
        }
        if std::fs::remove_dir(&dir).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Releases a launch's own prefix: drops the coordinator's endpoint (`ep`) with dead-node
/// cleanups before and after, and returns the shared-memory files iceoryx2's own cleanup
/// left (besides the prefix's management file).
///
/// A process SIGKILLed in the middle of creating or dropping a port (an agent that did not
/// exit in time on a loaded machine) can leave a file that no node owns any more, so the
/// dead-node cleanup never finds it. With every process of the run reaped (`all_reaped`) and
/// no node of the prefix alive, the prefix belongs to no one: its remaining files, the
/// management file included, are removed. Used at the end of every launch and when one fails
/// or is interrupted while starting, so neither leaves anything in `/dev/shm`.
pub fn release_prefix(prefix: &str, ep: &mut Option<IoxEndpoint>, all_reaped: bool) -> Vec<String> {
    let mut alive = None;
    if let Ok(cfg) = make_config(prefix) {
        let _ = cleanup_dead_nodes(&cfg);
        drop(ep.take());
        alive = cleanup_dead_nodes(&cfg).ok().map(|c| c.alive);
    } else {
        drop(ep.take());
    }
    let left = shm_files(prefix);
    if all_reaped && alive == Some(0) {
        remove_shm_files(prefix);
    }
    left.into_iter()
        .filter(|f| !is_management_file(f))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_dirs_of_dead_launches_go_and_only_theirs() {
        let temp = tempfile::tempdir().expect("temp dir");
        // A pid above the kernel's limit (4 194 304) never runs.
        let dead = run_dir(temp.path(), "swarmrank_4999999_0_");
        let live = run_dir(temp.path(), &format!("swarmrank_{}_0_", std::process::id()));
        let foreign_inside = run_dir(temp.path(), "swarmrank_4999998_1_");
        let not_ours = temp.path().join("swarmrank_4999999_0_other");
        for d in [&dead, &live, &foreign_inside, &not_ours] {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join(SPEC_FILE), "spec").unwrap();
        }
        std::fs::write(dead.join(world_plan::FILE_NAME), "plan").unwrap();
        std::fs::write(foreign_inside.join("notes.txt"), "mine").unwrap();
        let removed = clean_stale_run_dirs(temp.path(), std::process::id());
        assert_eq!(removed, 1);
        assert!(!dead.exists());
        assert!(
            live.join(SPEC_FILE).exists(),
            "a live launch's folder stays"
        );
        assert!(
            foreign_inside.join("notes.txt").exists(),
            "what we did not write stays"
        );
        assert!(
            not_ours.join(SPEC_FILE).exists(),
            "a name not of our shape stays"
        );
    }

    #[test]
    fn owner_pids_are_parsed_only_from_our_shape() {
        assert_eq!(
            owner_pid("swarmrank_123_4_9204ddab.global_mgmt"),
            Some((123, "swarmrank_123_4_".to_string()))
        );
        assert_eq!(
            owner_pid("swarmrank_123_t7_x"),
            Some((123, "swarmrank_123_t7_".to_string()))
        );
        assert_eq!(owner_pid("swarmrank_abc_4_x"), None);
        assert_eq!(owner_pid("iox2_123_4_x"), None);
    }
}
