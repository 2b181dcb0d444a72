//! The `jamkit` command-line tool: create, inspect, shear and analyse jammed packings.
//!
//! Exit codes: 0 when everything asked for was done and every relaxation converged; 2 for
//! bad input (arguments, files) or a failure that stopped the run; 3 when the run finished
//! and wrote its results but some member did not converge (the message says which).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod convert;
mod create;
mod info;
mod response;
mod shear;
mod study;
mod values;

/// A run that finished and wrote its results, some of which did not converge (exit code 3).
#[derive(Debug)]
pub(crate) struct NotConverged(pub String);

impl std::fmt::Display for NotConverged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotConverged {}

/// Exit code of a run whose results are written but not all converged.
const EXIT_NOT_CONVERGED: u8 = 3;

/// jamkit: a toolkit for jammed soft-disk packings.
#[derive(Parser)]
#[command(name = "jamkit", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Create shear-stabilised packings at a target pressure.
    Create(create::Args),
    /// Print a packing's properties.
    Info(info::Args),
    /// Run a study: ensembles over an (N, P0) grid, ending in its report.
    Study(study::Args),
    /// Write the report of a study directory from its stored records.
    Report(study::ReportArgs),
    /// Time the engines on fixed cases.
    Bench(bench::Args),
    /// Convert a packing between the jamkit and the reference format.
    Convert(convert::Args),
    /// Linear response: moduli, stability and predicted contact changes under shear.
    Response(response::Args),
    /// Shear a packing quasistatically: contact-change search or fixed strain steps.
    Shear(shear::Args),
}

/// A progress bar with ETA on stderr, hidden when `quiet` or when stderr is not a terminal.
pub(crate) fn progress_bar(len: u64, quiet: bool, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    let bar = indicatif::ProgressBar::new(len);
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let template = format!("{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what}, ETA {{eta}}");
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Create(a) => create::run(a),
        Command::Info(a) => info::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Study(a) => study::run(a),
        Command::Report(a) => study::run_report(a),
        Command::Convert(a) => convert::run(a),
        Command::Response(a) => response::run(a),
        Command::Shear(a) => shear::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<NotConverged>().is_some() => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_NOT_CONVERGED)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_offers_every_group_it_documents() {
        for g in ["all", "create", "fire", "shear", "response"] {
            let cli = Cli::try_parse_from(["jamkit", "bench", "--only", g]);
            assert!(cli.is_ok(), "--only {g} refused");
        }
        assert!(Cli::try_parse_from(["jamkit", "bench", "--only", "lammps"]).is_err());
    }

    #[test]
    fn negative_numbers_reach_the_value_parsers() {
        let err = |args: &[&str]| match Cli::try_parse_from(args) {
            Ok(_) => panic!("{args:?} accepted"),
            Err(e) => e.to_string(),
        };
        let e = err(&["jamkit", "create", "--n", "-16", "--pressure", "1e-3"]);
        assert!(e.contains("--n <N>") && e.contains("negative"), "{e}");
        let e = err(&[
            "jamkit",
            "create",
            "--n",
            "16",
            "--pressure",
            "1e-3",
            "--ladder-start",
            "-1e-4",
        ]);
        assert!(e.contains("--ladder-start"), "{e}");
        let e = err(&[
            "jamkit",
            "shear",
            "f",
            "--to-strain",
            "-0.01",
            "--steps",
            "2",
        ]);
        assert!(e.contains("--to-strain"), "{e}");
    }
}
