//! The `swarmrank` command line, built as a binary of this test crate so that
//! `cargo test` always builds it (cargo only builds a package's binaries for its own
//! integration tests). The multi-process tests run `launch` through it as a real process;
//! it finds `swarmrank-agent` and `swarmrank-world` next to itself in the target directory.

fn main() -> std::process::ExitCode {
    swarmrank_coordinator::cli::main()
}
