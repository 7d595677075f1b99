//! `qpath`, the command line: the glue between flags and the qpath libraries.
//!
//! Flags are parsed by clap into raw arguments, then validated into library values; every
//! error is printed once, as one line naming the input at fault, and exits with code 2.

mod commands;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = match commands::Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version go to stdout with code 0, as clap prints them.
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            // clap's first line says what is wrong; the usage lines after it are not needed
            // to fix one flag, and one line per error is this binary's rule.
            let message = e.to_string();
            let first = message.lines().next().unwrap_or_default();
            eprintln!("qpath: error: {}", first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match commands::execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of stdout has gone (`qpath plan ... | head`): nothing is wrong with the
        // input, and nobody is left to tell, as ripgrep does.
        Err(err) if err.is::<commands::StdoutClosed>() => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("qpath: error: {}", chain(&err));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes on one line, outermost first, skipping causes whose text the outer
/// message already contains.
fn chain(err: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    line
}
