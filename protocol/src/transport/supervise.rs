//! Process supervision helpers shared by the coordinator, the world and the agents (Linux).
//!
//! * [`install_stop_handler`]: SIGINT/SIGTERM/SIGHUP/SIGQUIT set a flag that [`stop_requested`] reads and
//!   that makes [`IoxTransport`](super::iox::IoxTransport)'s [`wait`](super::Transport::wait) return
//!   `Wake::Stop`.
//! * [`die_with_parent`]: `PR_SET_PDEATHSIG` so a child gets SIGTERM when its parent dies, plus
//!   [`parent_alive`] for the periodic check that covers the race before the prctl.
//! * [`resource_usage`]: CPU time, peak RSS and context switches of this process.
//! * [`shm_files`] / [`remove_shm_files`]: the `/dev/shm` files of an iceoryx2 prefix (its
//!   shared memory and the service and node files under iceoryx2's root folder there).

use std::sync::atomic::{AtomicBool, Ordering};

use crate::frames::ProcessStats;

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Routes SIGINT, SIGTERM, SIGHUP (a closed terminal) and SIGQUIT (Ctrl-\\) to the stop flag (no
/// `SA_RESTART`: blocking waits return): each ends a run the same way, with what was collected
/// written (a quit that dumped core instead would leave the run's staging folder behind).
pub fn install_stop_handler() -> std::io::Result<()> {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT] {
        // SAFETY: a zeroed sigaction is a valid starting value; the handler only stores an
        // atomic, which is async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_stop_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut sa.sa_mask);
            sa.sa_flags = 0;
            if libc::sigaction(sig, &sa, std::ptr::null_mut()) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
    }
    Ok(())
}

/// True once SIGINT, SIGTERM, SIGHUP or SIGQUIT arrived (or [`request_stop`] was called).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// `CLOCK_MONOTONIC` in nanoseconds: one clock for every process of the host.
pub fn clock_monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Asks the kernel to send SIGTERM to this process when its parent dies, then checks that
/// the parent is still `expected_parent` (it may have died before the prctl). Returns false
/// if it already died.
pub fn die_with_parent(expected_parent: u32) -> bool {
    // SAFETY: plain prctl with integer arguments.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
    }
    parent_alive(expected_parent)
}

/// True while this process's parent is `expected_parent` (an orphan is re-parented).
pub fn parent_alive(expected_parent: u32) -> bool {
    // SAFETY: getppid cannot fail.
    let ppid = unsafe { libc::getppid() };
    ppid as u32 == expected_parent
}

/// True if a process `pid` exists (it may be a zombie).
pub fn process_exists(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: signal 0 only checks for existence and permission.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Whether `pid` runs: it exists and is neither a zombie nor dead (`/proc/PID/stat`'s state),
/// unlike [`process_exists`], which also counts a child its parent has not reaped yet.
pub fn process_running(pid: u32) -> bool {
    process_state(pid).is_some_and(|s| s != 'Z' && s != 'X')
}

/// `pid`'s state letter in `/proc/PID/stat` (`R`, `S`, `T` stopped by a signal, `Z`, ...);
/// `None` when it does not exist.
pub fn process_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    rest.split_whitespace().next()?.chars().next()
}

/// The running children of `parent`, read from `/proc` (what a supervisor or a test checks
/// when it must know which processes a child started).
pub fn running_children(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, r)| r.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) && process_running(pid) {
            out.push(pid);
        }
    }
    out
}

/// Sends `sig` to `pid`; false if it does not exist.
pub fn signal(pid: u32, sig: libc::c_int) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: plain kill(2).
    unsafe { libc::kill(pid, sig) == 0 }
}

/// Peak resident set size in KiB from `/proc/self/status` (`VmHWM`). `getrusage`'s
/// `ru_maxrss` is not used: it keeps the parent's figure across `execve`.
fn peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// This process's CPU time, peak RSS and context switches (the rest of the fields zero).
pub fn resource_usage() -> ProcessStats {
    // SAFETY: a zeroed rusage is a valid out-value for getrusage.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer, RUSAGE_SELF.
    unsafe {
        libc::getrusage(libc::RUSAGE_SELF, &mut ru);
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    ProcessStats {
        pid: std::process::id(),
        user_cpu_s: secs(ru.ru_utime),
        sys_cpu_s: secs(ru.ru_stime),
        max_rss_kib: peak_rss_kib(),
        voluntary_switches: ru.ru_nvcsw as u64,
        involuntary_switches: ru.ru_nivcsw as u64,
        ..ProcessStats::default()
    }
}

/// This process's soft limit on open files (`ulimit -n`), if it can be read.
pub fn open_files_limit() -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: valid pointer to an rlimit.
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } == 0;
    // rlim_t is u64 on the 64-bit targets; the conversion keeps 32-bit ones compiling.
    #[allow(clippy::useless_conversion)]
    ok.then_some(u64::from(r.rlim_cur))
}

/// How many files this process has open (`/proc/self/fd`), if it can be read.
pub fn open_files() -> Option<u64> {
    count_open_files().ok()
}

fn count_open_files() -> std::io::Result<u64> {
    let rd = std::fs::read_dir("/proc/self/fd")?;
    // The directory handle being read is one of them.
    Ok((rd.count() as u64).saturating_sub(1))
}

/// Files a process may still have free after a failed open and count as out of them: the
/// open that failed closed what it had opened (opening a link takes a dozen or more: the
/// service, its ports, their shared memory and sockets), so the count is read after the fact.
/// At least this many, or an eighth of the limit, or the most one earlier open took.
const FD_HEADROOM: u64 = 32;

/// Watches how many files a run of opens takes, so that a failed open can tell whether it
/// ran out of them. iceoryx2 reports running out as an "internal failure" only; the count
/// after the failure is the count of what is still held, so it must be read while the
/// earlier opens' ports are alive (not after the function that held them returned).
#[derive(Debug, Clone)]
pub struct FdWatch {
    last: Option<u64>,
    most_per_open: u64,
}

impl FdWatch {
    /// Starts watching at the current count.
    pub fn start() -> Self {
        FdWatch {
            last: open_files(),
            most_per_open: 0,
        }
    }

    /// One open succeeded: remembers how many files it took.
    pub fn opened(&mut self) {
        let now = open_files();
        if let (Some(before), Some(now)) = (self.last, now) {
            self.most_per_open = self.most_per_open.max(now.saturating_sub(before));
        }
        self.last = now;
    }

    /// After a failed open, with everything opened before it still held: a sentence that
    /// says this process ran out of file descriptors and how to raise the limit, when the
    /// files still free are fewer than one more open needs; `None` otherwise.
    pub fn out_of_files_note(&self) -> Option<String> {
        let limit = open_files_limit()?;
        // Listing the open files takes one more: when none is left, that says it.
        let open = match count_open_files() {
            Ok(n) => n,
            Err(e) if e.raw_os_error() == Some(libc::EMFILE) => limit,
            Err(_) => return None,
        };
        let needed = FD_HEADROOM.max(limit / 8).max(self.most_per_open);
        (open + needed >= limit).then(|| {
            format!(
                "out of file descriptors: {open} open, the limit is {limit} (`ulimit -n`); \
                 raise it, e.g. `ulimit -n 65536`, before launching a swarm this big"
            )
        })
    }
}

/// When this process has (nearly) run out of file descriptors, a sentence that says so and
/// how to raise the limit; `None` otherwise. For a process that fails to open its ports and
/// still holds the ones it opened before; a run of opens asks an [`FdWatch`] instead.
pub fn out_of_files_note() -> Option<String> {
    FdWatch::start().out_of_files_note()
}

const SHM: &str = "/dev/shm";

/// Files of `prefix` in `dir` (relative to [`SHM`], `""` for itself), as paths relative to it.
fn prefixed_in(dir: &str, prefix: &str, out: &mut Vec<String>) {
    let Ok(rd) = std::fs::read_dir(std::path::Path::new(SHM).join(dir)) else {
        return;
    };
    for e in rd.flatten() {
        let Ok(name) = e.file_name().into_string() else {
            continue;
        };
        if name.starts_with(prefix) && !e.file_type().is_ok_and(|t| t.is_dir()) {
            out.push(if dir.is_empty() {
                name
            } else {
                format!("{dir}/{name}")
            });
        }
    }
}

/// The files of iceoryx2 prefix `prefix` in `/dev/shm`, as paths relative to it, sorted: the
/// shared memory at the top (its name starts with the prefix) and the service and node files
/// under the iceoryx2 root folder ([`super::iox::ROOT_PATH`]: `services/` and one folder per
/// node under `nodes/`), whose names start with the prefix too.
pub fn shm_files(prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    prefixed_in("", prefix, &mut out);
    let root = super::iox::ROOT_PATH
        .trim_start_matches(SHM)
        .trim_matches('/');
    prefixed_in(&format!("{root}/services"), prefix, &mut out);
    let nodes = format!("{root}/nodes");
    if let Ok(rd) = std::fs::read_dir(std::path::Path::new(SHM).join(&nodes)) {
        for e in rd.flatten() {
            if let Ok(node) = e.file_name().into_string() {
                prefixed_in(&format!("{nodes}/{node}"), prefix, &mut out);
            }
        }
    }
    out.sort();
    out
}

/// True for iceoryx2's per-prefix management file (the domain's node-id counter), which stays
/// in `/dev/shm` by design after every node of the prefix is gone.
pub fn is_management_file(name: &str) -> bool {
    name.ends_with(".global_mgmt") || name.contains("global_mgmt")
}

/// Removes every `/dev/shm` file of `prefix` ([`shm_files`]) and the node folders that left
/// empty. Only safe when no process of the prefix is alive.
pub fn remove_shm_files(prefix: &str) -> usize {
    let mut n = 0;
    for f in shm_files(prefix) {
        let path = std::path::Path::new(SHM).join(&f);
        if std::fs::remove_file(&path).is_ok() {
            n += 1;
        }
        // A node's folder (`nodes/<id>/`) holds only that node's files: empty, it goes too
        // (`remove_dir` refuses a folder that still holds anything).
        if f.contains("/nodes/")
            && let Some(dir) = path.parent()
        {
            let _ = std::fs::remove_dir(dir);
        }
    }
    n
}
