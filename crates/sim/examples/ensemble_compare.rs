//! Are two creation paths the same ensemble? (issue 18)
//!
//! Creation near jamming is chaotic (a 1e-15 perturbation sends most members at N ≥ 256 to
//! another minimum, `roundoff_sensitivity.rs`), so a faster path cannot be checked member by
//! member; what it must reproduce is the *distribution* of packings. This example creates an
//! ensemble per path (`PROTOCOL:SEED`, independent seeds) and compares each with the first
//! path on, per member:
//!
//! * φ; Z of the non-rattlers; the excess contacts N_c − (2N′ + 1); the rattler fraction;
//! * G0, the simple-shear modulus from linear response (`response::linear_response`);
//! * the first contact change under simple shear at fixed area (the event search): its
//!   post-change strain γ* and its class (break, make, make_rattler, mixed).
//!
//! Tests, each at the 1 % level: two-sample Kolmogorov–Smirnov and k-sample Anderson–Darling
//! (Scholz–Stephens, `jamkit_analysis::stats::ad_k_sample`) for φ, Z, rattler fraction, G0
//! and ln γ*; Pearson's χ² on the class counts and on the excess-contact counts (categories
//! merged from the top until every expected count is at least 5); and the means within 3
//! combined standard errors (every quantity). A path passes if no test rejects. Power: add a
//! path that differs (the ladder protocol, denser); calibration: the same protocol with
//! other seeds. Members run on rayon's pool (`RAYON_NUM_THREADS`).
//!
//! ```text
//! cargo run --profile ci -p jamkit-sim --example ensemble_compare -- \
//!     [--n 64] [--p 1e-6] [--members 200] [--paths direct:1,fast:2,direct:3,ladder:4] \
//!     [--out table.md] [--csv DIR]
//! ```
//! With `--csv DIR` each path's members are written to `DIR/{protocol}-s{seed}.csv` as soon as
//! the path is done (φ, Z, excess, rattler fraction, G0, ln γ*, class, converged, seconds).
//! `ladder` alone is `ladder(1e-4)`. The table of a run is in `ensemble_compare.md` beside
//! this file.

use jamkit_core::{contacts, rattler_analysis, Harmonic, NeighborList, Real};
use jamkit_sim::create::{create, CreateParams, Protocol};
use jamkit_sim::shear::{find_changes, NoObserver, SearchMode, ShearParams};
use rayon::prelude::*;
use std::fmt::Write as _;

/// What the comparison reads of one member.
#[derive(Clone, Debug)]
struct Member {
    phi: Real,
    z: Real,
    excess: i64,
    rattlers: Real,
    g0: Real,
    ln_gamma: Real,
    class: String,
    converged: bool,
    seconds: Real,
}

/// Create member `k` of (n, p0) with `protocol` and seed `seed`, and measure it.
fn member(n: usize, p0: Real, protocol: Protocol, seed: u64, k: u64) -> Result<Member, String> {
    let err = |e: jamkit_sim::SimError| e.to_string();
    let mut cp = CreateParams::new(n, p0, seed, k);
    cp.protocol = protocol;
    let t = std::time::Instant::now();
    let made = create(&cp).map_err(err)?;
    let seconds = t.elapsed().as_secs_f64();
    let p = made.packing;
    let mut nl = NeighborList::new(0.3);
    nl.build(&p).map_err(|e| e.to_string())?;
    let ra = rattler_analysis(p.n(), &contacts(&p, &nl));
    let g0 = jamkit_sim::response::linear_response(&p, &Harmonic::default(), &Default::default())
        .map_or(Real::NAN, |r| r.g);
    let params = ShearParams {
        changes: 1,
        search: SearchMode::Event,
        ..Default::default()
    };
    let (ln_gamma, class) = match find_changes(&p, &params, &mut NoObserver) {
        Ok(run) => match run.events.first() {
            Some(ev) => (ev.after.gamma.ln(), ev.change.kind.as_str().to_string()),
            None => (Real::NAN, "none".into()),
        },
        Err(_) => (Real::NAN, "error".into()),
    };
    Ok(Member {
        phi: p.phi(),
        z: ra.z(),
        excess: ra.excess_contacts(),
        rattlers: ra.n_rattlers as Real / n as Real,
        g0,
        ln_gamma,
        class,
        converged: made.relax.converged(),
        seconds,
    })
}

/// (b − a)/√(SEa² + SEb²); 0 for equal means without spread (e.g. every member isostatic).
fn z_score(ma: Real, sa: Real, mb: Real, sb: Real) -> Real {
    let se = sa.hypot(sb);
    if se > 0.0 {
        (mb - ma) / se
    } else if mb == ma {
        0.0
    } else {
        Real::INFINITY
    }
}

/// Mean and standard error of the finite values.
fn mean_se(v: &[Real]) -> (Real, Real, usize) {
    let v: Vec<Real> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len() as Real;
    let m = v.iter().sum::<Real>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (n - 1.0);
    (m, (var / n).sqrt(), v.len())
}

/// The value of option `name`, or `default`.
fn opt(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default.to_string(), |s| s.clone())
}

/// Parse `s`, naming the option on failure.
fn parse<T: std::str::FromStr>(name: &str, s: &str) -> Result<T, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("bad value {s:?} for {name}"))
}

type Getter = fn(&Member) -> Real;

const CONTINUOUS: [(&str, Getter); 5] = [
    ("phi", |m| m.phi),
    ("Z", |m| m.z),
    ("rattler fraction", |m| m.rattlers),
    ("G0", |m| m.g0),
    ("ln gamma*", |m| m.ln_gamma),
];

const CLASSES: [&str; 6] = ["break", "make", "make_rattler", "mixed", "none", "error"];

/// Compare ensemble `b` with the reference `a`: table rows and whether every test passes.
fn compare(a: &[Member], b: &[Member], out: &mut String) -> bool {
    let mut pass = true;
    for (name, get) in CONTINUOUS {
        let x: Vec<Real> = a.iter().map(get).collect();
        let y: Vec<Real> = b.iter().map(get).collect();
        let (ma, sa, _) = mean_se(&x);
        let (mb, sb, _) = mean_se(&y);
        let z = z_score(ma, sa, mb, sb);
        let ks = jamkit_analysis::stats::ks_two_sample(&x, &y);
        let ad = jamkit_analysis::stats::ad_k_sample(&[&x, &y]);
        let (ks_txt, ks_ok) = match ks {
            Ok(t) => (
                format!("{:.3} ({:.3}) p={:.3}", t.d, t.critical_1pct, t.p_value),
                t.d < t.critical_1pct,
            ),
            Err(e) => (e.to_string(), false),
        };
        let (ad_txt, ad_ok) = match ad {
            Ok(t) => (
                format!("{:.2} ({:.2}) p={:.3}", t.t, t.critical_1pct, t.p_value),
                !t.rejects_1pct(),
            ),
            Err(e) => (e.to_string(), false),
        };
        let ok = ks_ok && ad_ok && z.abs() < 3.0;
        pass &= ok;
        let _ = writeln!(
            out,
            "| {name} | {ma:.6} ± {sa:.6} | {mb:.6} ± {sb:.6} | {z:+.2} | KS {ks_txt}; AD {ad_txt} | {} |",
            if ok { "pass" } else { "**reject**" }
        );
    }
    // excess contacts: means and χ² over the counts 0, 1, 2, ... (merged at the top)
    let ex = |v: &[Member]| v.iter().map(|m| m.excess as Real).collect::<Vec<_>>();
    let (ma, sa, _) = mean_se(&ex(a));
    let (mb, sb, _) = mean_se(&ex(b));
    let z = z_score(ma, sa, mb, sb);
    let top = a
        .iter()
        .chain(b)
        .map(|m| m.excess)
        .max()
        .unwrap_or(0)
        .max(0) as usize;
    let counts = |v: &[Member]| {
        let mut c = vec![0u64; top + 2];
        for m in v {
            // negative excess (a packing below 2N'+1: not shear-stabilised) in its own bin
            let k = if m.excess < 0 {
                top + 1
            } else {
                m.excess as usize
            };
            c[k] += 1;
        }
        c
    };
    let (chi2, df, p) = jamkit_analysis::stats::chi2_two_sample(&counts(a), &counts(b));
    let ok = p >= 0.01 && z.abs() < 3.0;
    pass &= ok;
    let _ = writeln!(
        out,
        "| N_c − (2N′+1) | {ma:.3} ± {sa:.3} | {mb:.3} ± {sb:.3} | {z:+.2} | χ² {chi2:.2} (df {df}) p={p:.3} | {} |",
        if ok { "pass" } else { "**reject**" }
    );
    let classes = |v: &[Member]| {
        CLASSES
            .iter()
            .map(|c| v.iter().filter(|m| m.class == *c).count() as u64)
            .collect::<Vec<_>>()
    };
    let (ca, cb) = (classes(a), classes(b));
    let (chi2, df, p) = jamkit_analysis::stats::chi2_two_sample(&ca, &cb);
    let ok = p >= 0.01;
    pass &= ok;
    let fmt = |c: &[u64]| {
        c.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join("/")
    };
    let _ = writeln!(
        out,
        "| first-change class (break/make/make_rattler/mixed/none/error) | {} | {} | | χ² {chi2:.2} (df {df}) p={p:.3} | {} |",
        fmt(&ca),
        fmt(&cb),
        if ok { "pass" } else { "**reject**" }
    );
    pass
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = parse("--n", &opt(&args, "--n", "64"))?;
    let p0: Real = parse("--p", &opt(&args, "--p", "1e-6"))?;
    let members: u64 = parse("--members", &opt(&args, "--members", "200"))?;
    let paths: Vec<(Protocol, u64)> = opt(&args, "--paths", "direct:1,fast:2,direct:3,ladder:4")
        .split(',')
        .map(|s| {
            let (name, seed) = s
                .rsplit_once(':')
                .ok_or(format!("bad value {s:?} for --paths (PROTOCOL:SEED)"))?;
            let protocol = match name {
                "ladder" => Protocol::Ladder { start: 1e-4 },
                other => Protocol::from_name(other)
                    .ok_or(format!("unknown protocol {other:?} in --paths"))?,
            };
            Ok::<_, String>((protocol, parse("--paths", seed)?))
        })
        .collect::<Result<_, _>>()?;
    if paths.len() < 2 || members < 8 {
        return Err("need at least two paths and 8 members".into());
    }
    let mut table = format!(
        "# Ensemble comparison at N = {n}, P0 = {p0:e}, {members} members per path\n\n\
         Command: `cargo run --profile ci -p jamkit-sim --example ensemble_compare -- --n {n} --p {p0:e} --members {members} --paths {}`\n\n",
        opt(&args, "--paths", "direct:1,fast:2,direct:3,ladder:4")
    );
    let mut ensembles = Vec::new();
    for &(protocol, seed) in &paths {
        let t = std::time::Instant::now();
        let ms: Vec<Member> = (0..members)
            .into_par_iter()
            .map(|k| member(n, p0, protocol, seed, k))
            .collect::<Result<_, _>>()?;
        let create_s: Real = ms.iter().map(|m| m.seconds).sum();
        let unconverged = ms.iter().filter(|m| !m.converged).count();
        let line = format!(
            "- {} seed {seed}: creation {:.3} s per member (wall, mean), {unconverged} unconverged; all measurements {:.0} s\n",
            protocol.name(),
            create_s / members as Real,
            t.elapsed().as_secs_f64()
        );
        eprint!("{line}");
        table += &line;
        let csv = opt(&args, "--csv", "");
        if !csv.is_empty() {
            let mut text =
                "phi,z,excess,rattler_fraction,g0,ln_gamma,class,converged,seconds\n".to_string();
            for m in &ms {
                let _ = writeln!(
                    text,
                    "{:?},{:?},{},{:?},{:?},{:?},{},{},{:.6}",
                    m.phi,
                    m.z,
                    m.excess,
                    m.rattlers,
                    m.g0,
                    m.ln_gamma,
                    m.class,
                    m.converged,
                    m.seconds
                );
            }
            std::fs::create_dir_all(&csv)?;
            std::fs::write(format!("{csv}/{}-s{seed}.csv", protocol.name()), text)?;
        }
        ensembles.push(ms);
    }
    let (p_ref, s_ref) = paths[0];
    for (i, &(protocol, seed)) in paths.iter().enumerate().skip(1) {
        let _ = write!(
            table,
            "\n## {} seed {seed} against {} seed {s_ref}\n\n\
             | quantity | {} (mean ± SE) | {} (mean ± SE) | Δ/SE | tests at 1 %: statistic (critical) p | verdict |\n\
             |---|---|---|---|---|---|\n",
            protocol.name(),
            p_ref.name(),
            p_ref.name(),
            protocol.name()
        );
        let pass = compare(&ensembles[0], &ensembles[i], &mut table);
        let _ = writeln!(
            table,
            "\n{}: {}",
            protocol.name(),
            if pass {
                "every test passes"
            } else {
                "rejected by at least one test"
            }
        );
    }
    println!("{table}");
    let out = opt(&args, "--out", "");
    if !out.is_empty() {
        std::fs::write(&out, &table)?;
    }
    Ok(())
}
