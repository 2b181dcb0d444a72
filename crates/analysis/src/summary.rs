//! Per-ensemble statistics with the paper's estimators, computed once from the tables and
//! shared by the figures and the headline summary.
//!
//! Conventions (the paper's): γcc = ⟨γ*⟩ is the mean first-change strain over members whose
//! first change is not a rattler joining the network (a rattler's position is arbitrary, so
//! that strain is algorithm dependent); Pr(mk) = n_make/(n_make + n_break) over the simple
//! events; γ*_LR = min(γ*_bk^LR, γ*_mk^LR) of the unstrained packing; widths of heavy-tailed
//! quantities (Q, λ, G1/G0, γ*_LR/γ*) are the robust half 16–84 % widths.

use crate::data::{ChangeKind, Ensemble, EnsembleKey};
use crate::stats::{self, AndersonDarling};

/// Statistics of one (N, P0) ensemble.
#[derive(Clone, Debug)]
pub struct EnsembleSummary {
    /// Ensemble key.
    pub key: EnsembleKey,
    /// N.
    pub n: f64,
    /// P0 (k).
    pub p: f64,
    /// Members (packings) in the tables.
    pub members: usize,
    /// Members with a first change.
    pub with_change: usize,
    /// First-change counts by class (break, make, make_rattler, mixed).
    pub kinds: [usize; 4],
    /// γ* of the first change of members whose first change is not make_rattler.
    pub gamma_first: Vec<f64>,
    /// γcc = mean of `gamma_first` (NaN if empty).
    pub gamma_cc: f64,
    /// Standard error of γcc.
    pub gamma_cc_sem: f64,
    /// Pr(mk) = n_make / (n_make + n_break).
    pub p_make: f64,
    /// Anderson–Darling exponentiality test of `gamma_first` (None below 5 values).
    pub ad: Option<AndersonDarling>,
    /// Mean excess contacts N·Δz/2 = N_c − 2N' (N' non-rattlers).
    pub n_dz_half: f64,
    /// σxy just before the first change, per member (k; not make_rattler).
    pub sigma_cc_values: Vec<f64>,
    /// σcc = mean of those (k).
    pub sigma_cc: f64,
    /// γ*_LR / γ*_DNS of members with both, first change not make_rattler.
    pub lr_ratio: Vec<f64>,
    /// Members whose first change is make_rattler and that have a prediction (excluded).
    pub lr_excluded_rattler: usize,
    /// Members with a prediction and a first change (the denominator of `lr_right`).
    pub lr_pairs: usize,
    /// Of those, the predicted pair is among the pairs made or broken.
    pub lr_right: usize,
    /// G1/G0: G after the first change over G of the unstrained packing, both from linear
    /// response (NaN-free).
    pub g_ratio: Vec<f64>,
    /// Q per member (packings table).
    pub q: Vec<f64>,
    /// λ per member (k).
    pub lambda: Vec<f64>,
    /// Mean γ*_bk^LR over members (unstrained packing).
    pub gamma_bk_lr: f64,
    /// Mean γ*_mk^LR over members.
    pub gamma_mk_lr: f64,
    /// Standard deviation of u∥ over all contacts of all members (R_s per unit γ; NaN if none).
    pub sigma_par: f64,
    /// Standard deviation of u⊥ over those contacts.
    pub sigma_perp: f64,
    /// Contacts counted for σ∥, σ⊥.
    pub contacts: usize,
    /// u∥ of every contact (R_s per unit γ).
    pub u_par: Vec<f64>,
    /// u⊥ of every contact (R_s per unit γ).
    pub u_perp: Vec<f64>,
    /// Pooled positive breaking strains γij† of every contact of every member.
    pub pool_bk: Vec<f64>,
    /// ⟨N_bk⟩: mean number of contacts per member that break under positive strain.
    pub mean_n_bk: f64,
    /// γ_dist: the pooled CDF reaches 1/⟨N_bk⟩ there.
    pub gamma_dist: f64,
    /// Per-member lists of positive breaking strains (for the extremal figures).
    pub per_member_bk: Vec<Vec<f64>>,
}

impl EnsembleSummary {
    /// N²P.
    pub fn n2p(&self) -> f64 {
        self.n * self.n * self.p
    }
    /// N²P·log10(N)^−0.7.
    pub fn n2p_log(&self) -> f64 {
        stats::n2p_log(self.n, self.p)
    }
    /// Fraction of first changes of a class.
    pub fn fraction(&self, kind: ChangeKind) -> f64 {
        let total: usize = self.kinds.iter().sum();
        if total == 0 {
            return f64::NAN;
        }
        let k = ChangeKind::ALL.iter().position(|x| *x == kind).unwrap_or(0);
        self.kinds[k] as f64 / total as f64
    }
}

fn finite_mean(v: impl Iterator<Item = f64>) -> f64 {
    let x: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    stats::mean(&x)
}

/// Summaries of every ensemble, in (N, P0) order.
pub fn summarize(ensembles: &[Ensemble<'_>]) -> Vec<EnsembleSummary> {
    ensembles.iter().map(summarize_one).collect()
}

fn summarize_one(e: &Ensemble<'_>) -> EnsembleSummary {
    let mut kinds = [0usize; 4];
    let mut gamma_first = Vec::new();
    let mut sigma_cc_values = Vec::new();
    let mut lr_ratio = Vec::new();
    let (mut excl, mut pairs, mut right) = (0, 0, 0);
    let mut g_ratio = Vec::new();
    let mut with_change = 0;
    for m in &e.members {
        let Some(f) = m.first() else { continue };
        with_change += 1;
        let k = ChangeKind::ALL
            .iter()
            .position(|x| *x == f.kind)
            .unwrap_or(0);
        kinds[k] += 1;
        let rattler = f.kind == ChangeKind::MakeRattler;
        if !rattler && f.gamma_after.is_finite() && f.gamma_after > 0.0 {
            gamma_first.push(f.gamma_after);
            if f.sigma_xy_before.is_finite() {
                sigma_cc_values.push(f.sigma_xy_before);
            }
        }
        if let Some(r) = m.response0 {
            let cands = [(r.gamma_bk, r.pair_bk), (r.gamma_mk, r.pair_mk)];
            let best = cands
                .iter()
                .filter(|(g, _)| g.is_finite() && *g > 0.0)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some(&(g_lr, pair)) = best {
                pairs += 1;
                if let Some(pp) = pair {
                    let hit = |v: &Vec<[u32; 2]>| {
                        v.iter()
                            .any(|q| *q == pp || (q[0] == pp[1] && q[1] == pp[0]))
                    };
                    if hit(&f.made) || hit(&f.broken) {
                        right += 1;
                    }
                }
                if rattler {
                    excl += 1;
                } else if f.gamma_after > 0.0 {
                    lr_ratio.push(g_lr / f.gamma_after);
                }
            }
            if r.g.is_finite() && r.g != 0.0 && f.g_after.is_finite() {
                g_ratio.push(f.g_after / r.g);
            }
        }
    }
    let ad = if gamma_first.len() >= 5 {
        stats::anderson_darling_exponential(&gamma_first).ok()
    } else {
        None
    };
    let (nmk, nbk) = (kinds[1], kinds[0]);
    let p_make = if nmk + nbk > 0 {
        nmk as f64 / (nmk + nbk) as f64
    } else {
        f64::NAN
    };
    let n_dz_half = finite_mean(e.members.iter().filter_map(|m| {
        let p = m.packing?;
        Some(p.contacts as f64 - 2.0 * (e.key.n as f64 - p.rattlers as f64))
    }));
    let q: Vec<f64> = e
        .members
        .iter()
        .filter_map(|m| m.packing.map(|p| p.q))
        .filter(|v| v.is_finite())
        .collect();
    let lambda: Vec<f64> = e
        .members
        .iter()
        .filter_map(|m| m.packing.map(|p| p.lambda))
        .filter(|v| v.is_finite())
        .collect();
    let gamma_bk_lr = finite_mean(
        e.members
            .iter()
            .filter_map(|m| m.response0.map(|r| r.gamma_bk)),
    );
    let gamma_mk_lr = finite_mean(
        e.members
            .iter()
            .filter_map(|m| m.response0.map(|r| r.gamma_mk)),
    );
    // contacts
    let (mut upar, mut uperp) = (Vec::new(), Vec::new());
    let mut per_member_bk = Vec::new();
    for m in &e.members {
        let mut bk = Vec::new();
        for c in m.contacts.iter().filter(|c| c.contact && !c.rattler) {
            if c.u_par.is_finite() && c.u_perp.is_finite() {
                upar.push(c.u_par);
                uperp.push(c.u_perp);
            }
            if c.gamma_pos.is_finite() && c.gamma_pos > 0.0 {
                bk.push(c.gamma_pos);
            }
        }
        if !m.contacts.is_empty() {
            per_member_bk.push(bk);
        }
    }
    let pool_bk: Vec<f64> = per_member_bk.iter().flatten().copied().collect();
    let mean_n_bk = if per_member_bk.is_empty() {
        f64::NAN
    } else {
        pool_bk.len() as f64 / per_member_bk.len() as f64
    };
    let gamma_dist = if mean_n_bk.is_finite() {
        stats::gamma_dist(&pool_bk, mean_n_bk)
    } else {
        f64::NAN
    };
    let gm = stats::mean(&gamma_first);
    EnsembleSummary {
        key: e.key,
        n: e.n(),
        p: e.p0(),
        members: e.members.len(),
        with_change,
        kinds,
        gamma_cc: gm,
        gamma_cc_sem: stats::std_dev(&gamma_first) / (gamma_first.len() as f64).sqrt(),
        gamma_first,
        p_make,
        ad,
        n_dz_half,
        sigma_cc: stats::mean(&sigma_cc_values),
        sigma_cc_values,
        lr_ratio,
        lr_excluded_rattler: excl,
        lr_pairs: pairs,
        lr_right: right,
        g_ratio,
        q,
        lambda,
        gamma_bk_lr,
        gamma_mk_lr,
        sigma_par: stats::std_dev(&upar),
        sigma_perp: stats::std_dev(&uperp),
        contacts: upar.len(),
        u_par: upar,
        u_perp: uperp,
        pool_bk,
        mean_n_bk,
        gamma_dist,
        per_member_bk,
    }
}
