//! The `jamkit` command-line tool: create, inspect, shear and analyse jammed packings.
//!
//! Exit codes: 0 when everything asked for was done and every relaxation converged; 2 for
//! bad input (arguments, files) or a failure that stopped the run; 3 when the run finished
//! and wrote its results but some member did not converge (the message says which).

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;
use std::sync::OnceLock;

/// The first error writing to standard output (a full disk behind `> file`, a closed pipe):
/// from then on output is dropped, and the run ends by saying that standard output failed
/// (exit code 2; a closed pipe, `jamkit … | head`, ends quietly with the command's own code).
static STDOUT_ERROR: OnceLock<std::io::Error> = OnceLock::new();

/// Write to standard output, recording the first failure in [`STDOUT_ERROR`] instead of
/// panicking as `std::println!` does.
pub(crate) fn write_stdout(args: std::fmt::Arguments<'_>) {
    if STDOUT_ERROR.get().is_some() {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        let _ = STDOUT_ERROR.set(e);
    }
}

/// Standard output as an [`std::io::Write`] that never fails: errors go to
/// [`STDOUT_ERROR`] (see [`write_stdout`]).
pub(crate) struct Stdout;

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if STDOUT_ERROR.get().is_none() {
            if let Err(e) = std::io::stdout().lock().write_all(buf) {
                let _ = STDOUT_ERROR.set(e);
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if STDOUT_ERROR.get().is_none() {
            if let Err(e) = std::io::stdout().lock().flush() {
                let _ = STDOUT_ERROR.set(e);
            }
        }
        Ok(())
    }
}

/// `println!` of this crate (it shadows the standard one in every module below): through
/// [`write_stdout`], so that a full or closed standard output is reported, not a panic.
macro_rules! println {
    () => {
        $crate::write_stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` of this crate, as [`println!`].
macro_rules! print {
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!($($arg)*))
    };
}

/// A rayon pool of `threads` workers (`None`: one per core); a pool the system refuses (a
/// limit on threads, processes or memory: "Resource temporarily unavailable") is an error
/// saying so and suggesting fewer threads.
pub(crate) fn thread_pool(threads: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| pool_error(threads, e))
}

/// The error of a thread pool of `threads` workers that could not be built.
fn pool_error(threads: Option<usize>, e: rayon::ThreadPoolBuildError) -> anyhow::Error {
    let how_many = threads.map_or("one worker thread per core".into(), |t| {
        format!("{t} worker threads")
    });
    anyhow::anyhow!(
        "cannot create the thread pool of {how_many}: {e}; the system refused them (a limit on threads, processes or memory): use fewer --threads"
    )
}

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
    let code = match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<NotConverged>().is_some() => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_NOT_CONVERGED)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    };
    match STDOUT_ERROR.get() {
        Some(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            eprintln!("error: cannot write to standard output: {e}; its output is lost (results written to files are kept)");
            ExitCode::from(2)
        }
        _ => code,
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
    fn a_pool_the_system_refuses_says_so_and_suggests_fewer_threads() {
        // the threads a memory or process limit refuses ("os error 11")
        let refused = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .spawn_handler(|_| Err(std::io::Error::from(std::io::ErrorKind::WouldBlock)))
            .build()
            .err()
            .unwrap();
        let e = pool_error(Some(4096), refused).to_string();
        assert!(
            e.contains("cannot create the thread pool of 4096 worker threads")
                && e.contains("use fewer --threads"),
            "{e}"
        );
        assert!(thread_pool(Some(1)).is_ok());
    }

    #[test]
    fn search_options_are_refused_with_fixed_steps() {
        let base = [
            "jamkit",
            "shear",
            "f",
            "--to-strain",
            "0.01",
            "--steps",
            "2",
        ];
        for extra in [
            &["--changes", "3"][..],
            &["--search", "event"],
            &["--predict"],
            &["--max-strain", "0.5"],
            &["--first-strain", "1e-7"],
            &["--first-factor", "2"],
            &["--later-factor", "2"],
            &["--bracket-tol", "1e-3"],
        ] {
            let args: Vec<&str> = base.iter().chain(extra).copied().collect();
            match Cli::try_parse_from(&args) {
                Ok(_) => panic!("{args:?} accepted"),
                Err(e) => assert!(e.to_string().contains("cannot be used with"), "{e}"),
            }
        }
        // the defaults of those options are no conflict, and the search takes them
        assert!(Cli::try_parse_from(base).is_ok());
        assert!(
            Cli::try_parse_from(["jamkit", "shear", "f", "--changes", "2", "--predict"]).is_ok()
        );
    }

    #[test]
    fn a_second_study_file_is_not_a_subcommand() {
        let cli = Cli::try_parse_from(["jamkit", "study", "a.toml", "b.toml"]).unwrap();
        let Command::Study(a) = cli.command else {
            panic!("not study")
        };
        let e = study::run(a).unwrap_err().to_string();
        assert!(
            e.contains("one study file per run, got 2: a.toml, b.toml"),
            "{e}"
        );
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
