//! The `jamkit` command-line tool: create, inspect, shear and analyse jammed packings.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod bench;
mod convert;
mod create;
mod info;
mod response;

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
    /// Time the engines on fixed cases.
    Bench(bench::Args),
    /// Convert a packing between the jamkit and the reference format.
    Convert(convert::Args),
    /// Linear response: moduli, stability and predicted contact changes under shear.
    Response(response::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Create(a) => create::run(a),
        Command::Info(a) => info::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Response(a) => response::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
