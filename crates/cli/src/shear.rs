//! `jamkit shear FILE`: quasistatic simple shear at fixed area and aspect ratio (see
//! `jamkit_sim::shear` for the protocol, strain conventions and units).
//!
//! Two modes:
//! * contact-change search (default): `--changes K` successive changes with the reference
//!   code's schedule (Δα = 1e-9·10^ζ, then log bisection to a bracket ratio 1 + 1e-6, later
//!   searches stepping by 10^(1/16)); prints each change, G0 and the fit σ = G2·γ + λ·γ²;
//! * fixed-strain stepping: `--to-strain X --steps M` relaxes at X·m/M, m = 1 … M.
//!
//! With `--out DIR` results are written as they are produced: `DIR/steps.csv` (every relaxed
//! step), `DIR/events.csv` (every change) and `DIR/change_KKK.jamkit` (the relaxed packing
//! just after change K, in jamkit's own format). Rows are flushed one by one, so a killed run
//! keeps what it had; existing files are never overwritten. `--json` prints one JSON object
//! at the end (keys `events`, `g0`, …). Strains: γ (geometric) and Δα = (1 + δ)·γ (the
//! reference code's); stresses and moduli in units k, energies k·R_s².

use crate::info::load;
use anyhow::{bail, Context};
use jamkit_io::{write_jamkit, CsvAppender, JamkitPacking, Metadata};
use jamkit_sim::response::{linear_response, ResponseParams};
use jamkit_sim::shear::{
    find_changes, shear_steps, ChangeEvent, Schedule, ShearObserver, ShearParams, StateSummary,
    StepRecord, StrainUnits,
};
use jamkit_sim::SimError;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `jamkit shear`.
#[derive(clap::Args)]
pub struct Args {
    /// Packing file, in the jamkit format or the reference code's format.
    pub file: PathBuf,
    /// Block of a multi-block reference file (0-based).
    #[arg(long)]
    pub block: Option<usize>,
    /// Number of successive contact changes to find.
    #[arg(long, default_value_t = 3)]
    pub changes: usize,
    /// Fixed-strain stepping up to this strain (in --units) instead of the search.
    #[arg(long, requires = "steps")]
    pub to_strain: Option<f64>,
    /// Number of fixed strain steps (with --to-strain).
    #[arg(long, requires = "to_strain")]
    pub steps: Option<usize>,
    /// Strain variable of the schedule and of --to-strain: dalpha (the reference code's
    /// Δα, default) or gamma.
    #[arg(long, default_value = "dalpha")]
    pub units: String,
    /// First strain of the first search.
    #[arg(long, default_value = "1e-8")]
    pub first_strain: f64,
    /// Step factor of the first search.
    #[arg(long, default_value_t = 10.0)]
    pub first_factor: f64,
    /// Step factor of later searches [default: 10^(1/16)].
    #[arg(long)]
    pub later_factor: Option<f64>,
    /// Bisection stops when x_hi/x_lo ≤ 1 + this.
    #[arg(long, default_value = "1e-6")]
    pub bracket_tol: f64,
    /// Largest strain tried.
    #[arg(long, default_value_t = 1.0)]
    pub max_strain: f64,
    /// Force tolerance: largest non-rattler net force / mean contact force.
    #[arg(long, default_value = "1e-12")]
    pub force_tol: f64,
    /// Directory for steps.csv, events.csv and the post-change packings.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object with the results.
    #[arg(long)]
    pub json: bool,
    /// Next to each change, the linear-response prediction made at the start of its search
    /// (the unstrained packing, then the packing just after the previous change).
    #[arg(long)]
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

/// The earlier of the predicted first break and first make of the packing `p` (sheared by
/// `from_gamma` from the original box, whose 1 + δ is `one_plus_delta`); an error message if
/// the state has no linear response (e.g. it is not rigid).
fn predict(
    p: &jamkit_core::Packing,
    from_gamma: f64,
    one_plus_delta: f64,
) -> Result<PredictionJson, String> {
    let r = linear_response(
        p,
        &jamkit_core::Harmonic::default(),
        &ResponseParams::default(),
    )
    .map_err(|e| e.to_string())?;
    let candidates = [("break", r.first_break), ("make", r.first_make)];
    let (kind, ev) = candidates
        .into_iter()
        .filter_map(|(k, e)| e.map(|e| (k, e)))
        .min_by(|a, b| a.1.strain.total_cmp(&b.1.strain))
        .ok_or_else(|| "no pair predicted to change".to_string())?;
    let strain = from_gamma + ev.strain;
    Ok(PredictionJson {
        kind,
        pair: ev.pair,
        strain,
        strain_dalpha: strain * one_plus_delta,
        from_gamma,
    })
}

/// One row of steps.csv.
#[derive(Serialize)]
struct StepRow {
    search: usize,
    phase: &'static str,
    gamma: f64,
    dalpha: f64,
    sigma_xx: f64,
    sigma_xy: f64,
    sigma_yy: f64,
    pressure: f64,
    energy: f64,
    contacts: usize,
    z: f64,
    rattlers: usize,
    made: usize,
    broken: usize,
    termination: &'static str,
    iterations: usize,
    cg_iterations: usize,
    fire_fallback: bool,
    residual: f64,
    tolerance: f64,
}

/// One side of a change, for JSON.
#[derive(Serialize, Clone, Copy)]
struct Side {
    gamma: f64,
    dalpha: f64,
    contacts: usize,
    z: f64,
    rattlers: usize,
    sigma_xx: f64,
    sigma_xy: f64,
    sigma_yy: f64,
    pressure: f64,
    energy: f64,
}

impl From<&StateSummary> for Side {
    fn from(s: &StateSummary) -> Self {
        Self {
            gamma: s.gamma,
            dalpha: s.dalpha,
            contacts: s.contacts,
            z: s.z,
            rattlers: s.rattlers,
            sigma_xx: s.stress[0],
            sigma_xy: s.stress[1],
            sigma_yy: s.stress[2],
            pressure: s.pressure,
            energy: s.energy,
        }
    }
}

/// One change, for JSON.
#[derive(Serialize)]
struct EventJson {
    index: usize,
    kind: &'static str,
    strain_before: f64,
    strain_after: f64,
    dalpha_before: f64,
    dalpha_after: f64,
    made: Vec<[u32; 2]>,
    broken: Vec<[u32; 2]>,
    joined: Vec<u32>,
    became_rattlers: Vec<u32>,
    modulus_after: Option<f64>,
    rigid: bool,
    before: Side,
    after: Side,
    /// With `--predict`: the linear-response prediction of this change (null if none).
    #[serde(skip_serializing_if = "Option::is_none")]
    predicted: Option<PredictionJson>,
}

impl From<&ChangeEvent> for EventJson {
    fn from(e: &ChangeEvent) -> Self {
        let pairs = |v: &[(u32, u32)]| v.iter().map(|&(i, j)| [i, j]).collect();
        Self {
            index: e.index,
            kind: e.change.kind.as_str(),
            strain_before: e.before.gamma,
            strain_after: e.after.gamma,
            dalpha_before: e.before.dalpha,
            dalpha_after: e.after.dalpha,
            made: pairs(&e.change.made),
            broken: pairs(&e.change.broken),
            joined: e.change.joined.clone(),
            became_rattlers: e.change.became_rattlers.clone(),
            modulus_after: e.modulus_after,
            rigid: e.rigid,
            before: (&e.before).into(),
            after: (&e.after).into(),
            predicted: None,
        }
    }
}

/// One row of events.csv: the event with both sides flattened.
#[derive(Serialize)]
struct EventRow {
    index: usize,
    kind: &'static str,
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
            kind: e.change.kind.as_str(),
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
    steps: Option<CsvAppender>,
    events: Option<CsvAppender>,
    dir: Option<PathBuf>,
    source: String,
    quiet: bool,
    /// 1 + δ of the unstrained box (Δα = (1 + δ)·γ).
    one_plus_delta: f64,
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
        t.write(&StepRow {
            search: s.search,
            phase: s.phase.as_str(),
            gamma: st.gamma,
            dalpha: st.dalpha,
            sigma_xx: st.stress[0],
            sigma_xy: st.stress[1],
            sigma_yy: st.stress[2],
            pressure: st.pressure,
            energy: st.energy,
            contacts: st.contacts,
            z: st.z,
            rattlers: st.rattlers,
            made: s.made,
            broken: s.broken,
            termination: o.reason.as_str(),
            iterations: o.iterations,
            cg_iterations: s.relaxation.cg_iterations,
            fire_fallback: s.relaxation.fire_fallback,
            residual: o.residuals.force,
            tolerance: o.tolerance,
        })
        .map_err(output)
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
            self.pending = Some(predict(after, e.after.gamma, self.one_plus_delta));
        }
        if let Some(t) = self.events.as_mut() {
            t.write(&EventRow::from(e)).map_err(output)?;
        }
        if let Some(dir) = &self.dir {
            let meta = Metadata {
                created_by: Some(format!("jamkit {} shear", env!("CARGO_PKG_VERSION"))),
                extra: vec![
                    ("source".into(), self.source.clone()),
                    ("change".into(), e.index.to_string()),
                    ("kind".into(), e.change.kind.as_str().into()),
                    ("gamma".into(), format!("{:?}", e.after.gamma)),
                    ("dalpha".into(), format!("{:?}", e.after.dalpha)),
                ],
                ..Default::default()
            };
            let file = JamkitPacking {
                packing: after.clone(),
                meta,
            };
            write_jamkit(dir.join(format!("change_{:03}.jamkit", e.index)), &file)
                .map_err(output)?;
        }
        Ok(())
    }
}

fn parse_params(a: &Args) -> anyhow::Result<ShearParams> {
    let units = match a.units.as_str() {
        "dalpha" => StrainUnits::DAlpha,
        "gamma" => StrainUnits::Gamma,
        u => bail!("--units must be dalpha or gamma (got {u:?})"),
    };
    let defaults = Schedule::default();
    let mut params = ShearParams {
        schedule: Schedule {
            units,
            first_strain: a.first_strain,
            first_factor: a.first_factor,
            later_factor: a.later_factor.unwrap_or(defaults.later_factor),
            bracket_tol: a.bracket_tol,
            max_strain: a.max_strain,
            ..defaults
        },
        changes: a.changes,
        ..Default::default()
    };
    params.relax.force_tol = a.force_tol;
    params.schedule.validate()?;
    params.relax.validate()?;
    Ok(params)
}

/// Create the output directory and open the tables, refusing to overwrite earlier results.
fn open_outputs(dir: &Path, search: bool) -> anyhow::Result<(CsvAppender, Option<CsvAppender>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut names = vec!["steps.csv"];
    if search {
        names.push("events.csv");
    }
    for name in &names {
        let path = dir.join(name);
        if path.exists() {
            bail!(
                "{} exists; choose another --out directory (earlier results are never overwritten)",
                path.display()
            );
        }
    }
    let steps = CsvAppender::open(dir.join("steps.csv"))?;
    let events = if search {
        Some(CsvAppender::open(dir.join("events.csv"))?)
    } else {
        None
    };
    Ok((steps, events))
}

#[derive(Serialize)]
struct FitJson {
    g2: f64,
    lambda: f64,
    q: f64,
    points: usize,
}

#[derive(Serialize)]
struct SearchJson {
    file: String,
    n: usize,
    p0: f64,
    g0: f64,
    fit: Option<FitJson>,
    stop: &'static str,
    relaxations: usize,
    start: Side,
    events: Vec<EventJson>,
}

#[derive(Serialize)]
struct StepsJson {
    file: String,
    n: usize,
    p0: f64,
    stop: &'static str,
    steps: Vec<Side>,
}

/// Run `jamkit shear`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let params = parse_params(&a)?;
    let loaded = load(&a.file, a.block)?;
    let p = loaded.packing;
    // the neighbour list needs a box wider than twice the interaction range
    crate::info::neighbours(&a.file, &p)?;
    let search = a.to_strain.is_none();
    let (steps, events) = match &a.out {
        Some(dir) => {
            let (s, e) = open_outputs(dir, search)?;
            (Some(s), e)
        }
        None => (None, None),
    };
    let source = a.file.display().to_string();
    let one_plus_delta = 1.0 + p.cell.delta();
    let mut writer = Writer {
        steps,
        events,
        dir: if search { a.out.clone() } else { None },
        source: source.clone(),
        quiet: a.json,
        one_plus_delta,
        pending: (a.predict && search).then(|| predict(&p, 0.0, one_plus_delta)),
        predictions: Vec::new(),
    };
    if let (Some(x), Some(m)) = (a.to_strain, a.steps) {
        let run = shear_steps(&p, x, m, &params, &mut writer)
            .with_context(|| format!("{source}: shear failed"))?;
        if a.json {
            let out = StepsJson {
                file: source,
                n: p.n(),
                p0: p.p0,
                stop: run.stop.as_str(),
                steps: run.states.iter().map(Side::from).collect(),
            };
            println!("{}", serde_json::to_string(&out)?);
        } else {
            println!("# gamma dalpha sigma_xy pressure energy contacts z rattlers");
            for s in &run.states {
                println!(
                    "{:.12e} {:.12e} {:.12e} {:.12e} {:.12e} {} {:.6} {}",
                    s.gamma,
                    s.dalpha,
                    s.stress[1],
                    s.pressure,
                    s.energy,
                    s.contacts,
                    s.z,
                    s.rattlers
                );
            }
            println!("stop: {}", run.stop.as_str());
        }
        return Ok(());
    }
    let run = find_changes(&p, &params, &mut writer)
        .with_context(|| format!("{source}: shear failed"))?;
    if a.json {
        let out = SearchJson {
            file: source,
            n: p.n(),
            p0: p.p0,
            g0: run.g0,
            fit: run.fit.map(|f| FitJson {
                g2: f.g2,
                lambda: f.lambda,
                q: f.q,
                points: f.points,
            }),
            stop: run.stop.as_str(),
            relaxations: run.relaxations,
            start: (&run.start).into(),
            events: run
                .events
                .iter()
                .enumerate()
                .map(|(k, e)| {
                    let mut j = EventJson::from(e);
                    j.predicted = writer.predictions.get(k).and_then(|p| p.clone().ok());
                    j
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
        println!(
            "stop: {} after {} relaxations",
            run.stop.as_str(),
            run.relaxations
        );
    }
    Ok(())
}
