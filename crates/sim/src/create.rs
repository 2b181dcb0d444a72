//! Creation of shear-stabilised (ε_all^+) packings.
//!
//! Protocol (the paper's Appendix A, with FIRE in both stages):
//! 1. N bidisperse disks (first N/2 small, R = 1; the rest large, R = 1.4) at uniformly random
//!    positions in a square box at packing fraction φ_init = 0.8;
//! 2. large overlaps are resolved at fixed box (FIRE until the mean overlap falls below
//!    `resolve_overlap`, or no overlaps are left);
//! 3. FIRE on the enthalpy H = U + P0·A with the box free (Lxx, Lyx, Lyy) until forces and
//!    stresses meet the convergence criteria of [`crate::fire`] ([`Protocol::Direct`]); or
//!    ([`Protocol::Newton`]) FIRE until the residuals are small and then Newton steps on the
//!    same enthalpy over particles and box, back to FIRE whenever the contact network
//!    changes ([`crate::enthalpy_newton`]): the same minimum and criteria; it saves the final
//!    digits, not FIRE's densification creep, in which the contact network still changes;
//!    or ([`Protocol::Fast`], experimental) the second-order method started inside the creep
//!    and going on through contact changes, with FIRE and the Newton tail as fallback.
//!
//! Every member of an ensemble draws from its own random stream seeded by
//! [`member_seed`]`(seed, N, P0, index)`, so a packing is reproducible bit for bit whatever the
//! number of threads or the order in which members run.

use crate::enthalpy_newton::{relax_hybrid, HybridParams, HybridReport};
use crate::{fire, BoxMode, FireParams, Outcome, SimError};
use jamkit_core::{Cell, NeighborList, Packing, Potential, Real, R_LARGE};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Smallest target pressure P0 accepted (k). Below it f64 cannot resolve the overlaps: the
/// round-off floor of the force criterion, about ε·L/P0, passes 1e-5 relative at N = 256, and
/// at 1e-300 the pressure itself underflows.
pub const P0_MIN: Real = 1e-9;
/// Largest target pressure P0 accepted (k): the paper's highest, where φ ≈ 1.0. Harmonic
/// disks at higher pressure overlap so much that the model (and the small-box check on N,
/// which assumes φ ≤ 1.1) no longer holds.
pub const P0_MAX: Real = 0.1;
/// Largest N accepted (memory and time grow with N; far above the paper's 1024).
pub const N_MAX: usize = 1_000_000;

/// Parameters of one packing's creation.
#[derive(Clone, Debug, PartialEq)]
pub struct CreateParams {
    /// Number of disks N (even, 10 ≤ N ≤ [`N_MAX`] in practice: [`CreateParams::validate`]
    /// refuses boxes too small for the nearest-image convention).
    pub n: usize,
    /// Target pressure P0 (units k).
    pub p0: Real,
    /// Ensemble master seed.
    pub seed: u64,
    /// Member index within the ensemble.
    pub index: u64,
    /// Initial packing fraction φ_init (the paper: 0.8, well below φ_J ≈ 0.84).
    pub phi_init: Real,
    /// Stage 2 ends when the mean overlap is below this (R_s; watched as the mean contact
    /// force of an overlap this size).
    pub resolve_overlap: Real,
    /// Verlet skin (R_s).
    pub skin: Real,
    /// FIRE settings of the free-box stages.
    pub fire: FireParams,
    /// How the free-box stage reaches P0.
    pub protocol: Protocol,
    /// The pair potential (harmonic, the paper's model, by default).
    pub potential: Potential,
}

pub use jamkit_core::Protocol;

/// |P − P0|/P0 at which [`Protocol::Fast`] hands over to Newton: where FIRE's creep starts
/// (93–97 % of FIRE's iterations near jamming are spent within 5 % of P0).
pub const FAST_CREEP_START: Real = 0.05;

/// The creation record of a packing file's header ([`Created::header_record`]), read back
/// typed.
#[derive(Clone, Debug, PartialEq)]
pub struct CreationRecord {
    /// FIRE iterations of all stages.
    pub iterations: u64,
    /// How the final minimisation ended.
    pub termination: crate::Termination,
    /// Largest non-rattler net force relative to the mean contact force.
    pub res_force: Real,
    /// |P − P0| / P0.
    pub res_pressure: Real,
    /// |σxy| / P0.
    pub res_shear: Real,
    /// |τ| / P0.
    pub res_tau: Real,
    /// Tolerance applied (max of 1e-12 and the round-off floor).
    pub tolerance: Real,
    /// The round-off floor c·ε·L/f̄ (relative, like the residuals).
    pub floor: Real,
    /// Creation protocol ([`Protocol::Direct`] when absent: files written before protocols
    /// existed).
    pub protocol: Protocol,
    /// Wall time of the creation (s).
    pub seconds: Real,
    /// The pair potential (harmonic when absent).
    pub potential: Potential,
}

impl CreationRecord {
    /// Read the record from a header's `key = value` lines (the first of a repeated key
    /// counts); the error names the missing or malformed key.
    pub fn from_header(extra: &[(String, String)]) -> Result<Self, String> {
        let get = |k: &str| {
            extra
                .iter()
                .find(|(key, _)| key == k)
                .map(|(_, v)| v.as_str())
        };
        let need = |k: &str| get(k).ok_or_else(|| format!("creation record lacks `{k}`"));
        fn number<T: std::str::FromStr>(k: &str, v: &str) -> Result<T, String> {
            v.parse()
                .map_err(|_| format!("`{k} = {v}` is not a number"))
        }
        let num = |k: &str| -> Result<Real, String> { number(k, need(k)?) };
        let termination = need("termination")?;
        let termination: crate::Termination = termination
            .parse()
            .map_err(|e| format!("`termination = {termination}`: {e}"))?;
        let protocol = match get("protocol") {
            None => Protocol::Direct,
            Some(v) => Protocol::from_name(v)
                .ok_or_else(|| format!("`protocol = {v}` is not a known creation protocol"))?,
        };
        let potential = match get("potential") {
            None => Potential::Harmonic,
            Some(v) => v.parse().map_err(|e| format!("`potential = {v}`: {e}"))?,
        };
        Ok(Self {
            iterations: number("iterations", need("iterations")?)?,
            termination,
            res_force: num("res_force")?,
            res_pressure: num("res_pressure")?,
            res_shear: num("res_shear")?,
            res_tau: num("res_tau")?,
            tolerance: num("tolerance")?,
            floor: num("floor")?,
            protocol,
            seconds: num("seconds")?,
            potential,
        })
    }

    /// Whether the final minimisation met its criteria.
    pub fn converged(&self) -> bool {
        self.termination == crate::Termination::Converged
    }
}

impl CreateParams {
    /// Defaults for (N, P0): φ_init = 0.8, overlaps resolved to a mean of 0.05 R_s, skin 0.3.
    pub fn new(n: usize, p0: Real, seed: u64, index: u64) -> Self {
        Self {
            n,
            p0,
            seed,
            index,
            phi_init: 0.8,
            resolve_overlap: 0.05,
            skin: 0.3,
            fire: FireParams::default(),
            protocol: Protocol::Direct,
            potential: Potential::Harmonic,
        }
    }

    /// Check N, P0 and φ_init.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.n < 4 || !self.n.is_multiple_of(2) {
            return Err(SimError::InvalidParameter {
                name: "N",
                value: self.n.to_string(),
                why: "must be even and at least 4 (half small, half large disks)",
            });
        }
        if self.n > N_MAX {
            return Err(SimError::InvalidParameter {
                name: "N",
                value: self.n.to_string(),
                why: "too large: at most N_MAX = 1000000",
            });
        }
        if !(self.p0.is_finite() && self.p0 > 0.0) {
            return Err(SimError::InvalidParameter {
                name: "pressure",
                value: self.p0.to_string(),
                why: "must be positive and finite",
            });
        }
        if !(P0_MIN..=P0_MAX).contains(&self.p0) {
            return Err(SimError::InvalidParameter {
                name: "pressure",
                value: format!("{:e}", self.p0),
                why: "outside the model's range [1e-9, 0.1] k: below, f64 cannot resolve the overlaps; above, harmonic disks overlap beyond the model (phi > 1)",
            });
        }
        if let Protocol::Ladder { start } = self.protocol {
            if !(start.is_finite() && start > 0.0) {
                return Err(SimError::InvalidParameter {
                    name: "ladder start pressure",
                    value: start.to_string(),
                    why: "must be positive and finite",
                });
            }
        }
        if !(self.phi_init > 0.0 && self.phi_init < 1.0) {
            return Err(SimError::InvalidParameter {
                name: "phi_init",
                value: self.phi_init.to_string(),
                why: "must lie in (0, 1)",
            });
        }
        if half_box_lower_bound(self.n) <= 2.0 * R_LARGE {
            return Err(SimError::InvalidParameter {
                name: "N",
                value: self.n.to_string(),
                why: "too small: the periodic box would be narrower than twice the largest contact distance, so a pair could touch through two images (N >= 10 works at every pressure)",
            });
        }
        self.fire.validate()
    }
}

/// A lower bound on half the smaller box edge of any packing we make of N disks (R_s): the
/// square box at φ = 1.1 (φ ≈ 1.0 at P0 = 0.1), less 5% for the box's aspect ratio.
fn half_box_lower_bound(n: usize) -> Real {
    let area: Real = Packing::bidisperse_radii(n)
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum();
    0.95 * 0.5 * (area / 1.1).sqrt()
}

/// SplitMix64 finaliser: a bijective 64-bit mixer.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of member `index` of ensemble (N, P0) under master seed `seed`.
pub fn member_seed(seed: u64, n: usize, p0: Real, index: u64) -> u64 {
    let mut h = mix64(seed);
    for v in [n as u64, p0.to_bits(), index] {
        h = mix64(h ^ v);
    }
    h
}

/// N bidisperse disks at uniform random positions in a square box at packing fraction `phi`.
pub fn random_packing(
    n: usize,
    phi: Real,
    p0: Real,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Packing, SimError> {
    let radii = Packing::bidisperse_radii(n);
    let disk_area: Real = radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    let cell = Cell::square((disk_area / phi).sqrt())?;
    let frac = (0..n)
        .map(|_| [rng.random::<Real>(), rng.random::<Real>()])
        .collect();
    Ok(Packing::new(cell, frac, radii, p0)?)
}

/// A created packing and how it was made.
#[derive(Clone, Debug)]
pub struct Created {
    /// The packing (positions wrapped into the box).
    pub packing: Packing,
    /// Outcome of the fixed-box overlap resolution.
    pub resolve: Outcome,
    /// Outcomes of the ladder's stages above P0 ([`Protocol::Ladder`]; empty otherwise).
    pub ladder: Vec<Outcome>,
    /// Outcome of the free-box enthalpy minimisation at P0 (for [`Protocol::Newton`] and
    /// [`Protocol::Fast`], FIRE's verdict on the final state: `iterations` counts only that
    /// last FIRE call).
    pub relax: Outcome,
    /// What the Newton phases did ([`Protocol::Newton`] and [`Protocol::Fast`] only).
    pub hybrid: Option<HybridReport>,
    /// The pair potential the packing was made with.
    pub potential: Potential,
}

impl Created {
    /// Total FIRE iterations of all stages.
    pub fn iterations(&self) -> usize {
        let relax = match &self.hybrid {
            Some(h) => h.fire_iterations,
            None => self.relax.iterations,
        };
        self.resolve.iterations + self.ladder.iter().map(|o| o.iterations).sum::<usize>() + relax
    }

    /// Newton steps of all phases (0 unless [`Protocol::Newton`] or [`Protocol::Fast`]).
    pub fn newton_steps(&self) -> usize {
        self.hybrid.map_or(0, |h| h.newton_steps)
    }

    /// The creation record that `jamkit create` and studies store in a packing file's header:
    /// iterations, termination, the four residuals, tolerance and floor used, protocol,
    /// wall time `seconds` (s) and, unless harmonic, the `potential`. Floats in Rust's
    /// shortest round-trip form.
    pub fn header_record(&self, protocol: &Protocol, seconds: Real) -> Vec<(String, String)> {
        let r = &self.relax.residuals;
        let mut record = vec![
            ("iterations".into(), self.iterations().to_string()),
            (
                "resolve_iterations".into(),
                self.resolve.iterations.to_string(),
            ),
            ("termination".into(), self.relax.reason.as_str().into()),
            ("res_force".into(), format!("{:?}", r.force)),
            ("res_pressure".into(), format!("{:?}", r.pressure)),
            ("res_shear".into(), format!("{:?}", r.shear_stress)),
            ("res_tau".into(), format!("{:?}", r.tau)),
            ("tolerance".into(), format!("{:?}", self.relax.tolerance)),
            ("floor".into(), format!("{:?}", self.relax.floor)),
            ("protocol".into(), protocol.name()),
            ("seconds".into(), format!("{seconds:.6}")),
        ];
        // harmonic, the model's potential, is implied when absent (so harmonic records stay
        // as they were before the key existed)
        if self.potential != Potential::Harmonic {
            record.push(("potential".into(), self.potential.as_str().into()));
        }
        record
    }
}

/// Create one shear-stabilised packing (see the module docs).
pub fn create(params: &CreateParams) -> Result<Created, SimError> {
    params.validate()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(member_seed(
        params.seed,
        params.n,
        params.p0,
        params.index,
    ));
    let mut p = random_packing(params.n, params.phi_init, params.p0, &mut rng)?;
    let mut nl = NeighborList::new(params.skin);
    let pot = params.potential;
    // the stage watches the mean contact force: the mean overlap δ for harmonic disks,
    // δ^{3/2} for Hertzian ones
    let limit = match pot {
        Potential::Harmonic => params.resolve_overlap,
        Potential::Hertzian => params.resolve_overlap.powf(1.5),
    };
    let resolve_params = FireParams {
        max_iter: 100_000,
        ..params.fire.clone()
    };
    let resolve = fire::minimize_until(
        &mut p,
        &mut nl,
        &pot,
        BoxMode::Fixed,
        &resolve_params,
        |_, e| e.contacts == 0 || e.force_sum / (e.contacts as Real) < limit,
    )?;
    let mut ladder = Vec::new();
    if let Protocol::Ladder { start } = params.protocol {
        let mut pressure = start;
        while pressure > params.p0 * (1.0 + 1e-9) {
            p.p0 = pressure;
            let out = fire::minimize(&mut p, &mut nl, &pot, BoxMode::Free, &params.fire)?;
            ladder.push(out);
            if !out.converged() {
                break;
            }
            pressure = (pressure / 10.0).max(params.p0);
        }
        p.p0 = params.p0;
    }
    let creep_start = match params.protocol {
        Protocol::Newton => Some(None),
        Protocol::Fast => Some(Some(FAST_CREEP_START)),
        Protocol::Direct | Protocol::Ladder { .. } => None,
    };
    let (relax, hybrid) = if let Some(creep_start) = creep_start {
        let hp = HybridParams {
            fire: params.fire.clone(),
            creep_start,
            ..HybridParams::default()
        };
        let (out, report) = relax_hybrid(&mut p, &mut nl, &pot, &hp)?;
        (out, Some(report))
    } else {
        let out = fire::minimize(&mut p, &mut nl, &pot, BoxMode::Free, &params.fire)?;
        (out, None)
    };
    p.wrap();
    Ok(Created {
        packing: p,
        resolve,
        ladder,
        relax,
        hybrid,
        potential: pot,
    })
}

#[cfg(test)]
mod creation_record_tests {
    use super::*;
    use crate::Termination;

    fn pairs(kv: &[(&str, &str)]) -> Vec<(String, String)> {
        kv.iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    const FULL: [(&str, &str); 10] = [
        ("iterations", "1234"),
        ("termination", "converged"),
        ("res_force", "1e-13"),
        ("res_pressure", "2e-14"),
        ("res_shear", "3e-15"),
        ("res_tau", "4e-16"),
        ("tolerance", "1e-12"),
        ("floor", "5e-13"),
        ("protocol", "newton"),
        ("seconds", "0.25"),
    ];

    #[test]
    fn a_full_record_reads_typed() {
        let r = CreationRecord::from_header(&pairs(&FULL)).unwrap();
        assert_eq!(r.iterations, 1234);
        assert!(r.converged());
        assert_eq!((r.res_force, r.res_tau, r.floor), (1e-13, 4e-16, 5e-13));
        assert_eq!((r.protocol, r.seconds), (Protocol::Newton, 0.25));
        // no `potential` key: the model's harmonic potential
        assert_eq!(r.potential, Potential::Harmonic);
        let mut hertz = FULL.to_vec();
        hertz.push(("potential", "hertzian"));
        hertz.push(("potential", "lj"));
        // the first `potential` line counts
        let r = CreationRecord::from_header(&pairs(&hertz)).unwrap();
        assert_eq!(r.potential, Potential::Hertzian);
        let mut stopped = FULL;
        stopped[1] = ("termination", "max_iterations");
        let r = CreationRecord::from_header(&pairs(&stopped)).unwrap();
        assert_eq!(r.termination, Termination::MaxIterations);
        assert!(!r.converged());
    }

    #[test]
    fn protocol_names_read_back() {
        for p in [
            Protocol::Direct,
            Protocol::Newton,
            Protocol::Fast,
            Protocol::Ladder { start: 1e-4 },
            Protocol::Ladder { start: 3.7e-2 },
        ] {
            assert_eq!(Protocol::from_name(&p.name()), Some(p));
        }
        for bad in ["ladder(-1)", "ladder()", "ladder(1e-4", "fire", ""] {
            assert_eq!(Protocol::from_name(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_missing_or_malformed_key_is_named() {
        let without: Vec<_> = FULL
            .iter()
            .copied()
            .filter(|(k, _)| *k != "floor")
            .collect();
        let e = CreationRecord::from_header(&pairs(&without)).unwrap_err();
        assert!(e.contains("`floor`"), "{e}");
        for (k, v) in [
            ("iterations", "many"),
            ("termination", "tired"),
            ("protocol", "fire"),
            ("potential", "lj"),
        ] {
            let mut bad: Vec<_> = FULL.iter().copied().filter(|(key, _)| *key != k).collect();
            bad.push((k, v));
            let e = CreationRecord::from_header(&pairs(&bad)).unwrap_err();
            assert!(e.contains(&format!("{k} = {v}")), "{e}");
        }
        // older files: no protocol means the direct protocol
        let old: Vec<_> = FULL
            .iter()
            .copied()
            .filter(|(k, _)| *k != "protocol")
            .collect();
        assert_eq!(
            CreationRecord::from_header(&pairs(&old)).unwrap().protocol,
            Protocol::Direct
        );
    }
}
