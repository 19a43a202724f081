//! The `swarmrank` command line.

fn main() -> std::process::ExitCode {
    swarmrank_coordinator::cli::main()
}
