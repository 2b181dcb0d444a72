//! Contacts and rattlers.
//!
//! A contact is a listed pair with overlap δ_ij = R_i + R_j − r_ij > 0. Rattlers are found
//! iteratively: a particle with fewer than 3 contacts among non-rattlers is a rattler; so is a
//! particle with exactly 3 such contacts whose centre lies outside (or on the edge of) the
//! triangle of its three contact neighbours, because three repulsive forces then cannot
//! balance. Removing a rattler can make its neighbours rattlers; the removal repeats until
//! nothing changes. Z = 2·N_c/N' counts contacts between non-rattlers only.

use crate::{NeighborList, Packing, Real};

/// One contact: i < j, r = x_i − x_j (nearest image, R_s), overlap δ > 0 (R_s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Pair vector r_ij = x_i − x_j + image (R_s).
    pub r: [Real; 2],
    /// Overlap δ = R_i + R_j − |r| (R_s).
    pub overlap: Real,
    /// Image shift n of the pair (see [`crate::Pair`]).
    pub shift: [Real; 2],
}

/// All overlapping pairs in the list, in list order.
pub fn contacts(p: &Packing, nl: &NeighborList) -> Vec<Contact> {
    let c = p.cell;
    let mut out = Vec::new();
    for q in nl.pairs() {
        let (si, sj) = (p.frac[q.i as usize], p.frac[q.j as usize]);
        let r = c.to_cart([si[0] - sj[0] + q.shift()[0], si[1] - sj[1] + q.shift()[1]]);
        let r2 = r[0] * r[0] + r[1] * r[1];
        if r2 < q.d * q.d {
            out.push(Contact {
                i: q.i,
                j: q.j,
                r,
                overlap: q.d - r2.sqrt(),
                shift: q.shift(),
            });
        }
    }
    out
}

/// The load-bearing network: which particles rattle, and contact numbers among the rest.
#[derive(Clone, Debug, PartialEq)]
pub struct RattlerAnalysis {
    /// `rattler[i]` is true for rattlers.
    pub rattler: Vec<bool>,
    /// Number of rattlers.
    pub n_rattlers: usize,
    /// N_c: contacts between non-rattlers.
    pub contacts: usize,
    /// Sorted (i, j) pairs of the contacts between non-rattlers.
    pub network: Vec<(u32, u32)>,
}

impl RattlerAnalysis {
    /// N': number of non-rattlers.
    pub fn n_nonrattlers(&self) -> usize {
        self.rattler.len() - self.n_rattlers
    }

    /// Z = 2 N_c / N' (0 when every particle rattles).
    pub fn z(&self) -> Real {
        let n = self.n_nonrattlers();
        if n == 0 {
            0.0
        } else {
            2.0 * self.contacts as Real / n as Real
        }
    }

    /// Largest net force magnitude on a non-rattler and on a rattler (k·R_s), from a force
    /// per particle; 0 where there is none.
    pub fn max_forces(&self, forces: &[[Real; 2]]) -> (Real, Real) {
        let (mut network, mut rattlers) = (0.0 as Real, 0.0 as Real);
        for (f, &r) in forces.iter().zip(&self.rattler) {
            let f2 = f[0] * f[0] + f[1] * f[1];
            if r {
                rattlers = rattlers.max(f2);
            } else {
                network = network.max(f2);
            }
        }
        (network.sqrt(), rattlers.sqrt())
    }

    /// Excess contacts N_c − (2N' + 1) over the isostatic count of a packing whose box
    /// degrees of freedom are free (two translations removed, three box modes added).
    pub fn excess_contacts(&self) -> i64 {
        self.contacts as i64 - (2 * self.n_nonrattlers() as i64 + 1)
    }
}

/// Whether the origin lies strictly inside the triangle with vertices a, b, c.
fn origin_strictly_inside(a: [Real; 2], b: [Real; 2], c: [Real; 2]) -> bool {
    let cross = |p: [Real; 2], q: [Real; 2]| p[0] * q[1] - p[1] * q[0];
    // orientation of the origin relative to each directed edge
    let s1 = cross([b[0] - a[0], b[1] - a[1]], [-a[0], -a[1]]);
    let s2 = cross([c[0] - b[0], c[1] - b[1]], [-b[0], -b[1]]);
    let s3 = cross([a[0] - c[0], a[1] - c[1]], [-c[0], -c[1]]);
    (s1 > 0.0 && s2 > 0.0 && s3 > 0.0) || (s1 < 0.0 && s2 < 0.0 && s3 < 0.0)
}

/// Identify rattlers from a contact list of `n` particles (see the module docs).
pub fn rattler_analysis(n: usize, contacts: &[Contact]) -> RattlerAnalysis {
    rattler_analysis_holding(n, contacts, &[])
}

/// [`rattler_analysis`] with the particles flagged in `held` (indexed like the particles; an
/// empty slice holds none) never counted as rattlers: a particle known to carry load (a
/// relaxed state's loaded rattler at a tipping point, see `jamkit_sim::newton`) stays in the
/// network with its contacts, and the count rule decides the rest.
pub fn rattler_analysis_holding(n: usize, contacts: &[Contact], held: &[bool]) -> RattlerAnalysis {
    // adjacency: for each particle, (contact index) list
    let mut deg = vec![0usize; n];
    for c in contacts {
        deg[c.i as usize] += 1;
        deg[c.j as usize] += 1;
    }
    let mut start = vec![0usize; n + 1];
    for i in 0..n {
        start[i + 1] = start[i] + deg[i];
    }
    let mut fill = start.clone();
    let mut adj = vec![0usize; start[n]];
    for (k, c) in contacts.iter().enumerate() {
        adj[fill[c.i as usize]] = k;
        fill[c.i as usize] += 1;
        adj[fill[c.j as usize]] = k;
        fill[c.j as usize] += 1;
    }
    let mut rattler = vec![false; n];
    let mut queued = vec![true; n];
    let mut queue: Vec<usize> = (0..n).collect();
    while let Some(i) = queue.pop() {
        queued[i] = false;
        if rattler[i] || held.get(i).copied().unwrap_or(false) {
            continue;
        }
        // live contacts of i: vectors from i to each non-rattler neighbour
        let mut live = 0usize;
        let mut vecs = [[0.0; 2]; 3];
        for &k in &adj[start[i]..start[i + 1]] {
            let c = &contacts[k];
            let (other, sign) = if c.i as usize == i {
                (c.j as usize, -1.0)
            } else {
                (c.i as usize, 1.0)
            };
            if rattler[other] {
                continue;
            }
            if live < 3 {
                vecs[live] = [sign * c.r[0], sign * c.r[1]];
            }
            live += 1;
        }
        let rattles = live < 3 || (live == 3 && !origin_strictly_inside(vecs[0], vecs[1], vecs[2]));
        if rattles {
            rattler[i] = true;
            for &k in &adj[start[i]..start[i + 1]] {
                let c = &contacts[k];
                let other = if c.i as usize == i {
                    c.j as usize
                } else {
                    c.i as usize
                };
                if !rattler[other] && !queued[other] {
                    queued[other] = true;
                    queue.push(other);
                }
            }
        }
    }
    let mut network: Vec<(u32, u32)> = contacts
        .iter()
        .filter(|c| !rattler[c.i as usize] && !rattler[c.j as usize])
        .map(|c| (c.i, c.j))
        .collect();
    network.sort_unstable();
    RattlerAnalysis {
        n_rattlers: rattler.iter().filter(|&&r| r).count(),
        contacts: network.len(),
        rattler,
        network,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(i: u32, j: u32, r: [Real; 2]) -> Contact {
        Contact {
            i,
            j,
            r,
            overlap: 0.01,
            shift: [0.0; 2],
        }
    }

    /// A chain (0–1–2, collinear) held at its ends by single contacts is all rattlers by the
    /// count rule; its particles held, they stay in the network and the rest rattle.
    #[test]
    fn a_held_particle_is_never_a_rattler() {
        // 1 between 0 and 2 on a line; 0 and 2 each held by two more (3, 4 and 5, 6)
        let cs = vec![
            c(0, 1, [-1.0, 0.0]),
            c(1, 2, [-1.0, 0.0]),
            c(0, 3, [-1.0, 1.0]),
            c(0, 4, [-1.0, -1.0]),
            c(2, 5, [1.0, 1.0]),
            c(2, 6, [1.0, -1.0]),
        ];
        let free = rattler_analysis(7, &cs);
        assert_eq!(free.n_rattlers, 7);
        let held = [true, true, true, false, false, false, false];
        let a = rattler_analysis_holding(7, &cs, &held);
        assert!(!a.rattler[1] && !a.rattler[0] && !a.rattler[2], "{a:?}");
        // 3, 4, 5, 6 have one contact each and are not held
        assert_eq!(a.n_rattlers, 4);
        assert!(a.rattler[3..].iter().all(|&r| r));
        assert_eq!(a.network, vec![(0, 1), (1, 2)]);
        assert_eq!(rattler_analysis_holding(7, &cs, &[]), free);
    }

    #[test]
    fn three_contacts_inside_and_outside_triangle() {
        // particle 0 at origin, neighbours at angles 90, 210, 330 degrees: inside
        let dirs = |angles: [f64; 3]| {
            angles.map(|a: f64| [a.to_radians().cos() * 2.0, a.to_radians().sin() * 2.0])
        };
        let inside = dirs([90.0, 210.0, 330.0]);
        // r_ij = x_0 - x_j = -dir
        let mut cs: Vec<Contact> = (0..3)
            .map(|k| c(0, k as u32 + 1, [-inside[k][0], -inside[k][1]]))
            .collect();
        // particles 1..=6 form a clique (5 contacts each), so they never rattle
        for a in 1..=6u32 {
            for b in (a + 1)..=6 {
                cs.push(c(a, b, [1.0, 0.1 * b as f64]));
            }
        }
        let next = 7u32;
        let ra = rattler_analysis(next as usize, &cs);
        assert!(!ra.rattler[0], "centre inside the triangle holds");
        // now all three neighbours in a half plane: 10, 60, 120 degrees
        let outside = dirs([10.0, 60.0, 120.0]);
        for k in 0..3 {
            cs[k].r = [-outside[k][0], -outside[k][1]];
        }
        let ra = rattler_analysis(next as usize, &cs);
        assert!(ra.rattler[0], "centre outside the triangle rattles");
    }

    #[test]
    fn max_forces_split_network_and_rattlers() {
        let ra = RattlerAnalysis {
            rattler: vec![false, true, false],
            n_rattlers: 1,
            contacts: 0,
            network: vec![],
        };
        let f = [[3.0, 4.0], [0.0, 7.0], [1.0, 0.0]];
        assert_eq!(ra.max_forces(&f), (5.0, 7.0));
    }

    #[test]
    fn removal_cascades() {
        // a chain: every particle has at most 2 contacts, all rattle
        let cs: Vec<Contact> = (0..5).map(|k| c(k, k + 1, [2.0, 0.0])).collect();
        let ra = rattler_analysis(6, &cs);
        assert_eq!(ra.n_rattlers, 6);
        assert_eq!(ra.contacts, 0);
        assert_eq!(ra.z(), 0.0);
    }
}
