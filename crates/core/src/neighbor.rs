//! Verlet neighbour list with a skin, built in O(N) by a cell list in fractional coordinates.
//!
//! Each listed [`Pair`] carries the integer image shift n for which the pair vector is
//! r_ij = h·(s_i − s_j + n). The list stays exact while no unlisted pair can have come within
//! its contact distance d_ij = R_i + R_j. With d_max the largest contact distance, skin w,
//! Δ the largest particle displacement since the build (measured in the build box) and σ the
//! smallest singular value of the box deformation F = h·h_build⁻¹ since the build, any
//! unlisted pair is at least σ·(d + w − 2Δ) apart, so the list is valid while
//! 2Δ ≤ w and σ·(d_max + w − 2Δ) ≥ d_max. This covers particle motion and box deformation
//! (enthalpy minimisation, shear) alike.
//!
//! Building: fractional coordinates are wrapped into [0, 1) and binned into nx × ny cells
//! with Lyy/ny ≥ ℓ and Lxx/nx ≥ ℓ·(1 + |Lyx|/Lyy), ℓ = d_max + w, so that every pair closer
//! than ℓ sits in adjacent cells at any tilt. Boxes with fewer than three cells along a
//! direction fall back to the all-pairs loop (the small-N case).

use crate::{Cell, CoreError, Packing, Real};

/// A listed pair i < j with its periodic image shift and contact distance. Lists are sorted
/// by (i, j), which [`crate::observables::evaluate_with`] relies on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// First particle.
    pub i: u32,
    /// Second particle (i < j).
    pub j: u32,
    /// Image shift n, r_ij = h·(s_i − s_j + n): whole numbers, stored compactly (exact in
    /// f32) to keep the list small; read it with [`Pair::shift`].
    image: [f32; 2],
    /// Contact distance d_ij = R_i + R_j (R_s).
    pub d: Real,
}

impl Pair {
    /// A pair; `shift` must hold whole numbers (as every image shift does).
    pub fn new(i: u32, j: u32, shift: [Real; 2], d: Real) -> Self {
        debug_assert!(shift.iter().all(|v| v.fract() == 0.0 && v.abs() < 1e7));
        Self {
            i,
            j,
            image: [shift[0] as f32, shift[1] as f32],
            d,
        }
    }

    /// The image shift n (whole numbers).
    #[inline(always)]
    pub fn shift(&self) -> [Real; 2] {
        [self.image[0] as Real, self.image[1] as Real]
    }
}

/// A Verlet list: pairs within d_ij + skin at build time.
#[derive(Clone, Debug)]
pub struct NeighborList {
    /// The skin asked for.
    requested_skin: Real,
    /// The skin of the current build (the requested one, capped to fit the box).
    skin: Real,
    pairs: Vec<Pair>,
    ref_frac: Vec<[Real; 2]>,
    ref_cell: Option<Cell>,
    d_max: Real,
    builds: usize,
    // scratch for the cell list
    heads: Vec<u32>,
    next: Vec<u32>,
    /// For large lists (see [`PARALLEL_MIN_PARTICLES`]): `row_start[i]..row_start[i+1]` are
    /// the pairs with first index i, and `incoming[incoming_start[j]..incoming_start[j+1]]`
    /// the indices of the pairs with second index j, in increasing order. Empty otherwise.
    row_start: Vec<u32>,
    incoming_start: Vec<u32>,
    incoming: Vec<u32>,
}

/// Lists of at least this many particles carry the per-particle index of their pairs that
/// the parallel force pass needs ([`crate::observables`]): 4 bytes per pair and 8 per
/// particle. Below it every pass is serial.
pub const PARALLEL_MIN_PARTICLES: usize = 4096;

const NONE: u32 = u32::MAX;

impl NeighborList {
    /// An empty list with the given skin (R_s). 0.3·R_s suits the paper's packings: the list
    /// holds about twice the contacts and rebuilds rarely.
    pub fn new(skin: Real) -> Self {
        Self {
            requested_skin: skin,
            skin,
            pairs: Vec::new(),
            ref_frac: Vec::new(),
            ref_cell: None,
            d_max: 0.0,
            builds: 0,
            heads: Vec::new(),
            next: Vec::new(),
            row_start: Vec::new(),
            incoming_start: Vec::new(),
            incoming: Vec::new(),
        }
    }

    /// The per-particle pair index of a large list: (row_start, incoming_start, incoming);
    /// `None` for lists below [`PARALLEL_MIN_PARTICLES`] particles.
    pub fn pair_index(&self) -> Option<(&[u32], &[u32], &[u32])> {
        (!self.row_start.is_empty()).then_some((
            &self.row_start[..],
            &self.incoming_start[..],
            &self.incoming[..],
        ))
    }

    /// Build the per-particle pair index (see [`NeighborList::pair_index`]).
    fn index_pairs(&mut self, n: usize) {
        self.row_start.clear();
        self.incoming_start.clear();
        self.incoming.clear();
        if n < PARALLEL_MIN_PARTICLES {
            return;
        }
        self.row_start.resize(n + 1, 0);
        self.incoming_start.resize(n + 1, 0);
        for q in &self.pairs {
            self.row_start[q.i as usize + 1] += 1;
            self.incoming_start[q.j as usize + 1] += 1;
        }
        for k in 0..n {
            self.row_start[k + 1] += self.row_start[k];
            self.incoming_start[k + 1] += self.incoming_start[k];
        }
        self.incoming.resize(self.pairs.len(), 0);
        let mut fill: Vec<u32> = self.incoming_start[..n].to_vec();
        for (k, q) in self.pairs.iter().enumerate() {
            let j = q.j as usize;
            self.incoming[fill[j] as usize] = k as u32;
            fill[j] += 1;
        }
    }

    /// The listed pairs.
    #[inline]
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// The skin of the current build (R_s): the requested one, or less in a box too small for
    /// it.
    pub fn skin(&self) -> Real {
        self.skin
    }

    /// How many times the list was built.
    pub fn builds(&self) -> usize {
        self.builds
    }

    /// Build the list for `p`. The list range d_max + skin must not exceed half the smaller
    /// box edge (else a pair could interact through two images): in a box too small for the
    /// requested skin, the skin of this build is reduced to fit; the build fails only if the
    /// box is narrower than 2·d_max.
    pub fn build(&mut self, p: &Packing) -> Result<(), CoreError> {
        let n = p.n();
        let c = p.cell;
        let d_max = 2.0 * p.max_radius();
        let half = 0.5 * c.lxx().min(c.lyy());
        if !(d_max < half) {
            return Err(CoreError::BoxTooSmall {
                range: d_max,
                half_width: half,
            });
        }
        self.skin = self.requested_skin.min(half - d_max);
        let range = d_max + self.skin;
        for s in &p.frac {
            if !(s[0].is_finite() && s[1].is_finite()) {
                return Err(CoreError::NonFinite("particle positions"));
            }
        }
        self.pairs.clear();
        self.d_max = d_max;
        // cells at least as large as the list range; in a dilute box, coarser cells so that
        // there are at most about 2N of them (memory stays O(N))
        let cap = (2 * n).max(9);
        let mut ny = ((c.lyy() / range).floor() as usize).min(cap);
        let mut nx =
            ((c.lxx() / (range * (1.0 + (c.lyx() / c.lyy()).abs()))).floor() as usize).min(cap);
        while nx * ny > cap {
            if nx >= ny {
                nx /= 2;
            } else {
                ny /= 2;
            }
        }
        if nx >= 3 && ny >= 3 && n >= 64 {
            self.build_cells(p, nx, ny, range);
        } else {
            self.build_all_pairs(p, range);
        }
        self.index_pairs(n);
        self.ref_frac.clear();
        self.ref_frac.extend_from_slice(&p.frac);
        self.ref_cell = Some(c);
        self.builds += 1;
        Ok(())
    }

    #[inline]
    fn try_pair(&mut self, p: &Packing, i: usize, j: usize, range: Real) {
        let (si, sj) = (p.frac[i], p.frac[j]);
        let ds = [si[0] - sj[0], si[1] - sj[1]];
        let n = p.cell.min_image_shift(ds);
        let r = p.cell.to_cart([ds[0] + n[0], ds[1] + n[1]]);
        let d = p.radii[i] + p.radii[j];
        let lim = d + self.skin;
        debug_assert!(lim <= range + 1e-12);
        if r[0] * r[0] + r[1] * r[1] < lim * lim {
            let (a, b, shift) = if i < j {
                (i, j, n)
            } else {
                (j, i, [-n[0], -n[1]])
            };
            self.pairs.push(Pair::new(a as u32, b as u32, shift, d));
        }
    }

    fn build_all_pairs(&mut self, p: &Packing, range: Real) {
        let n = p.n();
        for i in 0..n {
            for j in (i + 1)..n {
                self.try_pair(p, i, j, range);
            }
        }
    }

    fn build_cells(&mut self, p: &Packing, nx: usize, ny: usize, range: Real) {
        let n = p.n();
        self.heads.clear();
        self.heads.resize(nx * ny, NONE);
        self.next.clear();
        self.next.resize(n, NONE);
        let cell_of = |s: [Real; 2]| -> (usize, usize) {
            let u = s[0] - s[0].floor();
            let v = s[1] - s[1].floor();
            (
                ((u * nx as Real) as usize).min(nx - 1),
                ((v * ny as Real) as usize).min(ny - 1),
            )
        };
        for i in 0..n {
            let (cx, cy) = cell_of(p.frac[i]);
            let c = cy * nx + cx;
            self.next[i] = self.heads[c];
            self.heads[c] = i as u32;
        }
        for i in 0..n {
            let (cx, cy) = cell_of(p.frac[i]);
            for oy in [ny - 1, 0, 1] {
                let yy = (cy + oy) % ny;
                for ox in [nx - 1, 0, 1] {
                    let xx = (cx + ox) % nx;
                    let mut j = self.heads[yy * nx + xx];
                    while j != NONE {
                        let ju = j as usize;
                        if ju > i {
                            self.try_pair(p, i, ju, range);
                        }
                        j = self.next[ju];
                    }
                }
            }
        }
        // Deterministic order independent of binning, and cache-friendly by first index.
        self.pairs.sort_unstable_by_key(|q| (q.i, q.j));
    }

    /// Largest particle displacement since the build, measured in the build box (R_s);
    /// infinite before the first build.
    pub fn max_displacement(&self, p: &Packing) -> Real {
        let Some(rc) = self.ref_cell else {
            return Real::INFINITY;
        };
        if self.ref_frac.len() != p.n() {
            return Real::INFINITY;
        }
        let mut dmax2: Real = 0.0;
        for (s, s0) in p.frac.iter().zip(&self.ref_frac) {
            let d = rc.to_cart([s[0] - s0[0], s[1] - s0[1]]);
            dmax2 = dmax2.max(d[0] * d[0] + d[1] * d[1]);
        }
        dmax2.sqrt()
    }

    /// Whether the list is exact for `p` given an upper bound `dmax` on the particle
    /// displacements since the build (measured in the build box). O(1): callers that track a
    /// bound avoid the O(N) pass of [`NeighborList::is_valid`].
    pub fn is_valid_with(&self, p: &Packing, dmax: Real) -> bool {
        let Some(rc) = self.ref_cell else {
            return false;
        };
        let twice = 2.0 * dmax;
        if !(twice <= self.skin) || self.ref_frac.len() != p.n() {
            return false;
        }
        let sigma = p.cell.min_stretch_from(&rc);
        sigma >= 1.0 || sigma * (self.d_max + self.skin - twice) >= self.d_max
    }

    /// Smallest singular value of the box deformation since the build (1 before any build).
    pub fn min_stretch(&self, p: &Packing) -> Real {
        self.ref_cell.map_or(1.0, |rc| p.cell.min_stretch_from(&rc))
    }

    /// Whether the list is still exact for `p` (see the module docs for the criterion).
    pub fn is_valid(&self, p: &Packing) -> bool {
        self.is_valid_with(p, self.max_displacement(p))
    }

    /// Rebuild if the list is no longer exact; returns whether it rebuilt.
    pub fn update(&mut self, p: &Packing) -> Result<bool, CoreError> {
        if self.is_valid(p) {
            Ok(false)
        } else {
            self.build(p)?;
            Ok(true)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn random_packing(n: usize, phi: Real, tilt: Real, seed: u64) -> Packing {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let radii = Packing::bidisperse_radii(n);
        let area: Real = radii
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<Real>()
            / phi;
        let l = area.sqrt();
        let cell = Cell::new(l * 0.97, tilt * l, l / 0.97).unwrap();
        let frac = (0..n)
            .map(|_| [rng.random::<Real>() * 3.0 - 1.0, rng.random::<Real>()])
            .collect();
        Packing::new(cell, frac, radii, 0.0).unwrap()
    }

    /// All pairs within d + skin, found by brute force over images.
    fn brute(p: &Packing, skin: Real) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..p.n() {
            for j in (i + 1)..p.n() {
                let ds = [p.frac[i][0] - p.frac[j][0], p.frac[i][1] - p.frac[j][1]];
                let d = p.radii[i] + p.radii[j] + skin;
                let mut found = false;
                for a in -6..=6 {
                    for b in -3..=3 {
                        let r = p.cell.to_cart([ds[0] + a as Real, ds[1] + b as Real]);
                        if r[0] * r[0] + r[1] * r[1] < d * d {
                            found = true;
                        }
                    }
                }
                if found {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }

    #[test]
    fn cell_list_matches_brute_force_at_tilts() {
        for (k, &tilt) in [0.0, 0.31, -0.5, 1.7].iter().enumerate() {
            let p = random_packing(400, 0.85, tilt, k as u64);
            let mut nl = NeighborList::new(0.3);
            nl.build(&p).unwrap();
            let mut got: Vec<(u32, u32)> = nl.pairs().iter().map(|q| (q.i, q.j)).collect();
            got.sort();
            assert_eq!(got, brute(&p, 0.3), "tilt {tilt}");
        }
    }

    #[test]
    fn dilute_and_huge_boxes_stay_small_in_memory() {
        for l in [1e3, 1e6, 1e300] {
            let mut p = random_packing(100, 0.85, 0.0, 1);
            p.cell = Cell::new(l, 0.0, l).unwrap();
            let mut nl = NeighborList::new(0.3);
            nl.build(&p).unwrap();
            assert!(
                nl.heads.len() <= 200,
                "{} cells for N = 100",
                nl.heads.len()
            );
            assert_eq!(nl.pairs().len(), brute(&p, 0.3).len());
        }
    }

    #[test]
    fn skin_shrinks_to_fit_a_small_box_and_tiny_boxes_fail() {
        let mut p = random_packing(16, 0.9, 0.0, 2);
        p.cell = Cell::new(6.0, 0.0, 6.2).unwrap();
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        assert!(
            (nl.skin() - (3.0 - 2.8)).abs() < 1e-12,
            "skin {}",
            nl.skin()
        );
        let mut got: Vec<(u32, u32)> = nl.pairs().iter().map(|q| (q.i, q.j)).collect();
        got.sort();
        assert_eq!(got, brute(&p, nl.skin()));
        p.cell = Cell::new(5.5, 0.0, 6.2).unwrap();
        assert!(matches!(nl.build(&p), Err(CoreError::BoxTooSmall { .. })));
    }

    #[test]
    fn small_box_all_pairs() {
        let p = random_packing(16, 0.9, 0.4, 9);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        let mut got: Vec<(u32, u32)> = nl.pairs().iter().map(|q| (q.i, q.j)).collect();
        got.sort();
        assert_eq!(got, brute(&p, 0.3));
    }

    #[test]
    fn validity_tracks_motion_and_deformation() {
        let mut p = random_packing(100, 0.85, 0.1, 3);
        let mut nl = NeighborList::new(0.3);
        nl.build(&p).unwrap();
        assert!(nl.is_valid(&p));
        p.frac[5][0] += 0.1 / p.cell.lxx();
        assert!(nl.is_valid(&p), "a move of 0.1 < skin/2 keeps the list");
        p.frac[5][0] += 0.1 / p.cell.lxx();
        assert!(!nl.is_valid(&p), "a move of 0.2 > skin/2 invalidates it");
        nl.build(&p).unwrap();
        p.cell = p.cell.sheared(0.01);
        assert!(
            nl.is_valid(&p),
            "1% shear shrinks distances by 0.5%: within the skin"
        );
        p.cell = p.cell.sheared(0.2);
        assert!(!nl.is_valid(&p), "21% shear does not");
    }
}
