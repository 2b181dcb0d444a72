//! Is jamkit's creation as dense as the reference code's? (issue 18)
//!
//! The reference code's FIRE moves each box coordinate by at most 1e-5 R_s per iteration; a
//! slower box is a slower quench, which near jamming gives denser packings. This example
//! creates an ensemble at N = 64, P0 = 1e-2 (or N = 16, P0 = 1e-6: `--ensemble 16`) with
//! jamkit's direct protocol for each box-step cap asked for (`none`: today's default; a number: `FireParams::box_step_cap`, R_s per
//! iteration) and compares its φ and rattler fraction with the reference's 400 packings
//! (`tests/data/reference_ensemble_N64_P1e-2.csv`; 300 in `…_N16_P1e-6.csv`): means within 3 combined standard errors,
//! two-sample KS and k-sample Anderson–Darling at 1 %.
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example reference_density -- \
//!     [--members 400] [--caps none,1e-5] [--seed 5] [--ensemble 64|16]
//! ```
//! Members run on rayon's pool (`RAYON_NUM_THREADS`).

use jamkit_analysis::stats::{ad_k_sample, ks_two_sample, mean, std_dev};
use jamkit_core::{contacts, rattler_analysis, NeighborList, Real};
use jamkit_sim::create::{create, CreateParams};
use rayon::prelude::*;

/// The value of option `name`, or `default`.
fn opt(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default.to_string(), |s| s.clone())
}

/// One line of comparison of `x` (jamkit) with `r` (reference).
fn line(name: &str, x: &[Real], r: &[Real]) -> String {
    let se = |v: &[Real]| std_dev(v) / (v.len() as Real).sqrt();
    let z = (mean(x) - mean(r)) / se(x).hypot(se(r));
    let ks = ks_two_sample(x, r).expect("non-empty samples");
    let ad = ad_k_sample(&[x, r]).expect("non-empty samples");
    let ok = z.abs() < 3.0 && ks.d < ks.critical_1pct && !ad.rejects_1pct();
    format!(
        "| {name} | {:.5} ± {:.5} | {:.5} ± {:.5} | {z:+.2} | {:.3} ({:.3}) p={:.3} | {:.2} ({:.2}) p={:.3} | {} |",
        mean(x),
        se(x),
        mean(r),
        se(r),
        ks.d,
        ks.critical_1pct,
        ks.p_value,
        ad.t,
        ad.critical_1pct,
        ad.p_value,
        if ok { "pass" } else { "**reject**" }
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let members: u64 = opt(&args, "--members", "400").parse()?;
    let seed: u64 = opt(&args, "--seed", "5").parse()?;
    let caps: Vec<Option<Real>> = opt(&args, "--caps", "none,1e-5")
        .split(',')
        .map(|c| match c.trim() {
            "none" => Ok(None),
            v => v.parse().map(Some),
        })
        .collect::<Result<_, _>>()?;
    let (n, p0, file) = match opt(&args, "--ensemble", "64").as_str() {
        "64" => (64usize, 1e-2, "reference_ensemble_N64_P1e-2.csv"),
        "16" => (16, 1e-6, "reference_ensemble_N16_P1e-6.csv"),
        other => return Err(format!("--ensemble must be 64 or 16, not {other:?}").into()),
    };
    let data = format!("{}/../../tests/data/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&data)?;
    let (mut ref_phi, mut ref_ratt) = (Vec::new(), Vec::new());
    for (k, row) in text.lines().skip(1).enumerate() {
        let c: Vec<&str> = row.split(',').collect();
        let bad = || format!("{data}:{}: malformed row", k + 2);
        ref_phi.push(c.get(1).ok_or_else(bad)?.parse::<Real>()?);
        ref_ratt.push(c.get(3).ok_or_else(bad)?.parse::<Real>()? / n as Real);
    }
    println!(
        "# N = {n}, P0 = {p0:e}: jamkit (direct protocol, seed {seed}, {members} members) against the reference's {} packings\n",
        ref_phi.len()
    );
    println!("| box cap (R_s/iteration) | mean FIRE iterations | wall s per member (mean) |");
    println!("|---|---|---|");
    let mut tables = String::new();
    for cap in caps {
        let made: Vec<(Real, Real, usize, Real)> = (0..members)
            .into_par_iter()
            .map(|k| {
                let mut cp = CreateParams::new(n, p0, seed, k);
                cp.fire.box_step_cap = cap;
                let t = std::time::Instant::now();
                let c = create(&cp).map_err(|e| e.to_string())?;
                let secs = t.elapsed().as_secs_f64();
                if !c.relax.converged() {
                    return Err(format!("member {k} did not converge: {:?}", c.relax));
                }
                let mut nl = NeighborList::new(0.3);
                nl.build(&c.packing).map_err(|e| e.to_string())?;
                let ra = rattler_analysis(n, &contacts(&c.packing, &nl));
                Ok((
                    c.packing.phi(),
                    ra.n_rattlers as Real / n as Real,
                    c.iterations(),
                    secs,
                ))
            })
            .collect::<Result<_, String>>()?;
        let name = cap.map_or("none".to_string(), |c| format!("{c:e}"));
        let its = made.iter().map(|m| m.2 as Real).sum::<Real>() / members as Real;
        let secs = made.iter().map(|m| m.3).sum::<Real>() / members as Real;
        println!("| {name} | {its:.0} | {secs:.3} |");
        let phi: Vec<Real> = made.iter().map(|m| m.0).collect();
        let ratt: Vec<Real> = made.iter().map(|m| m.1).collect();
        tables += &format!(
            "\n## box cap {name}\n\n| quantity | jamkit (mean ± SE) | reference (mean ± SE) | Δ/SE | KS D (1 % critical) | AD T (1 % critical) | verdict |\n|---|---|---|---|---|---|---|\n{}\n{}\n",
            line("phi", &phi, &ref_phi),
            line("rattler fraction", &ratt, &ref_ratt)
        );
    }
    println!("{tables}");
    Ok(())
}
