//! A synthetic study with the paper's trends built in, for tests, for rendering the report
//! without a simulation, and for the report benchmark.
//!
//! Nothing here is physics: the numbers are drawn so that every figure has something to
//! show and the paper's scaling forms can be recovered from them (γcc = N⁻²·F(N^1.8·P) with
//! F(x) = 1/(1/(2.7x) + 1/(1.7√x)); P(make) → ½ for N²P ≫ 1; γ* exponential for
//! N²P·log10(N)^−0.7 ≫ 1 and anti-bunched (Weibull shape > 1) below; γ*_LR/γ* with a spread
//! of 5 % at N = 16 falling as N^−0.6; σ(G1/G0) ∝ (N²P)^−0.35 at large N²P; …).

use crate::data::*;
use crate::stats::{exponential, normal, rng, StatRng};
use rand::RngExt;

/// Parameters of a synthetic study.
#[derive(Clone, Debug)]
pub struct SynthSpec {
    /// System sizes.
    pub ns: Vec<usize>,
    /// Pressures (k).
    pub ps: Vec<f64>,
    /// Members per ensemble.
    pub members: usize,
    /// Contact changes per member (at least 1).
    pub changes: usize,
    /// Master seed.
    pub seed: u64,
    /// Whether to write `contacts` rows (one per contact; no gaps).
    pub contacts: bool,
}

impl SynthSpec {
    /// The default study's grid (N = 16 … 256, P = 1e-6 … 1e-2 in third decades) with
    /// `members` members each.
    pub fn default_grid(members: usize, seed: u64) -> Self {
        Self {
            ns: vec![16, 32, 64, 128, 256],
            ps: (0..13).map(|k| 10f64.powf(-6.0 + k as f64 / 3.0)).collect(),
            members,
            changes: 1,
            seed,
            contacts: true,
        }
    }
}

/// The synthetic mean first-change strain γcc(N, P).
pub fn synth_gamma_cc(n: f64, p: f64) -> f64 {
    let x = n.powf(1.8) * p;
    1.0 / (1.0 / (2.7 * x) + 1.0 / (1.7 * x.sqrt())) / (n * n)
}

fn weibull_unit_mean(r: &mut StatRng, k: f64) -> f64 {
    // mean of Weibull(λ = 1, k) is Γ(1 + 1/k); Γ by Stirling–Lanczos is overkill: use the
    // sample of 1/k-th power of an Exp(1) and a precomputed mean via numerical integral
    let e: f64 = exponential(r, 1.0);
    e.powf(1.0 / k) / gamma_1p(1.0 / k)
}

/// Γ(1 + x) for 0 ≤ x ≤ 1.
fn gamma_1p(x: f64) -> f64 {
    crate::stats::ln_gamma(1.0 + x).exp()
}

/// Generate the synthetic study.
pub fn synthetic_study(spec: &SynthSpec) -> StudyData {
    let mut d = StudyData {
        title: "synthetic study".into(),
        ..Default::default()
    };
    for &n in &spec.ns {
        for (pi, &p) in spec.ps.iter().enumerate() {
            for m in 0..spec.members {
                let mut r = rng(spec
                    .seed
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add((n as u64) << 40 | (pi as u64) << 24 | m as u64));
                member(&mut d, spec, n, p, m as u64, &mut r);
            }
        }
    }
    d
}

fn member(d: &mut StudyData, spec: &SynthSpec, n: usize, p: f64, index: u64, r: &mut StatRng) {
    let key = MemberKey {
        n,
        p0: p,
        seed: spec.seed,
        index,
    };
    let nf = n as f64;
    let y = crate::stats::n2p_log(nf, p);
    let rattlers = ((0.04 * nf * (0.5 + r.random::<f64>())).round() as u32).min(n as u32 / 4);
    let nprime = n as u32 - rattlers;
    let exc = (1.0 + 0.7 * (nf * nf * p).sqrt() * (0.8 + 0.4 * r.random::<f64>())).round() as u32;
    let contacts = 2 * nprime + exc;
    let g = 0.25 * (p.sqrt() + 0.5 / nf) * (1.0 + 0.05 * normal(r));
    // first change
    let gcc = synth_gamma_cc(nf, p);
    let shape = 1.0 + 0.8 / (1.0 + y);
    let gamma = gcc * weibull_unit_mean(r, shape);
    let pmake = 0.5 * y / (1.0 + y);
    let u: f64 = r.random::<f64>();
    let pmixed = 0.03 * (p / 1e-2).powf(0.3);
    let kind = if u < pmixed {
        ChangeKind::Mixed
    } else if u < pmixed + pmake * 0.9 {
        ChangeKind::Make
    } else if u < pmixed + pmake {
        ChangeKind::MakeRattler
    } else {
        ChangeKind::Break
    };
    let sig_lr = 0.05 * (16.0 / nf).powf(0.6) * (1.0 + (p / 1e-2).powf(0.3)) / 2.0;
    let pair = [r.random_range(0..n as u32), r.random_range(0..n as u32)];
    let lr = gamma * (1.0 + sig_lr * normal(r));
    let other = gamma * (1.0 + exponential(r, 1.0 + 1.0 / y.max(1e-3).sqrt()));
    let (gbk, gmk) = match kind {
        ChangeKind::Break | ChangeKind::Mixed => (lr, other),
        ChangeKind::Make => (other, lr),
        // a rattler's position is arbitrary: linear response cannot predict this event
        ChangeKind::MakeRattler => (other, gamma * 10f64.powf(r.random_range(-1.0..2.5))),
    };
    let right = r.random::<f64>() < 0.93;
    let wrong = [pair[0] ^ 1, pair[1] ^ 1];
    let (pair_bk, pair_mk) = match kind {
        ChangeKind::Make | ChangeKind::MakeRattler => (wrong, if right { pair } else { wrong }),
        _ => (if right { pair } else { wrong }, wrong),
    };
    d.response.push(ResponseRow {
        key,
        state: 0,
        g,
        k: 0.5 + 0.1 * normal(r),
        stable: true,
        gamma_bk: gbk,
        gamma_mk: gmk,
        pair_bk: Some(pair_bk),
        pair_mk: Some(pair_mk),
    });
    // stress before the first change: σ = G2 γ + λ γ²
    let s_q = 0.01
        * (1.0 + (p / 1e-2).powf(0.5) * (32.0 / nf) + 0.3 * (1e-6 / p).powf(0.3) * (nf / 256.0));
    let cauchy = (std::f64::consts::PI * (r.random::<f64>() - 0.5)).tan();
    let q = s_q * cauchy;
    let g2 = g * (1.0 + 0.01 * normal(r));
    let lambda = q * g2 / gamma;
    for k in 0..8 {
        let gm = gamma * k as f64 / 8.0;
        d.stress.push(StressRow {
            key,
            gamma: gm,
            sigma_xy: g2 * gm + lambda * gm * gm,
        });
    }
    d.packings.push(PackingRow {
        key,
        pressure: p * (1.0 + 1e-9 * normal(r)),
        phi: 0.8415 + 0.3 * p.sqrt() + 0.002 * normal(r),
        z: 2.0 * contacts as f64 / nprime as f64,
        contacts,
        rattlers,
        converged: true,
        excess_contacts: exc as i64 - 1,
        g0: g * (1.0 + 1e-3 * normal(r)),
        g2,
        lambda,
        q,
    });
    // the events
    let mut nc = contacts;
    let mut gam = 0.0;
    let mut gcur = g;
    for c in 0..spec.changes.max(1) {
        let (kind_c, dg) = if c == 0 {
            (kind, gamma)
        } else {
            // alternate make / break after two breaks at low N²P; independent otherwise
            let k = if y < 1.0 {
                if c == 1 || c % 2 == 0 {
                    ChangeKind::Make
                } else {
                    ChangeKind::Break
                }
            } else if r.random::<f64>() < pmake {
                ChangeKind::Make
            } else {
                ChangeKind::Break
            };
            let k = if y < 1.0 && c == 1 {
                ChangeKind::Break
            } else {
                k
            };
            (k, exponential(r, gcc))
        };
        gam += dg;
        let ratio = g1_over_g0(r, y, kind_c);
        let s_before = gcur * gam;
        gcur *= ratio;
        nc = match kind_c {
            ChangeKind::Break => nc.saturating_sub(if r.random::<f64>() < 0.08 { 3 } else { 1 }),
            ChangeKind::Make | ChangeKind::MakeRattler => nc + 1,
            ChangeKind::Mixed => nc,
        };
        let (made, broken) = match kind_c {
            ChangeKind::Break => (vec![], vec![pair]),
            ChangeKind::Make | ChangeKind::MakeRattler => (vec![pair], vec![]),
            ChangeKind::Mixed => (vec![pair], vec![wrong]),
        };
        d.events.push(EventRow {
            key,
            change: c as u32 + 1,
            kind: kind_c,
            gamma_before: gam * (1.0 - 1e-6),
            gamma_after: gam,
            made,
            broken,
            contacts_after: nc,
            rattlers_after: rattlers,
            sigma_xy_before: s_before,
            sigma_xy_after: s_before * (1.0 - 1e-4),
            g_after: gcur,
        });
    }
    if spec.contacts {
        let nbk = (contacts / 2).max(1) as usize;
        let raw: Vec<f64> = (0..nbk).map(|_| exponential(r, 1.0)).collect();
        let min = raw.iter().copied().fold(f64::INFINITY, f64::min);
        let scale = gbk / min;
        let sp = 0.5 * (1.0 + (nf * nf * p).powf(0.25)) / nf.powf(0.4);
        let sq = 0.4 * nf.powf(0.5) / (1.0 + (nf * nf * p).powf(0.2));
        for k in 0..contacts as usize {
            let gp = if k < nbk { raw[k] * scale } else { f64::NAN };
            let ov = p * exponential(r, 1.0);
            d.contacts.push(ContactRow {
                key,
                pair: [k as u32 % n as u32, (k as u32 + 1) % n as u32],
                contact: true,
                rattler: false,
                overlap: ov,
                force: ov,
                u_par: sp * normal(r),
                u_perp: sq * (normal(r).powi(2) + normal(r).powi(2)).sqrt(),
                gamma_pos: gp,
                gamma_neg: if k >= nbk {
                    raw[(k - nbk) % nbk] * scale
                } else {
                    f64::NAN
                },
                first: k < nbk && raw[k] == min,
            });
        }
    }
}

fn g1_over_g0(r: &mut StatRng, y: f64, kind: ChangeKind) -> f64 {
    let sign = match kind {
        ChangeKind::Break => -1.0,
        ChangeKind::Make | ChangeKind::MakeRattler => 1.0,
        ChangeKind::Mixed => 0.0,
    };
    if y < 0.3 {
        return if sign < 0.0 {
            0.45 * r.random::<f64>().powi(2)
        } else {
            1.0 + 0.3 * r.random::<f64>()
        };
    }
    let pneg = 0.3 * (-(y.log10()).powi(2)).exp();
    if sign < 0.0 && r.random::<f64>() < pneg {
        return -exponential(r, 3.0);
    }
    let w = 0.3 * y.powf(-0.35).min(1.0);
    1.0 + sign * w * normal(r).abs() + if sign == 0.0 { w * normal(r) } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanczos_gamma() {
        assert!((gamma_1p(0.0) - 1.0).abs() < 1e-12);
        assert!((gamma_1p(1.0) - 1.0).abs() < 1e-12);
        assert!((gamma_1p(0.5) - 0.886_226_925_452_758).abs() < 1e-12);
    }

    #[test]
    fn synthetic_study_is_reproducible_and_complete() {
        let spec = SynthSpec {
            ns: vec![16, 64],
            ps: vec![1e-6, 1e-2],
            members: 5,
            changes: 3,
            seed: 1,
            contacts: true,
        };
        let a = synthetic_study(&spec);
        // NaN != NaN, so compare the printed tables
        assert_eq!(format!("{a:?}"), format!("{:?}", synthetic_study(&spec)));
        assert_eq!(a.packings.len(), 20);
        assert_eq!(a.events.len(), 60);
        assert_eq!(a.response.len(), 20);
        assert_eq!(a.stress.len(), 160);
        let groups = group(&a);
        assert_eq!(groups.len(), 4);
        assert!(groups.iter().all(|e| e.members.len() == 5));
        // contacts: the first-break strain of linear response is the minimum over contacts
        for m in groups.iter().flat_map(|e| e.members.iter()) {
            let min = m
                .contacts
                .iter()
                .map(|c| c.gamma_pos)
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min);
            let r0 = m.response0.unwrap();
            assert!((min / r0.gamma_bk - 1.0).abs() < 1e-12);
        }
    }
}
