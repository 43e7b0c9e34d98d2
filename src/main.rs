//! The `thalweg` command line. See `thalweg --help`.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
