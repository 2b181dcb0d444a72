//! The paper's figures from the ensemble summaries: each function returns a [`Figure`] or
//! the reason the study's grid cannot support it (listed in the report, never dropped).
//!
//! Names follow the paper's figure labels; captions say what is plotted, from how many
//! packings, and which estimator is used.

use crate::data::ChangeKind;
use crate::plot::{colors, palette, Corner, Figure, Marker, Panel, Series, Style};
use crate::stats::{self, Ecdf, SyntheticKind};
use crate::summary::EnsembleSummary;

/// A figure, or why it cannot be drawn from this study.
pub type FigResult = Result<Figure, String>;

/// Distinct N of the summaries, increasing.
pub fn sizes(s: &[EnsembleSummary]) -> Vec<usize> {
    let mut v: Vec<usize> = s.iter().map(|e| e.key.n).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Distinct P0 of the summaries, increasing.
pub fn pressures(s: &[EnsembleSummary]) -> Vec<f64> {
    let mut v: Vec<f64> = s.iter().map(|e| e.p).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn of_n(s: &[EnsembleSummary], n: usize) -> Vec<&EnsembleSummary> {
    s.iter().filter(|e| e.key.n == n).collect()
}

fn members(s: &[&EnsembleSummary]) -> usize {
    s.iter().map(|e| e.members).sum()
}

fn all(s: &[EnsembleSummary]) -> Vec<&EnsembleSummary> {
    s.iter().collect()
}

/// One series per N of points `f(ensemble)` (None skips), coloured per N.
fn per_n(
    s: &[EnsembleSummary],
    style: Style,
    f: impl Fn(&EnsembleSummary) -> Option<(f64, f64)>,
) -> Vec<Series> {
    let ns = sizes(s);
    ns.iter()
        .enumerate()
        .filter_map(|(i, &n)| {
            let mut pts: Vec<(f64, f64)> = of_n(s, n).into_iter().filter_map(&f).collect();
            pts.retain(|(x, y)| x.is_finite() && y.is_finite());
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            (!pts.is_empty())
                .then(|| Series::new(format!("N = {n}"), palette(i, ns.len()), style.clone(), pts))
        })
        .collect()
}

fn unlabelled_n(
    s: &[EnsembleSummary],
    style: Style,
    f: impl Fn(&EnsembleSummary) -> Option<(f64, f64)>,
) -> Vec<Series> {
    unlabelled(per_n(s, style, f))
}

fn unlabelled(mut v: Vec<Series>) -> Vec<Series> {
    v.iter_mut().for_each(|s| s.label.clear());
    v
}

fn p_label(p: f64) -> String {
    let e = p.log10();
    if (e - e.round()).abs() < 1e-6 {
        format!("P = 1e{}", e.round() as i64)
    } else {
        format!("P = {p:.1e}")
    }
}

/// A guide line y = c·x^β over [x0, x1].
fn guide(label: &str, c: f64, beta: f64, x0: f64, x1: f64) -> Series {
    guide_c(label, c, beta, x0, x1, colors::GREY)
}

/// A guide line of a colour.
fn guide_c(label: &str, c: f64, beta: f64, x0: f64, x1: f64, col: (u8, u8, u8)) -> Series {
    let pts = (0..=20)
        .map(|k| {
            let x = x0 * (x1 / x0).powf(k as f64 / 20.0);
            (x, c * x.powf(beta))
        })
        .collect();
    Series::new(label, col, Style::Dashed, pts)
}

fn range_of(pts: impl Iterator<Item = f64>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in pts.filter(|v| v.is_finite() && *v > 0.0) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

/// The N used for single-N panels: 256 (the paper's) if present, else the largest.
fn showcase_n(s: &[EnsembleSummary]) -> Option<usize> {
    let ns = sizes(s);
    if ns.contains(&256) {
        Some(256)
    } else {
        ns.last().copied()
    }
}

/// Fig. 3: CDFs of γ* per P; stacked class probabilities vs P; Pr(make) vs N²P.
pub fn fig03(s: &[EnsembleSummary]) -> FigResult {
    let n = showcase_n(s).ok_or("no ensembles")?;
    let ens = of_n(s, n);
    if ens.iter().all(|e| e.gamma_first.is_empty()) {
        return Err(format!("no first contact changes at N = {n}"));
    }
    let k = ens.len();
    let cdfs: Vec<Series> = ens
        .iter()
        .enumerate()
        .filter(|(_, e)| !e.gamma_first.is_empty())
        .map(|(i, e)| {
            Series::new(
                p_label(e.p),
                palette(i, k),
                Style::Step,
                Ecdf::new(&e.gamma_first).cdf_points(400),
            )
        })
        .collect();
    let a = Panel {
        title: format!("(a) CDF of γ*, N = {n}"),
        x_label: "γ* (strain)".into(),
        y_label: "Pr(γ* < γ)".into(),
        x_log: true,
        y_range: Some((0.0, 1.0)),
        series: cdfs,
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    // stacked probabilities vs P
    let stack = |xs: &dyn Fn(&EnsembleSummary) -> f64, group: &[&EnsembleSummary]| -> Vec<Series> {
        let names = ["break", "make", "make (rattler)", "mixed"];
        let cols = [colors::BLUE, colors::RED, colors::PINK, colors::BLACK];
        let mut lower: Vec<f64> = vec![0.0; group.len()];
        let mut out = Vec::new();
        for (k, kind) in ChangeKind::ALL.iter().enumerate() {
            let mut pts = Vec::new();
            let mut err = Vec::new();
            for (i, e) in group.iter().enumerate() {
                let f = e.fraction(*kind);
                let f = if f.is_finite() { f } else { 0.0 };
                pts.push((xs(e), lower[i] + f));
                err.push((lower[i], f64::NAN));
                lower[i] += f;
            }
            out.push(Series::new(names[k], cols[k], Style::Band, pts).with_err(err));
        }
        out
    };
    let b = Panel {
        title: format!("(b) first-change classes, N = {n}"),
        x_label: "P (k)".into(),
        y_label: "cumulative probability".into(),
        x_log: true,
        y_range: Some((0.0, 1.0)),
        series: stack(&|e| e.p, &ens),
        ..Default::default()
    };
    let c = Panel {
        title: "(c) Pr(make) vs N²P, all N".into(),
        x_label: "N²P".into(),
        y_label: "Pr(mk) = n_mk/(n_mk + n_bk)".into(),
        x_log: true,
        y_range: Some((0.0, 0.6)),
        series: per_n(s, Style::Points(Marker::Dot, 4), |e| {
            Some((e.n2p(), e.p_make))
        }),
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    Ok(Figure {
        name: "fig03-cdf-gamma-and-classes".into(),
        paper_label: "CDF-gammacc-N-256, mk-bk-mixed-probabilities".into(),
        title: "First contact change: strain distributions and classes".into(),
        caption: format!(
            "(a) Empirical CDFs of the first-change strain γ* for N = {n}, one curve per pressure \
             ({} packings; first changes by a rattler joining the network excluded). (b) Stacked \
             fractions of the first change's class (break, make, make with rattler, mixed) vs P at \
             N = {n}. (c) Pr(mk) = n_make/(n_make + n_break) vs N²P for every ensemble ({} packings).",
            members(&ens),
            members(&all(s))
        ),
        panels: vec![a, b, c],
        cols: 3,
    })
}

/// Fig. 4: rescaled CCDFs vs e^−k; Anderson–Darling verdicts over (N, P).
pub fn fig04(s: &[EnsembleSummary]) -> FigResult {
    let ns = sizes(s);
    let big = showcase_n(s).ok_or("no ensembles")?;
    let small = *ns.first().ok_or("no ensembles")?;
    let ccdf_panel = |n: usize, tag: &str| -> Panel {
        let ens = of_n(s, n);
        let k = ens.len();
        let mut series: Vec<Series> = ens
            .iter()
            .enumerate()
            .filter(|(_, e)| e.gamma_first.len() >= 2)
            .map(|(i, e)| {
                let m = e.gamma_cc;
                let pts = Ecdf::new(&e.gamma_first)
                    .ccdf_points(300)
                    .into_iter()
                    .map(|(x, y)| (x / m, y))
                    .collect();
                Series::new(p_label(e.p), palette(i, k), Style::Step, pts)
            })
            .collect();
        series.push(Series::new(
            "e^−k",
            colors::BLACK,
            Style::Dashed,
            (0..=60)
                .map(|i| (i as f64 * 0.1, (-(i as f64) * 0.1).exp()))
                .collect(),
        ));
        Panel {
            title: format!("{tag} rescaled CCDF, N = {n}"),
            x_label: "k = γ/⟨γ*⟩".into(),
            y_label: "Pr(γ* > k⟨γ*⟩)".into(),
            y_log: true,
            x_range: Some((0.0, 6.0)),
            y_range: Some((1e-3, 1.2)),
            series,
            ..Default::default()
        }
    };
    let tested: Vec<&EnsembleSummary> = s.iter().filter(|e| e.ad.is_some()).collect();
    if tested.is_empty() {
        return Err(
            "no ensemble has 5 or more first-change strains for the Anderson–Darling test".into(),
        );
    }
    let mut rej = Vec::new();
    let mut small_s = Vec::new();
    let mut mid = Vec::new();
    let mut large = Vec::new();
    for e in &tested {
        let t = e.ad.as_ref().expect("filtered");
        let pt = (e.p, e.n);
        if t.rejects(0.05) {
            rej.push(pt);
        } else if t.n <= 100 {
            small_s.push(pt);
        } else if t.n < 1000 {
            mid.push(pt);
        } else {
            large.push(pt);
        }
    }
    let (n0, n1) = (ns[0] as f64, *ns.last().unwrap_or(&ns[0]) as f64);
    let line: Vec<(f64, f64)> = (0..=40)
        .map(|k| {
            let n = (n0 * 0.8) * ((n1 * 1.25) / (n0 * 0.8)).powf(k as f64 / 40.0);
            (n.log10().powf(0.7) / (n * n), n)
        })
        .collect();
    let ps = pressures(s);
    let c = Panel {
        title: "(c) Anderson–Darling, 5 % level".into(),
        x_label: "P (k)".into(),
        y_label: "N".into(),
        x_log: true,
        y_log: true,
        x_range: Some((ps[0] / 2.0, ps[ps.len() - 1] * 2.0)),
        y_range: Some((n0 / 1.4, n1 * 6.0)),
        series: vec![
            Series::new(
                "rejected",
                colors::RED,
                Style::Points(Marker::Cross, 6),
                rej.clone(),
            ),
            Series::new(
                "≤ 100 samples",
                colors::BLACK,
                Style::Points(Marker::Dot, 2),
                small_s,
            ),
            Series::new(
                "100–1000",
                colors::BLACK,
                Style::Points(Marker::Circle, 5),
                mid,
            ),
            Series::new(
                "≥ 1000",
                colors::BLACK,
                Style::Points(Marker::Dot, 5),
                large,
            ),
            Series::new("N²P·log10(N)^−0.7 = 1", colors::BLUE, Style::Line, line),
        ],
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    Ok(Figure {
        name: "fig04-ccdf-and-anderson-darling".into(),
        paper_label: "CCDF-gammacc, weibulla, anderson-tests".into(),
        title: "Are first-change strains exponential?".into(),
        caption: format!(
            "(a, b) Complementary CDFs Pr(γ* > k⟨γ*⟩) of the first-change strain rescaled by the \
             ensemble mean, N = {big} ({} packings) and N = {small} ({} packings), one curve per P; \
             dashed: e^−k (exponential, a Poisson process). (c) Anderson–Darling test of \
             exponentiality with the mean estimated (A² with Stephens' factor 1 + 0.6/n, critical \
             value 1.341 at the 5 % level): red × rejected ({} of {} ensembles); other markers by \
             sample count. Blue: N²P·log10(N)^−0.7 = 1.",
            members(&of_n(s, big)),
            members(&of_n(s, small)),
            rej.len(),
            tested.len()
        ),
        panels: vec![ccdf_panel(big, "(a)"), ccdf_panel(small, "(b)"), c],
        cols: 3,
    })
}

/// ℵ of the collapse of γcc with abscissa `x(e)` and ordinate N²γcc.
pub fn aleph_of(s: &[EnsembleSummary], x: impl Fn(&EnsembleSummary) -> f64) -> f64 {
    let pts: Vec<(f64, f64)> = s
        .iter()
        .filter(|e| e.gamma_cc.is_finite())
        .map(|e| (x(e), e.n * e.n * e.gamma_cc))
        .collect();
    stats::collapse_aleph(&pts)
}

fn with_sem(e: &EnsembleSummary, x: f64, scale: f64) -> Option<(f64, f64, (f64, f64))> {
    let y = e.gamma_cc * scale;
    let d = e.gamma_cc_sem * scale;
    (y.is_finite() && y > 0.0).then_some((x, y, (y - d, y + d)))
}

fn per_n_err(
    s: &[EnsembleSummary],
    marker: Marker,
    f: impl Fn(&EnsembleSummary) -> Option<(f64, f64, (f64, f64))>,
) -> Vec<Series> {
    let ns = sizes(s);
    ns.iter()
        .enumerate()
        .filter_map(|(i, &n)| {
            let mut v: Vec<(f64, f64, (f64, f64))> =
                of_n(s, n).into_iter().filter_map(&f).collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            (!v.is_empty()).then(|| {
                Series::new(
                    format!("N = {n}"),
                    palette(i, ns.len()),
                    Style::ErrorBars(marker),
                    v.iter().map(|t| (t.0, t.1)).collect(),
                )
                .with_err(v.iter().map(|t| t.2).collect())
            })
        })
        .collect()
}

/// Fig. 5: N²γcc vs N²P without and with the log correction; inset Pr(make).
pub fn fig05(s: &[EnsembleSummary]) -> FigResult {
    if s.iter().filter(|e| e.gamma_cc.is_finite()).count() < 2 {
        return Err("fewer than two ensembles with first changes".into());
    }
    let a_plain = aleph_of(s, |e| e.n2p());
    let a_log = aleph_of(s, |e| e.n2p_log());
    let mk = |x: &dyn Fn(&EnsembleSummary) -> f64, title: &str, xl: &str| -> Panel {
        let mut series = per_n_err(s, Marker::Dot, |e| with_sem(e, x(e), e.n * e.n));
        let (x0, x1) = range_of(s.iter().map(x));
        series.push(guide_c(
            "∝ x",
            0.8,
            1.0,
            x0,
            x1.min(1.0).max(x0 * 10.0),
            colors::BLUE,
        ));
        series.push(guide_c(
            "∝ x^0.5",
            0.6,
            0.5,
            x0.max(1.0).min(x1 / 10.0),
            x1,
            colors::RED,
        ));
        Panel {
            title: title.into(),
            x_label: xl.into(),
            y_label: "N²γcc".into(),
            x_log: true,
            y_log: true,
            series,
            legend: Corner::LowerRight,
            ..Default::default()
        }
    };
    let mut b = mk(
        &|e| e.n2p_log(),
        &format!("(b) with log correction, ℵ = {a_log:.2}"),
        "N²P·log10(N)^−0.7",
    );
    b.inset = Some(Box::new(Panel {
        x_label: "N²P·log10(N)^−0.7".into(),
        y_label: "Pr(mk)".into(),
        x_log: true,
        y_range: Some((0.0, 0.6)),
        // colours as in the main legend: no second legend over the data
        series: per_n(s, Style::Points(Marker::Dot, 3), |e| {
            Some((e.n2p_log(), e.p_make))
        })
        .into_iter()
        .map(|mut se| {
            se.label.clear();
            se
        })
        .collect(),
        ..Default::default()
    }));
    b.inset_upper_left = true;
    b.legend = Corner::LowerRight;
    Ok(Figure {
        name: "fig05-gammacc-collapse".into(),
        paper_label: "gammamed-collapse, gammamed-collapse-log".into(),
        title: "Collapse of the mean first-change strain".into(),
        caption: format!(
            "N²γcc vs (a) N²P and (b) N²P·log10(N)^−0.7, one colour per N; γcc = ⟨γ*⟩ is the \
             arithmetic mean over first changes (rattler-joining events excluded), error bars one \
             standard error. Dashed: slopes 1 and ½. Collapse quality ℵ = {a_plain:.3} (a) and \
             {a_log:.3} (b) (area between running maximum and minimum, in decades²; 0 is perfect). \
             Inset: Pr(mk) = n_mk/(n_mk + n_bk). {} packings in {} ensembles.",
            members(&all(s)),
            s.len()
        ),
        panels: vec![
            mk(
                &|e| e.n2p(),
                &format!("(a) N²γcc vs N²P, ℵ = {a_plain:.2}"),
                "N²P",
            ),
            b,
        ],
        cols: 2,
    })
}

/// Fig. 6: N·Δz/2 vs N²P.
pub fn fig06(s: &[EnsembleSummary]) -> FigResult {
    if s.iter().all(|e| !e.n_dz_half.is_finite()) {
        return Err("no packing rows".into());
    }
    let mut series = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        Some((e.n2p(), e.n_dz_half))
    });
    let (x0, x1) = range_of(s.iter().map(|e| e.n2p()));
    series.push(guide("∝ (N²P)^0.5", 0.7, 0.5, x0.max(1.0).min(x1), x1));
    Ok(Figure {
        name: "fig06-excess-contacts".into(),
        paper_label: "PREr-graphs-F2b-dZscaling".into(),
        title: "Excess contacts".into(),
        caption: format!(
            "Mean excess contacts N·Δz/2 = N_c − 2N' (N' non-rattlers) vs N²P, one colour per N \
             ({} packings). Dashed: slope ½ (the high-pressure branch).",
            members(&all(s))
        ),
        panels: vec![Panel {
            x_label: "N²P".into(),
            y_label: "N·Δz/2".into(),
            x_log: true,
            y_log: true,
            series,
            legend: Corner::UpperLeft,
            ..Default::default()
        }],
        cols: 1,
    })
}

/// Fig. 7: σcc vs P/N.
pub fn fig07(s: &[EnsembleSummary]) -> FigResult {
    if s.iter().all(|e| !e.sigma_cc.is_finite()) {
        return Err("no first changes with a stress".into());
    }
    let mut series = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        Some((e.p / e.n, e.sigma_cc))
    });
    let (x0, x1) = range_of(s.iter().map(|e| e.p / e.n));
    let c = stats::median(
        &s.iter()
            .filter(|e| e.sigma_cc > 0.0)
            .map(|e| e.sigma_cc / (e.p / e.n))
            .collect::<Vec<_>>(),
    );
    if c.is_finite() {
        series.push(guide("∝ P/N", c, 1.0, x0, x1));
    }
    Ok(Figure {
        name: "fig07-sigma-cc".into(),
        paper_label: "scaling-sigma".into(),
        title: "Shear stress at the first contact change".into(),
        caption: format!(
            "σcc = mean shear stress σxy just before the first change (k; rattler-joining events \
             excluded) vs P/N, one colour per N ({} packings). Dashed: σcc ∝ P/N through the median \
             ratio.",
            members(&all(s))
        ),
        panels: vec![Panel {
            x_label: "P/N (k)".into(),
            y_label: "σcc (k)".into(),
            x_log: true,
            y_log: true,
            series,
            legend: Corner::UpperLeft,
            ..Default::default()
        }],
        cols: 1,
    })
}

/// Outliers of γ*_LR/γ* outside [lo, hi], as "N, P: ratio" strings.
fn lr_outliers(s: &[EnsembleSummary], lo: f64, hi: f64) -> Vec<String> {
    let mut v = Vec::new();
    for e in s {
        for r in &e.lr_ratio {
            if *r < lo || *r > hi {
                v.push(format!("N = {}, P = {:.1e}: {:.3}", e.key.n, e.p, r));
            }
        }
    }
    v
}

/// Fig. 9: PDFs of γ*_LR/γ*_DNS per N at the lowest and highest P; fraction of right pairs.
pub fn fig09(s: &[EnsembleSummary]) -> FigResult {
    let ps = pressures(s);
    if s.iter().all(|e| e.lr_ratio.is_empty()) {
        return Err(
            "no members with both a simulated first change and a linear-response prediction".into(),
        );
    }
    // window: the 1–99 % range of all ratios, symmetric about 1
    let pooled: Vec<f64> = s.iter().flat_map(|e| e.lr_ratio.iter().copied()).collect();
    let w = ((stats::quantile(&pooled, 0.01) - 1.0)
        .abs()
        .max((stats::quantile(&pooled, 0.99) - 1.0).abs())
        * 1.2)
        .clamp(0.03, 0.5);
    let w = (w * 100.0).ceil() / 100.0;
    let (lo, hi) = (1.0 - w, 1.0 + w);
    let edges = stats::linear_edges(lo, hi, 50);
    let panel = |p: f64, tag: &str| -> Panel {
        let ens: Vec<&EnsembleSummary> = s.iter().filter(|e| e.p == p).collect();
        let k = sizes(s).len();
        let series = ens
            .iter()
            .filter(|e| e.lr_ratio.len() >= 3)
            .map(|e| {
                let i = sizes(s).iter().position(|n| *n == e.key.n).unwrap_or(0);
                Series::new(
                    format!("N = {}: σ = {:.3}", e.key.n, stats::std_dev(&e.lr_ratio)),
                    palette(i, k),
                    Style::Step,
                    stats::density(&e.lr_ratio, &edges),
                )
            })
            .collect();
        Panel {
            title: format!("{tag} {}", p_label(p)),
            x_label: "γ*_LR / γ*_DNS".into(),
            y_label: "PDF".into(),
            series,
            legend: Corner::UpperLeft,
            ..Default::default()
        }
    };
    let right = Panel {
        title: "(c) linear response finds the pair".into(),
        x_label: "N²P".into(),
        y_label: "fraction of right pairs".into(),
        x_log: true,
        y_range: Some((0.0, 1.05)),
        series: per_n(s, Style::Points(Marker::Dot, 4), |e| {
            (e.lr_pairs > 0).then(|| (e.n2p(), e.lr_right as f64 / e.lr_pairs as f64))
        }),
        ..Default::default()
    };
    let out = lr_outliers(s, lo, hi);
    let excl: usize = s.iter().map(|e| e.lr_excluded_rattler).sum();
    let used: usize = s.iter().map(|e| e.lr_ratio.len()).sum();
    let list = if out.is_empty() {
        "none".to_string()
    } else if out.len() > 12 {
        format!("{} (first 12: {})", out.len(), out[..12].join("; "))
    } else {
        out.join("; ")
    };
    Ok(Figure {
        name: "fig09-lr-vs-dns".into(),
        paper_label: "gammalr_vs_gammamd_pdf".into(),
        title: "Linear response predicts the first change".into(),
        caption: format!(
            "Histogram densities of γ*_LR/γ*_DNS per N at (a) the lowest and (b) the highest \
             pressure, with γ*_LR = min(γ*_bk, γ*_mk) from linear response of the unstrained \
             packing and γ*_DNS the simulated first change; σ in the legend is the sample \
             standard deviation over ordinary events ({used} members in all ensembles). Excluded: \
             {excl} first changes by a rattler joining the network (linear response cannot predict \
             them: a rattler's position is arbitrary). Outliers outside [{lo}, {hi}] (counted in \
             σ, outside the plotted window): {list}. (c) Fraction of members whose predicted pair \
             is among the pairs changed in the simulated first change."
        ),
        panels: vec![panel(ps[0], "(a)"), panel(ps[ps.len() - 1], "(b)"), right],
        cols: 3,
    })
}

/// Fig. 13: G1/G0 distributions, fraction G1 < 0, robust width vs N²P·log10(N)^−0.7.
pub fn fig13(s: &[EnsembleSummary]) -> (FigResult, Option<stats::RangeFit>) {
    let with: Vec<&EnsembleSummary> = s.iter().filter(|e| e.g_ratio.len() >= 3).collect();
    if with.is_empty() {
        return (
            Err("no first changes with G after the change and G0 (linear response)".into()),
            None,
        );
    }
    // distributions of four ensembles spread over N²P log
    let mut sorted = with.clone();
    sorted.sort_by(|a, b| a.n2p_log().total_cmp(&b.n2p_log()));
    let picks: Vec<&EnsembleSummary> = if sorted.len() <= 4 {
        sorted.clone()
    } else {
        (0..4).map(|k| sorted[k * (sorted.len() - 1) / 3]).collect()
    };
    let edges = stats::linear_edges(-1.0, 2.0, 60);
    let hist = Panel {
        title: "(a) PDF of G1/G0".into(),
        x_label: "G1/G0".into(),
        y_label: "PDF".into(),
        series: picks
            .iter()
            .enumerate()
            .map(|(i, e)| {
                Series::new(
                    format!("N = {}, {} (x = {:.2})", e.key.n, p_label(e.p), e.n2p_log()),
                    palette(i, picks.len()),
                    Style::Step,
                    stats::density(&e.g_ratio, &edges),
                )
            })
            .collect(),
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    let neg = Panel {
        title: "(b) fraction G1 < 0".into(),
        legend: Corner::UpperLeft,
        x_label: "N²P·log10(N)^−0.7".into(),
        y_label: "Pr(G1 < 0)".into(),
        x_log: true,
        series: per_n(s, Style::Points(Marker::Dot, 4), |e| {
            (e.g_ratio.len() >= 3).then(|| {
                (
                    e.n2p_log(),
                    e.g_ratio.iter().filter(|g| **g < 0.0).count() as f64 / e.g_ratio.len() as f64,
                )
            })
        }),
        ..Default::default()
    };
    let pts: Vec<(f64, f64)> = with
        .iter()
        .map(|e| (e.n2p_log(), stats::robust_width(&e.g_ratio)))
        .collect();
    let fit = stats::fit_range_variation(&pts, (3.0, f64::INFINITY), 200, 13).ok();
    let mut series = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.g_ratio.len() >= 3).then(|| (e.n2p_log(), stats::robust_width(&e.g_ratio)))
    });
    let fit_text = match &fit {
        Some(f) => {
            let (x0, x1) = range_of(pts.iter().map(|p| p.0).filter(|x| *x >= 3.0));
            series.push(Series::new(
                format!("fit ∝ x^{:.2}", f.fit.exponent),
                colors::BLACK,
                Style::Line,
                (0..=10)
                    .map(|k| {
                        let x = x0 * (x1 / x0).powf(k as f64 / 10.0);
                        (x, f.fit.eval(x))
                    })
                    .collect(),
            ));
            format!(
                "Fit for x ≥ 3 (above the peak of fluctuations at x ≈ 1): S ∝ x^β with β = {:.3} ± {:.3} (fit-range variation by a decade; \
                 bootstrap ± {:.3}; {} ensembles); the paper: β = −0.35 ± 0.01.",
                f.fit.exponent, f.exponent_spread, f.exponent_bootstrap_se, f.fit.points
            )
        }
        None => "Too few ensembles with x ≥ 3 for a power-law fit.".into(),
    };
    let width = Panel {
        title: "(c) robust width of G1/G0".into(),
        legend: Corner::UpperLeft,
        x_label: "x = N²P·log10(N)^−0.7".into(),
        y_label: "S(G1/G0)".into(),
        x_log: true,
        y_log: true,
        series,
        ..Default::default()
    };
    let total: usize = with.iter().map(|e| e.g_ratio.len()).sum();
    (
        Ok(Figure {
            name: "fig13-g1-over-g0".into(),
            paper_label: "G1-G0-histograms, G1-lt-0-fraction, G1-G0-stddev".into(),
            title: "Shear modulus after the first change".into(),
            caption: format!(
                "G1/G0: the shear modulus just after the first change (linear response on the \
                 post-change packing) over that of the unstrained packing, {total} members. (a) \
                 Histogram densities for four ensembles across the range of N²P·log10(N)^−0.7 \
                 (window −1…2; values outside count in the normalisation). (b) Fraction with G1 < 0. \
                 (c) Robust width S = half the 16–84 % width (the tails of G1/G0 are heavy, so the \
                 standard deviation is not used). {fit_text}"
            ),
            panels: vec![hist, neg, width],
            cols: 3,
        }),
        fit,
    )
}

/// Branch fits of F(x) = N²γcc vs x = N^1.8·P (the paper's fig. 12).
#[derive(Clone, Copy, Debug)]
pub struct BranchFits {
    /// Lower branch (x < 0.1).
    pub lower: Option<stats::RangeFit>,
    /// Upper branch (x > 10).
    pub upper: Option<stats::RangeFit>,
}

/// Fig. 12: power-law fits of both branches, residuals, log vs power-law corrections.
pub fn fig12(s: &[EnsembleSummary]) -> (FigResult, BranchFits) {
    let pts: Vec<(f64, f64)> = s
        .iter()
        .filter(|e| e.gamma_cc.is_finite() && e.gamma_cc > 0.0)
        .map(|e| (e.n.powf(1.8) * e.p, e.n * e.n * e.gamma_cc))
        .collect();
    let lower = stats::fit_range_variation(&pts, (0.0, 0.1), 200, 121).ok();
    let upper = stats::fit_range_variation(&pts, (10.0, f64::INFINITY), 200, 122).ok();
    let fits = BranchFits { lower, upper };
    if lower.is_none() && upper.is_none() {
        return (
            Err("fewer than 3 ensembles on either branch (N^1.8·P < 0.1 or > 10)".into()),
            fits,
        );
    }
    let mut series = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.gamma_cc > 0.0).then(|| (e.n.powf(1.8) * e.p, e.n * e.n * e.gamma_cc))
    });
    let mut resid = Vec::new();
    let mut text = Vec::new();
    for (name, f, col) in [
        ("lower", lower, colors::BLUE),
        ("upper", upper, colors::RED),
    ] {
        let Some(f) = f else {
            text.push(format!("{name} branch: too few ensembles"));
            continue;
        };
        let inside: Vec<&(f64, f64)> = pts
            .iter()
            .filter(|(x, _)| *x >= f.window.0 && *x <= f.window.1)
            .collect();
        let (x0, x1) = range_of(inside.iter().map(|p| p.0));
        series.push(Series::new(
            format!("{name}: {:.2}·x^{:.2}", f.fit.prefactor, f.fit.exponent),
            col,
            Style::Line,
            (0..=10)
                .map(|k| {
                    let x = x0 * (x1 / x0).powf(k as f64 / 10.0);
                    (x, f.fit.eval(x))
                })
                .collect(),
        ));
        let mut r: Vec<(f64, f64)> = pts
            .iter()
            .map(|(x, y)| (*x, y / x.powf(f.fit.exponent)))
            .collect();
        r.sort_by(|a, b| a.0.total_cmp(&b.0));
        resid.push(Series::new(
            format!("F(x)/x^{:.2}", f.fit.exponent),
            col,
            Style::Points(Marker::Dot, 3),
            r,
        ));
        text.push(format!(
            "{name} branch ({} ensembles): F = ({:.2} ± {:.2})·x^({:.3} ± {:.3}) (fit-range \
             variation by a decade; bootstrap ± {:.3}; covariance ± {:.3})",
            f.fit.points,
            f.fit.prefactor,
            f.prefactor_spread,
            f.fit.exponent,
            f.exponent_spread,
            f.exponent_bootstrap_se,
            f.fit.exponent_se
        ));
    }
    let ns: Vec<f64> = (0..=40)
        .map(|k| 16.0 * 2f64.powf(k as f64 * 0.25))
        .collect();
    let corr = Panel {
        title: "(c) corrections c(N)".into(),
        x_label: "N".into(),
        y_label: "c(N)".into(),
        x_log: true,
        y_log: true,
        series: vec![
            Series::new(
                "log10(N)^−0.7",
                colors::BLUE,
                Style::Line,
                ns.iter().map(|n| (*n, n.log10().powf(-0.7))).collect(),
            ),
            Series::new(
                "N^−0.2",
                colors::RED,
                Style::Dashed,
                ns.iter().map(|n| (*n, n.powf(-0.2))).collect(),
            ),
            Series::new(
                "ratio",
                colors::BLACK,
                Style::Points(Marker::Dot, 2),
                ns.iter()
                    .map(|n| (*n, n.log10().powf(-0.7) / n.powf(-0.2)))
                    .collect(),
            ),
        ],
        ..Default::default()
    };
    (
        Ok(Figure {
            name: "fig12-branch-fits".into(),
            paper_label: "gammacc-vs-N2P-fitting-power-law, -residue, -Npwr-vs-logNpwr".into(),
            title: "Power-law fits of the two branches".into(),
            caption: format!(
                "(a) F(x) = N²γcc vs x = N^1.8·P with least-squares power laws in log–log on the \
                 lower (x < 0.1) and upper (x > 10) branches; {}. The paper: lower 2.7·x^1.00, \
                 upper 1.7·x^0.50. (b) Residuals F(x)/x^β. (c) The log correction \
                 log10(N)^−0.7, the power-law correction N^−0.2 and their ratio. {} packings.",
                text.join("; "),
                members(&all(s))
            ),
            panels: vec![
                Panel {
                    title: "(a) F(x) = N²γcc".into(),
                    x_label: "x = N^1.8·P".into(),
                    y_label: "N²γcc".into(),
                    x_log: true,
                    y_log: true,
                    series,
                    ..Default::default()
                },
                Panel {
                    title: "(b) residuals".into(),
                    x_label: "x = N^1.8·P".into(),
                    y_label: "F(x)/x^β".into(),
                    x_log: true,
                    y_log: true,
                    series: resid,
                    ..Default::default()
                },
                corr,
            ],
            cols: 3,
        }),
        fits,
    )
}

/// The (q, r) grid of the paper: q = 1.8…2.2, r = 1.6…2.0 in steps of 0.1.
pub fn qr_grid(s: &[EnsembleSummary]) -> Vec<(f64, f64, f64)> {
    let pts: Vec<stats::CollapsePoint> = s
        .iter()
        .filter(|e| e.gamma_cc.is_finite() && e.gamma_cc > 0.0)
        .map(|e| stats::CollapsePoint {
            n: e.n,
            p: e.p,
            y: e.gamma_cc,
        })
        .collect();
    let qs: Vec<f64> = (0..5).map(|k| 1.8 + 0.1 * k as f64).collect();
    let rs: Vec<f64> = (0..5).map(|k| 1.6 + 0.1 * k as f64).collect();
    stats::collapse_grid(&pts, &qs, &rs)
}

/// Fig. 11: ℵ over the (q, r) grid and the best collapse.
pub fn fig11(s: &[EnsembleSummary]) -> FigResult {
    if sizes(s).len() < 2 {
        return Err("one system size only: collapses over N need at least two".into());
    }
    let grid = qr_grid(s);
    let best = stats::best_collapse(&grid).ok_or("empty grid")?;
    let qs: Vec<f64> = (0..5).map(|k| 1.8 + 0.1 * k as f64).collect();
    let lines: Vec<Series> = qs
        .iter()
        .enumerate()
        .map(|(i, &q)| {
            Series::new(
                format!("q = {q:.1}"),
                palette(i, qs.len()),
                Style::Points(Marker::Dot, 4),
                grid.iter()
                    .filter(|g| (g.0 - q).abs() < 1e-9)
                    .map(|g| (g.1, g.2))
                    .collect(),
            )
        })
        .collect();
    let mut bestser = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.gamma_cc > 0.0).then(|| (e.n.powf(best.1) * e.p, e.n.powf(best.0) * e.gamma_cc))
    });
    bestser.retain(|x| !x.points.is_empty());
    Ok(Figure {
        name: "fig11-qr-collapses".into(),
        paper_label: "alternate-scaling-collapses".into(),
        title: "Which exponents collapse γcc best?".into(),
        caption: format!(
            "(a) Collapse quality ℵ of N^q·γcc vs N^r·P over q = 1.8…2.2, r = 1.6…2.0; (b) the \
             best collapse, q = {:.1}, r = {:.1}, ℵ = {:.3} (the paper: q = 2, r = 1.8, ℵ = 0.32; \
             with the log correction 0.37). γcc = arithmetic mean of γ* per ensemble, {} packings. \
             The table of ℵ is in the CSV.",
            best.0,
            best.1,
            best.2,
            members(&all(s))
        ),
        panels: vec![
            Panel {
                title: "(a) ℵ(q, r)".into(),
                x_label: "r".into(),
                y_range: Some((0.0, 1.6 * grid.iter().map(|g| g.2).fold(1e-3, f64::max))),
                y_label: "ℵ (decades²)".into(),
                series: lines,
                legend: Corner::UpperLeft,
                ..Default::default()
            },
            Panel {
                title: format!("(b) N^{:.1}·γcc vs N^{:.1}·P", best.0, best.1),
                x_label: format!("N^{:.1}·P", best.1),
                y_label: format!("N^{:.1}·γcc", best.0),
                x_log: true,
                y_log: true,
                series: bestser,
                legend: Corner::UpperLeft,
                ..Default::default()
            },
        ],
        cols: 2,
    })
}

/// Fig. 10: γbk^LR and γmk^LR collapsed; inset P_mk^LR = 1/(1 + γmk/γbk).
pub fn fig10(s: &[EnsembleSummary]) -> FigResult {
    if s.iter()
        .all(|e| !e.gamma_bk_lr.is_finite() && !e.gamma_mk_lr.is_finite())
    {
        return Err("no linear-response predictions".into());
    }
    let mk = |x: &dyn Fn(&EnsembleSummary) -> f64, title: &str, xl: &str| -> Panel {
        let mut series = Vec::new();
        for (mut se, lab) in per_n(s, Style::Points(Marker::TriangleDown, 5), |e| {
            Some((x(e), e.n * e.n * e.gamma_bk_lr))
        })
        .into_iter()
        .zip(std::iter::repeat("bk"))
        .chain(
            per_n(s, Style::Points(Marker::TriangleUp, 4), |e| {
                Some((x(e), e.n * e.n * e.gamma_mk_lr))
            })
            .into_iter()
            .zip(std::iter::repeat("mk")),
        ) {
            se.label = format!("{} {lab}", se.label);
            series.push(se);
        }
        Panel {
            title: title.into(),
            x_label: xl.into(),
            y_label: "N²γ (LR)".into(),
            x_log: true,
            y_log: true,
            series,
            legend: Corner::LowerRight,
            ..Default::default()
        }
    };
    let mut b = mk(
        &|e| e.n2p_log(),
        "(b) with log correction",
        "N²P·log10(N)^−0.7",
    );
    b.legend = Corner::UpperLeft;
    b.series.iter_mut().for_each(|x| x.label.clear());
    b.inset = Some(Box::new(Panel {
        x_label: "N²P·log10(N)^−0.7".into(),
        y_label: "P_mk^LR".into(),
        x_log: true,
        y_log: true,
        series: unlabelled(per_n(s, Style::Points(Marker::Dot, 3), |e| {
            Some((e.n2p_log(), 1.0 / (1.0 + e.gamma_mk_lr / e.gamma_bk_lr)))
        })),
        ..Default::default()
    }));
    b.inset_upper_left = false;
    Ok(Figure {
        name: "fig10-lr-ensemble-averages".into(),
        paper_label: "lr-ensemble-averages-N2P, lr-ensemble-averages-N2Plog".into(),
        title: "First break and first make from linear response".into(),
        caption: format!(
            "Ensemble means γbk^LR = ⟨γ*_bk^LR⟩ (▽) and γmk^LR = ⟨γ*_mk^LR⟩ (△) from linear \
             response of the unstrained packings, N²γ vs (a) N²P and (b) N²P·log10(N)^−0.7. \
             Inset: P_mk^LR = 1/(1 + γmk/γbk). {} packings.",
            members(&all(s))
        ),
        panels: vec![mk(&|e| e.n2p(), "(a) vs N²P", "N²P"), b],
        cols: 2,
    })
}

/// Fig. 8: S_Q and the width of λ over (N, P).
pub fn fig08(s: &[EnsembleSummary], groups: &[crate::data::Ensemble<'_>]) -> FigResult {
    if s.iter().all(|e| e.q.len() < 3) {
        return Err("no fits of σxy(γ) before the first change (Q, λ) in the tables".into());
    }
    let sq = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.q.len() >= 3).then(|| (e.p, stats::robust_width(&e.q)))
    });
    let sl = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.lambda.len() >= 3).then(|| (e.p, stats::robust_width(&e.lambda)))
    });
    Ok(Figure {
        name: "fig08-nonlinearity".into(),
        paper_label: "linres-stress-response-scaling-N-P".into(),
        title: "How linear is the stress before the first change?".into(),
        caption: format!(
            "Top: stress response of two packings of the smallest N at the highest P, the member of \
             median |Q| and the one of largest |Q|: relaxed σxy − σxy(0) before the first change \
             (×), the fit G2·γ + λ·γ² (solid), its linear part G2·γ (dashed) and linear response \
             G_LR·γ (green); grey: γ*. Bottom: from that fit for every member, \
             (c) S_Q, half the 16–84 % width of Q = λγ*/G2, and (d) half the 16–84 % width of λ \
             (k), vs P, one colour per N ({} packings with a fit). Robust widths, because Q has \
             heavy tails and no second moment.",
            s.iter().map(|e| e.q.len()).sum::<usize>()
        ),
        panels: vec![
            stress_example(groups, false),
            stress_example(groups, true),
            Panel {
                title: "(c) S_Q".into(),
                x_label: "P (k)".into(),
                y_label: "S_Q".into(),
                x_log: true,
                y_log: true,
                series: sq,
                legend: Corner::UpperLeft,
                ..Default::default()
            },
            Panel {
                title: "(d) width of λ".into(),
                x_label: "P (k)".into(),
                y_label: "S_λ (k)".into(),
                x_log: true,
                y_log: true,
                series: sl,
                ..Default::default()
            },
        ],
        cols: 2,
    })
}

/// A stress-response example: the member of median (or largest) |Q| of the smallest N at the
/// highest P.
fn stress_example(groups: &[crate::data::Ensemble<'_>], extreme: bool) -> Panel {
    let n_min = groups.iter().map(|e| e.key.n).min().unwrap_or(0);
    let ens = groups
        .iter()
        .filter(|e| e.key.n == n_min)
        .max_by(|a, b| a.p0().total_cmp(&b.p0()));
    let mut cands: Vec<&crate::data::Member<'_>> = ens
        .map(|e| {
            e.members
                .iter()
                .filter(|m| {
                    m.stress.len() >= 3
                        && m.packing
                            .is_some_and(|p| p.q.is_finite() && p.g2.is_finite())
                        && m.first().is_some()
                })
                .collect()
        })
        .unwrap_or_default();
    cands.sort_by(|a, b| {
        let qa = a.packing.map_or(0.0, |p| p.q.abs());
        let qb = b.packing.map_or(0.0, |p| p.q.abs());
        qa.total_cmp(&qb)
    });
    let pick = if extreme {
        cands.last()
    } else {
        cands.get(cands.len() / 2)
    };
    let Some(m) = pick else {
        return Panel {
            title: "no stress points".into(),
            ..Default::default()
        };
    };
    let p = m.packing.expect("filtered");
    let s0 = m.stress[0].sigma_xy;
    let gs = m.first().expect("filtered").gamma_after;
    let pts: Vec<(f64, f64)> = m
        .stress
        .iter()
        .map(|s| (s.gamma, s.sigma_xy - s0))
        .collect();
    let curve = |f: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        (0..=20)
            .map(|k| {
                let x = gs * k as f64 / 20.0;
                (x, f(x))
            })
            .collect()
    };
    let glr = m.response0.map_or(f64::NAN, |r| r.g);
    let fit = curve(&|x| p.g2 * x + p.lambda * x * x);
    let lin = curve(&|x| p.g2 * x);
    let lr = curve(&|x| glr * x);
    let ys = || {
        pts.iter()
            .chain(&fit)
            .chain(&lin)
            .chain(&lr)
            .map(|p| p.1)
            .filter(|v| v.is_finite())
    };
    let ymax = ys().fold(0.0, f64::max);
    let ymin = ys().fold(0.0, f64::min);
    Panel {
        title: format!(
            "{} N = {}, P = {:.0e}: Q = {:.3}",
            if extreme {
                "(b) largest |Q|,"
            } else {
                "(a) typical,"
            },
            p.key.n,
            p.key.p0,
            p.q
        ),
        x_label: "γ (strain)".into(),
        y_label: "σxy − σxy(0) (k)".into(),
        series: vec![
            Series::new("DNS", colors::RED, Style::Points(Marker::Cross, 5), pts),
            Series::new("G2·γ + λ·γ²", colors::BLUE, Style::Line, fit),
            Series::new("G2·γ", colors::BLACK, Style::Dashed, lin),
            Series::new("G_LR·γ", colors::GREEN, Style::Dashed, lr),
            Series::new("", colors::GREY, Style::Line, vec![(gs, ymin), (gs, ymax)]),
        ],
        legend: Corner::UpperLeft,
        ..Default::default()
    }
}

/// Fig. 15: extremal statistics: pooled CDF, γ_dist/γbk, synthetic ensembles.
pub fn fig15(s: &[EnsembleSummary]) -> FigResult {
    let with: Vec<&EnsembleSummary> = s.iter().filter(|e| e.pool_bk.len() >= 10).collect();
    if with.is_empty() {
        return Err("no per-contact breaking strains (contacts table) in the study".into());
    }
    // showcase: the largest N at the highest P
    let show = with
        .iter()
        .max_by(|a, b| {
            (a.key.n, a.p)
                .partial_cmp(&(b.key.n, b.p))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .copied()
        .ok_or("no ensembles")?;
    let cdf = Panel {
        title: format!(
            "(a) pooled CDF of γij†, N = {}, {}",
            show.key.n,
            p_label(show.p)
        ),
        x_label: "γij† (strain)".into(),
        y_label: "Pr(γij† < γ)".into(),
        x_log: true,
        y_log: true,
        series: vec![
            Series::new(
                "all contacts",
                colors::BLACK,
                Style::Step,
                Ecdf::new(&show.pool_bk).cdf_points(500),
            ),
            Series::new(
                format!("γ_dist = {:.2e}", show.gamma_dist),
                colors::BLUE,
                Style::Line,
                vec![
                    (
                        show.gamma_dist,
                        1e-6f64.max(0.1 / show.pool_bk.len() as f64),
                    ),
                    (show.gamma_dist, 1.0),
                ],
            ),
            Series::new(
                format!("γbk^LR = {:.2e}", show.gamma_bk_lr),
                colors::RED,
                Style::Dashed,
                vec![
                    (
                        show.gamma_bk_lr,
                        1e-6f64.max(0.1 / show.pool_bk.len() as f64),
                    ),
                    (show.gamma_bk_lr, 1.0),
                ],
            ),
        ],
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    let ratio = Panel {
        title: "(c) γ_dist / γbk^LR".into(),
        x_label: "N²P·log10(N)^−0.7".into(),
        y_label: "γ_dist/γbk^LR".into(),
        x_log: true,
        series: per_n(s, Style::Points(Marker::Dot, 4), |e| {
            (e.pool_bk.len() >= 10).then(|| (e.n2p_log(), e.gamma_dist / e.gamma_bk_lr))
        }),
        ..Default::default()
    };
    let mut sc = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.pool_bk.len() >= 10).then(|| (e.n2p_log(), e.n * e.n * e.gamma_dist))
    });
    let mut bg: Vec<(f64, f64)> = s
        .iter()
        .filter(|e| e.gamma_bk_lr.is_finite())
        .map(|e| (e.n2p_log(), e.n * e.n * e.gamma_bk_lr))
        .collect();
    bg.sort_by(|a, b| a.0.total_cmp(&b.0));
    sc.insert(
        0,
        Series::new(
            "N²γbk^LR",
            (200, 200, 200),
            Style::Points(Marker::Dot, 6),
            bg,
        ),
    );
    let scaling = Panel {
        title: "(b) N²γ_dist".into(),
        x_label: "N²P·log10(N)^−0.7".into(),
        y_label: "N²γ_dist".into(),
        x_log: true,
        y_log: true,
        series: sc,
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    // synthetic ensembles from the showcase pool
    let nbk = show.mean_n_bk.round().max(1.0) as usize;
    let nsys = 1000;
    let kinds = [
        ("uncorrelated", SyntheticKind::Uncorrelated, colors::BLACK),
        (
            "per-system scale",
            SyntheticKind::PerSystemScale,
            colors::PURPLE,
        ),
        (
            "one weak contact",
            SyntheticKind::OneWeakContact { factor: 1e3 },
            colors::BLUE,
        ),
    ];
    let thin = |v: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        let step = v.len().div_ceil(300).max(1);
        v.into_iter()
            .step_by(step)
            .filter(|p| p.1 > 0.0 && p.0 > 0.0)
            .collect()
    };
    let mut syn = Vec::new();
    let mut syn_r = Vec::new();
    for (k, (name, kind, col)) in kinds.iter().enumerate() {
        let sys = stats::synthetic_extremal(&show.pool_bk, nbk, nsys, *kind, 1500 + k as u64);
        syn.push(Series::new(
            format!("synthetic, {name}"),
            *col,
            Style::Dashed,
            thin(stats::minima_vs_pooled(&sys)),
        ));
        syn_r.push(Series::new(
            format!("synthetic, {name}"),
            *col,
            Style::Dashed,
            thin(stats::minima_vs_pooled(&stats::rescale_per_system(&sys))),
        ));
    }
    // the data: corner ensembles
    let mut corners: Vec<&EnsembleSummary> = Vec::new();
    for e in [
        with.iter()
            .min_by(|a, b| (a.key.n, a.p).partial_cmp(&(b.key.n, b.p)).unwrap()),
        with.iter()
            .max_by(|a, b| (a.key.n, a.p).partial_cmp(&(b.key.n, b.p)).unwrap()),
    ]
    .into_iter()
    .flatten()
    {
        if !corners.iter().any(|c| c.key == e.key) {
            corners.push(e);
        }
    }
    for (i, e) in corners.iter().enumerate() {
        let col = palette(i, corners.len().max(2));
        let lab = format!("data N = {}, {}", e.key.n, p_label(e.p));
        syn.push(Series::new(
            lab.clone(),
            col,
            Style::Line,
            thin(stats::minima_vs_pooled(&e.per_member_bk)),
        ));
        syn_r.push(Series::new(
            lab,
            col,
            Style::Line,
            thin(stats::minima_vs_pooled(&stats::rescale_per_system(
                &e.per_member_bk,
            ))),
        ));
    }
    let expo: Vec<(f64, f64)> = (0..=40)
        .map(|k| (k as f64 * 0.15, (-(k as f64) * 0.15).exp()))
        .collect();
    syn.push(Series::new(
        "exp(−x)",
        colors::GREY,
        Style::Line,
        expo.clone(),
    ));
    syn_r.push(Series::new("exp(−x)", colors::GREY, Style::Line, expo));
    let pan = |t: &str, series: Vec<Series>| Panel {
        title: t.into(),
        x_label: "x = ⟨N_bk⟩·Pr(γij < γ)".into(),
        y_label: "Pr(γ* ≥ γ)".into(),
        y_log: true,
        x_range: Some((0.0, 6.0)),
        y_range: Some((1e-3, 1.1)),
        series,
        ..Default::default()
    };
    Ok(Figure {
        name: "fig15-extremal".into(),
        paper_label: "cdf-extremal, scaling-extremal-via-cdf(-ratio), weakest-two".into(),
        title: "Extremal statistics of contact breaking".into(),
        caption: format!(
            "(a) Pooled empirical CDF of the positive breaking strains γij† (linear response) of \
             every contact of every packing of N = {}, P = {:.1e} ({} packings, ⟨N_bk⟩ = {:.1}); \
             γ_dist solves Pr(γij† < γ_dist) = 1/⟨N_bk⟩; γbk^LR is the mean per-packing minimum. \
             (b) N²γ_dist for every ensemble with contacts (grey: N²γbk^LR) and (c) the ratio \
             γ_dist/γbk^LR. (d) Survival function of the \
             per-system minima vs ⟨N_bk⟩ times the pooled CDF, for {nsys} bootstrapped synthetic \
             systems of {nbk} strains drawn from (a)'s pool (seeded): uncorrelated, with a per-system \
             scale ~ U(0, 1), and with one strain per system divided by 10³; solid: the study's \
             packings. (e) The same with every strain divided by its system's mean.",
            show.key.n,
            show.p,
            show.members,
            show.mean_n_bk
        ),
        panels: vec![
            cdf,
            scaling,
            ratio,
            pan("(d) minima vs pooled CDF", syn),
            pan("(e) rescaled per system", syn_r),
        ],
        cols: 3,
    })
}

/// Rescaled PDFs of u∥ or u⊥ for the showcase N at the lowest, a middle and the highest P.
fn u_pdf(s: &[EnsembleSummary], par: bool) -> Panel {
    let n = showcase_n(s).unwrap_or(0);
    let ens: Vec<&EnsembleSummary> = of_n(s, n).into_iter().filter(|e| e.contacts > 1).collect();
    let picks: Vec<&EnsembleSummary> = match ens.len() {
        0 => vec![],
        1 | 2 => ens.clone(),
        k => vec![ens[0], ens[k / 2], ens[k - 1]],
    };
    let edges = if par {
        stats::linear_edges(-4.0, 4.0, 60)
    } else {
        stats::linear_edges(0.0, 5.0, 50)
    };
    let series = picks
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let (u, sd) = if par {
                (&e.u_par, e.sigma_par)
            } else {
                (&e.u_perp, e.sigma_perp)
            };
            let x: Vec<f64> = u.iter().map(|v| v / sd).collect();
            Series::new(
                format!("{}: σ = {}", p_label(e.p), crate::plot::short_num(sd)),
                palette(i, picks.len().max(2)),
                Style::Step,
                stats::density(&x, &edges),
            )
        })
        .collect();
    let (t, xl) = if par {
        (format!("(a) PDF of u∥/σ∥, N = {n}"), "u∥/σ∥")
    } else {
        (format!("(b) PDF of u⊥/σ⊥, N = {n}"), "u⊥/σ⊥")
    };
    Panel {
        title: t,
        x_label: xl.into(),
        y_label: "PDF".into(),
        y_log: true,
        series,
        legend: if par {
            Corner::LowerRight
        } else {
            Corner::UpperRight
        },
        ..Default::default()
    }
}

/// Fig. 16: u∥, u⊥ distributions rescaled by their widths; σ∥ and σ⊥ collapses.
pub fn fig16(s: &[EnsembleSummary]) -> FigResult {
    if s.iter().all(|e| e.contacts < 2) {
        return Err("no per-contact u∥, u⊥ (contacts table) in the study".into());
    }
    Ok(Figure {
        name: "fig16-upar-uperp".into(),
        paper_label: "upar-uperp-multi, upar-scaling, uperp-scaling".into(),
        title: "Relative motion of contacting pairs under shear".into(),
        caption: format!(
            "Top: histogram densities of u∥/σ∥ and u⊥/σ⊥ over every contact of every packing, for \
             N = {} at three pressures (σ in the legend, R_s per unit strain). Bottom: standard \
             deviations σ∥ (c, scaled by N^0.5) and σ⊥ (d, scaled by N^−0.5) vs N²P, one colour \
             per N ({} contacts).",
            showcase_n(s).unwrap_or(0),
            s.iter().map(|e| e.contacts).sum::<usize>()
        ),
        panels: vec![
            u_pdf(s, true),
            u_pdf(s, false),
            Panel {
                title: "(c) σ∥".into(),
                x_label: "N²P".into(),
                y_label: "N^0.5·σ∥".into(),
                x_log: true,
                y_log: true,
                series: per_n(s, Style::Points(Marker::Dot, 4), |e| {
                    (e.contacts > 1).then(|| (e.n2p(), e.n.sqrt() * e.sigma_par))
                }),
                legend: Corner::UpperLeft,
                ..Default::default()
            },
            Panel {
                title: "(d) σ⊥".into(),
                x_label: "N²P".into(),
                y_label: "N^−0.5·σ⊥".into(),
                x_log: true,
                y_log: true,
                series: unlabelled_n(s, Style::Points(Marker::Dot, 4), |e| {
                    (e.contacts > 1).then(|| (e.n2p(), e.sigma_perp / e.n.sqrt()))
                }),
                ..Default::default()
            },
        ],
        cols: 2,
    })
}

/// Fig. 17: Schreck et al. and Wyart rescalings with residuals.
pub fn fig17(s: &[EnsembleSummary]) -> FigResult {
    if s.iter().filter(|e| e.gamma_cc > 0.0).count() < 3 {
        return Err("fewer than three ensembles with first changes".into());
    }
    let beta = 1.7;
    let q_c = (beta + 3.0) / 2.0;
    let corey = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.gamma_cc > 0.0).then(|| (e.n2p(), e.n.powf(q_c) * e.gamma_cc))
    });
    let corey_res = per_n(s, Style::Points(Marker::Dot, 3), |e| {
        (e.gamma_cc > 0.0).then(|| (e.n2p(), e.n.powf(q_c) * e.gamma_cc / e.n2p().powf(0.75)))
    });
    let wy = per_n(s, Style::Points(Marker::Dot, 4), |e| {
        (e.gamma_cc > 0.0).then(|| (e.n.powf(1.8) * e.p, e.n.powf(1.95) * e.gamma_cc))
    });
    let wy_res = per_n(s, Style::Points(Marker::Dot, 3), |e| {
        (e.gamma_cc > 0.0).then(|| {
            let x = e.n.powf(1.8) * e.p;
            (x, e.n.powf(1.95) * e.gamma_cc / x)
        })
    });
    let p = |t: &str, xl: &str, yl: &str, series: Vec<Series>| Panel {
        title: t.into(),
        x_label: xl.into(),
        y_label: yl.into(),
        x_log: true,
        y_log: true,
        series,
        legend: Corner::UpperLeft,
        ..Default::default()
    };
    Ok(Figure {
        name: "fig17-alternative-scalings".into(),
        paper_label: "corey-scaling, corey-residue, wyart-scaling, wyart-residue".into(),
        title: "Alternative scaling models".into(),
        caption: format!(
            "(a) N^((β+3)/2)·γcc vs N²P with β = 1.7 (Schreck et al.), (b) its residual against the \
             predicted upper-branch power 0.75; (c) N^1.95·γcc vs N^1.8·P (Wyart: γ ∝ P/N^0.15), (d) \
             residual against x^1. γcc = mean first-change strain; {} packings.",
            members(&all(s))
        ),
        panels: vec![
            p("(a) Schreck et al.", "N²P", "N^2.35·γcc", corey),
            p("(b) residual", "N²P", "N^2.35·γcc / (N²P)^0.75", unlabelled(corey_res)),
            p("(c) Wyart", "N^1.8·P", "N^1.95·γcc", wy),
            p("(d) residual", "N^1.8·P", "N^1.95·γcc / x", unlabelled(wy_res)),
        ],
        cols: 2,
    })
}

/// Fig. 1b: the stress–strain curve of one member with the kink (G0 before, G1 after).
pub fn fig01(groups: &[crate::data::Ensemble<'_>]) -> FigResult {
    let pick = groups
        .iter()
        .flat_map(|e| e.members.iter().map(move |m| (e.key, m)))
        .filter(|(_, m)| {
            m.stress.len() >= 3
                && m.first()
                    .is_some_and(|f| f.g_after.is_finite() && f.gamma_after > 0.0)
        })
        .min_by_key(|(k, _)| ((k.n as i64 - 64).abs(), (k.p0().log10() + 6.0).abs() as i64))
        .ok_or("no member with stress points before its first change and G after it")?;
    let (key, m) = pick;
    let f = m.first().expect("filtered");
    let pts: Vec<(f64, f64)> = m.stress.iter().map(|s| (s.gamma, s.sigma_xy)).collect();
    let s0 = pts[0].1;
    let g0 = m
        .packing
        .map(|p| p.g0)
        .filter(|g| g.is_finite())
        .or(m.response0.map(|r| r.g))
        .unwrap_or(f64::NAN);
    let gs = f.gamma_after;
    let before: Vec<(f64, f64)> = (0..=10)
        .map(|k| {
            let x = gs * k as f64 / 10.0;
            (x, s0 + g0 * x)
        })
        .collect();
    let after: Vec<(f64, f64)> = (0..=10)
        .map(|k| {
            let x = gs * (1.0 + k as f64 / 10.0);
            (x, f.sigma_xy_after + f.g_after * (x - gs))
        })
        .collect();
    let ymax = pts
        .iter()
        .map(|p| p.1)
        .chain(after.iter().map(|p| p.1))
        .fold(f64::NEG_INFINITY, f64::max);
    let ymin = pts
        .iter()
        .map(|p| p.1)
        .chain(after.iter().map(|p| p.1))
        .fold(f64::INFINITY, f64::min);
    Ok(Figure {
        name: "fig01-stress-strain".into(),
        paper_label: "pack-en-stresstrain (b)".into(),
        title: "Stress–strain curve through the first contact change".into(),
        caption: format!(
            "One packing (N = {}, P = {:.1e}, member {}): relaxed σxy(γ) before the first change              (points, stress table), the line σxy(0) + G0·γ with G0 = {} from the simulation, and after              the change ({}, γ* = {:.4e}) the line through σxy just after it with slope G1 = {}              from linear response on the post-change packing.",
            key.n,
            key.p0(),
            m.packing.map_or(0, |p| p.key.index),
            crate::plot::short_num(g0),
            f.kind.as_str(),
            gs,
            crate::plot::short_num(f.g_after)
        ),
        panels: vec![Panel {
            x_label: "γ (strain)".into(),
            y_label: "σxy (k)".into(),
            series: vec![
                Series::new("relaxed states", colors::RED, Style::Points(Marker::Cross, 5), pts),
                Series::new("G0 (before)", colors::BLUE, Style::Line, before),
                Series::new("G1 (after)", colors::GREEN, Style::Line, after),
                Series::new("γ*", colors::GREY, Style::Dashed, vec![(gs, ymin), (gs, ymax)]),
            ],
            legend: Corner::UpperLeft,
            ..Default::default()
        }],
        cols: 1,
    })
}

/// The transition diagram of paths through integer states (N_c, or N_c − 2N', against the
/// number of contact changes): a grey segment per step taken by at least 1 % of the paths,
/// as thick as its conditional probability, and the states as dots in three size classes
/// by the fraction of paths through them.
fn path_diagram(paths: &[Vec<i64>]) -> Vec<Series> {
    use std::collections::BTreeMap;
    let total = paths.len().max(1) as f64;
    let mut nodes: BTreeMap<(usize, i64), usize> = BTreeMap::new();
    let mut edges: BTreeMap<(usize, i64, i64), usize> = BTreeMap::new();
    for p in paths {
        for (c, x) in p.iter().enumerate() {
            *nodes.entry((c, *x)).or_default() += 1;
            if let Some(next) = p.get(c + 1) {
                *edges.entry((c, *x, *next)).or_default() += 1;
            }
        }
    }
    let mut series = Vec::new();
    for ((c, a, b), n) in &edges {
        let prob = *n as f64 / nodes[&(*c, *a)] as f64;
        if (*n as f64) / total < 0.01 {
            continue;
        }
        series.push(Series::new(
            "",
            colors::GREY,
            Style::Thick((1.0 + 7.0 * prob).round() as u32),
            vec![(*c as f64, *a as f64), (*c as f64 + 1.0, *b as f64)],
        ));
    }
    for (lab, lo, hi, size) in [
        ("≥ 30 % of systems", 0.3, 1.1, 9),
        ("5–30 %", 0.05, 0.3, 6),
        ("1–5 %", 0.01, 0.05, 3),
    ] {
        let pts: Vec<(f64, f64)> = nodes
            .iter()
            .filter(|(_, n)| {
                let f = **n as f64 / total;
                f >= lo && f < hi
            })
            .map(|((c, x), _)| (*c as f64, *x as f64))
            .collect();
        series.push(Series::new(
            lab,
            colors::BLUE,
            Style::Points(Marker::Dot, size),
            pts,
        ));
    }
    series
}

/// Fig. 14: N_c against the number of changes, as a transition diagram.
pub fn fig14(groups: &[crate::data::Ensemble<'_>]) -> FigResult {
    let e = groups
        .iter()
        .filter(|e| !e.members.is_empty())
        .max_by(|a, b| {
            let ca = a.members.iter().map(|m| m.events.len()).sum::<usize>() as f64
                / a.members.len() as f64;
            let cb = b.members.iter().map(|m| m.events.len()).sum::<usize>() as f64
                / b.members.len() as f64;
            ca.total_cmp(&cb).then(b.key.cmp(&a.key))
        })
        .ok_or("no ensembles")?;
    let paths: Vec<Vec<u32>> = e
        .members
        .iter()
        .filter_map(|m| {
            let p = m.packing?;
            let mut v = vec![p.contacts];
            v.extend(m.events.iter().map(|x| x.contacts_after));
            Some(v)
        })
        .collect();
    let depth = paths.iter().map(|p| p.len()).max().unwrap_or(0);
    if depth < 4 {
        return Err("no ensemble was sheared through 3 or more contact changes".into());
    }
    let paths: Vec<Vec<i64>> = paths
        .iter()
        .map(|p| p.iter().map(|&c| c as i64).collect())
        .collect();
    let series = path_diagram(&paths);
    Ok(Figure {
        name: "fig14-contact-number-path".into(),
        paper_label: "excess-contacts-N16-lowP".into(),
        title: "Contact number along the shear path".into(),
        caption: format!(
            "N_c (contacts between non-rattlers) against the number of contact changes for N = {},              P = {:.1e} ({} packings, the ensemble with the most changes per member). Marker size:              fraction of systems with that N_c; line width: transition probability from the node              (transitions taken by < 1 % of systems omitted).",
            e.key.n,
            e.key.p0(),
            paths.len()
        ),
        panels: vec![Panel {
            x_label: "number of contact changes".into(),
            y_label: "N_c".into(),
            series,
            legend: Corner::LowerRight,
            ..Default::default()
        }],
        cols: 1,
    })
}

/// Excess contacts N_c − 2N' of a state with `contacts` network contacts and `rattlers`
/// rattlers among `n` disks.
fn excess(n: usize, contacts: u32, rattlers: u32) -> i64 {
    contacts as i64 - 2 * (n as i64 - rattlers as i64)
}

/// One member's path of N_c − 2N' (start, then after each change) and its minimum over the
/// rigid states.
pub type ExcessPath = (Vec<i64>, i64);

/// Per boundary condition (by name), for every member of `ensemble` that was sheared, its
/// [`ExcessPath`].
pub fn boundary_paths(
    data: &crate::data::StudyData,
    ensemble: crate::data::EnsembleKey,
) -> Vec<(crate::data::Boundary, Vec<ExcessPath>)> {
    use std::collections::BTreeMap;
    let starts: BTreeMap<u64, &crate::data::PackingRow> = data
        .packings
        .iter()
        .filter(|p| p.key.ensemble() == ensemble)
        .map(|p| (p.key.index, p))
        .collect();
    data.boundaries
        .iter()
        .map(|b| {
            let mut per: BTreeMap<u64, Vec<&crate::data::PathEvent>> = BTreeMap::new();
            for e in b.events.iter().filter(|e| e.key.ensemble() == ensemble) {
                per.entry(e.key.index).or_default().push(e);
            }
            let paths = starts
                .iter()
                .map(|(idx, p)| {
                    let start = excess(ensemble.n, p.contacts, p.rattlers);
                    let mut path = vec![start];
                    let mut min = start;
                    let mut evs = per.remove(idx).unwrap_or_default();
                    evs.sort_by_key(|e| e.change);
                    for e in evs {
                        let x = excess(ensemble.n, e.contacts_after, e.rattlers_after);
                        path.push(x);
                        if e.rigid {
                            min = min.min(x);
                        }
                    }
                    (path, min)
                })
                .collect();
            (b.boundary, paths)
        })
        .collect()
}

/// The N_c path diagram (as Fig. 14) per shear boundary condition, and the distribution of
/// the minimal N_c − 2N' reached by rigid states, for the ensemble with the most members;
/// only for a study sheared under more than one boundary condition.
pub fn fig_boundaries(data: &crate::data::StudyData) -> FigResult {
    if data.boundaries.len() < 2 {
        return Err(
            "the study shears under one boundary condition only (study key `boundary`)".into(),
        );
    }
    let mut counts: std::collections::BTreeMap<crate::data::EnsembleKey, usize> =
        Default::default();
    for p in &data.packings {
        *counts.entry(p.key.ensemble()).or_default() += 1;
    }
    let ens = counts
        .iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(k, _)| *k)
        .ok_or("no packings")?;
    let all = boundary_paths(data, ens);
    let n_boundaries = all.len();
    let mut panels = Vec::new();
    let mut dist_series = Vec::new();
    let mut table = Vec::new();
    for (k, (name, paths)) in all.iter().enumerate() {
        let total = paths.len().max(1) as f64;
        let series = path_diagram(&paths.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>());
        panels.push(Panel {
            title: name.to_string(),
            x_label: "number of contact changes".into(),
            y_label: "N_c − 2N'".into(),
            series,
            legend: Corner::UpperRight,
            ..Default::default()
        });
        let mut hist: std::collections::BTreeMap<i64, usize> = Default::default();
        for (_, m) in paths {
            *hist.entry(*m).or_default() += 1;
        }
        // boundaries side by side around each integer, so that equal fractions stay visible
        let shift = 0.12 * (k as f64 - 0.5 * (n_boundaries as f64 - 1.0));
        let pts: Vec<(f64, f64)> = hist
            .iter()
            .map(|(x, n)| (*x as f64 + shift, *n as f64 / total))
            .collect();
        table.push(format!(
            "{name}: {}",
            hist.iter()
                .map(|(x, n)| format!("{x:+}: {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        dist_series.push(Series::new(
            name.to_string(),
            [colors::BLUE, colors::RED, colors::GREEN, colors::PURPLE][k % 4],
            Style::Points(Marker::Dot, 7),
            pts,
        ));
    }
    panels.push(Panel {
        title: "minimal N_c − 2N' of rigid states".into(),
        x_label: "min (N_c − 2N') over the start and the rigid post-change states".into(),
        y_label: "fraction of packings".into(),
        series: dist_series,
        legend: Corner::UpperRight,
        ..Default::default()
    });
    Ok(Figure {
        name: "boundaries-contact-number-path".into(),
        paper_label: "boundary-conditions".into(),
        title: "Contact number along the shear path per boundary condition".into(),
        caption: format!(
            "N_c − 2N' (N' non-rattlers) along the shear path for N = {}, P0 = {:.1e} ({} packings), one \
             panel per boundary condition (as Fig. 14), and the distribution of its minimum over the \
             start and the rigid post-change states (rigid: N_c ≥ 2N' − 1, or 2N' with a free aspect). \
             Packings per minimum — {}.",
            ens.n,
            ens.p0(),
            counts[&ens],
            table.join("; ")
        ),
        cols: 2,
        panels,
    })
}
