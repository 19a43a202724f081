//! Running code and processes inside a named network namespace (`/run/netns/NAME`, as
//! `ip netns add` makes them): a thread that joins it for a closure, or a child that joins it
//! before `exec`. Only the network namespace changes (unlike `ip netns exec`, which also
//! remounts `/sys`): the ptys, `/dev/shm` and the file system stay the test's.

use std::ffi::OsStr;
use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::Command;

/// Where `ip netns` keeps namespace `name`.
pub fn ns_path(name: &str) -> PathBuf {
    PathBuf::from("/run/netns").join(name)
}

fn join(file: &File) -> io::Result<()> {
    // SAFETY: setns on an open namespace file descriptor only changes the calling thread's
    // network namespace.
    if unsafe { libc::setns(file.as_raw_fd(), libc::CLONE_NEWNET) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Runs `f` on a fresh thread inside namespace `name`. Sockets `f` makes belong to that
/// namespace for good, and threads it spawns start inside it (so a mock server or a relay
/// started here lives there).
pub fn in_netns<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> io::Result<T> {
    let file = File::open(ns_path(name))?;
    std::thread::spawn(move || {
        join(&file)?;
        Ok(f())
    })
    .join()
    .map_err(|_| io::Error::other(format!("the thread inside {name} panicked")))?
}

/// A command whose process joins namespace `name` before it runs (its children too).
pub fn command_in(name: &str, program: impl AsRef<OsStr>) -> io::Result<Command> {
    let file = File::open(ns_path(name))?;
    let mut c = Command::new(program);
    // SAFETY: the hook only calls setns(2), which is async-signal-safe, on a descriptor
    // opened before the fork.
    unsafe {
        c.pre_exec(move || join(&file));
    }
    Ok(c)
}
