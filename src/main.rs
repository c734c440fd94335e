//! The `platoon` binary: parses flags, calls the library, maps errors to exit
//! codes (0 success, 2 bad usage or input, 130 interrupted by Ctrl-C, 1
//! anything else).

mod cli;

fn main() {
    // a reader that closed the pipe (`platoon man | head`) ends the process
    // as it ends other Unix tools, instead of a panic in `println!` (the Rust
    // runtime ignores SIGPIPE)
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default, before any thread starts
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(cli::main());
}
