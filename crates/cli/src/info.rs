//! `jamkit info FILE [--json] [--block K]`: read a packing (jamkit or reference format,
//! detected from the content) and print its properties.
//!
//! Everything is recomputed from positions, radii and box with the harmonic potential
//! (k = 1): energy U and enthalpy H = U + P0·A (k·R_s²), stress σ (tension-positive, k),
//! pressure P = −(σxx+σyy)/2 and τ = (σxx−σyy)/2 (k), box (R_s) and the reference code's
//! L, α, δ, contacts and rattlers (Z and contacts count non-rattlers only), and the largest
//! net force on a non-rattler (k·R_s). `--json` prints exactly one JSON object.

use anyhow::{bail, Context};
use jamkit_core::{contacts, evaluate, rattler_analysis, NeighborList, Observables, Packing};
use jamkit_io::{read_packing_file, Format, Metadata, PackingFile};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Arguments of `jamkit info`.
#[derive(clap::Args)]
pub struct Args {
    /// Packing file, in the jamkit format or the reference code's format.
    pub file: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Block to show of a reference file holding several (0-based; shear runs store one per
    /// strain step). Required for such files.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::values::block)]
    pub block: Option<usize>,
}

/// One packing taken from a file, with what the file says about it.
pub(crate) struct Loaded {
    pub packing: Packing,
    pub format: Format,
    /// The block index for reference files.
    pub block: Option<usize>,
    /// The reference header's measured pressure `P` (k).
    pub header_pressure: Option<f64>,
    /// Provenance of a jamkit file.
    pub meta: Option<Metadata>,
}

impl Loaded {
    /// The pair potential: `chosen` if given, else the one the file's header records
    /// (harmonic, the model's, for reference files and jamkit files without the key).
    pub fn potential(
        &self,
        file: &Path,
        chosen: Option<jamkit_core::Potential>,
    ) -> anyhow::Result<jamkit_core::Potential> {
        if let Some(p) = chosen {
            return Ok(p);
        }
        match &self.meta {
            Some(m) => {
                jamkit_io::potential_of(m).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))
            }
            None => Ok(jamkit_core::Potential::Harmonic),
        }
    }
}

/// Read `path` and select one packing (`block` for multi-block reference files); coordinates
/// more than a box length outside the box are brought back into it
/// ([`jamkit_io::wrap_far`]: the same periodic image, every other coordinate bit for bit).
pub(crate) fn load(path: &Path, block: Option<usize>) -> anyhow::Result<Loaded> {
    let mut loaded = select(path, block)?;
    jamkit_io::wrap_far(&mut loaded.packing.frac);
    Ok(loaded)
}

/// The packing `block` of `path`, as read.
fn select(path: &Path, block: Option<usize>) -> anyhow::Result<Loaded> {
    match read_packing_file(path)? {
        PackingFile::Jamkit(j) => {
            if block.is_some_and(|b| b > 0) {
                bail!(
                    "{}: a jamkit file holds a single packing (block 0)",
                    path.display()
                );
            }
            Ok(Loaded {
                packing: j.packing,
                format: Format::Jamkit,
                block: None,
                header_pressure: None,
                meta: Some(j.meta),
            })
        }
        PackingFile::Reference(mut blocks) => {
            let count = blocks.len();
            let k = match block {
                Some(k) if k < count => k,
                Some(k) => bail!(
                    "{}: block {k} requested but the file holds {count} (0-based)",
                    path.display()
                ),
                None if count == 1 => 0,
                None => bail!(
                    "{}: the file holds {count} packings; choose one with --block 0..{}",
                    path.display(),
                    count - 1
                ),
            };
            let b = blocks.swap_remove(k);
            Ok(Loaded {
                packing: b.packing,
                format: Format::Reference,
                block: Some(k),
                header_pressure: Some(b.pressure),
                meta: None,
            })
        }
    }
}

/// The properties printed by `jamkit info` (units in the module docs).
#[derive(Serialize)]
pub(crate) struct Summary {
    pub file: String,
    pub format: &'static str,
    pub block: Option<usize>,
    pub n: usize,
    pub p0: f64,
    pub pressure: f64,
    pub header_pressure: Option<f64>,
    pub phi: f64,
    pub z: f64,
    pub contacts: usize,
    pub contacts_all: usize,
    pub rattlers: usize,
    pub excess_contacts: i64,
    pub sigma_xx: f64,
    pub sigma_yy: f64,
    pub sigma_xy: f64,
    pub tau: f64,
    pub energy: f64,
    pub enthalpy: f64,
    pub lxx: f64,
    pub lyx: f64,
    pub lyy: f64,
    pub l: f64,
    pub alpha: f64,
    pub delta: f64,
    pub max_force_nonrattler: f64,
    pub mean_contact_force: f64,
    pub seed: Option<u64>,
    pub index: Option<u64>,
    pub created_by: Option<String>,
}

/// Packing fractions below this are refused before the neighbour search: the core's cell
/// list allocates about A/(2.8 R_s + skin)² cells, which for an absurd box (say 1e6 R_s on
/// a side) exhausts memory. Jammed packings have φ ≈ 0.84.
const MIN_PHI: f64 = 1e-3;

/// A neighbour list for `p` (skin 0.3 R_s), with a readable error for unusable boxes.
pub(crate) fn neighbours(file: &Path, p: &Packing) -> anyhow::Result<NeighborList> {
    let c = p.cell;
    if c.lyx().abs() > MAX_TILT * c.lyy() {
        bail!(
            "{}: box tilt Lyx = {:e} is beyond {MAX_TILT}·Lyy (Lyy = {:e}); not a box this tool evaluates or shears",
            file.display(),
            c.lyx(),
            c.lyy()
        );
    }
    if let Some(i) = p
        .frac
        .iter()
        .position(|s| s[0].abs() > MAX_FRAC || s[1].abs() > MAX_FRAC)
    {
        bail!(
            "{}: particle {i} (0-based) lies {:e} box lengths away; positions beyond {MAX_FRAC:e} boxes lose their precision (wrap them into the box)",
            file.display(),
            p.frac[i][0].abs().max(p.frac[i][1].abs())
        );
    }
    let phi = p.phi();
    if phi < MIN_PHI {
        bail!("{}: packing fraction φ = {phi:e} is below {MIN_PHI}; not a packing this tool evaluates", file.display());
    }
    let mut nl = NeighborList::new(0.3);
    nl.build(p)
        .with_context(|| format!("{}: cannot evaluate the packing", file.display()))?;
    // two disks at one position have no contact normal: forces, stress and pressure would
    // be NaN
    for pair in nl.pairs() {
        let (si, sj) = (p.frac[pair.i as usize], p.frac[pair.j as usize]);
        let n = pair.shift();
        let r = p.cell.to_cart([si[0] - sj[0] + n[0], si[1] - sj[1] + n[1]]);
        let dist = r[0].hypot(r[1]);
        if dist.is_nan() || dist <= MIN_DISTANCE {
            bail!(
                "{}: particles {} and {} (0-based) lie at the same position (distance {dist:e} R_s); remove one",
                file.display(),
                pair.i,
                pair.j
            );
        }
    }
    Ok(nl)
}

/// The largest tilt |Lyx/Lyy| evaluated (a box sheared by a strain of 100; the tools shear
/// to strains of order 1).
const MAX_TILT: f64 = 100.0;

/// The largest |fractional coordinate| evaluated: image shifts are stored compactly (exact to
/// about 1e7 boxes), and far-away coordinates lose the precision of positions in the box.
const MAX_FRAC: f64 = 1e6;

/// Centres closer than this (R_s) count as one position: a contact normal computed from such
/// a separation carries no precision. Overlaps in jammed packings are at most a few 0.1 R_s.
const MIN_DISTANCE: f64 = 1e-9;

/// Recompute the properties of a loaded packing.
pub(crate) fn summarise(file: &Path, l: &Loaded) -> anyhow::Result<Summary> {
    let p = &l.packing;
    let nl = neighbours(file, p)?;
    let e = evaluate(p, &nl, &l.potential(file, None)?);
    let obs = Observables::from_evaluation(p, &e);
    let ra = rattler_analysis(p.n(), &contacts(p, &nl));
    let max_force_nonrattler = ra.max_forces(&e.forces).0;
    let c = p.cell;
    Ok(Summary {
        file: file.display().to_string(),
        format: match l.format {
            Format::Jamkit => "jamkit",
            Format::Reference => "reference",
        },
        block: l.block,
        n: p.n(),
        p0: p.p0,
        pressure: obs.pressure,
        header_pressure: l.header_pressure,
        phi: obs.phi,
        z: ra.z(),
        contacts: ra.contacts,
        contacts_all: e.contacts,
        rattlers: ra.n_rattlers,
        excess_contacts: ra.excess_contacts(),
        sigma_xx: obs.stress[0],
        sigma_yy: obs.stress[2],
        sigma_xy: obs.stress[1],
        tau: obs.tau,
        energy: obs.energy,
        enthalpy: obs.enthalpy,
        lxx: c.lxx(),
        lyx: c.lyx(),
        lyy: c.lyy(),
        l: c.l(),
        alpha: c.alpha(),
        delta: c.delta(),
        max_force_nonrattler,
        mean_contact_force: obs.mean_contact_force,
        seed: l.meta.as_ref().and_then(|m| m.seed),
        index: l.meta.as_ref().and_then(|m| m.index),
        created_by: l.meta.as_ref().and_then(|m| m.created_by.clone()),
    })
}

/// A float for people: plain below 1e6 and above 1e-3, scientific otherwise; shortest
/// round-trip digits either way.
fn g(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The human-readable table of `jamkit info`.
fn table(s: &Summary) -> String {
    let block = s.block.map(|b| format!(", block {b}")).unwrap_or_default();
    let mut out = format!("{} ({} format{block})\n", s.file, s.format);
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    let rows: Vec<(&str, String)> = vec![
        ("N", s.n.to_string()),
        ("P (measured) [k]", g(s.pressure)),
        ("P0 (target) [k]", g(s.p0)),
        ("P (file header) [k]", opt(s.header_pressure.map(g))),
        ("phi", g(s.phi)),
        ("Z (non-rattlers)", g(s.z)),
        ("contacts N_c (non-rattlers)", s.contacts.to_string()),
        ("contacts (all)", s.contacts_all.to_string()),
        ("rattlers", s.rattlers.to_string()),
        ("excess contacts N_c-(2N'+1)", s.excess_contacts.to_string()),
        ("sigma_xx [k]", g(s.sigma_xx)),
        ("sigma_yy [k]", g(s.sigma_yy)),
        ("sigma_xy [k]", g(s.sigma_xy)),
        ("tau [k]", g(s.tau)),
        ("energy U [k R^2]", g(s.energy)),
        ("enthalpy H = U+P0 A [k R^2]", g(s.enthalpy)),
        (
            "Lxx, Lyx, Lyy [R]",
            format!("{}, {}, {}", g(s.lxx), g(s.lyx), g(s.lyy)),
        ),
        (
            "L, alpha, delta (reference)",
            format!("{}, {}, {}", g(s.l), g(s.alpha), g(s.delta)),
        ),
        (
            "max net force, non-rattler [k R]",
            g(s.max_force_nonrattler),
        ),
        ("mean contact force [k R]", g(s.mean_contact_force)),
        ("seed", opt(s.seed.map(|v| v.to_string()))),
        ("index", opt(s.index.map(|v| v.to_string()))),
        ("created by", opt(s.created_by.clone())),
    ];
    for (k, v) in rows {
        out.push_str(&format!("  {k:<34} {v}\n"));
    }
    out
}

/// Run `jamkit info`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let loaded = load(&args.file, args.block)?;
    let s = summarise(&args.file, &loaded)?;
    let text = if args.json {
        format!("{}\n", serde_json::to_string(&s)?)
    } else {
        table(&s)
    };
    // a closed pipe (`jamkit info f | head`) is not an error; a full one is (`main`)
    print!("{text}");
    Ok(())
}
