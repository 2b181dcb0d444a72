//! `jamkit study [FILE]`, `jamkit study estimate FILE` and `jamkit report DIR`: a thin shell
//! over [`jamkit_study`], which defines, runs, resumes and splits studies and stores their
//! results as Parquet tables (schema in `crates/io/TABLES.md`; study file format in
//! `jamkit_study::spec`).
//!
//! Output directory: `study.toml`, `packings/`, `parts/` (finished members until their task's
//! tables are written), `tables/{table}.{tag}.parquet`, and once every member is stored
//! `ensembles.csv` (one row per (N, P0): means and standard errors) and `report.md`, both
//! computed from the tables alone. A rerun skips every stored member; `--tasks C --task I` (or
//! `$SLURM_ARRAY_TASK_ID` with `$SLURM_ARRAY_TASK_COUNT`) runs members I, I+C, I+2C, … of the
//! fixed member order; `jamkit report DIR` writes the report once all tasks are done, and
//! names the members still missing otherwise. One process runs a task at a time: a second
//! `jamkit study` on a task that is running (or a task of another split) is refused at once,
//! naming the running one's pid, host and start time; tasks of one split run side by side.

use anyhow::{bail, Context, Result};
use jamkit_io::tables::StudyTables;
use jamkit_io::write_atomic;
use jamkit_study::{RunOptions, Study};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `jamkit study`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    /// Other actions on a study file.
    #[command(subcommand)]
    pub action: Option<Action>,
    /// Study file (TOML); without it the built-in default study runs.
    pub file: Option<PathBuf>,
    /// Further study files: refused by name (one study per run and output directory), not
    /// taken for a subcommand.
    #[arg(hide = true)]
    pub more_files: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "jamkit-study")]
    pub out: PathBuf,
    /// Worker threads (default: all cores; at most 4096).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::threads)]
    pub threads: Option<usize>,
    /// Number of array tasks the study is split into (default 1, or
    /// $SLURM_ARRAY_TASK_COUNT under a Slurm array job).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::tasks)]
    pub tasks: Option<usize>,
    /// This task's number, 0 ≤ task < tasks (default: $SLURM_ARRAY_TASK_ID, less
    /// $SLURM_ARRAY_TASK_MIN unless --tasks is given; else 0).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::task)]
    pub task: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `jamkit study` actions besides running.
#[derive(clap::Subcommand)]
pub enum Action {
    /// Project a study's cost from short measured runs at its grid corners.
    Estimate(EstimateArgs),
}

/// Arguments of `jamkit study estimate`.
#[derive(clap::Args)]
pub struct EstimateArgs {
    /// Study file (TOML).
    pub file: PathBuf,
    /// Cores the study would run on (for the wall-time line; 1 to 10^7).
    #[arg(long, default_value_t = 2, allow_hyphen_values = true, value_parser = crate::values::cores)]
    pub cores: usize,
    /// Members measured per grid corner (1 to 10000).
    #[arg(long, default_value_t = 2, allow_hyphen_values = true, value_parser = crate::values::samples)]
    pub samples: u64,
    /// Largest N measured (larger N are extrapolated; 10 to 1000000).
    #[arg(long, default_value_t = 128, allow_hyphen_values = true, value_parser = crate::values::max_n)]
    pub max_n: usize,
    /// Worker threads of the measurement (default: all cores; at most 4096).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::threads)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Arguments of `jamkit report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// A study directory.
    pub dir: PathBuf,
}

fn env_number(name: &str) -> Result<Option<usize>> {
    match std::env::var(name) {
        Ok(v) => Ok(Some(v.trim().parse().with_context(|| {
            format!("${name} = {v:?} is not a non-negative integer")
        })?)),
        Err(_) => Ok(None),
    }
}

/// The (tasks, task) split from the options and the Slurm environment.
fn split(args: &Args) -> Result<(usize, usize)> {
    if let Some(task) = args.task {
        return Ok((args.tasks.unwrap_or(1), task));
    }
    match env_number("SLURM_ARRAY_TASK_ID")? {
        // an explicit --tasks C: the array task ids are the task numbers (resubmitting task I
        // alone as `--array=I` keeps the split)
        Some(id) if args.tasks.is_some() => Ok((args.tasks.unwrap_or(1), id)),
        Some(id) => {
            let min = env_number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let task = id.checked_sub(min).with_context(|| {
                format!("$SLURM_ARRAY_TASK_ID = {id} is below $SLURM_ARRAY_TASK_MIN = {min}")
            })?;
            let tasks = env_number("SLURM_ARRAY_TASK_COUNT")?.with_context(|| {
                format!("$SLURM_ARRAY_TASK_ID = {id} is set but the number of tasks is not: pass --tasks or set $SLURM_ARRAY_TASK_COUNT")
            })?;
            Ok((tasks, task))
        }
        None => Ok((args.tasks.unwrap_or(1), 0)),
    }
}

/// Run `jamkit study`.
pub fn run(args: Args) -> Result<()> {
    if let Some(Action::Estimate(e)) = args.action {
        return run_estimate(e);
    }
    if !args.more_files.is_empty() {
        let names: Vec<String> = args
            .file
            .iter()
            .chain(&args.more_files)
            .map(|f| f.display().to_string())
            .collect();
        bail!(
            "one study file per run, got {}: {}; run each study with its own --out directory",
            names.len(),
            names.join(", ")
        );
    }
    let study = match &args.file {
        Some(f) => Study::read(f)?,
        None => Study::default_study(),
    };
    let (tasks, task) = split(&args)?;
    let opts = RunOptions {
        tasks,
        task,
        threads: args.threads,
    };
    let bar = crate::progress_bar(0, args.quiet, "members");
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let summary = jamkit_study::run_task(&args.out, &study, opts, &progress)?;
    bar.finish_and_clear();
    if !args.quiet {
        let remade = if summary.remade > 0 {
            format!(
                ", {} missing packing file(s) re-made (checked against their rows)",
                summary.remade
            )
        } else {
            String::new()
        };
        eprintln!(
            "task {task}/{tasks}: {} member(s) run, {} skipped{remade}, in {:.1} s; {} of {} members of the study stored in the tables",
            summary.run,
            summary.skipped,
            summary.seconds,
            summary.done,
            summary.total
        );
    }
    if !summary.failed.is_empty() {
        let lines: Vec<String> = summary
            .failed
            .iter()
            .map(|(m, e)| format!("  {m}: {e}"))
            .collect();
        bail!(
            "{} member(s) failed (the others are stored; a rerun retries them):\n{}",
            summary.failed.len(),
            lines.join("\n")
        );
    }
    if summary.complete() {
        let (study, tables) = jamkit_study::load(&args.out)?;
        let report = write_report(&args.out, &study.name, &tables)?;
        if !args.quiet {
            eprintln!("report: {}", report.display());
        }
        // a member whose creation or shear did not converge: results written, exit 3 (a
        // response that fails on a floppy post-change state is physics, not a failure)
        let problems = unconverged_members(&tables);
        if !problems.is_empty() {
            const SHOWN: usize = 20;
            let more = problems.len().saturating_sub(SHOWN);
            return Err(crate::NotConverged(format!(
                "{} member(s) did not converge (see the report and the `problems` column of the packings table):\n{}{}",
                problems.len(),
                problems[..problems.len().min(SHOWN)].join("\n"),
                if more > 0 { format!("\n  … and {more} more") } else { String::new() }
            ))
            .into());
        }
    } else if !args.quiet {
        eprintln!(
            "run `jamkit report {}` once every task is done",
            args.out.display()
        );
    }
    Ok(())
}

fn run_estimate(a: EstimateArgs) -> Result<()> {
    let study = Study::read(&a.file)?;
    let bar = crate::progress_bar(0, a.quiet, "measured members");
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let e = jamkit_study::estimate(&study, a.samples, a.max_n, a.threads, &progress)?;
    bar.finish_and_clear();
    println!(
        "study {:?} ({}): {} members in {} ensembles",
        study.name,
        a.file.display(),
        study.member_count(),
        e.ensembles.len()
    );
    println!(
        "measured {} member(s) per corner in {:.1} s (one core each):",
        a.samples, e.measure_seconds
    );
    for (n, p0, t, k) in &e.measured {
        println!("  N = {n:5}  P0 = {p0:8.1e}: {t:9.3} core-s per member ({k} run)");
    }
    println!(
        "fit: ln t = {:.3} + {:.3} ln N + {:.3} ln P0 + {:.4} ln N ln P0",
        e.fit[0], e.fit[1], e.fit[2], e.fit[3]
    );
    println!("     N        P0   members   core-s/member   core-hours");
    for c in &e.ensembles {
        println!(
            "{:6} {:9.2e} {:9} {:15.3} {:12.4}",
            c.n, c.p0, c.count, c.seconds_per_member, c.core_hours
        );
    }
    println!(
        "total: {:.2} core-hours; {:.2} h wall on {} core(s)",
        e.total_core_hours,
        e.wall_hours(a.cores),
        a.cores
    );
    Ok(())
}

/// Write `ensembles.csv`, `report.md` and the HTML report `report/index.html` (figures as
/// SVG inline, PNG and CSV beside) from the stored tables; returns the HTML page's path.
fn write_report(dir: &Path, title: &str, tables: &StudyTables) -> Result<PathBuf> {
    if tables.packings.is_empty() {
        bail!("{}: the tables hold no member", dir.display());
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    for e in jamkit_analysis::ensembles(tables) {
        w.serialize(EnsembleRow::from(&e))?;
    }
    write_atomic(
        &dir.join("ensembles.csv"),
        &w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?,
    )?;
    write_atomic(
        &dir.join("report.md"),
        jamkit_analysis::report_markdown(title, tables).as_bytes(),
    )?;
    let data = jamkit_analysis::from_tables(title, tables)
        .with_context(|| format!("{}: tables unfit for the report", dir.display()))?;
    let html = jamkit_analysis::write_html_report(dir, &data)?;
    Ok(html)
}

/// Flat CSV row of an ensemble's statistics.
#[derive(Serialize)]
struct EnsembleRow {
    n: usize,
    p0: f64,
    n2p: f64,
    members: usize,
    converged: usize,
    phi: f64,
    phi_sem: f64,
    z: f64,
    z_sem: f64,
    excess_contacts: f64,
    g0: f64,
    g0_sem: f64,
    g_lr: f64,
    g_lr_sem: f64,
    stable: usize,
    gamma_first: f64,
    gamma_first_sem: f64,
    frac_break: f64,
    frac_make: f64,
    frac_make_rattler: f64,
    frac_mixed: f64,
    predicted: usize,
    predicted_pair_correct: usize,
    prediction_ratio: f64,
}

impl From<&jamkit_analysis::EnsembleStats> for EnsembleRow {
    fn from(e: &jamkit_analysis::EnsembleStats) -> Self {
        let f = e.first_kind_fractions;
        Self {
            n: e.n,
            p0: e.p0,
            n2p: e.n2p,
            members: e.members,
            converged: e.converged,
            phi: e.phi.mean,
            phi_sem: e.phi.sem,
            z: e.z.mean,
            z_sem: e.z.sem,
            excess_contacts: e.excess_contacts.mean,
            g0: e.g0.mean,
            g0_sem: e.g0.sem,
            g_lr: e.g_lr.mean,
            g_lr_sem: e.g_lr.sem,
            stable: e.stable,
            gamma_first: e.gamma_first.mean,
            gamma_first_sem: e.gamma_first.sem,
            frac_break: f[0],
            frac_make: f[1],
            frac_make_rattler: f[2],
            frac_mixed: f[3],
            predicted: e.predicted,
            predicted_pair_correct: e.predicted_pair_correct,
            prediction_ratio: e.prediction_ratio.mean,
        }
    }
}

/// Run `jamkit report`: the report of a finished study from its tables alone.
pub fn run_report(args: ReportArgs) -> Result<()> {
    let (study, tables) = jamkit_study::load(&args.dir)?;
    let report = write_report(&args.dir, &study.name, &tables)?;
    println!("{}", std::fs::read_to_string(args.dir.join("report.md"))?);
    println!("report: {}", report.display());
    Ok(())
}

/// One line per member whose creation did not converge or one of whose contact-change
/// searches (one per boundary condition, the typed `shear_stops` column) stopped
/// `not_converged`, naming the member and its recorded problems.
fn unconverged_members(tables: &StudyTables) -> Vec<String> {
    tables
        .packings
        .iter()
        .filter(|r| {
            !r.converged
                || r.shear_stops
                    .contains(&jamkit_sim::shear::StopReason::NotConverged)
        })
        .map(|r| {
            format!(
                "  {} (N = {}, P0 = {:e}, index {}): {}",
                r.file,
                r.n,
                r.p0,
                r.index,
                r.problems.as_deref().unwrap_or("did not converge")
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamkit_io::tables::PackingRow;
    use jamkit_sim::Boundary;

    #[test]
    fn a_search_under_any_boundary_that_stopped_unconverged_is_named() {
        let row = |index: u64, stops: &[&str]| PackingRow {
            n: 16,
            p0: 1e-3,
            index,
            file: format!("m{index}"),
            converged: true,
            shear_boundaries: Boundary::ALL[..stops.len()].to_vec(),
            shear_stops: stops.iter().map(|s| s.parse().unwrap()).collect(),
            ..Default::default()
        };
        let mut t = StudyTables::default();
        t.packings.push(row(0, &["completed", "lost_rigidity"]));
        t.packings.push(row(1, &["completed", "not_converged"]));
        t.packings.push(row(2, &["not_converged"]));
        t.packings.push(row(3, &[]));
        let mut bad = row(4, &["completed"]);
        bad.converged = false;
        t.packings.push(bad);
        let named = unconverged_members(&t);
        assert_eq!(named.len(), 3, "{named:?}");
        for (line, m) in named.iter().zip(["m1", "m2", "m4"]) {
            assert!(line.starts_with(&format!("  {m} ")), "{line}");
        }
    }
}
