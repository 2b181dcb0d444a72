//! The projected cost of a study from short measured runs.
//!
//! A few members (`samples`) are run, in memory, at each corner of the study's grid: the
//! smallest and the largest N (capped at `max_n`, so that the measurement stays short) × the
//! lowest and the highest P0, with the study's own stages (creation, shear search, response).
//! Each member runs on one core, so its wall time is its cost in core-seconds. The mean cost
//! per corner is fitted by
//!
//! ln t = a + b·ln N + c·ln P0 + d·ln N·ln P0
//!
//! (exact through four corners; terms dropped when the grid has a single N or a single P0),
//! and the fit gives the cost of every ensemble: count × t(N, P0). Extrapolation beyond the
//! measured N is a power law in N at each P0; treat it as an order of magnitude.

use crate::member::{create_packing, run_on};
use crate::spec::{MemberKey, Study};
use crate::StudyError;
use rayon::prelude::*;
use std::time::Instant;

/// The projected cost of one (N, P0) ensemble.
#[derive(Clone, Debug, PartialEq)]
pub struct EnsembleCost {
    /// Number of disks.
    pub n: usize,
    /// Target pressure (k).
    pub p0: f64,
    /// Members.
    pub count: u64,
    /// Projected core-seconds per member.
    pub seconds_per_member: f64,
    /// Projected core-hours of the ensemble.
    pub core_hours: f64,
}

/// A measured corner: (N, P0, mean core-seconds per member, members run).
pub type Measured = (usize, f64, f64, usize);

/// Result of [`estimate`].
#[derive(Clone, Debug, PartialEq)]
pub struct CostEstimate {
    /// The measured corners.
    pub measured: Vec<Measured>,
    /// Fit coefficients (a, b, c, d) of ln t (see the module docs).
    pub fit: [f64; 4],
    /// Every ensemble, in study order.
    pub ensembles: Vec<EnsembleCost>,
    /// Sum over ensembles (core-hours).
    pub total_core_hours: f64,
    /// Wall time of the measurement itself (s).
    pub measure_seconds: f64,
}

impl CostEstimate {
    /// Wall hours on `cores` cores (perfect parallelism over members).
    pub fn wall_hours(&self, cores: usize) -> f64 {
        self.total_core_hours / cores.max(1) as f64
    }
}

/// Solve the small dense system A x = b (Gaussian elimination with partial pivoting).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() <= 1e-300 || a[p][c].is_nan() {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let pivot = a[c].clone();
        for r in c + 1..n {
            let f = a[r][c] / pivot[c];
            for (x, &y) in a[r][c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * y;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    Some(x)
}

/// Least-squares fit of ln t over the measured corners with the basis terms `use_terms` of
/// (1, ln N, ln P, ln N·ln P).
fn fit(points: &[Measured], use_terms: [bool; 4]) -> Option<[f64; 4]> {
    let basis = |n: usize, p: f64| {
        let (x, y) = ((n as f64).ln(), p.ln());
        [1.0, x, y, x * y]
    };
    let idx: Vec<usize> = (0..4).filter(|&k| use_terms[k]).collect();
    let m = idx.len();
    let mut a = vec![vec![0.0; m]; m];
    let mut b = vec![0.0; m];
    for &(n, p, t, _) in points {
        let f = basis(n, p);
        for (r, &i) in idx.iter().enumerate() {
            for (c, &j) in idx.iter().enumerate() {
                a[r][c] += f[i] * f[j];
            }
            b[r] += f[i] * t.max(1e-6).ln();
        }
    }
    let x = solve(a, b)?;
    let mut out = [0.0; 4];
    for (r, &i) in idx.iter().enumerate() {
        out[i] = x[r];
    }
    Some(out)
}

/// Estimate the cost of `study` (see the module docs): `samples` members per corner, N
/// measured up to `max_n`, on `threads` worker threads (`None`: all cores).
pub fn estimate(
    study: &Study,
    samples: u64,
    max_n: usize,
    threads: Option<usize>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CostEstimate, StudyError> {
    study.validate()?;
    if samples == 0 {
        return Err(StudyError::Options("samples must be at least 1".into()));
    }
    let t0 = Instant::now();
    let list = study.ensemble_list();
    let ns: Vec<usize> = list.iter().map(|e| e.0).collect();
    let n_lo = ns.iter().copied().min().unwrap_or(16);
    // the measured N must be a valid size: the largest study N not above the cap
    let n_hi = ns
        .iter()
        .copied()
        .filter(|&n| n <= max_n.max(n_lo))
        .max()
        .unwrap_or(n_lo);
    let p_lo = list.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
    let p_hi = list.iter().map(|e| e.1).fold(0.0, f64::max);
    let mut corners = vec![(n_lo, p_lo), (n_lo, p_hi), (n_hi, p_lo), (n_hi, p_hi)];
    corners.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    corners.dedup();
    let jobs: Vec<MemberKey> = corners
        .iter()
        .flat_map(|&(n, p0)| (0..samples).map(move |index| MemberKey { n, p0, index }))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| StudyError::Threads(e.to_string()))?;
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let times: Vec<Result<f64, StudyError>> = pool.install(|| {
        jobs.par_iter()
            .map(|m| {
                let t = Instant::now();
                let jp = create_packing(study, m)?;
                run_on(study, m, &jp)?;
                let k = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(k, jobs.len());
                Ok(t.elapsed().as_secs_f64())
            })
            .collect()
    });
    let times: Vec<f64> = times.into_iter().collect::<Result<_, _>>()?;
    let measured: Vec<Measured> = corners
        .iter()
        .map(|&(n, p0)| {
            let ts: Vec<f64> = jobs
                .iter()
                .zip(&times)
                .filter(|(m, _)| m.n == n && m.p0 == p0)
                .map(|(_, &t)| t)
                .collect();
            (n, p0, ts.iter().sum::<f64>() / ts.len() as f64, ts.len())
        })
        .collect();
    let several_n = n_lo != n_hi;
    let several_p = p_lo != p_hi;
    let coef = fit(
        &measured,
        [true, several_n, several_p, several_n && several_p],
    )
    .ok_or_else(|| StudyError::Options("the cost fit is singular".into()))?;
    let ensembles: Vec<EnsembleCost> = list
        .iter()
        .map(|&(n, p0)| {
            let (x, y) = ((n as f64).ln(), p0.ln());
            let s = (coef[0] + coef[1] * x + coef[2] * y + coef[3] * x * y).exp();
            EnsembleCost {
                n,
                p0,
                count: study.count,
                seconds_per_member: s,
                core_hours: s * study.count as f64 / 3600.0,
            }
        })
        .collect();
    let total_core_hours = ensembles.iter().map(|e| e.core_hours).sum();
    Ok(CostEstimate {
        measured,
        fit: coef,
        ensembles,
        total_core_hours,
        measure_seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_is_exact_through_four_corners() {
        // t = 2·N^1.5·P^-0.3·exp(0.01 ln N ln P)
        let t = |n: usize, p: f64| {
            let (x, y) = ((n as f64).ln(), p.ln());
            (2f64.ln() + 1.5 * x - 0.3 * y + 0.01 * x * y).exp()
        };
        let pts: Vec<Measured> = [(16, 1e-6), (16, 1e-2), (256, 1e-6), (256, 1e-2)]
            .iter()
            .map(|&(n, p)| (n, p, t(n, p), 1))
            .collect();
        let c = fit(&pts, [true; 4]).unwrap();
        for (got, want) in c.iter().zip([2f64.ln(), 1.5, -0.3, 0.01]) {
            assert!((got - want).abs() < 1e-9, "{c:?}");
        }
        // a single N: only the P0 dependence is fitted
        let c = fit(&pts[..2], [true, false, true, false]).unwrap();
        assert_eq!((c[1], c[3]), (0.0, 0.0));
        assert!((c[0] + c[2] * 1e-2f64.ln() - t(16, 1e-2).ln()).abs() < 1e-9);
    }
}
