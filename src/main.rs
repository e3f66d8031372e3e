//! The `voxcast` command line: render, compare, devices.

mod cli;

fn main() -> std::process::ExitCode {
    cli::run()
}
