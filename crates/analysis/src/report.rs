//! The study report: one self-contained HTML page `DIR/report/index.html` with a headline
//! summary, every supported figure of the paper inline as SVG (and as PNG beside the page),
//! a caption under each figure, the numbers behind each figure as CSV, and the list of
//! figures the study's grid cannot support, with the reason.
//!
//! Everything is computed from the stored tables ([`StudyData`]); nothing is re-simulated.

use crate::data::{group, ChangeKind, StudyData};
use crate::figures::{self, BranchFits};
use crate::plot::{Figure, PlotError};
use crate::stats::{self, RangeFit};
use crate::summary::{summarize, EnsembleSummary};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One row of the headline table.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadlineRow {
    /// N.
    pub n: usize,
    /// P0 (k).
    pub p: f64,
    /// Packings.
    pub members: usize,
    /// γcc = ⟨γ*⟩ (rattler-joining first changes excluded).
    pub gamma_cc: f64,
    /// Its standard error.
    pub gamma_cc_sem: f64,
    /// Fraction of first changes that are breaks (all classes in the denominator).
    pub p_break: f64,
    /// Pr(mk) = n_mk/(n_mk + n_bk).
    pub p_make: f64,
    /// Anderson–Darling modified statistic A*² (NaN if not tested).
    pub ad_a2: f64,
    /// Its p-value (NaN if not tested).
    pub ad_p: f64,
    /// Rejected at 5 % (None if not tested).
    pub ad_reject: Option<bool>,
    /// Standard deviation of γ*_LR/γ* over ordinary events (NaN if < 2).
    pub lr_sigma: f64,
    /// Fraction of members whose predicted pair is the simulated one (NaN if none).
    pub lr_right: f64,
    /// Robust width of G1/G0 (NaN if < 3).
    pub g_ratio_width: f64,
}

/// The headline summary.
#[derive(Clone, Debug)]
pub struct Headline {
    /// Per ensemble.
    pub rows: Vec<HeadlineRow>,
    /// ℵ of N²γcc vs N²P.
    pub aleph_n2p: f64,
    /// ℵ of N²γcc vs N²P·log10(N)^−0.7.
    pub aleph_log: f64,
    /// Best (q, r, ℵ) of the paper's grid (None with one N).
    pub best_qr: Option<(f64, f64, f64)>,
    /// Branch fits of N²γcc vs N^1.8·P.
    pub branches: BranchFits,
    /// Fit of the robust width of G1/G0 vs N²P·log10(N)^−0.7 for x ≥ 3.
    pub g_width_fit: Option<RangeFit>,
    /// All members with a prediction: fraction with the right pair.
    pub lr_right_total: f64,
    /// Ensembles rejected / tested by the AD test.
    pub ad_rejected: (usize, usize),
    /// Packings in the study.
    pub packings: usize,
}

/// The report, before writing.
#[derive(Clone, Debug)]
pub struct Report {
    /// Study title.
    pub title: String,
    /// The headline.
    pub headline: Headline,
    /// Figures that could be drawn.
    pub figures: Vec<Figure>,
    /// Figures the study cannot support: (paper label, reason).
    pub unsupported: Vec<(String, String)>,
    /// How the contact-change searches ended: (boundary, stop, members) ([`StudyData::search_stops`]).
    pub search_stops: Vec<(crate::data::Boundary, crate::data::StopReason, usize)>,
}

/// Error while writing the report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or directory could not be written.
    #[error("report: cannot write {path}: {source}")]
    Write {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A figure failed to render.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

fn headline_rows(s: &[EnsembleSummary]) -> Vec<HeadlineRow> {
    s.iter()
        .map(|e| HeadlineRow {
            n: e.key.n,
            p: e.p,
            members: e.members,
            gamma_cc: e.gamma_cc,
            gamma_cc_sem: e.gamma_cc_sem,
            p_break: e.fraction(ChangeKind::Break),
            p_make: e.p_make,
            ad_a2: e.ad.map_or(f64::NAN, |a| a.a2_modified),
            ad_p: e.ad.map_or(f64::NAN, |a| a.p_value),
            ad_reject: e.ad.map(|a| a.rejects(0.05)),
            lr_sigma: stats::std_dev(&e.lr_ratio),
            lr_right: if e.lr_pairs > 0 {
                e.lr_right as f64 / e.lr_pairs as f64
            } else {
                f64::NAN
            },
            g_ratio_width: if e.g_ratio.len() >= 3 {
                stats::robust_width(&e.g_ratio)
            } else {
                f64::NAN
            },
        })
        .collect()
}

/// Compute the report (headline, figures, unsupported list) from the tables.
pub fn build_report(data: &StudyData) -> Report {
    let groups = group(data);
    let s = summarize(&groups);
    let mut figs = Vec::new();
    let mut unsupported = Vec::new();
    let mut push = |label: &str, r: figures::FigResult, figs: &mut Vec<Figure>| match r {
        Ok(f) => figs.push(f),
        Err(why) => unsupported.push((label.to_string(), why)),
    };
    push(
        "3 (CDF-gammacc-N-256, mk-bk-mixed-probabilities)",
        figures::fig03(&s),
        &mut figs,
    );
    push(
        "4 (CCDF-gammacc, weibulla, anderson-tests)",
        figures::fig04(&s),
        &mut figs,
    );
    push("5 (gammamed-collapse, -log)", figures::fig05(&s), &mut figs);
    push("6 (dZscaling)", figures::fig06(&s), &mut figs);
    push("7 (scaling-sigma)", figures::fig07(&s), &mut figs);
    push("9 (gammalr_vs_gammamd_pdf)", figures::fig09(&s), &mut figs);
    let (f13, g_fit) = figures::fig13(&s);
    push("13 (G1-G0-*)", f13, &mut figs);
    let (f12, branches) = figures::fig12(&s);
    push("12 (gammacc-vs-N2P-*)", f12, &mut figs);
    push("10 (lr-ensemble-averages)", figures::fig10(&s), &mut figs);
    push(
        "8 (linres-stress-response-scaling)",
        figures::fig08(&s, &groups),
        &mut figs,
    );
    push(
        "15 (cdf-extremal, scaling-extremal, weakest-two)",
        figures::fig15(&s),
        &mut figs,
    );
    push(
        "16 (upar-scaling, uperp-scaling)",
        figures::fig16(&s),
        &mut figs,
    );
    push(
        "11 (alternate-scaling-collapses)",
        figures::fig11(&s),
        &mut figs,
    );
    push("17 (corey-*, wyart-*)", figures::fig17(&s), &mut figs);
    push(
        "1 (pack-en-stresstrain)",
        figures::fig01(&groups),
        &mut figs,
    );
    push(
        "14 (excess-contacts-N16-lowP)",
        figures::fig14(&groups),
        &mut figs,
    );
    if data.boundaries.len() >= 2 {
        push(
            "boundary conditions (N_c path per boundary)",
            figures::fig_boundaries(data),
            &mut figs,
        );
    }
    unsupported.push((
        "1a (the packing drawn with the first-change pair)".into(),
        "particle positions are in the packing files, not in the study tables the report reads"
            .into(),
    ));
    unsupported.push((
        "2 (rattler-naar-nul: overlaps vs strain for a rattler creation)".into(),
        "per-pair overlaps along the strain path are not stored in the study tables".into(),
    ));
    let ns = figures::sizes(&s);
    if !ns.contains(&1024) {
        unsupported.push((
            "N = 1024 panels (4a, 9, 15a of the paper use N = 1024 or 256)".into(),
            format!(
                "the study has no N = 1024 ensemble (sizes: {}); the largest N is shown instead",
                ns.iter()
                    .map(|n| n.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let (mut right, mut pairs) = (0, 0);
    for e in &s {
        right += e.lr_right;
        pairs += e.lr_pairs;
    }
    let tested = s.iter().filter(|e| e.ad.is_some()).count();
    let rejected = s
        .iter()
        .filter(|e| e.ad.is_some_and(|a| a.rejects(0.05)))
        .count();
    let best_qr = if ns.len() >= 2 {
        stats::best_collapse(&figures::qr_grid(&s))
    } else {
        None
    };
    let headline = Headline {
        rows: headline_rows(&s),
        aleph_n2p: figures::aleph_of(&s, |e| e.n2p()),
        aleph_log: figures::aleph_of(&s, |e| e.n2p_log()),
        best_qr,
        branches,
        g_width_fit: g_fit,
        lr_right_total: if pairs > 0 {
            right as f64 / pairs as f64
        } else {
            f64::NAN
        },
        ad_rejected: (rejected, tested),
        packings: data.packings.len(),
    };
    Report {
        title: data.title.clone(),
        headline,
        figures: figs,
        unsupported,
        search_stops: data.search_stops.clone(),
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn g(x: f64) -> String {
    if x.is_finite() {
        crate::plot::short_num(x)
    } else {
        "–".into()
    }
}

fn fit_text(f: &Option<RangeFit>) -> String {
    match f {
        Some(f) => format!(
            "{}·x^({:.3} ± {:.3})",
            g(f.fit.prefactor),
            f.fit.exponent,
            f.exponent_spread.max(f.exponent_bootstrap_se)
        ),
        None => "–".into(),
    }
}

/// Mean of `f` over the rows with `keep` (NaN-free), or NaN.
fn mean_over(
    h: &Headline,
    keep: impl Fn(&HeadlineRow) -> bool,
    f: impl Fn(&HeadlineRow) -> f64,
) -> f64 {
    let v: Vec<f64> = h
        .rows
        .iter()
        .filter(|r| keep(r))
        .map(f)
        .filter(|x| x.is_finite())
        .collect();
    stats::mean(&v)
}

/// Headline bullets for the paper's trends: Pr(mk) at small and large N²P·log10(N)^−0.7 and
/// σ(γ*_LR/γ*) at the smallest and largest N.
fn trend_bullets(h: &Headline) -> String {
    let x = |r: &HeadlineRow| stats::n2p_log(r.n as f64, r.p);
    let lo = mean_over(h, |r| x(r) < 0.1, |r| r.p_make);
    let hi = mean_over(h, |r| x(r) > 10.0, |r| r.p_make);
    let nmin = h.rows.iter().map(|r| r.n).min().unwrap_or(0);
    let nmax = h.rows.iter().map(|r| r.n).max().unwrap_or(0);
    let s_lo = mean_over(h, |r| r.n == nmin, |r| r.lr_sigma);
    let s_hi = mean_over(h, |r| r.n == nmax, |r| r.lr_sigma);
    format!(
        "<li>Pr(mk), mean over ensembles: {} for N²P·log10(N)^−0.7 &lt; 0.1, {} above 10 (the \
         paper: → 0 and → ½).</li><li>σ(γ*_LR/γ*) averaged over P: {} at N = {nmin}, {} at N = \
         {nmax} (the paper: ≈ 5 % at N = 16, ≈ 1 % at large N).</li>",
        g(lo),
        g(hi),
        g(s_lo),
        g(s_hi)
    )
}

/// The headline summary as CSV (one row per ensemble).
pub fn headline_csv(h: &Headline) -> String {
    let mut s = String::from(
        "n,p0,n2p,members,gamma_cc,gamma_cc_sem,p_break,p_make,ad_a2_modified,ad_p_value,ad_reject_5pct,lr_sigma,lr_right_pair,g1_g0_robust_width\n",
    );
    for r in &h.rows {
        let _ = writeln!(
            s,
            "{},{:e},{:e},{},{:e},{:e},{},{},{},{},{},{},{},{}",
            r.n,
            r.p,
            (r.n * r.n) as f64 * r.p,
            r.members,
            r.gamma_cc,
            r.gamma_cc_sem,
            r.p_break,
            r.p_make,
            r.ad_a2,
            r.ad_p,
            r.ad_reject.map_or(String::new(), |b| b.to_string()),
            r.lr_sigma,
            r.lr_right,
            r.g_ratio_width
        );
    }
    s
}

/// Render the report as one HTML page (figures as inline SVG), with links to the PNG and
/// CSV files named after each figure.
pub fn render_html(r: &Report) -> Result<String, ReportError> {
    let h = &r.headline;
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
         body{{font-family:sans-serif;max-width:1600px;margin:auto;padding:1em;color:#222}}\
         table{{border-collapse:collapse;font-size:90%}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}\
         figure{{margin:2em 0;border-top:1px solid #ddd;padding-top:1em}}figcaption{{max-width:1100px;line-height:1.4}}\
         .rej{{color:#c00;font-weight:bold}}svg{{max-width:100%;height:auto}}</style></head><body>\n\
         <h1>{t}</h1>\n",
        t = esc(&r.title)
    );
    let _ = writeln!(
        s,
        "<h2>Headline</h2><ul>\
         <li>{} packings in {} ensembles.</li>\
         <li>Collapse of γcc: ℵ = {:.3} for N²γcc vs N²P, {:.3} with the log correction N²P·log10(N)^−0.7{}.</li>\
         <li>Branch fits of N²γcc vs x = N^1.8·P: lower (x &lt; 0.1) {}; upper (x &gt; 10) {} (error: larger of fit-range variation and bootstrap).</li>\
         <li>Anderson–Darling exponentiality of γ* rejected at 5 % in {} of {} ensembles tested.</li>\
         <li>Linear response predicts the right pair in {} of first changes.</li>\
         <li>Robust width of G1/G0 vs N²P·log10(N)^−0.7 (x ≥ 3): {}.</li>{}</ul>",
        h.packings,
        h.rows.len(),
        h.aleph_n2p,
        h.aleph_log,
        match h.best_qr {
            Some((q, rr, a)) => format!("; best of the (q, r) grid: N^{q:.1}·γ vs N^{rr:.1}·P, ℵ = {a:.3}"),
            None => String::new(),
        },
        fit_text(&h.branches.lower),
        fit_text(&h.branches.upper),
        h.ad_rejected.0,
        h.ad_rejected.1,
        if h.lr_right_total.is_finite() {
            format!("{:.1} %", 100.0 * h.lr_right_total)
        } else {
            "–".into()
        },
        fit_text(&h.g_width_fit),
        trend_bullets(h),
    );
    s.push_str(
        "<table><tr><th>N</th><th>P0</th><th>N²P</th><th>packings</th><th>γcc ± sem</th>\
         <th>P(break)</th><th>Pr(mk)</th><th>AD A*²</th><th>AD p</th><th>σ(γ*_LR/γ*)</th>\
         <th>right pair</th><th>S(G1/G0)</th></tr>\n",
    );
    for row in &h.rows {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{:.1e}</td><td>{}</td><td>{}</td><td>{} ± {}</td><td>{}</td><td>{}</td>\
             <td{}>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            row.n,
            row.p,
            g((row.n * row.n) as f64 * row.p),
            row.members,
            g(row.gamma_cc),
            g(row.gamma_cc_sem),
            g(row.p_break),
            g(row.p_make),
            if row.ad_reject == Some(true) { " class=\"rej\"" } else { "" },
            g(row.ad_a2),
            g(row.ad_p),
            g(row.lr_sigma),
            g(row.lr_right),
            g(row.g_ratio_width)
        );
    }
    s.push_str("</table><p>Numbers: <a href=\"headline.csv\">headline.csv</a>. AD A*² in red: exponentiality rejected at the 5 % level (critical value 1.341).</p>\n");
    if !r.search_stops.is_empty() {
        s.push_str(
            "<h2>Contact-change searches</h2>\n<table><tr><th>boundary</th><th>stop</th><th>members</th></tr>\n",
        );
        for (b, stop, k) in &r.search_stops {
            let _ = writeln!(
                s,
                "<tr><td>{}</td><td>{}</td><td>{k}</td></tr>",
                b.as_str(),
                stop.as_str()
            );
        }
        s.push_str("</table>\n");
    }
    s.push_str("<h2>Figures</h2>\n");
    for f in &r.figures {
        let svg = f.to_svg()?;
        let svg = match svg.find("<svg") {
            Some(k) => &svg[k..],
            None => &svg[..],
        };
        let _ = write!(
            s,
            "<figure id=\"{n}\"><h3>{t} <small>(paper: {l})</small></h3>\n{svg}\n<figcaption>{c} \
             <a href=\"{n}.png\">PNG</a> · <a href=\"{n}.csv\">CSV</a></figcaption></figure>\n",
            n = esc(&f.name),
            t = esc(&f.title),
            l = esc(&f.paper_label),
            c = esc(&f.caption)
        );
    }
    s.push_str("<h2>Figures this study cannot support</h2><ul>\n");
    for (l, why) in &r.unsupported {
        let _ = writeln!(s, "<li>Figure {}: {}</li>", esc(l), esc(why));
    }
    s.push_str("</ul></body></html>\n");
    Ok(s)
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|source| ReportError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Write `DIR/report/index.html`, one PNG and one CSV per figure and `headline.csv`;
/// returns the path of `index.html`.
pub fn write_html_report(dir: &Path, data: &StudyData) -> Result<PathBuf, ReportError> {
    let out = dir.join("report");
    std::fs::create_dir_all(&out).map_err(|source| ReportError::Write {
        path: out.display().to_string(),
        source,
    })?;
    let r = build_report(data);
    for f in &r.figures {
        f.write_png(&out.join(format!("{}.png", f.name)))?;
        write(&out.join(format!("{}.csv", f.name)), &f.to_csv())?;
    }
    write(&out.join("headline.csv"), &headline_csv(&r.headline))?;
    let html = render_html(&r)?;
    let index = out.join("index.html");
    let tmp = out.join("index.html.tmp");
    write(&tmp, &html)?;
    std::fs::rename(&tmp, &index).map_err(|source| ReportError::Write {
        path: index.display().to_string(),
        source,
    })?;
    Ok(index)
}
