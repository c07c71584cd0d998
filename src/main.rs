//! `neuroretract`: the command line. Errors are printed here and only here;
//! every failure exits with code 2.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = neuroretract::cli::Cli::parse();
    match neuroretract::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
