//! The `platoon` binary: parses flags, calls the library, maps errors to exit
//! codes (0 success, 2 bad usage or input, 1 anything else).

mod cli;

fn main() {
    std::process::exit(cli::main());
}
