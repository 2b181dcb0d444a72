//! `jamkit create`: an ensemble of shear-stabilised packings at one (N, P0), made in parallel.
//!
//! Every packing is written (atomically) as soon as it is done, as
//! `OUT/N{N}-P{P0}-s{seed}-{index:05}.jamkit` in jamkit's own format, with its creation
//! record (iterations, termination, residuals, seconds) in the file's header. A row per
//! packing is appended to `OUT/summary.csv` as it finishes; at the end the summary is
//! rewritten with a row for every packing file `create` wrote to OUT, whichever ensemble it
//! belongs to (several may share one folder), sorted by (N, P0, seed, index). A rerun skips
//! every packing whose file exists, so a killed run loses at most the packings in flight, and
//! removes the hidden temporary files a killed run of this program left behind.
//!
//! A run in which some packing did not converge still writes everything, then ends with an
//! error (exit code 3) naming those packings.

use anyhow::{bail, Context, Result};
use jamkit_core::Real;
use jamkit_io::{read_jamkit, write_atomic, write_jamkit, CsvAppender, JamkitPacking};
use jamkit_sim::create::{CreateParams, Protocol};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `jamkit create`.
#[derive(clap::Args, Clone)]
pub struct Args {
    /// Number of disks N (even, from 10 to 1000000; half small R = 1, half large R = 1.4).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::disks)]
    pub n: usize,
    /// Target pressure P0 (units of k; from 1e-9 to 0.1, the model's range; the paper uses
    /// 1e-7 … 1e-1).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::pressure)]
    pub pressure: f64,
    /// Number of packings (1 to 1000000).
    #[arg(long, default_value_t = 1, allow_hyphen_values = true, value_parser = crate::values::count)]
    pub count: u64,
    /// Master seed; member k uses a seed derived from (seed, N, P0, k).
    #[arg(long, default_value_t = 1, allow_hyphen_values = true, value_parser = crate::values::seed)]
    pub seed: u64,
    /// Index of the first packing (array jobs split an ensemble by index ranges); the last
    /// index, first + count − 1, must not exceed 999999999.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = crate::values::index)]
    pub first_index: u64,
    /// Output directory (created if missing; several ensembles may share it).
    #[arg(long, default_value = "jamkit-out")]
    pub out: PathBuf,
    /// Worker threads (default: all cores; at most 4096).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::threads)]
    pub threads: Option<usize>,
    /// FIRE iteration budget of the final stage (1 to 1e9).
    #[arg(long, default_value_t = 5_000_000, allow_hyphen_values = true, value_parser = crate::values::max_iter)]
    pub max_iter: usize,
    /// No progress bar or final message.
    #[arg(long)]
    pub quiet: bool,
    /// How the free-box stage reaches P0: `direct` (the paper's protocol, FIRE only),
    /// `newton` (the paper's protocol with a Newton tail on the enthalpy over particles and
    /// box: the same minima, but not faster yet — the cost is FIRE's creep before the tail),
    /// `fast` (experimental: Newton through contact changes from within FIRE's creep; not
    /// faster than `direct` yet and denser at N = 256, P0 = 1e-7, see `jamkit bench --only
    /// fast` and crates/sim/examples/ensemble_compare.md) or `ladder` (first at
    /// --ladder-start, then a decade at a time down to P0: much faster at low pressure, but a
    /// different protocol that gives denser packings).
    #[arg(long, default_value = "direct", value_parser = ["direct", "newton", "fast", "ladder"])]
    pub protocol: String,
    /// First pressure of the ladder protocol (k; with --protocol ladder only; at least
    /// --pressure and at most 0.1, the model's range) [default: 1e-4].
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::ladder_start)]
    pub ladder_start: Option<f64>,
    /// Pair potential: `harmonic` (U = ½δ², the paper's model) or `hertzian` (U = (2/5)δ^{5/2});
    /// recorded in each packing's header.
    #[arg(long, default_value = "harmonic", value_parser = crate::values::potential)]
    pub potential: jamkit_core::Potential,
}

impl Args {
    /// The creation protocol the arguments ask for. `--ladder-start` is refused without
    /// `--protocol ladder` (no other protocol reads it) and below `--pressure` (the ladder
    /// runs from its start down to P0; below P0 it would silently be the direct protocol).
    pub fn protocol(&self) -> Result<Protocol> {
        if let Some(start) = self.ladder_start {
            if self.protocol != "ladder" {
                bail!(
                    "--ladder-start is the first pressure of the ladder protocol and needs --protocol ladder (got --protocol {})",
                    self.protocol
                );
            }
            if start < self.pressure {
                bail!(
                    "--ladder-start {start:e} is below --pressure {:e}: the ladder steps down from its start to P0; give a start of at least P0, or --protocol direct",
                    self.pressure
                );
            }
        }
        match self.protocol.as_str() {
            "direct" => Ok(Protocol::Direct),
            "newton" => Ok(Protocol::Newton),
            "fast" => Ok(Protocol::Fast),
            "ladder" => Ok(Protocol::Ladder {
                start: self.ladder_start.unwrap_or(LADDER_START),
            }),
            other => {
                bail!("--protocol must be `direct`, `newton`, `fast` or `ladder` (got {other:?})")
            }
        }
    }
}

/// The ladder protocol's first pressure when `--ladder-start` is not given (k).
const LADDER_START: Real = 1e-4;

/// One row of `summary.csv`.
#[derive(Serialize, Clone, Debug)]
pub struct SummaryRow {
    /// Packing file name (relative to the output directory).
    pub file: String,
    /// Number of disks.
    pub n: usize,
    /// Target pressure P0 (k).
    pub p0: Real,
    /// Master seed.
    pub seed: u64,
    /// Member index.
    pub index: u64,
    /// Measured pressure P (k).
    pub pressure: Real,
    /// Packing fraction.
    pub phi: Real,
    /// Contact number Z among non-rattlers.
    pub z: Real,
    /// Contacts between non-rattlers N_c.
    pub contacts: usize,
    /// Rattlers.
    pub rattlers: usize,
    /// Excess contacts N_c − (2N'+1).
    pub excess_contacts: i64,
    /// σxx (k, tension-positive).
    pub sigma_xx: Real,
    /// σyy (k).
    pub sigma_yy: Real,
    /// σxy (k).
    pub sigma_xy: Real,
    /// Energy U (k·R_s²).
    pub energy: Real,
    /// Enthalpy H = U + P0·A (k·R_s²).
    pub enthalpy: Real,
    /// FIRE iterations, both stages.
    pub iterations: u64,
    /// Why the final stage stopped.
    pub termination: jamkit_sim::Termination,
    /// Largest non-rattler net force / mean contact force.
    pub res_force: Real,
    /// |P − P0| / P0.
    pub res_pressure: Real,
    /// |σxy| / P0.
    pub res_shear: Real,
    /// |τ| / P0.
    pub res_tau: Real,
    /// Tolerance applied (max of 1e-12 and the round-off floor).
    pub tolerance: Real,
    /// The round-off floor c·ε·L/f̄ at the end (relative, like the residuals).
    pub floor: Real,
    /// Wall time of the creation (s).
    pub seconds: Real,
    /// Creation protocol (`direct`, or `ladder(START)`).
    pub protocol: String,
}

/// `N{N}-P{P0}-s{seed}-{index:05}.jamkit`; packings of a potential other than the model's
/// harmonic one carry its name before the index (`…-s1-hertzian-00000.jamkit`), so that
/// ensembles of both potentials can share a folder.
fn file_name(args: &Args, index: u64) -> String {
    let (n, p0, seed) = (args.n, args.pressure, args.seed);
    match args.potential {
        jamkit_core::Potential::Harmonic => format!("N{n}-P{p0:e}-s{seed}-{index:05}.jamkit"),
        other => format!("N{n}-P{p0:e}-s{seed}-{}-{index:05}.jamkit", other.as_str()),
    }
}

/// The summary row of a stored packing, from the packing itself and its creation record.
pub fn summary_row(path: &Path, jp: &JamkitPacking) -> Result<SummaryRow> {
    let p = &jp.packing;
    let loaded = crate::info::Loaded {
        packing: p.clone(),
        format: jamkit_io::Format::Jamkit,
        block: None,
        header_pressure: None,
        meta: Some(jp.meta.clone()),
    };
    let s = crate::info::summarise(path, &loaded)?;
    let rec = jamkit_sim::create::CreationRecord::from_header(&jp.meta.extra)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(SummaryRow {
        file: path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        n: p.n(),
        p0: p.p0,
        seed: jp.meta.seed.unwrap_or(0),
        index: jp.meta.index.unwrap_or(0),
        pressure: s.pressure,
        phi: s.phi,
        z: s.z,
        contacts: s.contacts,
        rattlers: s.rattlers,
        excess_contacts: s.excess_contacts,
        sigma_xx: s.sigma_xx,
        sigma_yy: s.sigma_yy,
        sigma_xy: s.sigma_xy,
        energy: s.energy,
        enthalpy: s.enthalpy,
        iterations: rec.iterations,
        termination: rec.termination,
        res_force: rec.res_force,
        res_pressure: rec.res_pressure,
        res_shear: rec.res_shear,
        res_tau: rec.res_tau,
        tolerance: rec.tolerance,
        floor: rec.floor,
        seconds: rec.seconds,
        protocol: rec.protocol.name(),
    })
}

/// What a `create` run did.
pub struct Report {
    /// Packings made in this run.
    pub made: u64,
    /// Packings found already done and skipped.
    pub skipped: u64,
    /// Rows of the final summary, in index order.
    pub rows: Vec<SummaryRow>,
    /// Path of the summary table.
    pub summary: PathBuf,
}

fn validate(args: &Args) -> Result<()> {
    let mut params = CreateParams::new(args.n, args.pressure, args.seed, 0);
    params.protocol = args.protocol()?;
    params.potential = args.potential;
    params.validate().context("bad --n or --pressure")?;
    if args.count == 0 {
        bail!("--count must be at least 1");
    }
    let last = args.first_index.checked_add(args.count - 1);
    if last.is_none_or(|l| l > crate::values::INDEX_MAX) {
        bail!(
            "--first-index {} with --count {} runs past the largest index {}",
            args.first_index,
            args.count,
            crate::values::INDEX_MAX
        );
    }
    if args.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    if args.max_iter == 0 {
        bail!("--max-iter must be at least 1");
    }
    Ok(())
}

/// Make member `k` of the ensemble of `args`, write its file, return its summary row.
pub fn make_one(args: &Args, k: u64) -> Result<SummaryRow> {
    let mut params = CreateParams::new(args.n, args.pressure, args.seed, k);
    params.fire.max_iter = args.max_iter;
    params.protocol = args.protocol()?;
    params.potential = args.potential;
    let path = args.out.join(file_name(args, k));
    let jp = jamkit_study::member::make_packing(&params, "create")?;
    write_jamkit(&path, &jp)?;
    summary_row(&path, &jp)
}

/// Create the ensemble described by `args` (see the module docs).
pub fn run_ensemble(args: &Args) -> Result<Report> {
    validate(args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output directory {}", args.out.display()))?;
    for stale in jamkit_io::remove_stale_temps(&args.out)? {
        if !args.quiet {
            eprintln!("removed {} (left by a killed run)", stale.display());
        }
    }
    let indices: Vec<u64> = (args.first_index..args.first_index + args.count).collect();
    let path_of = |k: u64| args.out.join(file_name(args, k));
    let todo: Vec<u64> = indices
        .iter()
        .copied()
        .filter(|&k| !path_of(k).exists())
        .collect();
    let skipped = (indices.len() - todo.len()) as u64;
    let summary = args.out.join("summary.csv");
    let table = Mutex::new(CsvAppender::open(&summary)?);
    let bar = crate::progress_bar(todo.len() as u64, args.quiet, "packings");
    let work = |k: u64| -> Result<(u64, SummaryRow)> {
        let row = make_one(args, k)?;
        table
            .lock()
            .map_err(|_| anyhow::anyhow!("summary writer poisoned"))?
            .write(&row)?;
        jamkit_io::stop::stored("packing");
        bar.inc(1);
        Ok((k, row))
    };
    let pool = crate::thread_pool(args.threads)?;
    let results: Vec<Result<(u64, SummaryRow)>> =
        pool.install(|| todo.par_iter().map(|&k| work(k)).collect());
    bar.finish_and_clear();
    let mut made = std::collections::HashMap::new();
    for r in results {
        let (k, row) = r?;
        made.insert(k, row);
    }
    drop(table);
    // the final summary: this run's rows, and those of every other packing file in the
    // folder (earlier runs, other ensembles, concurrent array tasks) from their files
    let mut rows = Vec::with_capacity(indices.len());
    for &k in &indices {
        match made.remove(&k) {
            Some(row) => rows.push(row),
            None => {
                let path = path_of(k);
                rows.push(summary_row(&path, &read_jamkit(&path)?)?);
            }
        }
    }
    let ours: std::collections::HashSet<String> = rows.iter().map(|r| r.file.clone()).collect();
    let mut all = rows.clone();
    for path in created_files(&args.out)? {
        let name = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        if ours.contains(&name) {
            continue;
        }
        match read_jamkit(&path)
            .map_err(anyhow::Error::from)
            .and_then(|jp| summary_row(&path, &jp))
        {
            Ok(row) => all.push(row),
            Err(e) => eprintln!("warning: {} left out of the summary: {e:#}", path.display()),
        }
    }
    all.sort_by(|a, b| {
        a.n.cmp(&b.n)
            .then(a.p0.total_cmp(&b.p0))
            .then(a.seed.cmp(&b.seed))
            .then(a.index.cmp(&b.index))
            .then(a.file.cmp(&b.file))
    });
    write_summary(&summary, &all)?;
    Ok(Report {
        made: todo.len() as u64,
        skipped,
        rows,
        summary,
    })
}

/// The packing files `create` writes in `dir` (`N{N}-P{P0}-s{seed}-{index}.jamkit`), in no
/// particular order.
fn created_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if is_created_name(&name) {
            out.push(entry.path());
        }
    }
    Ok(out)
}

/// Whether a file name has the form `create` gives its packings.
fn is_created_name(name: &str) -> bool {
    let Some(stem) = name.strip_suffix(".jamkit") else {
        return false;
    };
    let Some(rest) = stem.strip_prefix('N') else {
        return false;
    };
    let parts: Vec<&str> = rest.split('-').collect();
    // N16-P1e-2-s5-00001 splits as ["16", "P1e", "2", "s5", "00001"]
    parts.len() >= 4
        && parts[0].parse::<usize>().is_ok()
        && parts[1].starts_with('P')
        && parts[parts.len() - 2]
            .strip_prefix('s')
            .is_some_and(|s| s.parse::<u64>().is_ok())
        && parts[parts.len() - 1].parse::<u64>().is_ok()
}

/// Rewrite a summary table atomically.
fn write_summary(path: &Path, rows: &[SummaryRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("summary buffer: {e}"))?;
    write_atomic(path, &bytes)?;
    Ok(())
}

/// Run `jamkit create`.
pub fn run(args: Args) -> Result<()> {
    let t = Instant::now();
    let report = run_ensemble(&args)?;
    let bad: Vec<&SummaryRow> = report
        .rows
        .iter()
        .filter(|r| r.termination != jamkit_sim::Termination::Converged)
        .collect();
    if !args.quiet {
        eprintln!(
            "{} packing(s) made, {} already present, in {:.2} s; summary: {}",
            report.made,
            report.skipped,
            t.elapsed().as_secs_f64(),
            report.summary.display(),
        );
    }
    if !bad.is_empty() {
        let list: Vec<String> = bad
            .iter()
            .take(20)
            .map(|r| format!("{} ({})", r.file, r.termination.as_str()))
            .collect();
        let more = if bad.len() > list.len() {
            format!(", and {} more", bad.len() - list.len())
        } else {
            String::new()
        };
        return Err(crate::NotConverged(format!(
            "{} of {} packing(s) did NOT converge: {}{more} (they are written; see the termination column of {})",
            bad.len(),
            report.rows.len(),
            list.join(", "),
            report.summary.display()
        ))
        .into());
    }
    Ok(())
}
