//! The cage of a rattler and how fast it closes: the "pseudo-gap" that lets the event search
//! ([`super::event`]) predict a former rattler joining the network.
//!
//! A rattler carries no force, so every relaxer leaves it where it is (in fractional
//! coordinates) unless a neighbour's overlap pushes it, and with the harmonic potential a
//! pushed rattler slides on to zero overlap. Its **cage** is the set of positions p where a
//! disk of its radius R_r overlaps none of its neighbours; the network cannot change through
//! the rattler while the cage is non-empty, and the rattler must join (carry force) when the
//! cage shrinks to a point.
//!
//! **Clearance.** With neighbour j at r_j (relative to the rattler, nearest image) and reach
//! s_j = R_r + R_j, the clearance at p is C(p) = min_j (|p − r_j| − s_j) (R_s); the cage is
//! C ≥ 0. The cage's size is the local maximum c of C reached by ascent from the rattler's own
//! position ([`cage_vertex`]). A local maximum of a minimum of distance functions lies where
//! three of them are equal (the problem of Apollonius, [`apollonius`]: |p − r_j| = s_j + c,
//! j = 1..3) with 0 inside the convex hull of the three unit vectors n_j = (p − r_j)/|p − r_j|
//! (no direction increases all three). The ascent walks the additively weighted Voronoi
//! diagram of the neighbours: from the start along n of the nearest neighbour until a second
//! is as near, then along the two's bisector (clearance increasing) until a third is, and at
//! each such vertex either stops (a local maximum) or follows the one bisector along which the
//! clearance keeps increasing.
//!
//! **Rate** ([`clearance_rate`]). Differentiating the three equations along a motion of the
//! neighbours ṙ_j: n_j·(ṗ − ṙ_j) = ċ, a 3×3 solve for (ṗ, ċ). Under the linear response of a
//! relaxed state ([`cages`]) the rattler moves affinely and a non-rattler neighbour's relative
//! position moves as ṙ_j = ε(e)·r_j + v_j per unit ε_xy, e the box strain per unit ε_xy
//! ([`crate::response::box_shear_strain`], simple shear at fixed area) and v_j the non-affine
//! response along it ([`Response::nonaffine`]).
//!
//! A cage is left out (no pseudo-gap) when a neighbour defining its vertex is itself a
//! rattler (it moves only when pushed, not linearly), when the ascent finds no vertex (the
//! listed neighbours do not close the cage), or when a particle beyond the response's gap
//! cutoff could be nearer to the vertex than the clearance.
//!
//! **Clusters** ([`cluster_cages`]). Rattlers within the gap cutoff of each other, none of
//! which has a cage of its own, form a cluster of k members whose cage lives in the 2k
//! coordinates of their positions: its clearance is the local maximum of the smallest gap
//! of a member to a neighbour or to another member, reached from the members' own positions
//! (a log-barrier path, max t + μ·Σ ln(g_i − t) with μ → 0, kept inside the start's part of
//! the cage by cutting every step where the tangent of a gap — each g_i is convex — would
//! reach the boundary; then Newton on the 2k + 1 active equations). Its rate is
//! Σ λ_i ∂g_i/∂x with the maximum's multipliers λ (the envelope theorem; for one rattler the
//! same as the 3×3 solve).

use crate::response::{path_tangent, Response};
use crate::Boundary;
use jamkit_core::{Packing, Real};

/// One neighbour of a rattler, in the rattler's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// The neighbour's particle index (0-based).
    pub index: u32,
    /// Its centre relative to the rattler's, nearest image (R_s).
    pub centre: [Real; 2],
    /// The contact distance R_r + R_j (R_s).
    pub reach: Real,
    /// The rate of change of `centre` along the motion considered (R_s per unit strain).
    pub velocity: [Real; 2],
    /// Whether the neighbour is itself a rattler.
    pub rattler: bool,
}

/// A local maximum of the clearance: the centre of the largest free disk of the cage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    /// The point, in the frame of the neighbours' centres (R_s).
    pub point: [Real; 2],
    /// The clearance c there (R_s): |p − r_j| − s_j of its three neighbours.
    pub clearance: Real,
    /// The three neighbours it is equidistant (in clearance) from, as indices into the slice
    /// given to [`cage_vertex`].
    pub neighbours: [usize; 3],
}

/// A rattler's cage under the linear response of a relaxed state ([`cages`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cage {
    /// The rattler (0-based).
    pub rattler: u32,
    /// The three neighbours defining the cage's vertex (particle indices).
    pub neighbours: [u32; 3],
    /// The largest clearance c of the cage (R_s).
    pub clearance: Real,
    /// dc/dε_xy along the linear response (R_s per unit ε_xy).
    pub rate: Real,
    /// The vertex relative to the rattler's centre (R_s).
    pub point: [Real; 2],
}

fn sub(a: [Real; 2], b: [Real; 2]) -> [Real; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: [Real; 2], b: [Real; 2]) -> Real {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: [Real; 2], b: [Real; 2]) -> Real {
    a[0] * b[1] - a[1] * b[0]
}

fn norm(a: [Real; 2]) -> Real {
    a[0].hypot(a[1])
}

fn unit(a: [Real; 2]) -> Option<[Real; 2]> {
    let l = norm(a);
    (l > 0.0 && l.is_finite()).then(|| [a[0] / l, a[1] / l])
}

/// The points p and clearances t with |p − c_i| = s_i + t for the three circles (centres `c`,
/// radii `s`, R_s) and s_i + t > 0 for all three: none, one or two solutions of the problem
/// of Apollonius for circles touching all three externally at distance t. Empty when the
/// centres are collinear.
pub fn apollonius(c: [[Real; 2]; 3], s: [Real; 3]) -> Vec<([Real; 2], Real)> {
    // relative to c₀: q·d_i = α_i + β_i·t (i = 1, 2) from the differences of the squared
    // equations, then |q|² = (s₀ + t)²
    let d = [sub(c[1], c[0]), sub(c[2], c[0])];
    let det = cross(d[0], d[1]);
    let scale = dot(d[0], d[0]).max(dot(d[1], d[1]));
    if !(det.abs() > 1e-12 * scale) {
        return Vec::new();
    }
    let alpha = |i: usize| 0.5 * (dot(d[i - 1], d[i - 1]) - s[i] * s[i] + s[0] * s[0]);
    let beta = |i: usize| s[0] - s[i];
    // q = D⁻¹·(α + β t) with D's rows d₁, d₂
    let solve = |b1: Real, b2: Real| {
        [
            (b1 * d[1][1] - d[0][1] * b2) / det,
            (d[0][0] * b2 - d[1][0] * b1) / det,
        ]
    };
    let q0 = solve(alpha(1), alpha(2));
    let w = solve(beta(1), beta(2));
    // (w·w − 1)t² + 2(q₀·w − s₀)t + q₀·q₀ − s₀² = 0
    let a = dot(w, w) - 1.0;
    let b = dot(q0, w) - s[0];
    let cc = dot(q0, q0) - s[0] * s[0];
    let mut roots = Vec::with_capacity(2);
    if a.abs() <= 1e-14 * (b.abs() + cc.abs().sqrt()).max(1.0) {
        if b != 0.0 {
            roots.push(-cc / (2.0 * b));
        }
    } else {
        let disc = b * b - a * cc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            // the two forms avoid cancellation
            let big = -b - sq.copysign(b);
            if big != 0.0 {
                roots.push(big / a);
                roots.push(cc / big);
            } else {
                roots.push(0.0);
            }
        }
    }
    roots
        .into_iter()
        .filter(|t| t.is_finite() && s.iter().all(|si| si + t > 0.0))
        .map(|t| {
            let q = [q0[0] + t * w[0], q0[1] + t * w[1]];
            ([q[0] + c[0][0], q[1] + c[0][1]], t)
        })
        .collect()
}

/// The clearance of `p` against neighbour `k`: |p − r_k| − s_k (R_s).
fn gap(n: &Neighbour, p: [Real; 2]) -> Real {
    norm(sub(p, n.centre)) - n.reach
}

/// The local maximum of the clearance C(p) = min_j (|p − r_j| − s_j) over `neighbours`
/// reached by ascent from `start` (module docs), or `None` when the ascent leaves the listed
/// neighbours (a ray or a bisector along which no further neighbour comes as near: the cage is
/// not closed by them) or degenerates (collinear centres, ties).
pub fn cage_vertex(neighbours: &[Neighbour], start: [Real; 2]) -> Option<Vertex> {
    let n = neighbours.len();
    if n < 3 {
        return None;
    }
    let c = |k: usize| neighbours[k].centre;
    let s = |k: usize| neighbours[k].reach;
    // one neighbour nearest: move straight away from it until a second is as near
    let (j, t0) = (0..n)
        .map(|k| (k, gap(&neighbours[k], start)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let dir = unit(sub(start, c(j)))?;
    let mut first: Option<(Real, usize)> = None;
    for k in (0..n).filter(|&k| k != j) {
        // |q + σ·dir| = a + σ with q = start − r_k, a = t₀ + s_k
        let q = sub(start, c(k));
        let a = t0 + s(k);
        let den = a - dot(q, dir);
        if !(den > 0.0) {
            continue;
        }
        let sigma = ((dot(q, q) - a * a) / (2.0 * den)).max(0.0);
        if a + sigma > 0.0 && first.is_none_or(|(f, _)| sigma < f) {
            first = Some((sigma, k));
        }
    }
    let (sigma, k) = first?;
    let mut p = [start[0] + sigma * dir[0], start[1] + sigma * dir[1]];
    let mut t = t0 + sigma;
    let (mut a, mut b) = (j, k);
    let mut dropped: Option<usize> = None;
    // the clearance increases strictly from vertex to vertex: at most one visit each
    for _ in 0..(4 * n + 8) {
        let side = cross(sub(c(b), c(a)), sub(p, c(a)));
        let mut next: Option<([Real; 2], Real, usize)> = None;
        for m in (0..n).filter(|&m| m != a && m != b && Some(m) != dropped) {
            for (q, tq) in apollonius([c(a), c(b), c(m)], [s(a), s(b), s(m)]) {
                let same_side = cross(sub(c(b), c(a)), sub(q, c(a))) * side > 0.0;
                if tq > t && same_side && next.is_none_or(|(_, tn, _)| tq < tn) {
                    next = Some((q, tq, m));
                }
            }
        }
        let (q, tq, m) = next?;
        let tri = [a, b, m];
        let u = [
            unit(sub(q, c(a)))?,
            unit(sub(q, c(b)))?,
            unit(sub(q, c(m)))?,
        ];
        let z = [cross(u[0], u[1]), cross(u[1], u[2]), cross(u[2], u[0])];
        if z.iter().all(|&x| x > 0.0) || z.iter().all(|&x| x < 0.0) {
            // a local maximum: no neighbour nearer than the three
            let tol = 1e-9 * (1.0 + tq.abs());
            if (0..n).any(|k| gap(&neighbours[k], q) < tq - tol) {
                return None;
            }
            return Some(Vertex {
                point: q,
                clearance: tq,
                neighbours: tri,
            });
        }
        // the bisector along which the clearance keeps increasing: its direction d (with
        // n_x·d = n_y·d = 1) moves away from the third faster than from the two
        let mut edge = None;
        for (x, y, w) in [(0, 2, 1), (1, 2, 0)] {
            let det = cross(u[x], u[y]);
            if det == 0.0 {
                continue;
            }
            let d = [(u[y][1] - u[x][1]) / det, (u[x][0] - u[y][0]) / det];
            if dot(u[w], d) > 1.0 {
                edge = Some((tri[x], tri[y], tri[w]));
            }
        }
        let (x, y, w) = edge?;
        (a, b, dropped) = (x, y, Some(w));
        (p, t) = (q, tq);
    }
    None
}

/// dc/dx of the vertex `v` of `neighbours` when each neighbour's centre moves at its
/// [`Neighbour::velocity`]: the solution ċ of n_j·(ṗ − ṙ_j) = ċ over the vertex's three
/// neighbours (R_s per unit of the velocities' parameter); `None` if the system is singular.
pub fn clearance_rate(neighbours: &[Neighbour], v: &Vertex) -> Option<Real> {
    // rows [n_x, n_y, −1]·(ṗ_x, ṗ_y, ċ) = n·ṙ
    let mut m = [[0.0; 3]; 3];
    let mut rhs = [0.0; 3];
    for (row, &k) in v.neighbours.iter().enumerate() {
        let nb = &neighbours[k];
        let u = unit(sub(v.point, nb.centre))?;
        m[row] = [u[0], u[1], -1.0];
        rhs[row] = dot(u, nb.velocity);
    }
    let det3 = |a: &[[Real; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let det = det3(&m);
    if !(det.abs() > 1e-14) {
        return None;
    }
    let mut mc = m;
    for row in 0..3 {
        mc[row][2] = rhs[row];
    }
    let rate = det3(&mc) / det;
    rate.is_finite().then_some(rate)
}

/// The neighbours of `rattler` in `p` among `others` (particle indices; the rattler itself is
/// skipped), nearest image, with zero velocities and no rattler flags.
fn neighbours_of(p: &Packing, rattler: u32, others: impl Iterator<Item = u32>) -> Vec<Neighbour> {
    let r = rattler as usize;
    others
        .filter(|&j| j != rattler)
        .map(|j| {
            let (a, b) = (p.frac[j as usize], p.frac[r]);
            Neighbour {
                index: j,
                centre: p.cell.min_image([a[0] - b[0], a[1] - b[1]]),
                reach: p.radii[r] + p.radii[j as usize],
                velocity: [0.0, 0.0],
                rattler: false,
            }
        })
        .collect()
}

/// The box strain per unit ε_xy under `boundary` and the particles' non-affine velocities
/// along it ([`path_tangent`]); `None` if the box strain is not finite.
fn box_and_velocities(r: &Response, boundary: Boundary) -> Option<([Real; 3], Vec<[Real; 2]>)> {
    let (e, v) = path_tangent(r, boundary);
    e.iter().all(|x| x.is_finite()).then_some((e, v))
}

/// The cage of every rattler of `p` (with its linear response `r`, computed under
/// `boundary`) that has one (module docs): its vertex reached by ascent from the rattler's
/// centre among the pairs `r` lists (gaps below [`Response::gap_cutoff`]), and the rate of its
/// clearance per unit ε_xy.
pub fn cages(p: &Packing, r: &Response, boundary: Boundary) -> Vec<Cage> {
    let Some((e, vel)) = box_and_velocities(r, boundary) else {
        return Vec::new();
    };
    let v = |i: usize| vel[i];
    let mut listed: Vec<Vec<u32>> = vec![Vec::new(); p.n()];
    for q in r.pairs.iter().filter(|q| q.rattler) {
        for (a, b) in [(q.i, q.j), (q.j, q.i)] {
            if r.rattler[a as usize] {
                listed[a as usize].push(b);
            }
        }
    }
    let mut out = Vec::new();
    for (ra, others) in listed.into_iter().enumerate() {
        if !r.rattler[ra] || others.len() < 3 {
            continue;
        }
        let vr = v(ra);
        let mut nb = neighbours_of(p, ra as u32, others.into_iter());
        for x in nb.iter_mut() {
            let (c, vj) = (x.centre, v(x.index as usize));
            // ε(e)·r_j + v_j − v_r, ε = [[ε_xx, ε_xy], [0, ε_yy]]
            x.velocity = [
                e[0] * c[0] + e[1] * c[1] + vj[0] - vr[0],
                e[2] * c[1] + vj[1] - vr[1],
            ];
            x.rattler = r.rattler[x.index as usize];
        }
        let Some(vx) = cage_vertex(&nb, [0.0, 0.0]) else {
            continue;
        };
        if vx.neighbours.iter().any(|&k| nb[k].rattler) {
            continue;
        }
        // an unlisted particle has a gap of at least the cutoff from the rattler's centre,
        // so at least cutoff − |p| from the vertex
        if !(vx.clearance < r.gap_cutoff - norm(vx.point)) {
            continue;
        }
        let Some(rate) = clearance_rate(&nb, &vx) else {
            continue;
        };
        out.push(Cage {
            rattler: ra as u32,
            neighbours: vx.neighbours.map(|k| nb[k].index),
            clearance: vx.clearance,
            rate,
            point: vx.point,
        });
    }
    out
}

/// The clearance (R_s) of the vertex of `rattler`'s cage defined by the three particles
/// `triple` in `p`: of the Apollonius solutions for the three, the one nearest the rattler's
/// centre (where a rattler that has joined sits), negative when the three overlap the
/// rattler there. `None` for collinear centres or no solution.
pub fn triple_clearance(p: &Packing, rattler: u32, triple: [u32; 3]) -> Option<Real> {
    let nb = neighbours_of(p, rattler, triple.into_iter());
    if nb.len() != 3 {
        return None;
    }
    apollonius(
        [nb[0].centre, nb[1].centre, nb[2].centre],
        [nb[0].reach, nb[1].reach, nb[2].reach],
    )
    .into_iter()
    .min_by(|a, b| norm(a.0).total_cmp(&norm(b.0)))
    .map(|(_, t)| t)
}

/// One constraint of a cluster's cage: member `a` against a neighbour that is no member
/// (its centre and reach, and the centre's velocity), or against member `b`.
#[derive(Clone, Copy, Debug)]
enum Link {
    Fixed {
        a: usize,
        centre: [Real; 2],
        reach: Real,
        velocity: [Real; 2],
    },
    Mutual {
        a: usize,
        b: usize,
        reach: Real,
    },
}

impl Link {
    /// The distance vector whose length minus the reach is the clearance, its length, and the
    /// members it involves (the second with the opposite sign, if any).
    fn vector(&self, p: &[[Real; 2]]) -> ([Real; 2], Real, usize, Option<usize>) {
        let (d, a, b) = match *self {
            Link::Fixed { a, centre, .. } => (sub(p[a], centre), a, None),
            Link::Mutual { a, b, .. } => (sub(p[a], p[b]), a, Some(b)),
        };
        (d, norm(d), a, b)
    }

    fn reach(&self) -> Real {
        match *self {
            Link::Fixed { reach, .. } | Link::Mutual { reach, .. } => reach,
        }
    }

    fn gap(&self, p: &[[Real; 2]]) -> Real {
        self.vector(p).1 - self.reach()
    }
}

/// Solve the dense system `a`·x = `b` by Gaussian elimination with partial pivoting.
fn solve_dense(mut a: Vec<Vec<Real>>, mut b: Vec<Real>) -> Option<Vec<Real>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if !(a[piv][col].abs() > 0.0) {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        let (top, rest) = a.split_at_mut(col + 1);
        let pivot_row = &top[col];
        for (r, row) in rest.iter_mut().enumerate() {
            let f = row[col] / pivot_row[col];
            for (x, &y) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * y;
            }
            b[col + 1 + r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: Real = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The local maximum of min_i g_i over the members' positions `p` (the cluster's clearance),
/// followed from `start` along the central path of the log barrier t + μ·Σ ln(g_i − t),
/// μ → 0, then polished on its active set when that has 2k + 1 constraints (k members). The
/// clearance, the multipliers λ_i (λ ≥ 0, Σλ = 1, Σ λ_i ∇g_i = 0) and the positions;
/// `None` if it does not converge or the clearance exceeds `limit` (the cage is open).
type MaxMin = (Real, Vec<Real>, Vec<[Real; 2]>);
fn max_min(links: &[Link], start: &[[Real; 2]], limit: Real) -> Option<MaxMin> {
    let k = start.len();
    let nv = 2 * k + 1;
    let mut p = start.to_vec();
    let g_min = links
        .iter()
        .map(|l| l.gap(&p))
        .fold(Real::INFINITY, Real::min);
    if !g_min.is_finite() || links.len() < nv {
        return None;
    }
    // a small slack keeps the path in the start's part of the cage
    let mut t = g_min - 1e-4;
    let value = |p: &[[Real; 2]], t: Real, mu: Real| -> Option<Real> {
        let mut f = t;
        for l in links {
            let h = l.gap(p) - t;
            if !(h > 0.0) {
                return None;
            }
            f += mu * h.ln();
        }
        Some(f)
    };
    // gradient of g_i in (p, t) space (the t entry of ∇(g_i − t) is −1)
    let grad = |l: &Link, p: &[[Real; 2]]| -> Vec<Real> {
        let (d, r, a, b) = l.vector(p);
        let n = [d[0] / r, d[1] / r];
        let mut g = vec![0.0; nv];
        g[2 * a] = n[0];
        g[2 * a + 1] = n[1];
        if let Some(b) = b {
            g[2 * b] = -n[0];
            g[2 * b + 1] = -n[1];
        }
        g[nv - 1] = -1.0;
        g
    };
    let mut mu = 1e-5;
    while mu > 1e-13 {
        for _ in 0..200 {
            let mut gv = vec![0.0; nv];
            gv[nv - 1] = 1.0;
            let mut neg_h = vec![vec![0.0; nv]; nv];
            for l in links {
                let (d, r, a, b) = l.vector(&p);
                let h = r - l.reach() - t;
                let dg = grad(l, &p);
                for i in 0..nv {
                    gv[i] += mu * dg[i] / h;
                    for j in 0..nv {
                        neg_h[i][j] += mu * dg[i] * dg[j] / (h * h);
                    }
                }
                // the curvature of |d|: (I − n nᵀ)/|d| on the members' blocks
                let n = [d[0] / r, d[1] / r];
                let m = [
                    [(1.0 - n[0] * n[0]) / r, -n[0] * n[1] / r],
                    [-n[0] * n[1] / r, (1.0 - n[1] * n[1]) / r],
                ];
                let blocks: Vec<(usize, Real)> = match b {
                    Some(b) => vec![(a, 1.0), (b, -1.0)],
                    None => vec![(a, 1.0)],
                };
                for &(x, sx) in &blocks {
                    for &(y, sy) in &blocks {
                        for i in 0..2 {
                            for j in 0..2 {
                                neg_h[2 * x + i][2 * y + j] -= mu / h * sx * sy * m[i][j];
                            }
                        }
                    }
                }
            }
            // an ascent direction: (−H + σI)Δ = ∇f, σ raised until Δ ascends
            let scale = (0..nv).map(|i| neg_h[i][i].abs()).fold(0.0, Real::max);
            let mut sigma = 0.0;
            let mut step = None;
            for _ in 0..30 {
                let mut a = neg_h.clone();
                for (i, row) in a.iter_mut().enumerate() {
                    row[i] += sigma;
                }
                if let Some(dz) = solve_dense(a, gv.clone()) {
                    let dec: Real = dz.iter().zip(&gv).map(|(x, y)| x * y).sum();
                    if dec > 0.0 {
                        step = Some((dz, dec));
                        break;
                    }
                }
                sigma = if sigma == 0.0 {
                    1e-10 * scale.max(1e-300)
                } else {
                    10.0 * sigma
                };
            }
            let (dz, dec) = step?;
            if dec < 1e-22 {
                break;
            }
            let f0 = value(&p, t, mu)?;
            // the whole step stays inside the cage: every g_i is convex (a distance), so
            // g_i − t lies above its tangent along the step, and the step is cut where a
            // tangent would reach zero (fraction to the boundary)
            let mut alpha: Real = 1.0;
            for l in links {
                let h = l.gap(&p) - t;
                let slope: Real = grad(l, &p).iter().zip(&dz).map(|(a, b)| a * b).sum();
                if slope < 0.0 {
                    alpha = alpha.min(0.99 * h / -slope);
                }
            }
            let mut moved = false;
            for _ in 0..60 {
                let q: Vec<[Real; 2]> = (0..k)
                    .map(|a| [p[a][0] + alpha * dz[2 * a], p[a][1] + alpha * dz[2 * a + 1]])
                    .collect();
                let tq = t + alpha * dz[nv - 1];
                if value(&q, tq, mu).is_some_and(|f| f >= f0 + 1e-4 * alpha * dec) {
                    (p, t) = (q, tq);
                    moved = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !moved {
                break;
            }
            if !(t < limit) {
                return None;
            }
        }
        mu *= 0.1;
    }
    // the multipliers of the barrier, and the active set they single out
    let h: Vec<Real> = links.iter().map(|l| l.gap(&p) - t).collect();
    let w: Vec<Real> = h.iter().map(|&h| 1.0 / h).collect();
    let total: Real = w.iter().sum();
    let mut lambda: Vec<Real> = w.iter().map(|x| x / total).collect();
    let active: Vec<usize> = (0..links.len()).filter(|&i| lambda[i] > 1e-6).collect();
    if active.len() == nv {
        // Newton on g_i(p) = t over the active set
        let mut z: Vec<Real> = p.iter().flat_map(|x| [x[0], x[1]]).chain([t]).collect();
        let unpack =
            |z: &[Real]| -> Vec<[Real; 2]> { (0..k).map(|a| [z[2 * a], z[2 * a + 1]]).collect() };
        for _ in 0..20 {
            let q = unpack(&z);
            let jac: Vec<Vec<Real>> = active.iter().map(|&i| grad(&links[i], &q)).collect();
            let res: Vec<Real> = active
                .iter()
                .map(|&i| -(links[i].gap(&q) - z[nv - 1]))
                .collect();
            let Some(dz) = solve_dense(jac, res) else {
                break;
            };
            for (zi, d) in z.iter_mut().zip(&dz) {
                *zi += d;
            }
            if dz.iter().map(|x| x.abs()).fold(0.0, Real::max) < 1e-15 {
                break;
            }
        }
        let q = unpack(&z);
        let tz = z[nv - 1];
        // Jᵀλ = −e_t: Σ λ_i ∇g_i = 0, Σ λ_i = 1
        let jt: Vec<Vec<Real>> = (0..nv)
            .map(|c| active.iter().map(|&i| grad(&links[i], &q)[c]).collect())
            .collect();
        let mut rhs = vec![0.0; nv];
        rhs[nv - 1] = -1.0;
        let feasible = links
            .iter()
            .all(|l| l.gap(&q) >= tz - 1e-9 * (1.0 + tz.abs()));
        if let (Some(lam), true) = (solve_dense(jt, rhs), feasible) {
            if lam.iter().all(|&x| x >= 0.0) && (tz - t).abs() < 1e-6 {
                lambda = vec![0.0; links.len()];
                for (&i, &l) in active.iter().zip(&lam) {
                    lambda[i] = l;
                }
                (t, p) = (tz, q);
            }
        }
    }
    Some((t, lambda, p))
}

/// The cage of a cluster of rattlers in contact range of each other ([`cluster_cages`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ClusterCage {
    /// The cluster's rattlers, ascending (0-based).
    pub rattlers: Vec<u32>,
    /// The largest clearance c (R_s): the local maximum over the members' positions, from
    /// their own, of the smallest gap of a member to a neighbour or to another member.
    pub clearance: Real,
    /// dc/dε_xy along the linear response (R_s per unit ε_xy): Σ λ_i ∂g_i/∂ε_xy over the
    /// constraints with the maximum's multipliers λ (the envelope theorem).
    pub rate: Real,
    /// The gap cutoff its neighbours were listed with (R_s), for [`cluster_clearance`] in
    /// another state.
    pub cutoff: Real,
}

/// The members' positions relative to the first (nearest image along a spanning tree of
/// `near`), and every link: members against their neighbours `others[a]` (velocities from
/// `velocity` of the particle and its relative centre) and against each other when listed in
/// `near`.
fn cluster_links(
    p: &Packing,
    members: &[u32],
    others: &[Vec<u32>],
    near: &[(usize, usize)],
    velocity: &dyn Fn(u32, [Real; 2]) -> [Real; 2],
) -> Option<(Vec<[Real; 2]>, Vec<Link>)> {
    let k = members.len();
    let rel = |a: u32, b: u32| {
        let (x, y) = (p.frac[b as usize], p.frac[a as usize]);
        p.cell.min_image([x[0] - y[0], x[1] - y[1]])
    };
    let mut pos: Vec<Option<[Real; 2]>> = vec![None; k];
    pos[0] = Some([0.0, 0.0]);
    for _ in 0..k {
        for &(a, b) in near {
            for (x, y) in [(a, b), (b, a)] {
                if let (Some(px), None) = (pos[x], pos[y]) {
                    let d = rel(members[x], members[y]);
                    pos[y] = Some([px[0] + d[0], px[1] + d[1]]);
                }
            }
        }
    }
    let pos: Vec<[Real; 2]> = pos.into_iter().collect::<Option<_>>()?;
    let radius = |i: u32| p.radii[i as usize];
    let mut links = Vec::new();
    for (a, list) in others.iter().enumerate() {
        for &j in list.iter().filter(|j| !members.contains(j)) {
            let d = rel(members[a], j);
            let centre = [pos[a][0] + d[0], pos[a][1] + d[1]];
            links.push(Link::Fixed {
                a,
                centre,
                reach: radius(members[a]) + radius(j),
                velocity: velocity(j, centre),
            });
        }
    }
    for &(a, b) in near {
        links.push(Link::Mutual {
            a,
            b,
            reach: radius(members[a]) + radius(members[b]),
        });
    }
    Some((pos, links))
}

/// The clearance and its rate of a cluster from its links (`None` unless the cage is closed
/// within `cutoff` of the members' start positions).
fn cluster_solution(pos: &[[Real; 2]], links: &[Link], cutoff: Real) -> Option<(Real, Real)> {
    let (c, lambda, at) = max_min(links, pos, cutoff)?;
    // a particle beyond the cutoff from a member's start is at least cutoff − |moved| away
    if pos
        .iter()
        .zip(&at)
        .any(|(a, b)| !(c < cutoff - norm(sub(*b, *a))))
    {
        return None;
    }
    let rate: Real = links
        .iter()
        .zip(&lambda)
        .map(|(l, &w)| match *l {
            // a moved centre changes |p_a − r_j| by −n·ṙ_j at fixed p
            Link::Fixed {
                a,
                centre,
                velocity,
                ..
            } => -w * dot(unit(sub(at[a], centre)).unwrap_or([0.0, 0.0]), velocity),
            Link::Mutual { .. } => 0.0,
        })
        .sum();
    (c.is_finite() && rate.is_finite()).then_some((c, rate))
}

/// The largest number of rattlers in a cluster whose cage [`cluster_cages`] follows.
pub const MAX_CLUSTER: usize = 4;

/// The cages of the clusters of rattlers of `p` (with its linear response `r` under
/// `boundary`): the connected groups of 2 … [`MAX_CLUSTER`] rattlers whose pairs `r` lists
/// (gaps below [`Response::gap_cutoff`]) and none of which has a cage of its own
/// ([`cages`]: its vertex is defined by another rattler). A cluster's clearance is the local
/// maximum, from the members' own positions, of the smallest gap of a member to its listed
/// neighbours and to the other members; the members join the network when it reaches zero.
pub fn cluster_cages(
    p: &Packing,
    r: &Response,
    boundary: Boundary,
    single: &[Cage],
) -> Vec<ClusterCage> {
    let Some((e, vel)) = box_and_velocities(r, boundary) else {
        return Vec::new();
    };
    let v = |i: usize| vel[i];
    let mut listed: Vec<Vec<u32>> = vec![Vec::new(); p.n()];
    for q in r.pairs.iter().filter(|q| q.rattler) {
        listed[q.i as usize].push(q.j);
        listed[q.j as usize].push(q.i);
    }
    // connected components of rattlers through listed pairs
    let mut seen = vec![false; p.n()];
    let mut out = Vec::new();
    for first in 0..p.n() {
        if !r.rattler[first] || seen[first] {
            continue;
        }
        let mut members = vec![first as u32];
        seen[first] = true;
        let mut k = 0;
        while k < members.len() {
            let m = members[k] as usize;
            for &j in &listed[m] {
                if r.rattler[j as usize] && !seen[j as usize] {
                    seen[j as usize] = true;
                    members.push(j);
                }
            }
            k += 1;
        }
        members.sort_unstable();
        if members.len() < 2
            || members.len() > MAX_CLUSTER
            || single.iter().any(|c| members.contains(&c.rattler))
        {
            continue;
        }
        let others: Vec<Vec<u32>> = members
            .iter()
            .map(|&m| listed[m as usize].clone())
            .collect();
        let mut near = Vec::new();
        for a in 0..members.len() {
            for b in a + 1..members.len() {
                if listed[members[a] as usize].contains(&members[b]) {
                    near.push((a, b));
                }
            }
        }
        let v0 = v(members[0] as usize);
        let velocity = |j: u32, c: [Real; 2]| {
            let vj = v(j as usize);
            // ε(e)·r_j + v_j − v_first, ε = [[ε_xx, ε_xy], [0, ε_yy]]
            [
                e[0] * c[0] + e[1] * c[1] + vj[0] - v0[0],
                e[2] * c[1] + vj[1] - v0[1],
            ]
        };
        // a neighbour that is a rattler outside the cluster cannot be: components are closed
        let Some((pos, links)) = cluster_links(p, &members, &others, &near, &velocity) else {
            continue;
        };
        if let Some((clearance, rate)) = cluster_solution(&pos, &links, r.gap_cutoff) {
            out.push(ClusterCage {
                rattlers: members,
                clearance,
                rate,
                cutoff: r.gap_cutoff,
            });
        }
    }
    out
}

/// The clearance (R_s) of the cage of the cluster `members` in `p`, its neighbours every
/// particle within a gap `cutoff` of a member (found by a scan over all particles): the
/// local maximum from the members' positions, negative once the cluster is compressed.
pub fn cluster_clearance(p: &Packing, members: &[u32], cutoff: Real) -> Option<Real> {
    let gap = |a: u32, b: u32| {
        let (x, y) = (p.frac[a as usize], p.frac[b as usize]);
        let d = p.cell.min_image([x[0] - y[0], x[1] - y[1]]);
        norm(d) - p.radii[a as usize] - p.radii[b as usize]
    };
    let others: Vec<Vec<u32>> = members
        .iter()
        .map(|&m| {
            (0..p.n() as u32)
                .filter(|&j| j != m && !members.contains(&j) && gap(m, j) < cutoff)
                .collect()
        })
        .collect();
    let mut near = Vec::new();
    for a in 0..members.len() {
        for b in a + 1..members.len() {
            if gap(members[a], members[b]) < cutoff {
                near.push((a, b));
            }
        }
    }
    let (pos, links) = cluster_links(p, members, &others, &near, &|_, _| [0.0, 0.0])?;
    cluster_solution(&pos, &links, cutoff).map(|(c, _)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nb(index: u32, centre: [Real; 2], reach: Real, velocity: [Real; 2]) -> Neighbour {
        Neighbour {
            index,
            centre,
            reach,
            velocity,
            rattler: false,
        }
    }

    fn five() -> Vec<Neighbour> {
        vec![
            nb(0, [2.1, 0.3], 2.0, [0.3, -0.1]),
            nb(1, [-0.4, 2.3], 2.4, [0.0, 0.2]),
            nb(2, [-1.9, -1.2], 2.0, [-0.2, 0.5]),
            nb(3, [0.6, -2.2], 2.4, [0.4, 0.1]),
            nb(4, [-2.6, 1.4], 2.0, [0.1, -0.3]),
        ]
    }

    /// Three unit disks on an equilateral triangle of side L shrinking about its centre
    /// (r_j → (1 − ε)·r_j), around a rattler of radius R: the cage's vertex is the centre,
    /// c = L/√3 − 1 − R and dc/dε = −L/√3, whatever the start inside the cage.
    #[test]
    fn a_shrinking_triangle_of_three_disks() {
        let (l, rr) = (2.6, 0.4);
        let rc = l / 3.0_f64.sqrt();
        let centres: Vec<[Real; 2]> = (0..3)
            .map(|k| {
                let a = 0.3 + 2.0 * std::f64::consts::PI * k as Real / 3.0;
                [rc * a.cos(), rc * a.sin()]
            })
            .collect();
        let neigh: Vec<Neighbour> = centres
            .iter()
            .enumerate()
            .map(|(k, &c)| nb(k as u32, c, 1.0 + rr, [-c[0], -c[1]]))
            .collect();
        for start in [[0.0, 0.0], [0.05, -0.02], [-0.08, 0.03]] {
            let v = cage_vertex(&neigh, start).expect("a closed cage");
            assert!(norm(v.point) < 1e-12, "vertex {:?}", v.point);
            assert!((v.clearance - (rc - 1.0 - rr)).abs() < 1e-12);
            let rate = clearance_rate(&neigh, &v).unwrap();
            assert!((rate + rc).abs() < 1e-12, "rate {rate}");
        }
        // the cage closes at ε = c/|ċ|: there the clearance is zero
        let eps = (rc - 1.0 - rr) / rc;
        let shrunk: Vec<Neighbour> = neigh
            .iter()
            .map(|n| {
                nb(
                    n.index,
                    n.centre.map(|x| (1.0 - eps) * x),
                    n.reach,
                    n.velocity,
                )
            })
            .collect();
        let v = cage_vertex(&shrunk, [0.0, 0.0]).unwrap();
        assert!(v.clearance.abs() < 1e-12, "{}", v.clearance);
    }

    /// Five neighbours of different sizes: the ascent from an off-centre start ends at a vertex
    /// whose clearance no neighbour undercuts and which is a local maximum (every small step
    /// lowers the clearance); its rate matches a central finite difference of the vertex
    /// clearance of the moved neighbours.
    #[test]
    fn the_rate_matches_a_finite_difference_of_moved_neighbours() {
        let neigh = five();
        let clear = |ns: &[Neighbour], p: [Real; 2]| {
            ns.iter().map(|n| gap(n, p)).fold(Real::MAX, Real::min)
        };
        let start = [0.02, -0.03];
        let v = cage_vertex(&neigh, start).expect("closed");
        assert!(v.clearance > clear(&neigh, start));
        assert!((clear(&neigh, v.point) - v.clearance).abs() < 1e-12);
        for k in 0..16 {
            let a = 2.0 * std::f64::consts::PI * k as Real / 16.0;
            let q = [v.point[0] + 1e-4 * a.cos(), v.point[1] + 1e-4 * a.sin()];
            assert!(clear(&neigh, q) < v.clearance, "not a maximum along {a}");
        }
        let rate = clearance_rate(&neigh, &v).unwrap();
        let h = 1e-6;
        let moved = |sign: Real| -> Real {
            let ns: Vec<Neighbour> = neigh
                .iter()
                .map(|n| {
                    let c = [
                        n.centre[0] + sign * h * n.velocity[0],
                        n.centre[1] + sign * h * n.velocity[1],
                    ];
                    nb(n.index, c, n.reach, n.velocity)
                })
                .collect();
            let w = cage_vertex(&ns, start).unwrap();
            assert_eq!(w.neighbours, v.neighbours);
            w.clearance
        };
        let fd = (moved(1.0) - moved(-1.0)) / (2.0 * h);
        assert!(rate.abs() > 1e-3);
        assert!(
            (rate - fd).abs() < 1e-7 * rate.abs().max(1.0),
            "rate {rate}, FD {fd}"
        );
    }

    #[test]
    fn an_open_cage_has_no_vertex() {
        // three neighbours on one side: the ascent runs away from them
        let neigh = vec![
            nb(0, [2.0, 0.0], 2.0, [0.0; 2]),
            nb(1, [2.0, 2.5], 2.0, [0.0; 2]),
            nb(2, [2.0, -2.5], 2.0, [0.0; 2]),
        ];
        assert!(cage_vertex(&neigh, [0.0, 0.0]).is_none());
        assert!(cage_vertex(&neigh[..2], [0.0, 0.0]).is_none());
    }

    /// On created packings with rattlers, relaxed under simple shear (and under a free box):
    /// each cage's clearance and rate from the linear response of a relaxed state against
    /// the vertex clearance of the same three neighbours in states relaxed at two nearby
    /// strains.
    #[test]
    fn cage_rates_match_relaxed_states_of_created_packings() {
        use crate::create::{create, CreateParams};
        let mut checked = 0;
        for (index, b) in [
            (0, Boundary::FixedArea),
            (1, Boundary::FixedArea),
            (2, Boundary::FixedPressure),
            (3, Boundary::FixedArea),
        ] {
            let packing = create(&CreateParams::new(32, 1e-3, 5, index))
                .unwrap()
                .packing;
            let dx = 1e-7;
            let (lo, minus, plus, r) = relaxed_around(&packing, b, 1e-6, dx);
            // dε_xy/dγ = 1 (fixed aspect)
            for cage in cages(&lo.packing, &r, b) {
                let at = |p: &Packing| triple_clearance(p, cage.rattler, cage.neighbours).unwrap();
                assert!((at(&lo.packing) - cage.clearance).abs() < 1e-12);
                let fd = (at(&plus.packing) - at(&minus.packing)) / (2.0 * dx);
                println!(
                    "{b} #{index} rattler {}: c {:.4e}, rate {:.6e}, FD {:.6e}",
                    cage.rattler, cage.clearance, cage.rate, fd
                );
                assert!(cage.clearance > 0.0);
                assert!(
                    (cage.rate - fd).abs() < 1e-4 * cage.rate.abs().max(0.1),
                    "rattler {}: rate {} vs FD {fd}",
                    cage.rattler,
                    cage.rate
                );
                checked += 1;
            }
        }
        assert!(checked >= 2, "only {checked} cages checked");
    }

    /// The barrier's maximum of one rattler's clearance is the ascent's vertex, and the
    /// envelope rate Σ λ_i ∂g_i the 3×3 solve's.
    #[test]
    fn the_cluster_maximum_of_one_rattler_is_its_vertex() {
        let neigh = five();
        let v = cage_vertex(&neigh, [0.02, -0.03]).unwrap();
        let rate = clearance_rate(&neigh, &v).unwrap();
        // from inside the cage, near its vertex
        let start = [v.point[0] + 0.02, v.point[1] - 0.01];
        let links: Vec<Link> = neigh
            .iter()
            .map(|n| Link::Fixed {
                a: 0,
                centre: n.centre,
                reach: n.reach,
                velocity: n.velocity,
            })
            .collect();
        let (c, r) = cluster_solution(&[start], &links, 10.0).unwrap();
        assert!((c - v.clearance).abs() < 1e-12, "{c} vs {}", v.clearance);
        assert!((r - rate).abs() < 1e-9, "{r} vs {rate}");
    }

    /// Two rattlers in a ring of eight disks: the cluster's clearance is a local maximum
    /// (no small move of the two raises the smallest gap) and its rate matches a central
    /// finite difference of the clearance of the moved ring.
    #[test]
    fn a_pair_of_rattlers_in_a_ring() {
        let ring: Vec<([Real; 2], Real, [Real; 2])> = (0..8)
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as Real / 8.0 + 0.1 * (k % 3) as Real;
                let (rx, ry) = (3.3 + 0.1 * (k % 2) as Real, 2.6);
                let radius = if k % 2 == 0 { 1.0 } else { 1.4 };
                let c = [rx * a.cos(), ry * a.sin()];
                (c, radius, [-0.5 * c[0] + 0.2 * c[1], -0.3 * c[1]])
            })
            .collect();
        let radii = [0.9, 0.8];
        let build = |h: Real| -> Vec<Link> {
            let mut links = Vec::new();
            for (a, ra) in radii.iter().enumerate() {
                for &(c, radius, v) in &ring {
                    links.push(Link::Fixed {
                        a,
                        centre: [c[0] + h * v[0], c[1] + h * v[1]],
                        reach: radius + ra,
                        velocity: v,
                    });
                }
            }
            links.push(Link::Mutual {
                a: 0,
                b: 1,
                reach: radii[0] + radii[1],
            });
            links
        };
        let start = [[-0.9, 0.1], [0.8, -0.2]];
        let links = build(0.0);
        let (c, lambda, at) = max_min(&links, &start, 10.0).unwrap();
        assert!(c > 0.0, "{c}");
        let smallest = |q: &[[Real; 2]]| links.iter().map(|l| l.gap(q)).fold(Real::MAX, Real::min);
        assert!((smallest(&at) - c).abs() < 1e-12);
        assert_eq!(lambda.iter().filter(|&&x| x > 0.0).count(), 5);
        for k in 0..32 {
            let a = k as Real;
            let d = [a.sin(), (1.7 * a).cos(), (2.3 * a).sin(), (0.7 * a).cos()];
            let q = [
                [at[0][0] + 1e-4 * d[0], at[0][1] + 1e-4 * d[1]],
                [at[1][0] + 1e-4 * d[2], at[1][1] + 1e-4 * d[3]],
            ];
            assert!(smallest(&q) < c, "not a maximum along {d:?}");
        }
        let (c0, rate) = cluster_solution(&start, &links, 10.0).unwrap();
        assert_eq!(c0, c);
        let h = 1e-6;
        let at_h = |h: Real| cluster_solution(&start, &build(h), 10.0).unwrap().0;
        let fd = (at_h(h) - at_h(-h)) / (2.0 * h);
        assert!(rate.abs() > 1e-2);
        assert!(
            (rate - fd).abs() < 1e-6 * rate.abs(),
            "rate {rate}, FD {fd}"
        );
    }

    /// On created packings with clusters of rattlers: each cluster's clearance and rate
    /// from the linear response against its clearance in states relaxed at two nearby
    /// strains.
    #[test]
    fn cluster_rates_match_relaxed_states_of_created_packings() {
        use crate::create::{create, CreateParams};
        let mut checked = 0;
        for index in 0..12 {
            let packing = create(&CreateParams::new(64, 1e-3, 5, index))
                .unwrap()
                .packing;
            let dx = 1e-7;
            let (lo, minus, plus, r) = relaxed_around(&packing, Boundary::FixedArea, 1e-6, dx);
            let single = cages(&lo.packing, &r, Boundary::FixedArea);
            for cl in cluster_cages(&lo.packing, &r, Boundary::FixedArea, &single) {
                let cut = r.gap_cutoff;
                let at = |p: &Packing| cluster_clearance(p, &cl.rattlers, cut).unwrap();
                assert!((at(&lo.packing) - cl.clearance).abs() < 1e-9);
                let fd = (at(&plus.packing) - at(&minus.packing)) / (2.0 * dx);
                println!(
                    "#{index} rattlers {:?}: c {:.4e}, rate {:.6e}, FD {:.6e}",
                    cl.rattlers, cl.clearance, cl.rate, fd
                );
                assert!(
                    (cl.rate - fd).abs() < 1e-4 * cl.rate.abs().max(0.1),
                    "{:?}: rate {} vs FD {fd}",
                    cl.rattlers,
                    cl.rate
                );
                checked += 1;
            }
        }
        assert!(checked >= 1, "no cluster checked");
    }

    /// `packing` relaxed at γ = 0, then at `x0` and `x0 ∓ dx` (γ) from there under `boundary`,
    /// each converged with the start's network, and the harmonic linear response of the
    /// state at `x0`: (state at x0, at x0 − dx, at x0 + dx, its response).
    fn relaxed_around(
        packing: &Packing,
        boundary: Boundary,
        x0: Real,
        dx: Real,
    ) -> (
        crate::shear::RelaxedState,
        crate::shear::RelaxedState,
        crate::shear::RelaxedState,
        Response,
    ) {
        use crate::response::{linear_response_under, ResponseParams};
        use crate::shear::{ShearParams, ShearPath, StrainUnits};
        let mut params = ShearParams {
            boundary,
            ..Default::default()
        };
        params.schedule.units = StrainUnits::Gamma;
        let mut path = ShearPath::new(packing, &params);
        let start = path.relax_at(packing, 0.0).unwrap();
        let lo = path.relax_at(&start.packing, x0).unwrap();
        let minus = path.relax_at(&lo.packing, x0 - dx).unwrap();
        let plus = path.relax_at(&lo.packing, x0 + dx).unwrap();
        for s in [&lo, &minus, &plus] {
            assert!(s.relaxation.outcome.converged());
            assert_eq!(s.analysis.network, start.analysis.network, "a change");
        }
        let r = linear_response_under(
            &lo.packing,
            &jamkit_core::Harmonic::default(),
            &ResponseParams::default(),
            boundary,
        )
        .unwrap();
        (lo, minus, plus, r)
    }
}
