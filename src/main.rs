//! `neuroretract`: the command line. Errors are printed here and only here.
//! Exit codes: 0 success, 2 bad input (a file, field or value the user gave:
//! it is named), 1 a runtime failure (a result or recording that could not
//! be written or sent once work had started).

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = neuroretract::cli::Cli::parse();
    match neuroretract::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", neuroretract::cli::error_text(&e));
            ExitCode::from(neuroretract::cli::exit_code(&e))
        }
    }
}
