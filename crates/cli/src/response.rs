//! `jamkit response`: linear response of packings to box deformations.
//!
//! For every packing in every FILE (jamkit or reference format; a reference file may hold
//! several blocks) it computes the moduli, the stability verdict and the predicted first
//! contact changes under simple shear (see `jamkit_sim::response` for definitions).
//!
//! Output:
//! * default: one line of text per packing;
//! * `--csv`: the same per-packing table as CSV on stdout;
//! * `--json`: JSON Lines, one object per packing (also for a single file), with at least
//!   `g` (k, per unit geometric strain γ), `bulk_modulus`, `stable`, `first_break` and
//!   `first_make` as `{strain, strain_dalpha, pair}` (γ, the reference code's Δα = (1+δ)γ,
//!   0-based `[i, j]`) or `null`; `pure_shear_modulus_reference_convention` = μ + P₀/4 is what
//!   the reference analysis reports (it halves the pressure term of the box block);
//! * `--refine`: also follows the first predicted change along the relaxed shear path
//!   (`first_change_refined` in JSON, an extra line in text);
//! * `--pairs PATH`: the per-pair table (every contact and gap up to the cutoff: gap, u∥, u⊥,
//!   predicted strain) as CSV, with the file and block of each row.
//!
//! A packing that fails (bad file, no rigid network, …) is reported on stderr; the others are
//! still processed and the command exits with an error at the end.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};
use jamkit_core::{Packing, Potential, Real};
use jamkit_sim::response::{
    dense_modes, linear_response, refine_event, Event, RefinedEvent, Response, ResponseParams,
};
use serde::Serialize;

/// Arguments of `jamkit response`.
#[derive(clap::Args)]
pub struct Args {
    /// Packing files (jamkit or reference format).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print one JSON object per packing per line (JSON Lines).
    #[arg(long, conflicts_with = "csv")]
    json: bool,
    /// Print the per-packing table as CSV.
    #[arg(long)]
    csv: bool,
    /// Write the per-pair predictions (contacts and gaps) as CSV to this file.
    #[arg(long, value_name = "PATH")]
    pairs: Option<PathBuf>,
    /// Gaps up to this distance (R_s) are candidates for making contact.
    #[arg(long, default_value_t = 0.5, allow_hyphen_values = true, value_parser = crate::values::non_negative)]
    gap_cutoff: Real,
    /// Also compute dense eigenmodes (at most 4096 coordinates) and count zero modes.
    #[arg(long)]
    modes: bool,
    /// Also follow the first predicted change along the relaxed (nonlinear) shear path to
    /// the strain where the pair's gap vanishes (a few fixed-box Newton relaxations).
    #[arg(long)]
    refine: bool,
    /// Pair potential: `harmonic` or `hertzian` [default: the one each packing's header
    /// records; harmonic for reference files].
    #[arg(long, value_parser = crate::values::potential)]
    potential: Option<jamkit_core::Potential>,
}

/// A predicted event in both strain conventions.
#[derive(Serialize)]
struct EventOut {
    strain: Real,
    strain_dalpha: Real,
    pair: [u32; 2],
}

/// Dense-mode summary.
#[derive(Serialize)]
struct ModesOut {
    zero_modes: usize,
    extended_zero_modes: usize,
    lowest_nonzero: Vec<Real>,
}

/// One packing's results.
#[derive(Serialize)]
struct Summary {
    file: String,
    block: usize,
    n: usize,
    n_nonrattlers: usize,
    contacts: usize,
    p0: Real,
    pressure: Real,
    g: Real,
    g_per_dalpha: Real,
    g_stress: Real,
    bulk_modulus: Real,
    bulk_modulus_stress: Real,
    pure_shear_modulus: Real,
    pure_shear_modulus_stress: Real,
    pure_shear_modulus_reference_convention: Real,
    elastic_constants: [[Real; 3]; 3],
    elastic_eigenvalues: [Real; 3],
    stable: bool,
    first_break: Option<EventOut>,
    first_make: Option<EventOut>,
    first_change: Option<EventOut>,
    make_search_bound: Real,
    make_complete: bool,
    residual: Real,
    lambda_min: Real,
    modes: Option<ModesOut>,
    first_change_refined: Option<RefinedEvent>,
    seconds: f64,
}

fn summarise(
    file: &str,
    block: usize,
    p: &Packing,
    r: &Response,
    modes: Option<ModesOut>,
    refined: Option<RefinedEvent>,
) -> Summary {
    let one_plus_delta = 1.0 + p.cell.delta();
    let ev = |e: Option<Event>| {
        e.map(|e| EventOut {
            strain: e.strain,
            strain_dalpha: e.strain * one_plus_delta,
            pair: e.pair,
        })
    };
    Summary {
        file: file.to_string(),
        block,
        n: r.n,
        n_nonrattlers: r.n_nonrattlers(),
        contacts: r.network_contacts,
        p0: r.p0,
        pressure: r.pressure,
        g: r.g,
        g_per_dalpha: r.g / one_plus_delta,
        g_stress: r.g_stress,
        bulk_modulus: r.bulk,
        bulk_modulus_stress: r.bulk_stress,
        pure_shear_modulus: r.pure_shear,
        pure_shear_modulus_stress: r.pure_shear_stress,
        pure_shear_modulus_reference_convention: r.pure_shear + 0.25 * r.p0,
        elastic_constants: r.elastic,
        elastic_eigenvalues: r.elastic_eigenvalues,
        stable: r.stable,
        first_break: ev(r.first_break),
        first_make: ev(r.first_make),
        first_change: ev(r.first_change()),
        make_search_bound: r.make_search_bound,
        make_complete: r.make_complete(),
        residual: r.residual,
        lambda_min: r.lambda_min,
        modes,
        first_change_refined: refined,
        seconds: r.timings.total(),
    }
}

/// The packings of one file with their block numbers.
/// The packings of `path` and their pair potential (`chosen`, else the one a jamkit
/// header records; harmonic for reference files).
fn read_packings(
    path: &PathBuf,
    chosen: Option<Potential>,
) -> anyhow::Result<(Vec<Packing>, Potential)> {
    let file = jamkit_io::read_packing_file(path)?;
    let (packings, recorded): (Vec<Packing>, Potential) = match file {
        jamkit_io::PackingFile::Jamkit(j) => {
            let pot = jamkit_io::potential_of(&j.meta)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            (vec![j.packing], pot)
        }
        jamkit_io::PackingFile::Reference(blocks) => (
            blocks.into_iter().map(|b| b.packing).collect(),
            Potential::Harmonic,
        ),
    };
    // the checks every command applies before evaluating a packing (box size, coincident
    // particles)
    for p in &packings {
        crate::info::neighbours(path, p)?;
    }
    Ok((packings, chosen.unwrap_or(recorded)))
}

fn fmt_event(e: &Option<EventOut>) -> String {
    match e {
        Some(e) => format!("{:.6e} {}-{}", e.strain, e.pair[0], e.pair[1]),
        None => "none".into(),
    }
}

const CSV_HEADER: &str = "file,block,n,n_nonrattlers,contacts,p0,pressure,g,g_per_dalpha,g_stress,bulk_modulus,\
pure_shear_modulus,stable,first_break_strain,first_break_i,first_break_j,first_make_strain,first_make_i,first_make_j,\
make_complete,residual";

fn csv_line(s: &Summary) -> String {
    let ev = |e: &Option<EventOut>| match e {
        Some(e) => format!("{:?},{},{}", e.strain, e.pair[0], e.pair[1]),
        None => ",,".into(),
    };
    format!(
        "{},{},{},{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{},{},{:?}",
        s.file.replace(',', "_"),
        s.block,
        s.n,
        s.n_nonrattlers,
        s.contacts,
        s.p0,
        s.pressure,
        s.g,
        s.g_per_dalpha,
        s.g_stress,
        s.bulk_modulus,
        s.pure_shear_modulus,
        s.stable,
        ev(&s.first_break),
        ev(&s.first_make),
        s.make_complete,
        s.residual
    )
}

/// Run `jamkit response`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.gap_cutoff.is_finite() && args.gap_cutoff >= 0.0) {
        bail!(
            "--gap-cutoff must be a finite non-negative distance, got {}",
            args.gap_cutoff
        );
    }
    let params = ResponseParams {
        gap_cutoff: args.gap_cutoff,
        ..Default::default()
    };
    let mut pairs_out = match &args.pairs {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "file,block,i,j,contact,rattler,gap,u_par,u_perp,strain")?;
            Some(w)
        }
        None => None,
    };
    let mut out = crate::Stdout;
    if args.csv {
        writeln!(out, "{CSV_HEADER}")?;
    } else if !args.json {
        writeln!(
            out,
            "{:<28} {:>5} {:>5} {:>6} {:>12} {:>12} {:>12} {:>6}  {:<22} {:<22}",
            "file[block]",
            "N",
            "N'",
            "Nc",
            "G",
            "K",
            "mu",
            "stable",
            "first break (γ, pair)",
            "first make (γ, pair)"
        )?;
    }
    let (mut done, mut failed) = (0usize, 0usize);
    for path in &args.files {
        let name = path.display().to_string();
        let (packings, pot) = match read_packings(path, args.potential) {
            Ok(v) => v,
            Err(e) => {
                // most messages name the file already
                let msg = format!("{e:#}");
                if msg.starts_with(&name) {
                    eprintln!("error: {msg}");
                } else {
                    eprintln!("error: {name}: {msg}");
                }
                failed += 1;
                continue;
            }
        };
        for (block, p) in packings.iter().enumerate() {
            let r = match linear_response(p, &pot, &params) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {name}[{block}]: {e}");
                    failed += 1;
                    continue;
                }
            };
            let modes = if args.modes {
                match dense_modes(p, &pot, 4096) {
                    Ok(m) => Some(ModesOut {
                        zero_modes: m.zero_modes,
                        extended_zero_modes: m.extended_zero_modes,
                        lowest_nonzero: m
                            .values
                            .iter()
                            .skip(m.zero_modes)
                            .take(4)
                            .cloned()
                            .collect(),
                    }),
                    Err(e) => {
                        eprintln!("warning: {name}[{block}]: no dense modes: {e}");
                        None
                    }
                }
            } else {
                None
            };
            let refined = match (args.refine, r.first_change()) {
                (true, Some(ev)) => match refine_event(p, &pot, &params, &r, ev, 40) {
                    Ok(x) => Some(x),
                    Err(e) => {
                        eprintln!("warning: {name}[{block}]: refinement failed: {e}");
                        None
                    }
                },
                _ => None,
            };
            let s = summarise(&name, block, p, &r, modes, refined);
            if let Some(w) = pairs_out.as_mut() {
                for q in &r.pairs {
                    writeln!(
                        w,
                        "{},{block},{},{},{},{},{:?},{:?},{:?},{}",
                        name.replace(',', "_"),
                        q.i,
                        q.j,
                        q.contact,
                        q.rattler,
                        q.gap,
                        q.u_par,
                        q.u_perp,
                        q.strain.map_or(String::new(), |g| format!("{g:?}"))
                    )?;
                }
            }
            if args.json {
                writeln!(out, "{}", serde_json::to_string(&s)?)?;
            } else if args.csv {
                writeln!(out, "{}", csv_line(&s))?;
            } else {
                let short = path
                    .file_name()
                    .map_or(name.clone(), |f| f.to_string_lossy().into_owned());
                writeln!(
                    out,
                    "{:<28} {:>5} {:>5} {:>6} {:>12.6e} {:>12.6e} {:>12.6e} {:>6}  {:<22} {:<22}",
                    format!("{short}[{block}]"),
                    s.n,
                    s.n_nonrattlers,
                    s.contacts,
                    s.g,
                    s.bulk_modulus,
                    s.pure_shear_modulus,
                    s.stable,
                    fmt_event(&s.first_break),
                    fmt_event(&s.first_make)
                )?;
                if let Some(x) = &s.first_change_refined {
                    writeln!(
                        out,
                        "  refined: pair {}-{} at γ = {:.9e} on the relaxed path ({} relaxations, first: {})",
                        x.pair[0], x.pair[1], x.strain, x.iterations, x.first
                    )?;
                }
                if let Some(m) = &s.modes {
                    writeln!(
                        out,
                        "  modes: {} zero modes of the particle Hessian, {} of the extended one; lowest non-zero {:?}",
                        m.zero_modes, m.extended_zero_modes, m.lowest_nonzero
                    )?;
                }
            }
            done += 1;
        }
    }
    if let Some(mut w) = pairs_out {
        w.flush()?;
    }
    if failed > 0 {
        bail!("{failed} file(s) or packing(s) failed ({done} done)");
    }
    Ok(())
}
