//! The report's input: the study's tables as plain rows (one struct per table, mirroring the
//! columns of the study tables: packings, events, response, contacts, stress), and the
//! per-ensemble view the figures are computed from.
//!
//! Every row carries the member's key (N, P0, seed, index). Strains are geometric
//! γ = ΔLyx/Lyy (dimensionless), stresses and moduli in units of k (per unit γ for moduli),
//! lengths in units of the small radius R_s.

use std::collections::BTreeMap;

/// A study member's key: the ensemble (N, P0) and the member (seed, index).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemberKey {
    /// Number of disks N.
    pub n: usize,
    /// Target pressure P0 (k).
    pub p0: f64,
    /// Study seed.
    pub seed: u64,
    /// Member index within the ensemble.
    pub index: u64,
}

impl MemberKey {
    /// The ensemble key (N, P0 bits) used for grouping.
    pub fn ensemble(&self) -> EnsembleKey {
        EnsembleKey {
            n: self.n,
            p0_bits: self.p0.to_bits(),
        }
    }
    /// A totally ordered member id: (N, P0 bits, seed, index).
    pub fn id(&self) -> (usize, u64, u64, u64) {
        (self.n, self.p0.to_bits(), self.seed, self.index)
    }
}

/// An ensemble (N, P0), ordered by N then P0 (P0 > 0, so its bits order like its value).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EnsembleKey {
    /// Number of disks N.
    pub n: usize,
    /// Bits of P0 (`f64::to_bits`).
    pub p0_bits: u64,
}

impl EnsembleKey {
    /// Target pressure P0 (k).
    pub fn p0(&self) -> f64 {
        f64::from_bits(self.p0_bits)
    }
    /// The scaling variable N²P0.
    pub fn n2p(&self) -> f64 {
        (self.n * self.n) as f64 * self.p0()
    }
    /// The log-corrected scaling variable N²P0·log10(N)^−0.7.
    pub fn n2p_log(&self) -> f64 {
        crate::stats::n2p_log(self.n as f64, self.p0())
    }
}

/// Row of the `packings` table: the creation result.
#[derive(Clone, Debug, PartialEq)]
pub struct PackingRow {
    /// Member key.
    pub key: MemberKey,
    /// Measured pressure P (k).
    pub pressure: f64,
    /// Packing fraction φ.
    pub phi: f64,
    /// Contact number Z among non-rattlers.
    pub z: f64,
    /// Number of contacts N_c among non-rattlers.
    pub contacts: u32,
    /// Number of rattlers.
    pub rattlers: u32,
    /// Whether creation converged.
    pub converged: bool,
    /// Excess contacts N_c − (2N' + 1), N' the non-rattlers.
    pub excess_contacts: i64,
    /// G0 from the shear simulation (k; NaN if none).
    pub g0: f64,
    /// G2 of the fit σxy − σxy(0) = G2·γ + λ·γ² before the first change (k; NaN if none).
    pub g2: f64,
    /// λ of that fit (k; NaN if none).
    pub lambda: f64,
    /// Q = λ·γ*/G2 (NaN if none).
    pub q: f64,
}

pub use jamkit_core::{Boundary, ChangeKind, StopReason};

/// Row of the `events` table: one contact change of one member.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRow {
    /// Member key.
    pub key: MemberKey,
    /// 1 for the first change, 2 for the second, …
    pub change: u32,
    /// Class.
    pub kind: ChangeKind,
    /// Last strain before the change.
    pub gamma_before: f64,
    /// First strain after the change (γ* of this change).
    pub gamma_after: f64,
    /// Pairs (i, j) made.
    pub made: Vec<[u32; 2]>,
    /// Pairs (i, j) broken.
    pub broken: Vec<[u32; 2]>,
    /// Contacts N_c after the change (non-rattlers).
    pub contacts_after: u32,
    /// Rattlers after the change.
    pub rattlers_after: u32,
    /// Shear stress σxy just before the change (k).
    pub sigma_xy_before: f64,
    /// Shear stress σxy just after the change (k).
    pub sigma_xy_after: f64,
    /// Shear modulus after the change from linear response on the post-change packing
    /// (k; NaN if not computed).
    pub g_after: f64,
}

/// Row of the `response` table: linear response of one member's state.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseRow {
    /// Member key.
    pub key: MemberKey,
    /// 0 for the unstrained packing, k for the state after change k.
    pub state: u32,
    /// Shear modulus G (k).
    pub g: f64,
    /// Bulk modulus K (k).
    pub k: f64,
    /// Stable to all box deformations (ε_all^+).
    pub stable: bool,
    /// Predicted first breaking strain γ*_bk (NaN if none).
    pub gamma_bk: f64,
    /// Predicted first making strain γ*_mk (NaN if none).
    pub gamma_mk: f64,
    /// Pair of the predicted first break.
    pub pair_bk: Option<[u32; 2]>,
    /// Pair of the predicted first make.
    pub pair_mk: Option<[u32; 2]>,
}

/// Row of the `contacts` table: one contact (or near gap) of an unstrained packing.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactRow {
    /// Member key.
    pub key: MemberKey,
    /// Pair (i, j).
    pub pair: [u32; 2],
    /// Whether the pair is in contact (overlap > 0).
    pub contact: bool,
    /// Whether either particle is a rattler.
    pub rattler: bool,
    /// Overlap (> 0, a contact) or minus the gap (< 0), in R_s.
    pub overlap: f64,
    /// Contact force |F| (k·R_s).
    pub force: f64,
    /// Relative velocity along the contact, u∥ = ∂(x_i − x_j)/∂γ · r̂ (R_s per unit γ).
    pub u_par: f64,
    /// Magnitude of the perpendicular relative velocity u⊥ (R_s per unit γ).
    pub u_perp: f64,
    /// Linear-response change strain under positive shear (NaN if none).
    pub gamma_pos: f64,
    /// Linear-response change strain under negative shear, as a positive number (NaN if none).
    pub gamma_neg: f64,
    /// Whether this pair is the first to change under positive shear (linear response).
    pub first: bool,
}

/// Row of the `stress` table: one relaxed point σxy(γ) before the first change.
#[derive(Clone, Debug, PartialEq)]
pub struct StressRow {
    /// Member key.
    pub key: MemberKey,
    /// Strain γ.
    pub gamma: f64,
    /// Shear stress σxy (k).
    pub sigma_xy: f64,
}

/// One contact change of a search under some boundary condition: what the N_c path per
/// boundary needs.
#[derive(Clone, Debug, PartialEq)]
pub struct PathEvent {
    /// Member key.
    pub key: MemberKey,
    /// 1 for the first change, 2 for the second, …
    pub change: u32,
    /// Contacts N_c after the change (non-rattlers).
    pub contacts_after: u32,
    /// Rattlers after the change.
    pub rattlers_after: u32,
    /// Whether the network after the change is rigid under the boundary condition.
    pub rigid: bool,
}

/// The changes of every member under one shear boundary condition.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoundaryPaths {
    /// The boundary condition.
    pub boundary: Boundary,
    /// Its events, in table order.
    pub events: Vec<PathEvent>,
}

/// The study's tables: what the report reads (nothing is re-simulated).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StudyData {
    /// Study title.
    pub title: String,
    /// `packings` table.
    pub packings: Vec<PackingRow>,
    /// `events` table.
    pub events: Vec<EventRow>,
    /// `response` table.
    pub response: Vec<ResponseRow>,
    /// `contacts` table.
    pub contacts: Vec<ContactRow>,
    /// `stress` table.
    pub stress: Vec<StressRow>,
    /// The events of every boundary condition, in order of first appearance (the first is
    /// the primary one, whose events are also `events`); empty when the events table has
    /// only one boundary condition.
    pub boundaries: Vec<BoundaryPaths>,
    /// How the contact-change searches ended: (boundary, stop, members), from the packings
    /// table's per-search stops ([`crate::search_stops`]).
    pub search_stops: Vec<(Boundary, StopReason, usize)>,
}

/// One member with its rows gathered.
#[derive(Clone, Debug, Default)]
pub struct Member<'a> {
    /// The packing row (None if missing).
    pub packing: Option<&'a PackingRow>,
    /// Events, by change index.
    pub events: Vec<&'a EventRow>,
    /// Linear response of the unstrained packing.
    pub response0: Option<&'a ResponseRow>,
    /// Contacts and near gaps.
    pub contacts: Vec<&'a ContactRow>,
    /// Stress points, by strain.
    pub stress: Vec<&'a StressRow>,
}

impl Member<'_> {
    /// The first contact change.
    pub fn first(&self) -> Option<&EventRow> {
        self.events.first().copied()
    }
}

/// An ensemble (N, P0) with its members.
#[derive(Clone, Debug)]
pub struct Ensemble<'a> {
    /// Key.
    pub key: EnsembleKey,
    /// Members in id order.
    pub members: Vec<Member<'a>>,
}

impl Ensemble<'_> {
    /// N as f64.
    pub fn n(&self) -> f64 {
        self.key.n as f64
    }
    /// P0 (k).
    pub fn p0(&self) -> f64 {
        self.key.p0()
    }
}

/// Group the tables by ensemble and member (ensembles in (N, P0) order, members in id order).
pub fn group(data: &StudyData) -> Vec<Ensemble<'_>> {
    type Id = (usize, u64, u64, u64);
    let mut members: BTreeMap<Id, Member<'_>> = BTreeMap::new();
    for p in &data.packings {
        members.entry(p.key.id()).or_default().packing = Some(p);
    }
    for e in &data.events {
        members.entry(e.key.id()).or_default().events.push(e);
    }
    for r in data.response.iter().filter(|r| r.state == 0) {
        members.entry(r.key.id()).or_default().response0 = Some(r);
    }
    for c in &data.contacts {
        members.entry(c.key.id()).or_default().contacts.push(c);
    }
    for s in &data.stress {
        members.entry(s.key.id()).or_default().stress.push(s);
    }
    let mut out: Vec<Ensemble<'_>> = Vec::new();
    for ((n, p0_bits, _, _), mut m) in members {
        m.events.sort_by_key(|e| e.change);
        m.stress.sort_by(|a, b| a.gamma.total_cmp(&b.gamma));
        let key = EnsembleKey { n, p0_bits };
        match out.last_mut() {
            Some(e) if e.key == key => e.members.push(m),
            _ => out.push(Ensemble {
                key,
                members: vec![m],
            }),
        }
    }
    out
}
