//! `jamkit study [FILE]`: the paper's ensembles over an (N, P0) grid, resumable, in parallel,
//! and splittable into array jobs; `jamkit report DIR` turns the stored records into the
//! report.
//!
//! A study file is TOML:
//!
//! ```toml
//! name = "first contact changes"
//! seed = 1                 # master seed; member k of (N, P0) uses a seed derived from it
//! n = [16, 32, 64]         # system sizes (even, >= 4)
//! pressure = [1e-2, 1e-4]  # target pressures (> 0)
//! count = 8                # packings per (N, P0)
//! changes = 3              # contact changes to find per packing (0: no shear)
//! response = true          # linear-response predictions per packing
//! protocol = "direct"      # creation: "direct" (the paper's), "newton" (same, Newton tail) or "ladder"
//! ladder_start = 1e-4      # first pressure of the ladder
//! ```
//!
//! Without a file the built-in default below runs. Layout of the output directory:
//! `study.toml` (the resolved study; a rerun must match it), `packings/*.jamkit`,
//! `members/*.json` (one record per finished member, written atomically), and after the last
//! member `summary.csv`, `ensembles.csv` and `report.md`. A rerun skips finished members and
//! reuses finished packings, so a killed study loses only the members in flight. With
//! `--tasks C --task I` the process runs members I, I+C, I+2C, … of the fixed member order;
//! run `jamkit report DIR` once all tasks are done.

use crate::create::{self, summary_row};
use anyhow::{bail, Context, Result};
use jamkit_io::study::{
    read_record, read_records, write_record, CreateRecord, EventRecord, MemberRecord,
    PredictionRecord, ResponseRecord, ShearRecord, RECORD_VERSION,
};
use jamkit_io::{read_jamkit, write_atomic};
use jamkit_sim::response::{linear_response, ResponseParams};
use jamkit_sim::shear::{find_changes, NoObserver, ShearParams};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A study definition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Title of the report.
    pub name: String,
    /// Master seed.
    #[serde(default = "one")]
    pub seed: u64,
    /// System sizes N.
    pub n: Vec<usize>,
    /// Target pressures P0 (k).
    pub pressure: Vec<f64>,
    /// Packings per (N, P0).
    pub count: u64,
    /// Contact changes per packing (0: no shear).
    #[serde(default)]
    pub changes: usize,
    /// Linear response per packing.
    #[serde(default)]
    pub response: bool,
    /// Creation protocol: `direct` (the paper's, default), `newton` or `ladder` (see
    /// `jamkit create`).
    #[serde(default = "direct")]
    pub protocol: String,
    /// First pressure of the ladder protocol (k).
    #[serde(default = "ladder_start")]
    pub ladder_start: f64,
}

fn direct() -> String {
    "direct".into()
}

fn ladder_start() -> f64 {
    1e-4
}

fn one() -> u64 {
    1
}

impl Default for Study {
    /// The built-in default: a small study that runs in about a minute on two cores.
    fn default() -> Self {
        Self {
            name: "jamkit default study".into(),
            seed: 1,
            n: vec![16, 32, 64],
            pressure: vec![1e-2, 1e-3, 1e-4],
            count: 6,
            changes: 3,
            response: true,
            protocol: direct(),
            ladder_start: ladder_start(),
        }
    }
}

impl Study {
    /// Check every field; errors name the field and the offending value.
    pub fn validate(&self) -> Result<()> {
        if self.n.is_empty() || self.pressure.is_empty() {
            bail!("`n` and `pressure` must list at least one value each");
        }
        for &n in &self.n {
            jamkit_sim::create::CreateParams::new(n, 1e-3, 0, 0)
                .validate()
                .with_context(|| format!("`n` = {n}"))?;
        }
        for &p in &self.pressure {
            jamkit_sim::create::CreateParams::new(16, p, 0, 0)
                .validate()
                .with_context(|| format!("`pressure` = {p}"))?;
        }
        if self.count == 0 {
            bail!("`count` must be at least 1");
        }
        if !["direct", "newton", "ladder"].contains(&self.protocol.as_str()) {
            bail!(
                "`protocol` must be \"direct\", \"newton\" or \"ladder\" (got {:?})",
                self.protocol
            );
        }
        if !(self.ladder_start.is_finite() && self.ladder_start > 0.0) {
            bail!(
                "`ladder_start` = {} must be positive and finite",
                self.ladder_start
            );
        }
        Ok(())
    }

    /// Read and validate a study file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read study file {}", path.display()))?;
        let s: Study =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        s.validate()
            .with_context(|| format!("{}: invalid study", path.display()))?;
        Ok(s)
    }

    /// Every member (N, P0, index), in the fixed order that array tasks split.
    pub fn members(&self) -> Vec<(usize, f64, u64)> {
        let mut out = Vec::new();
        for &n in &self.n {
            for &p in &self.pressure {
                for k in 0..self.count {
                    out.push((n, p, k));
                }
            }
        }
        out
    }
}

/// Arguments of `jamkit study`.
#[derive(clap::Args)]
pub struct Args {
    /// Study file (TOML); without it the built-in default study runs.
    pub file: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "jamkit-study")]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Number of array tasks the study is split into.
    #[arg(long, default_value_t = 1)]
    pub tasks: usize,
    /// This task's number, 0 ≤ task < tasks (default: $SLURM_ARRAY_TASK_ID, else 0).
    #[arg(long)]
    pub task: Option<usize>,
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

fn member_name(seed: u64, n: usize, p: f64, k: u64) -> String {
    format!("N{n}-P{p:e}-s{seed}-{k:05}")
}

/// Run one member: its packing (made or reused), shear and response; returns its record.
fn run_member(study: &Study, dir: &Path, n: usize, p0: f64, k: u64) -> Result<MemberRecord> {
    let name = member_name(study.seed, n, p0, k);
    let rel = format!("packings/{name}.jamkit");
    let path = dir.join(&rel);
    if !path.exists() {
        let args = create::Args {
            n,
            pressure: p0,
            count: 1,
            seed: study.seed,
            first_index: k,
            out: dir.join("packings"),
            threads: Some(1),
            max_iter: 5_000_000,
            quiet: true,
            protocol: study.protocol.clone(),
            ladder_start: study.ladder_start,
        };
        create::make_one(&args, k)?;
    }
    let jp = read_jamkit(&path)?;
    let row = summary_row(&path, &jp)?;
    let record = MemberRecord {
        version: RECORD_VERSION,
        n,
        p0,
        seed: study.seed,
        index: k,
        packing_file: rel,
        create: CreateRecord {
            pressure: row.pressure,
            phi: row.phi,
            z: row.z,
            contacts: row.contacts,
            rattlers: row.rattlers,
            excess_contacts: row.excess_contacts,
            iterations: row.iterations,
            converged: row.termination == "converged",
            seconds: row.seconds,
        },
        shear: None,
        response: None,
        problems: Vec::new(),
    };
    let mut record = record;
    if study.changes > 0 {
        record.shear = Some(shear_member(&jp.packing, study.changes)?);
    }
    if study.response {
        match response_member(&jp.packing) {
            Ok(r) => record.response = Some(r),
            Err(e) => record.problems.push(format!("linear response: {e:#}")),
        }
    }
    Ok(record)
}

/// The shear part of a member: the first `changes` contact changes.
fn shear_member(p: &jamkit_core::Packing, changes: usize) -> Result<ShearRecord> {
    let t = Instant::now();
    let params = ShearParams {
        changes,
        ..Default::default()
    };
    let run = find_changes(p, &params, &mut NoObserver)?;
    let pairs = |v: &[(u32, u32)]| v.iter().map(|&(i, j)| [i, j]).collect();
    Ok(ShearRecord {
        g0: run.g0.is_finite().then_some(run.g0),
        q: run.fit.map(|f| f.q),
        events: run
            .events
            .iter()
            .map(|e| EventRecord {
                index: e.index,
                kind: e.change.kind.as_str().into(),
                gamma_before: e.before.gamma,
                gamma_after: e.after.gamma,
                made: pairs(&e.change.made),
                broken: pairs(&e.change.broken),
                sigma_xy_before: e.before.stress[1],
                sigma_xy_after: e.after.stress[1],
                contacts_after: e.after.contacts,
                modulus_after: e.modulus_after,
            })
            .collect(),
        stop: run.stop.as_str().into(),
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The linear-response part of a member: moduli, stability and predicted first changes.
fn response_member(p: &jamkit_core::Packing) -> Result<ResponseRecord> {
    let t = Instant::now();
    let r = linear_response(
        p,
        &jamkit_core::Harmonic::default(),
        &ResponseParams::default(),
    )?;
    let pred = |e: Option<jamkit_sim::response::Event>| {
        e.map(|e| PredictionRecord {
            strain: e.strain,
            pair: e.pair,
        })
    };
    Ok(ResponseRecord {
        g: r.g,
        bulk_modulus: r.bulk,
        stable: r.stable,
        first_break: pred(r.first_break),
        first_make: pred(r.first_make),
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// Run `jamkit study`.
pub fn run(args: Args) -> Result<()> {
    let study = match &args.file {
        Some(f) => Study::read(f)?,
        None => Study::default(),
    };
    if args.tasks == 0 {
        bail!("--tasks must be at least 1");
    }
    let task = match args.task {
        Some(t) => t,
        None => match std::env::var("SLURM_ARRAY_TASK_ID") {
            Ok(v) => v
                .trim()
                .parse()
                .with_context(|| format!("SLURM_ARRAY_TASK_ID = {v:?} is not a task number"))?,
            Err(_) => 0,
        },
    };
    if task >= args.tasks {
        bail!("--task {task} must be below --tasks {}", args.tasks);
    }
    if args.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let dir = &args.out;
    for sub in ["packings", "members"] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
    }
    // the study definition: written once, checked on every rerun
    let spec_path = dir.join("study.toml");
    let spec = toml::to_string(&study)?;
    if spec_path.exists() {
        let old = Study::read(&spec_path)
            .with_context(|| format!("{} holds a study that cannot be read", dir.display()))?;
        if old != study {
            bail!(
                "{} holds a different study ({}); use another --out",
                dir.display(),
                spec_path.display()
            );
        }
    } else {
        write_atomic(&spec_path, spec.as_bytes())?;
    }
    let all = study.members();
    let mine: Vec<(usize, f64, u64)> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| i % args.tasks == task)
        .map(|(_, m)| *m)
        .collect();
    let record_path = |&(n, p, k): &(usize, f64, u64)| {
        dir.join("members")
            .join(format!("{}.json", member_name(study.seed, n, p, k)))
    };
    let todo: Vec<(usize, f64, u64)> = mine
        .iter()
        .copied()
        .filter(|m| read_record(record_path(m)).is_err())
        .collect();
    let bar = crate::progress_bar(todo.len() as u64, args.quiet, "members");
    let t = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()?;
    let results: Vec<Result<()>> = pool.install(|| {
        todo.par_iter()
            .map(|m| {
                let (n, p, k) = *m;
                let r = run_member(&study, dir, n, p, k)
                    .with_context(|| format!("member {}", member_name(study.seed, n, p, k)))?;
                write_record(record_path(m), &r)?;
                bar.inc(1);
                Ok(())
            })
            .collect()
    });
    bar.finish_and_clear();
    let failed: Vec<String> = results
        .into_iter()
        .filter_map(|r| r.err())
        .map(|e| format!("{e:#}"))
        .collect();
    let done = all.iter().filter(|m| record_path(m).exists()).count();
    if !args.quiet {
        eprintln!("task {task}/{}: {} member(s) run, {} skipped, in {:.1} s; {done} of {} members of the study done", args.tasks, todo.len() - failed.len(), mine.len() - todo.len(), t.elapsed().as_secs_f64(), all.len());
    }
    if !failed.is_empty() {
        bail!(
            "{} member(s) failed (the others are stored):\n{}",
            failed.len(),
            failed.join("\n")
        );
    }
    if done == all.len() {
        let report = write_report(dir, &study.name)?;
        if !args.quiet {
            eprintln!("report: {}", report.display());
        }
    } else if !args.quiet {
        eprintln!(
            "run `jamkit report {}` once every task is done",
            dir.display()
        );
    }
    Ok(())
}

/// Write `summary.csv`, `ensembles.csv` and `report.md` from the stored records.
fn write_report(dir: &Path, title: &str) -> Result<PathBuf> {
    let records = read_records(dir.join("members"))?;
    if records.is_empty() {
        bail!("{}: no member records", dir.join("members").display());
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    for e in jamkit_analysis::ensembles(&records) {
        w.serialize(EnsembleRow::from(&e))?;
    }
    write_atomic(
        &dir.join("ensembles.csv"),
        &w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?,
    )?;
    let report = dir.join("report.md");
    write_atomic(
        &report,
        jamkit_analysis::report_markdown(title, &records).as_bytes(),
    )?;
    Ok(report)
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

/// Run `jamkit report`.
pub fn run_report(args: ReportArgs) -> Result<()> {
    let spec = args.dir.join("study.toml");
    let title = if spec.exists() {
        Study::read(&spec)?.name
    } else {
        "jamkit report".into()
    };
    let report = write_report(&args.dir, &title)?;
    println!("{}", std::fs::read_to_string(&report)?);
    Ok(())
}
