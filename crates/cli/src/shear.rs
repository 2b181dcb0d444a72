//! `jamkit shear FILE`: quasistatic simple shear at fixed area and aspect ratio (see
//! `jamkit_sim::shear` for the protocol, strain conventions and units).
//!
//! Two modes:
//! * contact-change search (default): `--changes K` successive changes with the reference
//!   code's schedule (Δα = 1e-9·10^ζ, then log bisection to a bracket ratio 1 + 1e-6, later
//!   searches stepping by 10^(1/16)); prints each change, G0 and the fit σ = G2·γ + λ·γ²;
//!   `--search event` jumps from change to change on the linear-response prediction of the
//!   next one instead (bisection as fallback; the same changes, brackets and outputs, with
//!   far fewer relaxations; the G2/λ fit then has fewer points);
//! * fixed-strain stepping: `--to-strain X --steps M` relaxes at X·m/M, m = 1 … M.
//!
//! With `--out DIR` results are written as they are produced: `DIR/steps.csv` (every relaxed
//! step), `DIR/events.csv` (every change) and `DIR/change_KKK.jamkit` (the relaxed packing
//! just after change K, in jamkit's own format, written before its row in events.csv). Rows
//! are flushed one by one, so a killed run keeps what it had. `DIR/shear-run.json` records the
//! input file's fingerprint and every parameter; rerunning the same command with the same
//! `--out` resumes. A search continues after the last change stored completely (its
//! change file, its row of events.csv and the step rows up to its modulus probe; module
//! `resume`): the rows of the unfinished search are dropped and computed anew from the stored
//! post-change packing, so the directory ends as after an uninterrupted run — bit for bit
//! with `--search step` at fixed area; with `--search event` or a free box the later changes
//! agree to the bracket tolerance (the event search's probe history and the free-box
//! relaxer's Jacobian start afresh). Fixed steps are recomputed and every stored row is
//! checked. Hidden temporary files of the killed run are removed; a different input or
//! parameter (the manifest) or a damaged stored file is refused, naming the file.
//! A run that stops because a relaxation did not converge prints its results, then exits with
//! code 3. A search of a packing that is not rigid to begin with (no modulus, nothing to
//! search) prints its start, then exits with code 2 saying so, as `jamkit response` does; a
//! free box (`--boundary` other than fixed-area) of a packing whose header says p0 = 0 is
//! refused up front, and so are search options given with `--to-strain`. `--json` prints one JSON object
//! at the end (keys `events`, `g0`, …). Strains: γ (geometric) and Δα = (1 + δ)·γ (the
//! reference code's); stresses and moduli in units k, energies k·R_s².

mod resume;

use crate::info::load;
use anyhow::{bail, Context};
use jamkit_io::{write_jamkit, CsvAppender, JamkitPacking, Metadata};
use jamkit_sim::response::{linear_response_under, ResponseParams};
use jamkit_sim::shear::{
    continue_changes, find_changes, shear_steps, ChangeEvent, ChangeKind, Phase, Schedule,
    SearchMode, ShearObserver, ShearParams, StateSummary, StepRecord, StopReason, StrainUnits,
};
use jamkit_sim::{SimError, Termination};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `jamkit shear`.
#[derive(clap::Args)]
pub struct Args {
    /// Packing file, in the jamkit format or the reference code's format.
    pub file: PathBuf,
    /// Block of a multi-block reference file (0-based).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::block)]
    pub block: Option<usize>,
    /// Number of successive contact changes to find (0 to 100000; not with --to-strain).
    #[arg(long, default_value_t = 3, conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::changes)]
    pub changes: usize,
    /// Fixed-strain stepping up to this strain (in --units; positive, at most 10) instead of
    /// the search.
    #[arg(long, requires = "steps", allow_hyphen_values = true, value_parser = crate::values::strain)]
    pub to_strain: Option<f64>,
    /// Number of fixed strain steps (with --to-strain; 1 to 1000000).
    #[arg(long, requires = "to_strain", allow_hyphen_values = true, value_parser = crate::values::steps)]
    pub steps: Option<usize>,
    /// Strain variable of the schedule and of --to-strain.
    #[arg(long, value_enum, default_value_t = StrainUnits::DAlpha)]
    pub units: StrainUnits,
    /// How each search approaches the next change: `step` (the schedule's steps, then
    /// bisection: the reference code's search) or `event` (jump to the linear-response
    /// prediction of the next change, bisection as fallback; the same changes with far fewer
    /// relaxations).
    #[arg(long, value_enum, default_value_t = SearchMode::Step, conflicts_with = "to_strain")]
    pub search: SearchMode,
    /// First strain of the first search (positive, at most 10).
    #[arg(long, default_value = "1e-8", conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::strain)]
    pub first_strain: f64,
    /// Step factor of the first search (above 1, at most 1000).
    #[arg(long, default_value_t = 10.0, conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::factor)]
    pub first_factor: f64,
    /// Step factor of later searches (above 1, at most 1000) [default: 10^(1/16)].
    #[arg(long, conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::factor)]
    pub later_factor: Option<f64>,
    /// Bisection stops when x_hi/x_lo ≤ 1 + this (in (0, 1]).
    #[arg(long, default_value = "1e-6", conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::tolerance)]
    pub bracket_tol: f64,
    /// Largest strain tried (positive, at most 10; at least --first-strain).
    #[arg(long, default_value_t = 1.0, conflicts_with = "to_strain", allow_hyphen_values = true, value_parser = crate::values::strain)]
    pub max_strain: f64,
    /// Force tolerance: largest non-rattler net force / mean contact force (in (0, 1]).
    #[arg(long, default_value = "1e-12", allow_hyphen_values = true, value_parser = crate::values::tolerance)]
    pub force_tol: f64,
    /// What the box does under shear: fixed-area (area and aspect fixed, the paper's),
    /// fixed-pressure (the area relaxes at P0), fixed-shear-stress (the aspect relaxes at the
    /// initial τ) or fixed-pressure-and-shear-stress (both).
    #[arg(long, default_value = "fixed-area", value_parser = crate::values::boundary)]
    pub boundary: jamkit_sim::Boundary,
    /// Directory for steps.csv, events.csv and the post-change packings.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object with the results.
    #[arg(long)]
    pub json: bool,
    /// Pair potential: `harmonic` or `hertzian` [default: the one the packing's header
    /// records; harmonic for reference files].
    #[arg(long, value_parser = crate::values::potential)]
    pub potential: Option<jamkit_core::Potential>,
    /// Next to each change, the linear-response prediction made at the start of its search
    /// (the unstrained packing, then the packing just after the previous change), with the
    /// box's response under `--boundary` (a search option: not with --to-strain).
    #[arg(long, conflicts_with = "to_strain")]
    pub predict: bool,
}

/// A linear-response prediction of the next contact change, from the state at `from_gamma`.
#[derive(Serialize, Clone, Debug)]
struct PredictionJson {
    /// "break" or "make".
    kind: &'static str,
    /// The pair [i, j].
    pair: [u32; 2],
    /// Predicted strain of the change, γ (absolute: the search start plus the LR increment).
    strain: f64,
    /// The same as Δα.
    strain_dalpha: f64,
    /// Strain of the state the prediction was made from.
    from_gamma: f64,
}

/// What the `--predict` predictions of a run need: the potential, the boundary the box
/// relaxes under, and the unstrained box.
#[derive(Clone, Copy, Debug)]
struct Predictor {
    potential: jamkit_core::Potential,
    boundary: jamkit_sim::Boundary,
    /// The unstrained box (its η is the reference of the box's aspect).
    cell0: jamkit_core::Cell,
    /// 1 + δ of the unstrained box (Δα = (1 + δ)·γ).
    one_plus_delta: f64,
}

impl Predictor {
    /// The earlier of the predicted first break and first make of the packing `p` (at strain
    /// `from_gamma`), with the pair trajectories of the run's boundary (under a free box the
    /// box's linear response is part of them, [`jamkit_sim::response::linear_response_under`];
    /// its strain per unit ε_xy is converted to γ of the box with dε_xy/dγ = e^{2η}); an error
    /// message if the state has no linear response (e.g. it is not rigid).
    fn predict(&self, p: &jamkit_core::Packing, from_gamma: f64) -> Result<PredictionJson, String> {
        let r = linear_response_under(
            p,
            &self.potential,
            &ResponseParams::default(),
            self.boundary,
        )
        .map_err(|e| e.to_string())?;
        let per_gamma = if self.boundary.free_aspect() {
            (2.0 * jamkit_sim::boundary::box_coords(&self.cell0, &p.cell).eta).exp()
        } else {
            1.0
        };
        let candidates = [("break", r.first_break), ("make", r.first_make)];
        let (kind, ev) = candidates
            .into_iter()
            .filter_map(|(k, e)| e.map(|e| (k, e)))
            .min_by(|a, b| a.1.strain.total_cmp(&b.1.strain))
            .ok_or_else(|| "no pair predicted to change".to_string())?;
        let strain = from_gamma + ev.strain / per_gamma;
        Ok(PredictionJson {
            kind,
            pair: ev.pair,
            strain,
            strain_dalpha: strain * self.one_plus_delta,
            from_gamma,
        })
    }
}

/// One row of steps.csv.
#[derive(Serialize, serde::Deserialize)]
struct StepRow {
    search: usize,
    phase: Phase,
    gamma: f64,
    dalpha: f64,
    sigma_xx: f64,
    sigma_xy: f64,
    sigma_yy: f64,
    pressure: f64,
    tau: f64,
    area: f64,
    delta: f64,
    energy: f64,
    contacts: usize,
    z: f64,
    rattlers: usize,
    made: usize,
    broken: usize,
    termination: Termination,
    iterations: usize,
    cg_iterations: usize,
    fire_fallback: bool,
    residual: f64,
    tolerance: f64,
}

/// One change, for JSON: the event as the simulation serialises it, and with `--predict` its
/// prediction.
#[derive(Serialize)]
struct EventJson<'a> {
    #[serde(flatten)]
    event: &'a ChangeEvent,
    /// With `--predict`: the linear-response prediction of this change (null if none).
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted: Option<PredictionJson>,
}

/// One row of events.csv: the event with both sides flattened.
#[derive(Serialize, serde::Deserialize)]
struct EventRow {
    index: usize,
    kind: ChangeKind,
    gamma_before: f64,
    gamma_after: f64,
    dalpha_before: f64,
    dalpha_after: f64,
    made: String,
    broken: String,
    n_made: usize,
    n_broken: usize,
    joined: String,
    became_rattlers: String,
    modulus_after: Option<f64>,
    rigid: bool,
    contacts_before: usize,
    contacts_after: usize,
    z_before: f64,
    z_after: f64,
    rattlers_before: usize,
    rattlers_after: usize,
    sigma_xx_before: f64,
    sigma_xx_after: f64,
    sigma_xy_before: f64,
    sigma_xy_after: f64,
    sigma_yy_before: f64,
    sigma_yy_after: f64,
    pressure_before: f64,
    pressure_after: f64,
    energy_before: f64,
    energy_after: f64,
}

fn pair_list(v: &[(u32, u32)]) -> String {
    v.iter()
        .map(|(i, j)| format!("{i}-{j}"))
        .collect::<Vec<_>>()
        .join(";")
}

fn index_list(v: &[u32]) -> String {
    v.iter().map(u32::to_string).collect::<Vec<_>>().join(";")
}

impl From<&ChangeEvent> for EventRow {
    fn from(e: &ChangeEvent) -> Self {
        let (b, a) = (&e.before, &e.after);
        Self {
            index: e.index,
            kind: e.change.kind,
            gamma_before: b.gamma,
            gamma_after: a.gamma,
            dalpha_before: b.dalpha,
            dalpha_after: a.dalpha,
            made: pair_list(&e.change.made),
            broken: pair_list(&e.change.broken),
            n_made: e.change.made.len(),
            n_broken: e.change.broken.len(),
            joined: index_list(&e.change.joined),
            became_rattlers: index_list(&e.change.became_rattlers),
            modulus_after: e.modulus_after,
            rigid: e.rigid,
            contacts_before: b.contacts,
            contacts_after: a.contacts,
            z_before: b.z,
            z_after: a.z,
            rattlers_before: b.rattlers,
            rattlers_after: a.rattlers,
            sigma_xx_before: b.stress[0],
            sigma_xx_after: a.stress[0],
            sigma_xy_before: b.stress[1],
            sigma_xy_after: a.stress[1],
            sigma_yy_before: b.stress[2],
            sigma_yy_after: a.stress[2],
            pressure_before: b.pressure,
            pressure_after: a.pressure,
            energy_before: b.energy,
            energy_after: a.energy,
        }
    }
}

/// Writes steps, events and post-change packings as they arrive; reports events on stderr.
struct Writer {
    steps: Option<ResumableTable>,
    events: Option<ResumableTable>,
    dir: Option<PathBuf>,
    source: String,
    quiet: bool,
    /// The pair potential of the run.
    potential: jamkit_core::Potential,
    /// Whether the box is free under shear (not fixed area).
    free_box: bool,
    /// The run's predictor (for `--predict`).
    predictor: Predictor,
    /// With `--predict`: the prediction for the next change, and those of the changes so far.
    pending: Option<Result<PredictionJson, String>>,
    predictions: Vec<Result<PredictionJson, String>>,
}

fn output(e: impl std::fmt::Display) -> SimError {
    SimError::Output(e.to_string())
}

impl ShearObserver for Writer {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        let Some(t) = self.steps.as_mut() else {
            return Ok(());
        };
        let (st, o) = (&s.state, &s.relaxation.outcome);
        let appended = !t.is_stored_next();
        t.write(&StepRow {
            search: s.search,
            phase: s.phase,
            gamma: st.gamma,
            dalpha: st.dalpha,
            sigma_xx: st.stress[0],
            sigma_xy: st.stress[1],
            sigma_yy: st.stress[2],
            pressure: st.pressure,
            tau: st.tau,
            area: st.area,
            delta: st.delta,
            energy: st.energy,
            contacts: st.contacts,
            z: st.z,
            rattlers: st.rattlers,
            made: s.made,
            broken: s.broken,
            termination: o.reason,
            iterations: o.iterations,
            cg_iterations: s.relaxation.cg_iterations,
            fire_fallback: s.relaxation.fire_fallback,
            residual: o.residuals.force,
            tolerance: o.tolerance,
        })
        .map_err(output)?;
        if appended {
            jamkit_io::stop::stored("step");
        }
        Ok(())
    }

    fn event(&mut self, e: &ChangeEvent, after: &jamkit_core::Packing) -> Result<(), SimError> {
        if !self.quiet {
            eprintln!(
                "change {}: {} +[{}] -[{}] at γ = {:.12e} (Δα = {:.12e})",
                e.index,
                e.change.kind.as_str(),
                pair_list(&e.change.made),
                pair_list(&e.change.broken),
                e.after.gamma,
                e.after.dalpha
            );
        }
        if let Some(pred) = self.pending.take() {
            if !self.quiet {
                match &pred {
                    Ok(p) => eprintln!(
                        "  linear response predicted: {} {}-{} at γ = {:.12e}",
                        p.kind, p.pair[0], p.pair[1], p.strain
                    ),
                    Err(m) => eprintln!("  linear response: no prediction ({m})"),
                }
            }
            self.predictions.push(pred);
            self.pending = Some(self.predictor.predict(after, e.after.gamma));
        }
        // the change's packing first, then its row: a row never names a missing file
        let stored = self.events.as_ref().is_some_and(|t| t.is_stored_next());
        if let Some(dir) = &self.dir {
            let path = dir.join(format!("change_{:03}.jamkit", e.index));
            if !(stored && path.exists()) {
                let mut extra = vec![
                    ("source".into(), self.source.clone()),
                    ("change".into(), e.index.to_string()),
                    ("kind".into(), e.change.kind.as_str().into()),
                    ("gamma".into(), format!("{:?}", e.after.gamma)),
                    ("dalpha".into(), format!("{:?}", e.after.dalpha)),
                ];
                if self.potential != jamkit_core::Potential::Harmonic {
                    extra.push(("potential".into(), self.potential.as_str().into()));
                }
                // where a resumed run continues from (`resume`)
                extra.push((resume::SCHEDULE_STRAIN.into(), format!("{:?}", e.x_after)));
                if self.free_box {
                    extra.push((
                        resume::ROBUST_RELAXATIONS.into(),
                        e.robust_relaxations.to_string(),
                    ));
                }
                let meta = Metadata {
                    created_by: Some(jamkit_study::created_by("shear")),
                    extra,
                    ..Default::default()
                };
                let file = JamkitPacking {
                    packing: after.clone(),
                    meta,
                };
                write_jamkit(path, &file).map_err(output)?;
            }
        }
        if let Some(t) = self.events.as_mut() {
            t.write(&EventRow::from(e)).map_err(output)?;
            if !stored {
                jamkit_io::stop::stored("change");
            }
        }
        Ok(())
    }
}

/// A CSV table of a resumable run: rows already in the file are compared with the
/// recomputed ones instead of being written again; the rest are appended.
struct ResumableTable {
    path: PathBuf,
    /// Data lines already in the file (header excluded).
    stored: Vec<String>,
    /// Rows produced so far by this run.
    next: usize,
    appender: CsvAppender,
}

impl ResumableTable {
    /// Open `path`, dropping an incomplete last line a killed run may have left.
    fn open(path: PathBuf) -> anyhow::Result<Self> {
        let mut stored = Vec::new();
        if path.exists() {
            let bytes =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
            if complete < bytes.len() {
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(&path)
                    .and_then(|f| f.set_len(complete as u64))
                    .with_context(|| format!("cannot truncate {}", path.display()))?;
            }
            let text = std::str::from_utf8(&bytes[..complete])
                .with_context(|| format!("{}: not UTF-8 text", path.display()))?;
            stored = text
                .lines()
                .skip(1)
                .map(|l| l.trim_end_matches('\r').to_owned())
                .collect();
        }
        let appender = CsvAppender::open(&path)?;
        Ok(Self {
            path,
            stored,
            next: 0,
            appender,
        })
    }

    /// Keep only the first `n` stored rows (file and memory); rows after them are written
    /// anew.
    fn keep(&mut self, n: usize) -> anyhow::Result<()> {
        if n >= self.stored.len() {
            self.next = self.stored.len().min(n);
            return Ok(());
        }
        let bytes = std::fs::read(&self.path)
            .with_context(|| format!("cannot read {}", self.path.display()))?;
        // the header line and n data lines
        let end = bytes
            .iter()
            .enumerate()
            .filter(|&(_, &b)| b == b'\n')
            .nth(n)
            .map_or(bytes.len(), |(k, _)| k + 1);
        std::fs::OpenOptions::new()
            .write(true)
            .open(&self.path)
            .and_then(|f| f.set_len(end as u64))
            .with_context(|| format!("cannot truncate {}", self.path.display()))?;
        self.stored.truncate(n);
        self.next = n;
        self.appender = CsvAppender::open(&self.path)?;
        Ok(())
    }

    /// Whether the next row is one already stored.
    fn is_stored_next(&self) -> bool {
        self.next < self.stored.len()
    }

    /// Check a stored row or append a new one.
    fn write<T: Serialize>(&mut self, row: &T) -> anyhow::Result<()> {
        if let Some(old) = self.stored.get(self.next) {
            let line = csv_line(row)?;
            if line != *old {
                bail!(
                    "{} row {} differs from its recomputation (`{old}` stored, `{line}` now): the directory holds another run; choose another --out",
                    self.path.display(),
                    self.next + 1
                );
            }
        } else {
            self.appender.write(row)?;
        }
        self.next += 1;
        Ok(())
    }

    /// Refuse a file holding more rows than the run produced.
    fn finish(&self) -> anyhow::Result<()> {
        if self.next < self.stored.len() {
            bail!(
                "{} holds {} rows but the run produced {}: the directory holds another run",
                self.path.display(),
                self.stored.len(),
                self.next
            );
        }
        Ok(())
    }
}

/// One CSV data line (no header, no line end).
fn csv_line<T: Serialize>(row: &T) -> anyhow::Result<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(row)?;
    let bytes = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("csv buffer: {e}"))?;
    Ok(String::from_utf8(bytes)?
        .trim_end_matches(['\r', '\n'])
        .to_owned())
}

/// What `DIR/shear-run.json` records: everything that determines the run's results.
#[derive(Serialize, serde::Deserialize, PartialEq, Debug)]
struct Manifest {
    jamkit: String,
    /// FNV-1a hash of the input packing's box, P0, coordinates and radii (their bits).
    fingerprint: String,
    n: usize,
    block: Option<usize>,
    changes: usize,
    to_strain: Option<f64>,
    steps: Option<usize>,
    units: StrainUnits,
    /// The search mode (absent in manifests written before it existed: `step`).
    #[serde(default)]
    search: SearchMode,
    first_strain: f64,
    first_factor: f64,
    later_factor: Option<f64>,
    bracket_tol: f64,
    max_strain: f64,
    force_tol: f64,
    /// The pair potential's name; absent for harmonic (manifests from before the key).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    potential: Option<String>,
    /// Absent in manifests written before boundary conditions existed: fixed area.
    #[serde(default = "fixed_area")]
    boundary: String,
}

fn fixed_area() -> String {
    jamkit_sim::Boundary::FixedArea.as_str().to_string()
}

/// The manifest file's contents: the input's name (not compared) and the manifest.
#[derive(Serialize, serde::Deserialize)]
struct ManifestFile {
    source: String,
    run: Manifest,
}

fn fingerprint(p: &jamkit_core::Packing) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f64| {
        for b in x.to_bits().to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for x in [p.cell.lxx(), p.cell.lyx(), p.cell.lyy(), p.p0] {
        eat(x);
    }
    for (s, r) in p.frac.iter().zip(&p.radii) {
        eat(s[0]);
        eat(s[1]);
        eat(*r);
    }
    format!("{h:016x}")
}

fn manifest(a: &Args, p: &jamkit_core::Packing, pot: jamkit_core::Potential) -> Manifest {
    Manifest {
        jamkit: env!("CARGO_PKG_VERSION").into(),
        fingerprint: fingerprint(p),
        n: p.n(),
        block: a.block,
        changes: a.changes,
        to_strain: a.to_strain,
        steps: a.steps,
        units: a.units,
        search: a.search,
        first_strain: a.first_strain,
        first_factor: a.first_factor,
        later_factor: a.later_factor,
        bracket_tol: a.bracket_tol,
        max_strain: a.max_strain,
        force_tol: a.force_tol,
        potential: (pot != jamkit_core::Potential::Harmonic).then(|| pot.as_str().to_owned()),
        boundary: a.boundary.as_str().to_string(),
    }
}

fn parse_params(a: &Args) -> anyhow::Result<ShearParams> {
    if a.max_strain < a.first_strain {
        bail!(
            "--max-strain {:e} is below --first-strain {:e}: the search would stop before its first step; give a --max-strain of at least the first strain",
            a.max_strain,
            a.first_strain
        );
    }
    let defaults = Schedule::default();
    let mut params = ShearParams {
        schedule: Schedule {
            units: a.units,
            first_strain: a.first_strain,
            first_factor: a.first_factor,
            later_factor: a.later_factor.unwrap_or(defaults.later_factor),
            bracket_tol: a.bracket_tol,
            max_strain: a.max_strain,
            ..defaults
        },
        search: a.search,
        changes: a.changes,
        boundary: a.boundary,
        ..Default::default()
    };
    params.relax.force_tol = a.force_tol;
    params.schedule.validate()?;
    params.relax.validate()?;
    Ok(params)
}

/// The opened output tables, and with a search stored up to a change, where it continues.
struct Outputs {
    steps: ResumableTable,
    events: Option<ResumableTable>,
    stored: Option<resume::StoredRun>,
}

/// Create (or resume) the output directory: check or write its manifest, remove stale
/// temporary files, open the tables. A stored search is cut back to its last complete change
/// (`resume`), which the run continues from; stored fixed steps are recomputed and checked.
/// `input` is the sheared packing and `scale` x/γ of the schedule.
fn open_outputs(
    dir: &Path,
    search: bool,
    source: &str,
    run: Manifest,
    quiet: bool,
    input: &jamkit_core::Packing,
    scale: f64,
) -> anyhow::Result<Outputs> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for stale in jamkit_io::remove_stale_temps(dir)? {
        if !quiet {
            eprintln!("removed {} (left by a killed run)", stale.display());
        }
    }
    let manifest_path = dir.join("shear-run.json");
    if manifest_path.exists() {
        let text = std::fs::read_to_string(&manifest_path)
            .with_context(|| format!("cannot read {}", manifest_path.display()))?;
        let stored: ManifestFile = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not a shear run's manifest; choose another --out directory",
                manifest_path.display()
            )
        })?;
        if stored.run != run {
            bail!(
                "{} records a shear run of {} with other parameters or input ({:?}; now {:?}); choose another --out directory (earlier results are never overwritten)",
                manifest_path.display(),
                stored.source,
                stored.run,
                run
            );
        }
    } else {
        for name in ["steps.csv", "events.csv"] {
            let path = dir.join(name);
            if path.exists() {
                bail!(
                    "{} exists but {} does not; choose another --out directory (earlier results are never overwritten)",
                    path.display(),
                    manifest_path.display()
                );
            }
        }
        let file = ManifestFile {
            source: source.to_owned(),
            run,
        };
        jamkit_io::write_atomic(
            &manifest_path,
            format!("{}\n", serde_json::to_string_pretty(&file)?).as_bytes(),
        )?;
    }
    let mut steps = ResumableTable::open(dir.join("steps.csv"))?;
    if !search {
        if !quiet && !steps.stored.is_empty() {
            eprintln!(
                "resuming {}: {} step row(s) stored; recomputing and checking them",
                dir.display(),
                steps.stored.len()
            );
        }
        return Ok(Outputs {
            steps,
            events: None,
            stored: None,
        });
    }
    let mut events = ResumableTable::open(dir.join("events.csv"))?;
    if steps.stored.is_empty() && events.stored.is_empty() {
        return Ok(Outputs {
            steps,
            events: Some(events),
            stored: None,
        });
    }
    let stored = resume::stored_run(dir, &steps.stored, &events.stored, input, scale)?;
    let (step_rows, changes) = stored
        .as_ref()
        .map_or((0, 0), |s| (s.step_rows, s.event_rows));
    steps.keep(step_rows)?;
    events.keep(changes)?;
    // a change file of the unfinished search (written just before its row)
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let index = name
            .as_deref()
            .and_then(|n| n.strip_prefix("change_")?.strip_suffix(".jamkit"))
            .and_then(|k| k.parse::<usize>().ok());
        if index.is_some_and(|k| k > changes) {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove {}", path.display()))?;
        }
    }
    if !quiet {
        eprintln!(
            "resuming {}: continuing after change {changes} ({step_rows} step row(s) kept)",
            dir.display()
        );
    }
    Ok(Outputs {
        steps,
        events: Some(events),
        stored,
    })
}

#[derive(Serialize)]
struct FitJson {
    g2: f64,
    lambda: f64,
    q: f64,
    points: usize,
}

#[derive(Serialize)]
struct SearchJson<'a> {
    file: String,
    n: usize,
    p0: f64,
    g0: f64,
    fit: Option<FitJson>,
    stop: StopReason,
    relaxations: usize,
    /// Free-box relaxations that took the robust (FIRE) path (0 at fixed area).
    robust_relaxations: usize,
    start: StateSummary,
    events: Vec<EventJson<'a>>,
}

#[derive(Serialize)]
struct StepsJson<'a> {
    file: String,
    n: usize,
    p0: f64,
    stop: StopReason,
    steps: &'a [StateSummary],
}

/// Run `jamkit shear`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let mut params = parse_params(&a)?;
    let loaded = load(&a.file, a.block)?;
    params.potential = loaded.potential(&a.file, a.potential)?;
    let p = loaded.packing;
    // the neighbour list needs a box wider than twice the interaction range
    crate::info::neighbours(&a.file, &p)?;
    if p.p0 <= 0.0 && params.boundary != jamkit_sim::Boundary::FixedArea {
        bail!(
            "{}: the packing's header says p0 = 0 (a packing made at fixed box), so `--boundary {}` has no target pressure: a free box is held at P0 (and the initial τ) and its stresses are measured relative to P0; shear it with `--boundary fixed-area`, or write the pressure its box should hold into the header (`p0 = …`)",
            a.file.display(),
            params.boundary
        );
    }
    let search = a.to_strain.is_none();
    let source = a.file.display().to_string();
    let one_plus_delta = 1.0 + p.cell.delta();
    let scale = match a.units {
        StrainUnits::DAlpha => one_plus_delta,
        StrainUnits::Gamma => 1.0,
    };
    let (steps, events, stored) = match &a.out {
        Some(dir) => {
            let o = open_outputs(
                dir,
                search,
                &source,
                manifest(&a, &p, params.potential),
                a.json,
                &p,
                scale,
            )?;
            (Some(o.steps), o.events, o.stored)
        }
        None => (None, None, None),
    };
    let predictor = Predictor {
        potential: params.potential,
        boundary: params.boundary,
        cell0: p.cell,
        one_plus_delta,
    };
    let mut writer = Writer {
        steps,
        events,
        dir: if search { a.out.clone() } else { None },
        source: source.clone(),
        quiet: a.json,
        potential: params.potential,
        free_box: params.boundary != jamkit_sim::Boundary::FixedArea,
        pending: (a.predict && search).then(|| predictor.predict(&p, 0.0)),
        predictor,
        predictions: Vec::new(),
    };
    if let (Some(x), Some(m)) = (a.to_strain, a.steps) {
        let run = shear_steps(&p, x, m, &params, &mut writer)
            .with_context(|| format!("{source}: shear failed"))?;
        writer.finish()?;
        if a.json {
            let out = StepsJson {
                file: source.clone(),
                n: p.n(),
                p0: p.p0,
                stop: run.stop,
                steps: &run.states,
            };
            println!("{}", serde_json::to_string(&out)?);
        } else {
            println!("# gamma dalpha sigma_xy pressure tau area delta energy contacts z rattlers");
            for s in &run.states {
                println!(
                    "{:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {} {:.6} {}",
                    s.gamma,
                    s.dalpha,
                    s.stress[1],
                    s.pressure,
                    s.tau,
                    s.area,
                    s.delta,
                    s.energy,
                    s.contacts,
                    s.z,
                    s.rattlers
                );
            }
            println!("stop: {}", run.stop.as_str());
        }
        return stop_status(
            &source,
            (run.stop, run.failed),
            run.states.len().saturating_sub(1),
            "step(s)",
        );
    }
    let run = match stored {
        None => find_changes(&p, &params, &mut writer),
        Some(stored) => {
            if let Some(first) = writer.pending.take() {
                // the predictions the killed run made, again: from the input packing, then
                // from the packing after each stored change
                writer.predictions.push(first);
                let events = &stored.resume.run.events;
                for (e, after) in events.iter().zip(&stored.afters) {
                    let pred = predictor.predict(after, e.after.gamma);
                    writer.predictions.push(pred);
                }
                writer.pending = writer.predictions.pop();
            }
            continue_changes(&p, stored.resume, &params, &mut writer)
        }
    }
    .with_context(|| format!("{source}: shear failed"))?;
    writer.finish()?;
    if a.json {
        let out = SearchJson {
            file: source.clone(),
            n: p.n(),
            p0: p.p0,
            g0: run.g0,
            fit: run.fit.map(|f| FitJson {
                g2: f.g2,
                lambda: f.lambda,
                q: f.q,
                points: f.points,
            }),
            stop: run.stop,
            relaxations: run.relaxations,
            robust_relaxations: run.robust_relaxations,
            start: run.start,
            events: run
                .events
                .iter()
                .enumerate()
                .map(|(k, e)| EventJson {
                    event: e,
                    predicted: writer.predictions.get(k).and_then(|p| p.clone().ok()),
                })
                .collect(),
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!("file: {source}");
        println!("G0 (per unit γ): {:.10e}", run.g0);
        if let Some(f) = run.fit {
            println!(
                "fit before the first change: G2 = {:.10e}, λ = {:.6e}, Q = {:.6e} ({} points)",
                f.g2, f.lambda, f.q, f.points
            );
        }
        for e in &run.events {
            println!(
                "change {}: {:<12} γ {:.12e} → {:.12e}  Δα {:.12e} → {:.12e}  made [{}] broken [{}]  N_c {} → {}  G after {}",
                e.index,
                e.change.kind.as_str(),
                e.before.gamma,
                e.after.gamma,
                e.before.dalpha,
                e.after.dalpha,
                pair_list(&e.change.made),
                pair_list(&e.change.broken),
                e.before.contacts,
                e.after.contacts,
                e.modulus_after.map_or("n/a".into(), |g| format!("{g:.6e}")),
            );
            match writer.predictions.get(e.index - 1) {
                Some(Ok(p)) => println!(
                    "  predicted (linear response from γ = {:.6e}): {:<5} {}-{} at γ {:.12e}  ({:+.3}%)",
                    p.from_gamma,
                    p.kind,
                    p.pair[0],
                    p.pair[1],
                    p.strain,
                    100.0 * (p.strain - e.after.gamma) / (e.after.gamma - p.from_gamma)
                ),
                Some(Err(m)) => println!("  predicted: none ({m})"),
                None => {}
            }
        }
        let robust = if params.boundary == jamkit_sim::Boundary::FixedArea {
            String::new()
        } else {
            format!(
                " ({} on the free box's robust path)",
                run.robust_relaxations
            )
        };
        println!(
            "stop: {} after {} relaxations{robust}",
            run.stop.as_str(),
            run.relaxations
        );
    }
    if run.events.is_empty() && run.stop == StopReason::LostRigidity {
        return Err(not_rigid(&source, &run.start, p.n(), params.boundary));
    }
    stop_status(
        &source,
        (run.stop, run.failed),
        run.events.len(),
        "change(s)",
    )
}

/// The error of a search whose packing is not rigid to begin with (exit code 2, as bad
/// input: there is no modulus to measure and no contact change to search), with the counts
/// that decide it.
fn not_rigid(
    source: &str,
    start: &StateSummary,
    n: usize,
    boundary: jamkit_sim::Boundary,
) -> anyhow::Error {
    let nonrattlers = n.saturating_sub(start.rattlers);
    let why = if nonrattlers == 0 {
        format!("all {n} particles are rattlers (no load-bearing network)")
    } else {
        format!(
            "N_c = {} contacts among N' = {nonrattlers} non-rattlers, fewer than the {} rigidity needs",
            start.contacts,
            boundary.min_rigid_contacts(nonrattlers)
        )
    };
    anyhow::anyhow!(
        "{source}: the packing is not rigid under {boundary} to begin with: {why}; it has no shear modulus (G0 NaN) and no contact change to search (`jamkit response` says the same); shear a jammed packing (e.g. one made by `jamkit create`)"
    )
}

/// The run's exit: an error (exit code 3) when a relaxation did not converge.
fn stop_status(
    source: &str,
    (stop, failed): (StopReason, Option<jamkit_sim::Termination>),
    done: usize,
    what: &str,
) -> anyhow::Result<()> {
    match stop {
        StopReason::NotConverged => Err(crate::NotConverged(format!(
            "{source}: the shear stopped after {done} {what}: a relaxation did not converge ({}); the results before it are reported",
            failed.map_or("not converged", |t| t.as_str())
        ))
        .into()),
        _ => Ok(()),
    }
}

impl Writer {
    /// Check that no stored row was left unmatched by the run.
    fn finish(&self) -> anyhow::Result<()> {
        for t in [&self.steps, &self.events].into_iter().flatten() {
            t.finish()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_relaxation_that_did_not_converge_is_exit_code_3() {
        let stop = (
            StopReason::NotConverged,
            Some(jamkit_sim::Termination::MaxIterations),
        );
        let e = stop_status("f.txt", stop, 2, "change(s)").unwrap_err();
        let nc = e
            .downcast_ref::<crate::NotConverged>()
            .expect("NotConverged");
        assert!(
            nc.0.contains("f.txt")
                && nc.0.contains("after 2 change(s)")
                && nc.0.contains("(max_iterations)"),
            "{}",
            nc.0
        );
        for ok in [
            StopReason::Completed,
            StopReason::MaxStrain,
            StopReason::LostRigidity,
        ] {
            assert!(stop_status("f.txt", (ok, None), 1, "change(s)").is_ok());
        }
    }

    #[test]
    fn the_fingerprint_sees_every_bit() {
        let cell = jamkit_core::Cell::new(10.0, 0.5, 10.0).unwrap();
        let p = jamkit_core::Packing::new(cell, vec![[0.1, 0.2], [0.4, 0.6]], vec![1.0, 1.4], 1e-3)
            .unwrap();
        let mut q = p.clone();
        q.frac[1][0] = f64::from_bits(q.frac[1][0].to_bits() + 1);
        assert_ne!(fingerprint(&p), fingerprint(&q));
        assert_eq!(fingerprint(&p), fingerprint(&p.clone()));
    }
}
