//! The HTML report rendered from a synthetic study: every figure file exists and is not
//! trivial, and the headline numbers equal a direct computation from the tables.

use jamkit_analysis::data::{Boundary, ChangeKind, StopReason, StudyData};
use jamkit_analysis::report::build_report;
use jamkit_analysis::stats;
use jamkit_analysis::synth::{synthetic_study, SynthSpec};
use jamkit_analysis::write_html_report;
use std::path::PathBuf;

fn study() -> StudyData {
    let mut spec = SynthSpec::default_grid(40, 7);
    spec.changes = 4;
    synthetic_study(&spec)
}

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn report_renders_every_figure_with_numbers() {
    let data = study();
    let dir = out_dir("report-synthetic");
    let index = write_html_report(&dir, &data).expect("report");
    assert_eq!(index, dir.join("report/index.html"));
    let html = std::fs::read_to_string(&index).unwrap();
    let report = build_report(&data);
    // the priority figures are all drawn from this grid
    for name in [
        "fig03", "fig04", "fig05", "fig06", "fig07", "fig09", "fig13", "fig12", "fig10", "fig08",
        "fig15", "fig16", "fig11", "fig17", "fig01", "fig14",
    ] {
        let f = report
            .figures
            .iter()
            .find(|f| f.name.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing; unsupported: {:?}", report.unsupported));
        let png = dir.join(format!("report/{}.png", f.name));
        let len = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
        assert!(len > 15_000, "{} is only {len} bytes", png.display());
        let csv = std::fs::read_to_string(dir.join(format!("report/{}.csv", f.name))).unwrap();
        assert!(
            csv.lines().count() > 5,
            "{} CSV has {} lines",
            f.name,
            csv.lines().count()
        );
        assert!(html.contains(&format!("<figure id=\"{}\">", f.name)));
        assert!(!f.caption.is_empty());
    }
    assert_eq!(html.matches("<svg").count(), report.figures.len());
    assert!(html.contains("Figures this study cannot support"));
    assert!(html.contains("no N = 1024 ensemble"));
    assert!(report.unsupported.iter().any(|(l, _)| l.starts_with("2 ")));
    let headline = std::fs::read_to_string(dir.join("report/headline.csv")).unwrap();
    assert_eq!(headline.lines().count(), 1 + 65);
}

#[test]
fn headline_numbers_match_a_direct_computation() {
    let data = study();
    let report = build_report(&data);
    let h = &report.headline;
    assert_eq!(h.rows.len(), 65);
    assert_eq!(h.packings, data.packings.len());
    let mut tested = 0;
    let mut rejected = 0;
    for row in &h.rows {
        let first: Vec<_> = data
            .events
            .iter()
            .filter(|e| e.key.n == row.n && e.key.p0 == row.p && e.change == 1)
            .collect();
        let g: Vec<f64> = first
            .iter()
            .filter(|e| e.kind != ChangeKind::MakeRattler)
            .map(|e| e.gamma_after)
            .collect();
        let mean = g.iter().sum::<f64>() / g.len() as f64;
        assert!(
            (row.gamma_cc / mean - 1.0).abs() < 1e-12,
            "γcc N {} P {}",
            row.n,
            row.p
        );
        let brk = first.iter().filter(|e| e.kind == ChangeKind::Break).count() as f64;
        assert!((row.p_break - brk / first.len() as f64).abs() < 1e-12);
        let mk = first.iter().filter(|e| e.kind == ChangeKind::Make).count() as f64;
        assert!((row.p_make - mk / (mk + brk)).abs() < 1e-12);
        let ad = stats::anderson_darling_exponential(&g).unwrap();
        assert!((row.ad_a2 - ad.a2_modified).abs() < 1e-9);
        tested += 1;
        rejected += ad.rejects(0.05) as usize;
        // σ(γ*_LR/γ*) over ordinary events, by hand
        let ratios: Vec<f64> = first
            .iter()
            .filter(|e| e.kind != ChangeKind::MakeRattler)
            .map(|e| {
                let r = data
                    .response
                    .iter()
                    .find(|r| r.key == e.key && r.state == 0)
                    .unwrap();
                r.gamma_bk.min(r.gamma_mk) / e.gamma_after
            })
            .collect();
        let m = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let sd = (ratios.iter().map(|r| (r - m).powi(2)).sum::<f64>() / (ratios.len() - 1) as f64)
            .sqrt();
        assert!((row.lr_sigma - sd).abs() < 1e-12 * sd.max(1.0));
    }
    assert_eq!(h.ad_rejected, (rejected, tested));
    // the synthetic study is built with the paper's trends: check that the report finds them
    let small = h.rows.iter().filter(|r| (r.n * r.n) as f64 * r.p < 0.05);
    for r in small {
        assert!(r.p_break > 0.8, "breaks dominate at small N²P: {r:?}");
    }
    let best = h.best_qr.expect("grid");
    assert!(
        (best.0 - 2.0).abs() < 0.25 && (best.1 - 1.8).abs() < 0.25,
        "{best:?}"
    );
    let lower = h.branches.lower.expect("lower branch");
    let upper = h.branches.upper.expect("upper branch");
    assert!((lower.fit.exponent - 1.0).abs() < 0.15, "{lower:?}");
    assert!((upper.fit.exponent - 0.5).abs() < 0.15, "{upper:?}");
}

/// One ensemble (N = 16, P0 = 1e-3) of three members with one change each and no contacts.
fn tiny_study() -> StudyData {
    synthetic_study(&SynthSpec {
        ns: vec![16],
        ps: vec![1e-3],
        members: 3,
        changes: 1,
        seed: 1,
        contacts: false,
    })
}

#[test]
fn unwritable_report_directory_is_a_clear_error() {
    let dir = out_dir("report-blocked");
    std::fs::create_dir_all(&dir).unwrap();
    // a file where the report directory should go
    std::fs::write(dir.join("report"), "not a directory").unwrap();
    let data = tiny_study();
    let e = write_html_report(&dir, &data).unwrap_err();
    assert!(e.to_string().contains("report"), "{e}");
    assert!(e.to_string().contains("cannot write"), "{e}");
}

#[test]
fn a_tiny_study_lists_what_it_cannot_show() {
    // one ensemble, three members, no contacts: most figures are unsupported, none silently
    let data = tiny_study();
    let r = build_report(&data);
    let labels: Vec<&str> = r.unsupported.iter().map(|(l, _)| l.as_str()).collect();
    for want in ["4 ", "15 ", "16 ", "11 ", "14 "] {
        assert!(
            labels.iter().any(|l| l.starts_with(want)),
            "{want} not listed: {labels:?}"
        );
    }
    assert_eq!(r.figures.len() + r.unsupported.len() - 3, 16, "{labels:?}");
    let html = jamkit_analysis::report::render_html(&r).unwrap();
    assert!(html.contains("no per-contact breaking strains"));
}

#[test]
fn the_html_report_tables_the_stops_of_every_boundary() {
    let mut data = tiny_study();
    // the stops of two boundaries, as `from_tables` gathers them (`search_stops`)
    data.search_stops = vec![
        (Boundary::FixedArea, StopReason::Completed, 3),
        (Boundary::FixedPressure, StopReason::Completed, 2),
        (Boundary::FixedPressure, StopReason::LostRigidity, 1),
    ];
    let r = build_report(&data);
    assert_eq!(r.search_stops, data.search_stops);
    let html = jamkit_analysis::report::render_html(&r).unwrap();
    assert!(html.contains("<h2>Contact-change searches</h2>"));
    assert!(html.contains("<tr><td>fixed-pressure</td><td>lost_rigidity</td><td>1</td></tr>"));
}
