//! A jammed packing made at fixed box (P₀ = 0), for the response benchmark
//! (`jamkit bench --only response`) and for tests that need P ≠ P₀.

use jamkit_core::{NeighborList, Packing};

use super::ResponseError;
use crate::newton::{Newton, NewtonParams};

/// A jammed benchmark packing at fixed box: N bidisperse disks at random positions at
/// φ = 0.86 (above jamming, φ_J ≈ 0.84; P₀ = 0), relaxed by [`crate::fire`] at fixed box to a
/// force residual of 1e-5 of the mean contact force, then polished by [`crate::newton`] to its
/// default criterion. Takes a few minutes at N = 65536.
pub fn benchmark_packing(n: usize, seed: u64) -> Result<Packing, ResponseError> {
    use rand::SeedableRng;
    let pot = jamkit_core::Harmonic::default();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(crate::create::member_seed(
        seed, n, 0.0, 0,
    ));
    let mut p = crate::create::random_packing(n, 0.86, 0.0, &mut rng)?;
    let mut nl = NeighborList::new(0.3);
    let fire = crate::FireParams {
        force_tol: 1e-5,
        ..Default::default()
    };
    let out = crate::minimize(&mut p, &mut nl, &pot, crate::BoxMode::Fixed, &fire)?;
    if !out.converged() {
        return Err(ResponseError::NotConverged {
            stage: "benchmark packing (FIRE at fixed box)",
            reason: out.reason,
        });
    }
    let polished = Newton::new().relax(&mut p, &mut nl, &pot, &NewtonParams::default())?;
    if !polished.outcome.converged() {
        return Err(ResponseError::NotConverged {
            stage: "benchmark packing (Newton polish)",
            reason: polished.outcome.reason,
        });
    }
    p.wrap();
    Ok(p)
}
