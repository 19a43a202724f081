//! How the project's binaries write their log lines: colour only for a person at a terminal.
//! A log file, a pipe or a Slurm job gets plain text, and `NO_COLOR` (<https://no-color.org>)
//! turns colour off everywhere.

use std::io::IsTerminal;

/// Whether log lines on stderr may carry ANSI colour codes.
pub fn colour_on_stderr() -> bool {
    colour_allowed(
        std::env::var_os("NO_COLOR").as_deref(),
        std::io::stderr().is_terminal(),
    )
}

/// The rule itself: a terminal, and `NO_COLOR` unset or empty.
fn colour_allowed(no_colour: Option<&std::ffi::OsStr>, terminal: bool) -> bool {
    terminal && no_colour.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::colour_allowed;
    use std::ffi::OsStr;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(colour_allowed(None, true));
        assert!(colour_allowed(Some(OsStr::new("")), true));
        assert!(!colour_allowed(Some(OsStr::new("1")), true));
        assert!(!colour_allowed(None, false));
    }
}
