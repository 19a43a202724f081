//! When journal appends are made durable.

use std::fmt;
use std::str::FromStr;

/// How often [`super::Journal::append`] calls `sync_data`. `Always` is the only policy under
/// which a measurement acknowledged to the world survives a power cut; `Every(n)` bounds the
/// loss to n - 1 records; `Never` leaves it to the OS (a process crash loses nothing, a
/// machine crash may).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FsyncPolicy {
    Always,
    /// After every n-th record (n ≥ 1).
    Every(u32),
    Never,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fsync policy `{0}`: expected `always`, `every:N` (N a whole number ≥ 1) or `never`")]
pub struct ParseFsyncPolicyError(pub String);

impl FromStr for FsyncPolicy {
    type Err = ParseFsyncPolicyError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ParseFsyncPolicyError(s.to_string());
        match s {
            "always" => Ok(FsyncPolicy::Always),
            "never" => Ok(FsyncPolicy::Never),
            _ => {
                let n = s.strip_prefix("every:").ok_or_else(bad)?;
                match n.parse::<u32>() {
                    Ok(n) if n >= 1 => Ok(FsyncPolicy::Every(n)),
                    _ => Err(bad()),
                }
            }
        }
    }
}

impl fmt::Display for FsyncPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FsyncPolicy::Always => f.write_str("always"),
            FsyncPolicy::Every(n) => write!(f, "every:{n}"),
            FsyncPolicy::Never => f.write_str("never"),
        }
    }
}
