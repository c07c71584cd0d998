//! `neuroretract`: the command line. Errors are printed here and only here.
//! Exit codes: 0 success, 2 bad input (a file, field or value the user gave:
//! it is named), 1 a runtime failure (a result or recording that could not
//! be written or sent once work had started).

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    default_sigpipe();
    let cli = neuroretract::cli::Cli::parse();
    match neuroretract::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", neuroretract::cli::error_text(&e));
            ExitCode::from(neuroretract::cli::exit_code(&e))
        }
    }
}

/// Rust ignores SIGPIPE, so a print to a closed pipe (`neuroretract eval
/// --json | head -c 100`) is an error, and `println!` panics on it. The
/// command line takes the signal's default instead, as other command-line
/// tools do: it ends quietly when its reader does. (Sockets are unaffected:
/// the standard library sends with `MSG_NOSIGNAL`.)
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: sets one signal's disposition, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
