//! The statistics of the paper, as plain functions on `f64` slices.
//!
//! * empirical distribution functions ([`Ecdf`]) and quantiles ([`quantile`], linear
//!   interpolation between order statistics, the "type 7" rule of R and numpy);
//! * the robust width of the paper (half the 16–84 % width, [`robust_width`]), which equals
//!   one standard deviation for a Gaussian and stays finite for heavy tails;
//! * the Anderson–Darling test of exponentiality with an estimated mean
//!   ([`anderson_darling_exponential`]): A², Stephens' modification A²·(1 + 0.6/n), the
//!   critical values of D'Agostino & Stephens (1986, table 4.11) and their p-value formulas
//!   for this case (not the normal-case formulas that `statrs` applies to every distribution);
//! * power-law fits in log–log ([`fit_power_law`]) with standard errors from the covariance,
//!   from a seeded bootstrap over points and from fit-range variation ([`fit_range_variation`]);
//! * the collapse-quality measure ℵ of the paper ([`collapse_aleph`]) and the (q, r) grid
//!   search over collapses N^q·γ vs N^r·P ([`collapse_grid`]);
//! * seeded, reproducible bootstraps ([`bootstrap`]);
//! * the synthetic extremal ensembles of the paper's section on extremal statistics
//!   ([`synthetic_extremal`], [`minima_vs_pooled`], [`gamma_dist`]).
//!
//! Non-finite values are the caller's business: functions that sort use a total order and
//! document what an empty input gives.

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The random generator of every seeded procedure here.
pub type StatRng = Xoshiro256PlusPlus;

/// A generator from a seed (reproducible across platforms and thread counts).
pub fn rng(seed: u64) -> StatRng {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// Mean of a sample (NaN if empty).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample standard deviation with the n − 1 denominator (NaN for fewer than two values).
pub fn std_dev(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return f64::NAN;
    }
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
}

/// A sorted copy of `x` (total order: NaN sorts last).
pub fn sorted(x: &[f64]) -> Vec<f64> {
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// Quantile `p` ∈ [0, 1] of a sample, linear interpolation between order statistics at
/// h = (n − 1)·p (R's type 7, numpy's default). NaN for an empty sample or p outside [0, 1].
pub fn quantile(x: &[f64], p: f64) -> f64 {
    quantile_sorted(&sorted(x), p)
}

/// [`quantile`] of an already sorted sample.
pub fn quantile_sorted(s: &[f64], p: f64) -> f64 {
    if s.is_empty() || !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    let h = (s.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// Median (the 50 % quantile).
pub fn median(x: &[f64]) -> f64 {
    quantile(x, 0.5)
}

/// Lower probability of the paper's robust width: Φ(−1) ≈ 15.87 %.
pub const P16: f64 = 0.158_655_253_931_457_05;
/// Upper probability of the paper's robust width: Φ(1) ≈ 84.13 %.
pub const P84: f64 = 0.841_344_746_068_542_9;

/// The paper's robust width S: half the distance between the 16 % and 84 % quantiles
/// (exactly Φ(∓1), so that S is one standard deviation for a Gaussian). NaN if empty.
pub fn robust_width(x: &[f64]) -> f64 {
    let s = sorted(x);
    0.5 * (quantile_sorted(&s, P84) - quantile_sorted(&s, P16))
}

/// Empirical distribution function of a sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Ecdf {
    sorted: Vec<f64>,
}

impl Ecdf {
    /// The ECDF of `x` (non-finite values are dropped).
    pub fn new(x: &[f64]) -> Self {
        let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
        Self { sorted: sorted(&v) }
    }
    /// Sample size.
    pub fn len(&self) -> usize {
        self.sorted.len()
    }
    /// True for an empty sample.
    pub fn is_empty(&self) -> bool {
        self.sorted.is_empty()
    }
    /// The sorted values.
    pub fn values(&self) -> &[f64] {
        &self.sorted
    }
    /// Pr(X ≤ x): the fraction of values ≤ x (NaN if empty).
    pub fn cdf(&self, x: f64) -> f64 {
        if self.sorted.is_empty() {
            return f64::NAN;
        }
        self.sorted.partition_point(|v| *v <= x) as f64 / self.sorted.len() as f64
    }
    /// Pr(X < x): the fraction of values strictly below x (NaN if empty).
    pub fn cdf_strict(&self, x: f64) -> f64 {
        if self.sorted.is_empty() {
            return f64::NAN;
        }
        self.sorted.partition_point(|v| *v < x) as f64 / self.sorted.len() as f64
    }
    /// Pr(X > x) = 1 − cdf(x).
    pub fn ccdf(&self, x: f64) -> f64 {
        1.0 - self.cdf(x)
    }
    /// The step points (x_(i), i/n), i = 1…n, of the CDF, thinned to at most `max_points`
    /// (evenly in rank; the last point is always kept) for plotting.
    pub fn cdf_points(&self, max_points: usize) -> Vec<(f64, f64)> {
        let n = self.sorted.len();
        thin(n, max_points)
            .map(|i| (self.sorted[i], (i + 1) as f64 / n as f64))
            .collect()
    }
    /// The CCDF points (x_(i), 1 − (i − 1)/n): Pr(X ≥ x_(i)), thinned like
    /// [`cdf_points`](Self::cdf_points). Never zero, so it fits a log axis.
    pub fn ccdf_points(&self, max_points: usize) -> Vec<(f64, f64)> {
        let n = self.sorted.len();
        thin(n, max_points)
            .map(|i| (self.sorted[i], 1.0 - i as f64 / n as f64))
            .collect()
    }
}

/// Indices 0…n−1 thinned to about `max` (always including the last).
fn thin(n: usize, max: usize) -> impl Iterator<Item = usize> {
    let step = if max == 0 || n <= max {
        1
    } else {
        n.div_ceil(max)
    };
    (0..n).filter(move |i| i % step == 0 || *i == n - 1)
}

/// A histogram density on given bin edges: (bin centre, density) with density =
/// count / (n_total · width), counting every finite value of `x` in the total (values outside
/// the edges lower the density, as for a PDF restricted to a window).
pub fn density(x: &[f64], edges: &[f64]) -> Vec<(f64, f64)> {
    let total = x.iter().filter(|v| v.is_finite()).count();
    if edges.len() < 2 || total == 0 {
        return Vec::new();
    }
    let mut counts = vec![0usize; edges.len() - 1];
    for &v in x.iter().filter(|v| v.is_finite()) {
        let k = edges.partition_point(|e| *e <= v);
        if k >= 1 && k < edges.len() {
            counts[k - 1] += 1;
        } else if v == edges[edges.len() - 1] {
            counts[edges.len() - 2] += 1;
        }
    }
    counts
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let w = edges[k + 1] - edges[k];
            (
                0.5 * (edges[k] + edges[k + 1]),
                c as f64 / (total as f64 * w),
            )
        })
        .collect()
}

/// `n + 1` evenly spaced edges from `lo` to `hi`.
pub fn linear_edges(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|k| lo + (hi - lo) * k as f64 / n as f64)
        .collect()
}

/// Significance levels of the tabulated critical values (D'Agostino & Stephens 1986,
/// table 4.11, exponential distribution with estimated scale, "case 3").
pub const AD_EXP_LEVELS: [f64; 5] = [0.15, 0.10, 0.05, 0.025, 0.01];
/// Critical values of the *modified* statistic A*² = A²·(1 + 0.6/n) at [`AD_EXP_LEVELS`].
pub const AD_EXP_CRITICAL: [f64; 5] = [0.922, 1.078, 1.341, 1.606, 1.957];

/// Result of the two-sample Kolmogorov–Smirnov test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KolmogorovSmirnov {
    /// Sizes of the two samples (finite values only).
    pub n: usize,
    /// Size of the second sample.
    pub m: usize,
    /// The statistic D = sup |F_a − F_b| of the two empirical CDFs.
    pub d: f64,
    /// The asymptotic critical value at the 1 % level, 1.628·√((n + m)/(n·m)).
    pub critical_1pct: f64,
    /// Approximate p-value Q_KS((√nₑ + 0.12 + 0.11/√nₑ)·D), nₑ = n·m/(n + m) (Stephens'
    /// small-sample correction of the Kolmogorov distribution).
    pub p_value: f64,
}

/// Q_KS(λ) = 2 Σ_{k≥1} (−1)^(k−1) exp(−2k²λ²), the Kolmogorov distribution's tail
/// (1 for λ below 1e-3, where the series does not converge but the tail is 1 to all digits).
pub fn kolmogorov_q(lambda: f64) -> f64 {
    if lambda < 1e-3 {
        return 1.0;
    }
    let mut q = 0.0;
    for k in 1..=100 {
        let k = k as f64;
        let term = 2.0 * (-2.0 * k * k * lambda * lambda).exp();
        q += if k as u64 % 2 == 1 { term } else { -term };
        if term < 1e-17 {
            break;
        }
    }
    q.clamp(0.0, 1.0)
}

/// Two-sample Kolmogorov–Smirnov test of "a and b are drawn from the same distribution"
/// (non-finite values are left out). Needs at least one finite value in each sample.
pub fn ks_two_sample(a: &[f64], b: &[f64]) -> Result<KolmogorovSmirnov, StatError> {
    const WHAT: &str = "two-sample Kolmogorov–Smirnov test";
    let clean = |v: &[f64]| {
        let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (clean(a), clean(b));
    if a.is_empty() || b.is_empty() {
        return Err(StatError::TooFew {
            what: WHAT,
            need: 1,
            got: a.len().min(b.len()),
        });
    }
    let (n, m) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / n - j as f64 / m).abs());
    }
    let ne = n * m / (n + m);
    Ok(KolmogorovSmirnov {
        n: a.len(),
        m: b.len(),
        d,
        critical_1pct: 1.628 * ((n + m) / (n * m)).sqrt(),
        p_value: kolmogorov_q((ne.sqrt() + 0.12 + 0.11 / ne.sqrt()) * d),
    })
}

/// Result of the Anderson–Darling exponentiality test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AndersonDarling {
    /// Sample size.
    pub n: usize,
    /// The estimated mean (the exponential's scale).
    pub mean: f64,
    /// The statistic A².
    pub a2: f64,
    /// Stephens' modified statistic A*² = A²·(1 + 0.6/n).
    pub a2_modified: f64,
    /// Approximate p-value of A*² (D'Agostino & Stephens' formulas for this case).
    pub p_value: f64,
}

impl AndersonDarling {
    /// Whether the hypothesis "exponential" is rejected at significance `level` (one of
    /// [`AD_EXP_LEVELS`], compared with the tabulated critical value; other levels use the
    /// p-value).
    pub fn rejects(&self, level: f64) -> bool {
        match AD_EXP_LEVELS
            .iter()
            .position(|l| (*l - level).abs() < 1e-12)
        {
            Some(k) => self.a2_modified > AD_EXP_CRITICAL[k],
            None => self.p_value < level,
        }
    }
}

/// Significance levels of the k-sample Anderson–Darling table ([`ad_k_sample`]).
pub const AD_K_LEVELS: [f64; 7] = [0.25, 0.10, 0.05, 0.025, 0.01, 0.005, 0.001];

/// Result of the k-sample Anderson–Darling test (Scholz & Stephens, JASA 82, 918 (1987)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AndersonDarlingKSample {
    /// Number of samples k.
    pub k: usize,
    /// Total number of finite values N.
    pub n: usize,
    /// The statistic A²_akN of Scholz & Stephens' eq. (7): midranks, so ties are allowed.
    pub a2: f64,
    /// The standardised statistic T = (A²_akN − (k − 1))/σ_N, σ_N² its exact variance under
    /// the null hypothesis (their eq. (4)).
    pub t: f64,
    /// The critical value of T at the 1 % level for m = k − 1, from Scholz & Stephens'
    /// interpolation t_m(α) = b0 + b1/√m + b2/m.
    pub critical_1pct: f64,
    /// Approximate p-value: ln α fitted quadratic in the critical values t_m(α) of
    /// [`AD_K_LEVELS`] (as SciPy's `anderson_ksamp` does), and 0.001 or 0.25 for a T beyond
    /// the table's ends.
    pub p_value: f64,
}

impl AndersonDarlingKSample {
    /// Whether the test rejects "same distribution" at the 1 % level (T above t_m(0.01)).
    pub fn rejects_1pct(&self) -> bool {
        self.t > self.critical_1pct
    }
}

/// The critical values t_m(α) at [`AD_K_LEVELS`] for m = k − 1 (Scholz & Stephens' table 2
/// interpolation, extended to 0.005 and 0.001 as in SciPy).
pub fn ad_k_critical(m: usize) -> [f64; 7] {
    const B0: [f64; 7] = [0.675, 1.281, 1.645, 1.96, 2.326, 2.573, 3.085];
    const B1: [f64; 7] = [-0.245, 0.25, 0.678, 1.149, 1.822, 2.364, 3.615];
    const B2: [f64; 7] = [-0.105, -0.305, -0.362, -0.391, -0.396, -0.345, -0.154];
    let m = m.max(1) as f64;
    std::array::from_fn(|i| B0[i] + B1[i] / m.sqrt() + B2[i] / m)
}

/// k-sample Anderson–Darling test of "all samples are drawn from one distribution"
/// (non-finite values left out): Scholz & Stephens' A²_akN over the pooled distinct values
/// z_1 < … < z_L with multiplicities l_j,
/// A²_akN = (N−1)/N² Σ_i 1/n_i Σ_j l_j (N·M_aij − n_i·B_aj)² / (B_aj(N − B_aj) − N·l_j/4),
/// B_aj = B_j − l_j/2 (B_j values ≤ z_j in the pool), M_aij = M_ij − f_ij/2 (M_ij values ≤ z_j
/// in sample i, f_ij equal to it); standardised by its exact null mean k − 1 and variance.
/// Needs k ≥ 2 samples, each with a finite value, and N ≥ 4.
pub fn ad_k_sample(samples: &[&[f64]]) -> Result<AndersonDarlingKSample, StatError> {
    const WHAT: &str = "k-sample Anderson–Darling test";
    if samples.len() < 2 {
        return Err(StatError::TooFew {
            what: WHAT,
            need: 2,
            got: samples.len(),
        });
    }
    let clean: Vec<Vec<f64>> = samples
        .iter()
        .map(|v| {
            let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            v.sort_by(f64::total_cmp);
            v
        })
        .collect();
    let smallest = clean.iter().map(Vec::len).min().unwrap_or(0);
    let total: usize = clean.iter().map(Vec::len).sum();
    if smallest == 0 || total < 4 {
        return Err(StatError::TooFew {
            what: WHAT,
            need: if smallest == 0 { 1 } else { 4 },
            got: if smallest == 0 { 0 } else { total },
        });
    }
    let mut pool: Vec<f64> = clean.iter().flatten().copied().collect();
    pool.sort_by(f64::total_cmp);
    let nn = total as f64;
    let k = clean.len();
    let mut a2 = 0.0;
    for v in &clean {
        let ni = v.len() as f64;
        let (mut j, mut below, mut mi) = (0usize, 0usize, 0usize);
        let mut sum = 0.0;
        while j < pool.len() {
            let z = pool[j];
            let mut l = 0usize;
            while j < pool.len() && pool[j] == z {
                l += 1;
                j += 1;
            }
            let mut f = 0usize;
            while mi < v.len() && v[mi] == z {
                f += 1;
                mi += 1;
            }
            below += l;
            let (l, f) = (l as f64, f as f64);
            let ba = below as f64 - l / 2.0;
            let ma = mi as f64 - f / 2.0;
            let denom = ba * (nn - ba) - nn * l / 4.0;
            if denom > 0.0 {
                sum += l * (nn * ma - ni * ba).powi(2) / denom;
            }
        }
        a2 += sum / ni;
    }
    a2 *= (nn - 1.0) / (nn * nn);
    // exact variance under the null hypothesis (Scholz & Stephens eq. (4))
    let h_big: f64 = clean.iter().map(|v| 1.0 / v.len() as f64).sum();
    let h: f64 = (1..total).map(|i| 1.0 / i as f64).sum();
    let mut g = 0.0;
    for i in 1..total.saturating_sub(1) {
        let inner: f64 = (i + 1..total).map(|j| 1.0 / j as f64).sum();
        g += inner / (nn - i as f64);
    }
    let kf = k as f64;
    let a = (4.0 * g - 6.0) * (kf - 1.0) + (10.0 - 6.0 * g) * h_big;
    let b = (2.0 * g - 4.0) * kf * kf + 8.0 * h * kf + (2.0 * g - 14.0 * h - 4.0) * h_big - 8.0 * h
        + 4.0 * g
        - 6.0;
    let c = (6.0 * h + 2.0 * g - 2.0) * kf * kf
        + (4.0 * h - 4.0 * g + 6.0) * kf
        + (2.0 * h - 6.0) * h_big
        + 4.0 * h;
    let d = (2.0 * h + 6.0) * kf * kf - 4.0 * h * kf;
    let var = ((a * nn + b) * nn + c) * nn + d;
    let var = var / ((nn - 1.0) * (nn - 2.0) * (nn - 3.0));
    let t = (a2 - (kf - 1.0)) / var.sqrt();
    let crit = ad_k_critical(k - 1);
    // least-squares quadratic ln α = p0 + p1·t + p2·t² through the table
    let mut ata = [[0.0f64; 3]; 3];
    let mut aty = [0.0f64; 3];
    for (x, alpha) in crit.iter().zip(AD_K_LEVELS) {
        let row = [1.0, *x, x * x];
        for r in 0..3 {
            aty[r] += row[r] * alpha.ln();
            for c in 0..3 {
                ata[r][c] += row[r] * row[c];
            }
        }
    }
    let coef = solve3(ata, aty);
    // outside the table the fit is not used (it turns back up): the table's end values
    let p_value = if t >= crit[6] {
        AD_K_LEVELS[6]
    } else if t <= crit[0] {
        AD_K_LEVELS[0]
    } else {
        (coef[0] + coef[1] * t + coef[2] * t * t)
            .exp()
            .clamp(AD_K_LEVELS[6], AD_K_LEVELS[0])
    };
    Ok(AndersonDarlingKSample {
        k,
        n: total,
        a2,
        t,
        critical_1pct: crit[4],
        p_value,
    })
}

/// Solve a 3×3 linear system by Cramer's rule (well conditioned here: a 7-point fit).
fn solve3(m: [[f64; 3]; 3], y: [f64; 3]) -> [f64; 3] {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    std::array::from_fn(|c| {
        let mut mc = m;
        for r in 0..3 {
            mc[r][c] = y[r];
        }
        det(&mc) / d
    })
}

/// Error of a statistic that cannot be computed from its input.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StatError {
    /// Too few values for the statistic.
    #[error("{what}: need at least {need} values, got {got}")]
    TooFew {
        /// The statistic.
        what: &'static str,
        /// The minimum.
        need: usize,
        /// The sample size.
        got: usize,
    },
    /// A value outside the statistic's domain.
    #[error("{what}: value {value} at position {index} is not allowed ({why})")]
    BadValue {
        /// The statistic.
        what: &'static str,
        /// The value.
        value: f64,
        /// Its position in the input.
        index: usize,
        /// The domain.
        why: &'static str,
    },
}

/// p-value of the modified statistic A*² for the exponential case with estimated scale
/// (D'Agostino & Stephens 1986, table 4.12; the formulas reproduce the tabulated critical
/// values to within a few tenths of a percent).
pub fn ad_exponential_p_value(a2_modified: f64) -> f64 {
    let a = a2_modified;
    let p = if a < 0.26 {
        1.0 - (-12.2204 + 67.459 * a - 110.3 * a * a).exp()
    } else if a < 0.51 {
        1.0 - (-6.1327 + 20.218 * a - 18.663 * a * a).exp()
    } else if a < 0.95 {
        (0.9209 - 3.353 * a + 0.300 * a * a).exp()
    } else {
        (0.731 - 3.009 * a + 0.15 * a * a).exp()
    };
    p.clamp(0.0, 1.0)
}

/// The Anderson–Darling test of "x was drawn from an exponential distribution with unknown
/// mean": the mean is estimated from x, F(x) = 1 − exp(−x/mean),
/// A² = −n − (1/n) Σ (2i − 1)[ln F(x_(i)) + ln(1 − F(x_(n+1−i)))].
/// Needs at least 2 values, all finite and ≥ 0, not all zero.
pub fn anderson_darling_exponential(x: &[f64]) -> Result<AndersonDarling, StatError> {
    const WHAT: &str = "Anderson–Darling exponentiality test";
    if x.len() < 2 {
        return Err(StatError::TooFew {
            what: WHAT,
            need: 2,
            got: x.len(),
        });
    }
    if let Some((index, &value)) = x
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v < 0.0)
    {
        return Err(StatError::BadValue {
            what: WHAT,
            value,
            index,
            why: "values must be finite and non-negative",
        });
    }
    let s = sorted(x);
    let n = s.len();
    let m = mean(&s);
    if m <= 0.0 {
        return Err(StatError::BadValue {
            what: WHAT,
            value: m,
            index: 0,
            why: "the mean must be positive",
        });
    }
    // ln F(x) = ln(1 − e^{−x/m}) and ln(1 − F(x)) = −x/m, both without cancellation
    let ln_f = |v: f64| (-(-v / m).exp_m1()).ln();
    let mut sum = 0.0;
    for i in 0..n {
        let w = (2 * i + 1) as f64;
        sum += w * (ln_f(s[i]) - s[n - 1 - i] / m);
    }
    let a2 = -(n as f64) - sum / n as f64;
    let a2_modified = a2 * (1.0 + 0.6 / n as f64);
    Ok(AndersonDarling {
        n,
        mean: m,
        a2,
        a2_modified,
        p_value: ad_exponential_p_value(a2_modified),
    })
}

/// A power law y = C·x^β fitted by least squares of log10 y on log10 x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    /// Exponent β.
    pub exponent: f64,
    /// Prefactor C.
    pub prefactor: f64,
    /// Standard error of β from the fit's covariance (residual variance, n − 2 dof).
    pub exponent_se: f64,
    /// Standard error of log10 C from the covariance.
    pub log10_prefactor_se: f64,
    /// Number of points used.
    pub points: usize,
}

impl PowerLaw {
    /// The fitted value at x.
    pub fn eval(&self, x: f64) -> f64 {
        self.prefactor * x.powf(self.exponent)
    }
}

/// Least-squares power law through the points with x, y > 0 and finite (others are skipped);
/// needs at least 3 such points with at least two distinct x.
pub fn fit_power_law(points: &[(f64, f64)]) -> Result<PowerLaw, StatError> {
    let lp: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.log10(), y.log10()))
        .collect();
    let n = lp.len();
    if n < 3 {
        return Err(StatError::TooFew {
            what: "power-law fit (points with x, y > 0)",
            need: 3,
            got: n,
        });
    }
    let mx = lp.iter().map(|p| p.0).sum::<f64>() / n as f64;
    let my = lp.iter().map(|p| p.1).sum::<f64>() / n as f64;
    let sxx: f64 = lp.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return Err(StatError::TooFew {
            what: "power-law fit (distinct x values)",
            need: 2,
            got: 1,
        });
    }
    let sxy: f64 = lp.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let rss: f64 = lp.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let s2 = rss / (n - 2) as f64;
    Ok(PowerLaw {
        exponent: b,
        prefactor: 10f64.powf(a),
        exponent_se: (s2 / sxx).sqrt(),
        log10_prefactor_se: (s2 * (1.0 / n as f64 + mx * mx / sxx)).sqrt(),
        points: n,
    })
}

/// A power-law fit over a window of x with the paper's error bar: the largest change of the
/// exponent and prefactor when either end of the window moves by a decade (in or out).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeFit {
    /// The fit over the nominal window.
    pub fit: PowerLaw,
    /// Window in x (lower, upper bound; infinite for open).
    pub window: (f64, f64),
    /// Largest |Δβ| over the varied windows that still hold ≥ 3 points.
    pub exponent_spread: f64,
    /// Largest |ΔC| over those windows.
    pub prefactor_spread: f64,
    /// Bootstrap (over points, seeded) standard error of β.
    pub exponent_bootstrap_se: f64,
}

/// Fit a power law to the points with x in `window` and vary each finite end of the window by
/// a factor 10 in both directions (the paper's "fit range increased or decreased by a decade"),
/// plus a seeded bootstrap over points (`resamples` resamples).
pub fn fit_range_variation(
    points: &[(f64, f64)],
    window: (f64, f64),
    resamples: usize,
    seed: u64,
) -> Result<RangeFit, StatError> {
    let select = |lo: f64, hi: f64| -> Vec<(f64, f64)> {
        points
            .iter()
            .copied()
            .filter(|(x, _)| *x >= lo && *x <= hi)
            .collect()
    };
    let base_pts = select(window.0, window.1);
    let fit = fit_power_law(&base_pts)?;
    let mut db: f64 = 0.0;
    let mut dc: f64 = 0.0;
    let mut variants = Vec::new();
    for f in [0.1, 10.0] {
        if window.0.is_finite() && window.0 > 0.0 {
            variants.push((window.0 * f, window.1));
        }
        if window.1.is_finite() {
            variants.push((window.0, window.1 * f));
        }
    }
    for (lo, hi) in variants {
        if let Ok(v) = fit_power_law(&select(lo, hi)) {
            db = db.max((v.exponent - fit.exponent).abs());
            dc = dc.max((v.prefactor - fit.prefactor).abs());
        }
    }
    let boots = bootstrap(&base_pts, resamples, seed, |s| {
        fit_power_law(s).map(|f| f.exponent).unwrap_or(f64::NAN)
    });
    let finite: Vec<f64> = boots.into_iter().filter(|v| v.is_finite()).collect();
    Ok(RangeFit {
        fit,
        window,
        exponent_spread: db,
        prefactor_spread: dc,
        exponent_bootstrap_se: std_dev(&finite),
    })
}

/// `resamples` bootstrap replicates of `statistic` (resampling `data` with replacement), from
/// one seed: the same seed gives the same replicates.
pub fn bootstrap<T: Clone>(
    data: &[T],
    resamples: usize,
    seed: u64,
    statistic: impl Fn(&[T]) -> f64,
) -> Vec<f64> {
    if data.is_empty() {
        return vec![f64::NAN; resamples];
    }
    let mut r = rng(seed);
    let mut buf = Vec::with_capacity(data.len());
    (0..resamples)
        .map(|_| {
            buf.clear();
            for _ in 0..data.len() {
                buf.push(data[r.random_range(0..data.len())].clone());
            }
            statistic(&buf)
        })
        .collect()
}

/// The paper's collapse-quality measure ℵ of points (x, y) that should fall on one increasing
/// curve: with M(x) the running maximum of y over points with X ≤ x and m(x) the running
/// minimum over points with X > x, ℵ = ∫ max(0, log10 M − log10 m) d log10 x between the
/// smallest and largest x. ℵ = 0 when the points lie on one increasing curve (then M ≤ m
/// everywhere; the clamp at zero is our reading of "the area between the curves", which
/// the paper leaves implicit) and grows with the scatter about it. Points with x, y ≤ 0 or
/// non-finite are skipped; fewer than two points give 0.
pub fn collapse_aleph(points: &[(f64, f64)]) -> f64 {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.log10(), y.log10()))
        .collect();
    if p.len() < 2 {
        return 0.0;
    }
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let n = p.len();
    // suffix minimum over indices > k
    let mut suffix_min = vec![f64::INFINITY; n + 1];
    for k in (0..n).rev() {
        suffix_min[k] = suffix_min[k + 1].min(p[k].1);
    }
    let mut run_max = f64::NEG_INFINITY;
    let mut area = 0.0;
    let mut k = 0;
    while k < n {
        // all points sharing this x belong to X ≤ x
        let mut j = k;
        while j < n && p[j].0 == p[k].0 {
            run_max = run_max.max(p[j].1);
            j += 1;
        }
        if j < n {
            let gap = run_max - suffix_min[j];
            area += gap.max(0.0) * (p[j].0 - p[k].0);
        }
        k = j;
    }
    area
}

/// One ensemble's point for a collapse: system size, pressure and the quantity (e.g. γcc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollapsePoint {
    /// Number of disks N.
    pub n: f64,
    /// Pressure P (k).
    pub p: f64,
    /// The quantity to collapse (e.g. γcc, dimensionless).
    pub y: f64,
}

/// ℵ of the collapse N^q·y vs N^r·P for every (q, r) of the grid; returns rows
/// (q, r, ℵ) in the order of the grids (q outer).
pub fn collapse_grid(points: &[CollapsePoint], qs: &[f64], rs: &[f64]) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::with_capacity(qs.len() * rs.len());
    for &q in qs {
        for &r in rs {
            let pts: Vec<(f64, f64)> = points
                .iter()
                .map(|c| (c.n.powf(r) * c.p, c.n.powf(q) * c.y))
                .collect();
            out.push((q, r, collapse_aleph(&pts)));
        }
    }
    out
}

/// The (q, r, ℵ) row of smallest ℵ (None for an empty grid).
pub fn best_collapse(grid: &[(f64, f64, f64)]) -> Option<(f64, f64, f64)> {
    grid.iter().copied().min_by(|a, b| a.2.total_cmp(&b.2))
}

/// The paper's log correction to N²P: N²P·log10(N)^−0.7.
pub fn n2p_log(n: f64, p: f64) -> f64 {
    n * n * p * n.log10().powf(-0.7)
}

/// Kinds of synthetic extremal ensembles (the paper's section on extremal statistics).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SyntheticKind {
    /// Every strain drawn independently from the pooled distribution.
    Uncorrelated,
    /// As uncorrelated, then every strain of a system multiplied by one factor ~ U(0, 1).
    PerSystemScale,
    /// As uncorrelated, then one strain per system divided by `factor` (the paper: 10³).
    OneWeakContact {
        /// How much weaker the weak contact is.
        factor: f64,
    },
}

/// Draw `systems` synthetic systems of `per_system` breaking strains each from the pooled
/// strains `pool` (bootstrapping, with replacement), modified as `kind` says. Seeded.
pub fn synthetic_extremal(
    pool: &[f64],
    per_system: usize,
    systems: usize,
    kind: SyntheticKind,
    seed: u64,
) -> Vec<Vec<f64>> {
    if pool.is_empty() || per_system == 0 {
        return vec![Vec::new(); systems];
    }
    let mut r = rng(seed);
    (0..systems)
        .map(|_| {
            let mut s: Vec<f64> = (0..per_system)
                .map(|_| pool[r.random_range(0..pool.len())])
                .collect();
            match kind {
                SyntheticKind::Uncorrelated => {}
                SyntheticKind::PerSystemScale => {
                    let f: f64 = r.random::<f64>();
                    s.iter_mut().for_each(|v| *v *= f);
                }
                SyntheticKind::OneWeakContact { factor } => {
                    let k = r.random_range(0..s.len());
                    s[k] /= factor;
                }
            }
            s
        })
        .collect()
}

/// Divide every system's strains by that system's mean (the paper's per-system rescaling).
pub fn rescale_per_system(systems: &[Vec<f64>]) -> Vec<Vec<f64>> {
    systems
        .iter()
        .map(|s| {
            let m = mean(s);
            s.iter().map(|v| v / m).collect()
        })
        .collect()
}

/// Pr(γ* ≥ γ) against ⟨N_bk⟩·Pr(γij < γ) for systems of breaking strains, evaluated at
/// every system minimum γ = γ*_m in increasing order: points (⟨N_bk⟩·Pr(γij < γ*_m),
/// Pr(γ* ≥ γ*_m)), where Pr(γij < ·) is the pooled CDF over all strains of all systems and
/// Pr(γ* ≥ ·) the survival function of the minima. For uncorrelated systems this follows
/// exp(−x). Systems without strains are skipped.
pub fn minima_vs_pooled(systems: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let sys: Vec<&Vec<f64>> = systems.iter().filter(|s| !s.is_empty()).collect();
    if sys.is_empty() {
        return Vec::new();
    }
    let pooled: Vec<f64> = sys.iter().flat_map(|s| s.iter().copied()).collect();
    let pooled = Ecdf::new(&pooled);
    let mean_n = pooled.len() as f64 / sys.len() as f64;
    let minima = sorted(
        &sys.iter()
            .map(|s| s.iter().copied().fold(f64::INFINITY, f64::min))
            .collect::<Vec<_>>(),
    );
    let m = minima.len() as f64;
    minima
        .iter()
        .enumerate()
        .map(|(i, &g)| (mean_n * pooled.cdf_strict(g), 1.0 - i as f64 / m))
        .collect()
}

/// γ_dist: the strain at which the pooled CDF of breaking strains reaches 1/⟨N_bk⟩
/// (the paper's extremal-statistics estimate of the mean first breaking strain).
/// NaN if the pool is empty or ⟨N_bk⟩ < 1.
pub fn gamma_dist(pool: &[f64], mean_n_bk: f64) -> f64 {
    if mean_n_bk < 1.0 {
        return f64::NAN;
    }
    quantile(pool, 1.0 / mean_n_bk)
}

/// A standard normal deviate (Box–Muller; for synthetic data and tests).
pub fn normal(r: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - r.random::<f64>(); // (0, 1]
    let u2: f64 = r.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// An exponential deviate of the given mean (inverse transform).
pub fn exponential(r: &mut impl Rng, mean: f64) -> f64 {
    -mean * (1.0 - r.random::<f64>()).ln()
}

/// Q(a, x), the regularised upper incomplete gamma function (a > 0, x ≥ 0): the χ²
/// survival function with k degrees of freedom is Q(k/2, χ²/2) (series below a + 1, continued
/// fraction above; Numerical Recipes §6.2).
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_gamma_a = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - ln_gamma_a).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - ln_gamma_a).exp() * h
    }
}

/// ln Γ(x), Lanczos (g = 7, 9 terms), x > 0.
pub fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Pearson's two-sample χ² test of homogeneity of two count vectors over the same categories, with
/// categories merged from the last one down until every expected count is ≥ 5. Returns
/// (χ², degrees of freedom, p-value); p = 1 with a single category left.
pub fn chi2_two_sample(a: &[u64], b: &[u64]) -> (f64, usize, f64) {
    let (na, nb) = (a.iter().sum::<u64>() as f64, b.iter().sum::<u64>() as f64);
    let mut cats: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64, y as f64))
        .filter(|(x, y)| x + y > 0.0)
        .collect();
    let expected_ok = |c: &(f64, f64)| {
        let t = c.0 + c.1;
        t * na.min(nb) / (na + nb) >= 5.0
    };
    // merge the smallest-expected category into its neighbour until all are large enough
    while cats.len() > 1 && !cats.iter().all(expected_ok) {
        let (i, _) = cats
            .iter()
            .enumerate()
            .min_by(|x, y| (x.1 .0 + x.1 .1).total_cmp(&(y.1 .0 + y.1 .1)))
            .expect("non-empty");
        let j = if i + 1 < cats.len() { i + 1 } else { i - 1 };
        let c = cats.remove(i);
        let j = if j > i { j - 1 } else { j };
        cats[j].0 += c.0;
        cats[j].1 += c.1;
    }
    if cats.len() < 2 {
        return (0.0, 0, 1.0);
    }
    let mut chi2 = 0.0;
    for (x, y) in &cats {
        let t = x + y;
        let (ea, eb) = (t * na / (na + nb), t * nb / (na + nb));
        chi2 += (x - ea).powi(2) / ea + (y - eb).powi(2) / eb;
    }
    let df = cats.len() - 1;
    (chi2, df, gamma_q(df as f64 / 2.0, chi2 / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scholz & Stephens' smoothness data (their section 5), and two-sample subsets, against
    /// SciPy 1.17's `anderson_ksamp` (midrank form, the default).
    #[test]
    fn ad_k_sample_matches_scipy() {
        let u1 = [38.7, 41.5, 43.8, 44.5, 45.5, 46.0, 47.7, 58.0];
        let u2 = [39.2, 39.3, 39.7, 41.4, 41.8, 42.9, 43.3, 45.8];
        let u3 = [34.0, 35.0, 39.0, 40.0, 43.0, 43.0, 44.0, 45.0];
        let u4 = [34.0, 34.8, 34.8, 35.4, 37.2, 37.8, 41.2, 42.8];
        let r = ad_k_sample(&[&u1, &u2, &u3, &u4]).unwrap();
        assert!((r.t - 4.479780627135335).abs() < 1e-9, "{r:?}");
        assert!((r.p_value - 0.0022254423109335886).abs() < 1e-9, "{r:?}");
        assert!(r.rejects_1pct());
        let r = ad_k_sample(&[&u1, &u2]).unwrap();
        assert!((r.t - 1.7183096744360893).abs() < 1e-9, "{r:?}");
        assert!((r.p_value - 0.0635146772876083).abs() < 1e-9, "{r:?}");
        assert!((r.critical_1pct - 3.752).abs() < 1e-12);
        assert!(!r.rejects_1pct());
        // ties within and across samples
        let r = ad_k_sample(&[&u3, &u4]).unwrap();
        assert!((r.t - 1.1838143230001998).abs() < 1e-9, "{r:?}");
        assert!((r.p_value - 0.10584069207002958).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn ad_k_sample_sees_a_shift_and_not_a_relabelling() {
        let mut r = rng(7);
        let a: Vec<f64> = (0..300).map(|_| normal(&mut r)).collect();
        let b: Vec<f64> = (0..300).map(|_| normal(&mut r)).collect();
        let shifted: Vec<f64> = b.iter().map(|x| x + 0.4).collect();
        assert!(!ad_k_sample(&[&a, &b]).unwrap().rejects_1pct());
        let t = ad_k_sample(&[&a, &shifted]).unwrap();
        assert!(t.rejects_1pct() && t.p_value == 0.001, "{t:?}");
        // far beyond the table (T ≈ 50) the p-value stays at the table's end
        let far: Vec<f64> = b.iter().map(|x| x + 1.5).collect();
        let t_far = ad_k_sample(&[&a, &far]).unwrap();
        assert!(t_far.t > 20.0 && t_far.p_value == 0.001, "{t_far:?}");
        // symmetric in the samples; non-finite values left out
        let t2 = ad_k_sample(&[&shifted, &a]).unwrap();
        assert!((t.t - t2.t).abs() < 1e-9);
        let mut with_nan = a.clone();
        with_nan.push(f64::NAN);
        assert_eq!(
            ad_k_sample(&[&with_nan, &b]).unwrap(),
            ad_k_sample(&[&a, &b]).unwrap()
        );
        assert!(ad_k_sample(&[&a]).is_err());
        assert!(ad_k_sample(&[&a, &[f64::NAN]]).is_err());
    }

    #[test]
    fn kolmogorov_smirnov() {
        // the Kolmogorov distribution's tabulated quantiles: P(K > 1.628) = 0.01,
        // P(K > 1.358) = 0.05, P(K > 1.224) = 0.10
        assert!((kolmogorov_q(1.628) - 0.01).abs() < 2e-4);
        assert!((kolmogorov_q(1.358) - 0.05).abs() < 5e-4);
        assert!((kolmogorov_q(1.224) - 0.10).abs() < 5e-4);
        assert_eq!(kolmogorov_q(0.0), 1.0);
        // disjoint samples: D = 1; one sample: D = 0 and p = 1
        let t = ks_two_sample(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0, f64::NAN]).unwrap();
        assert_eq!((t.n, t.m, t.d), (3, 3, 1.0));
        let x: Vec<f64> = (0..50).map(|k| (k as f64 * 0.37).sin()).collect();
        let t = ks_two_sample(&x, &x).unwrap();
        assert_eq!((t.d, t.p_value), (0.0, 1.0));
        // interleaved halves of one sequence: D = 1/25 (one step), far from rejection
        let (even, odd): (Vec<f64>, Vec<f64>) = (0..50)
            .map(|k| k as f64)
            .partition(|v| (*v as u64).is_multiple_of(2));
        let t = ks_two_sample(&even, &odd).unwrap();
        assert!((t.d - 0.04).abs() < 1e-12 && t.p_value > 0.99, "{t:?}");
        assert!((t.critical_1pct - 1.628 * (50.0f64 / 625.0).sqrt()).abs() < 1e-12);
        assert!(ks_two_sample(&[], &[1.0]).is_err());
    }

    #[test]
    fn quantiles_match_hand_computation() {
        let x = [3.0, 1.0, 4.0, 1.0, 5.0];
        // sorted 1 1 3 4 5; h = 4p
        assert_eq!(quantile(&x, 0.0), 1.0);
        assert_eq!(quantile(&x, 1.0), 5.0);
        assert_eq!(quantile(&x, 0.5), 3.0);
        assert!((quantile(&x, 0.3) - 1.4).abs() < 1e-15); // h = 1.2: 1 + 0.2·2
        assert!((quantile(&x, 0.8) - 4.2).abs() < 1e-15); // h = 3.2
        assert!(quantile(&[], 0.5).is_nan());
        assert!(quantile(&x, 1.5).is_nan());
        assert_eq!(median(&[2.0, 8.0]), 5.0);
    }

    #[test]
    fn ecdf_and_ccdf_match_hand_computation() {
        let e = Ecdf::new(&[2.0, 1.0, 2.0, 4.0, f64::NAN]);
        assert_eq!(e.len(), 4);
        assert_eq!(e.cdf(0.5), 0.0);
        assert_eq!(e.cdf(1.0), 0.25);
        assert_eq!(e.cdf(2.0), 0.75);
        assert_eq!(e.cdf_strict(2.0), 0.25);
        assert_eq!(e.ccdf(3.0), 0.25);
        assert_eq!(e.cdf(4.0), 1.0);
        assert_eq!(
            e.cdf_points(10),
            vec![(1.0, 0.25), (2.0, 0.5), (2.0, 0.75), (4.0, 1.0)]
        );
        assert_eq!(
            e.ccdf_points(10),
            vec![(1.0, 1.0), (2.0, 0.75), (2.0, 0.5), (4.0, 0.25)]
        );
        let big = Ecdf::new(&(0..1000).map(|i| i as f64).collect::<Vec<_>>());
        let pts = big.cdf_points(100);
        assert!(pts.len() <= 101 && pts.len() >= 99, "{}", pts.len());
        assert_eq!(*pts.last().unwrap(), (999.0, 1.0));
    }

    #[test]
    fn density_integrates_to_the_fraction_inside() {
        let x = [0.1, 0.2, 0.6, 0.9, 1.0, 3.0];
        let d = density(&x, &linear_edges(0.0, 1.0, 2));
        assert_eq!(d.len(), 2);
        // 2 values in [0, 0.5), 3 in [0.5, 1] (1.0 included), 1 outside; n = 6, width 0.5
        assert!((d[0].1 - 2.0 / 3.0).abs() < 1e-12);
        assert!((d[1].1 - 1.0).abs() < 1e-12);
        assert_eq!(d[0].0, 0.25);
    }

    #[test]
    fn robust_width_is_sigma_for_a_gaussian_and_ignores_tails() {
        let mut r = rng(7);
        let g: Vec<f64> = (0..200_000).map(|_| 3.0 * normal(&mut r) + 1.0).collect();
        let s = robust_width(&g);
        assert!((s - 3.0).abs() < 0.03, "{s}");
        // heavy outliers change the standard deviation, not the robust width
        let mut h = g.clone();
        for v in h.iter_mut().take(100) {
            *v = -1e4;
        }
        assert!(std_dev(&h) > 50.0);
        assert!((robust_width(&h) - 3.0).abs() < 0.05);
        // hand case: 0..=100, quantiles at 100·P16 and 100·P84
        let lin: Vec<f64> = (0..=100).map(|i| i as f64).collect();
        assert!((robust_width(&lin) - 100.0 * (P84 - P16) / 2.0).abs() < 1e-9);
    }

    #[test]
    fn ad_p_values_reproduce_the_published_critical_values() {
        for (level, crit) in AD_EXP_LEVELS.iter().zip(AD_EXP_CRITICAL) {
            let p = ad_exponential_p_value(crit);
            assert!(
                (p - level).abs() < 0.1 * level,
                "p({crit}) = {p}, table {level}"
            );
        }
        // continuity at the breakpoints of the piecewise formula
        for b in [0.26, 0.51, 0.95] {
            let (lo, hi) = (
                ad_exponential_p_value(b - 1e-9),
                ad_exponential_p_value(b + 1e-9),
            );
            assert!((lo - hi).abs() < 0.02, "jump at {b}: {lo} vs {hi}");
        }
        // monotone decreasing
        let mut last = 1.0;
        for k in 0..400 {
            let p = ad_exponential_p_value(k as f64 * 0.01);
            assert!(p <= last + 1e-12, "not monotone at {}", k as f64 * 0.01);
            last = p;
        }
    }

    #[test]
    fn ad_statistic_matches_a_hand_computed_case() {
        // x = 1, 2, 3: mean 2, F = 1 − e^{−x/2}
        let x = [1.0, 2.0, 3.0];
        let f = |v: f64| 1.0 - (-v / 2.0f64).exp();
        let s: f64 = (1..=3)
            .map(|i| {
                let xi = x[i - 1];
                let xr = x[3 - i];
                (2 * i - 1) as f64 * (f(xi).ln() + (1.0 - f(xr)).ln())
            })
            .sum();
        let a2 = -3.0 - s / 3.0;
        let t = anderson_darling_exponential(&x).unwrap();
        assert!((t.a2 - a2).abs() < 1e-12, "{} vs {a2}", t.a2);
        assert!((t.a2_modified - a2 * 1.2).abs() < 1e-12);
        assert_eq!(t.mean, 2.0);
        // the statistic is scale-free
        let t2 = anderson_darling_exponential(&[1e-7, 2e-7, 3e-7]).unwrap();
        assert!((t2.a2 - t.a2).abs() < 1e-9);
    }

    #[test]
    fn ad_rejects_five_percent_of_exponential_samples_and_nearly_all_uniform_ones() {
        let mut r = rng(2024);
        let trials = 4000;
        let n = 100;
        let mut rej_exp = 0;
        let mut rej_exp_p = 0;
        let mut rej_uni = 0;
        for _ in 0..trials {
            let e: Vec<f64> = (0..n).map(|_| exponential(&mut r, 3e-5)).collect();
            let t = anderson_darling_exponential(&e).unwrap();
            rej_exp += t.rejects(0.05) as usize;
            rej_exp_p += (t.p_value < 0.05) as usize;
            let u: Vec<f64> = (0..n).map(|_| r.random::<f64>()).collect();
            rej_uni += anderson_darling_exponential(&u).unwrap().rejects(0.05) as usize;
        }
        let f = rej_exp as f64 / trials as f64;
        // binomial sd at 5 %: 0.0034; allow ±3 sd
        assert!((f - 0.05).abs() < 0.011, "exponential rejection rate {f}");
        let fp = rej_exp_p as f64 / trials as f64;
        assert!((fp - 0.05).abs() < 0.011, "rejection rate by p-value {fp}");
        let fu = rej_uni as f64 / trials as f64;
        assert!(fu > 0.97, "uniform rejection rate {fu}");
        // small samples too (n = 20): still about 5 %
        let mut rej = 0;
        for _ in 0..trials {
            let e: Vec<f64> = (0..20).map(|_| exponential(&mut r, 1.0)).collect();
            rej += anderson_darling_exponential(&e).unwrap().rejects(0.05) as usize;
        }
        let f20 = rej as f64 / trials as f64;
        assert!((f20 - 0.05).abs() < 0.013, "n = 20 rejection rate {f20}");
    }

    #[test]
    fn ad_matches_a_published_textbook_example() {
        // Failure times of n = 20 light bulbs, a standard exercise for the exponentiality test
        // with estimated mean: A*² = 1.671, 0.01 < p < 0.025.
        let w = [
            1354.0, 1552.0, 1766.0, 1325.0, 2183.0, 1354.0, 1299.0, 627.0, 695.0, 2586.0, 2420.0,
            71.0, 2195.0, 1825.0, 159.0, 1577.0, 3725.0, 884.0, 1014.0, 965.0,
        ];
        let t = anderson_darling_exponential(&w).unwrap();
        assert!((t.a2_modified - 1.671).abs() < 5e-4, "{}", t.a2_modified);
        assert!(t.p_value > 0.01 && t.p_value < 0.025, "{}", t.p_value);
        assert!(t.rejects(0.05) && t.rejects(0.025) && !t.rejects(0.01));
    }

    #[test]
    fn ad_refuses_bad_input() {
        assert!(matches!(
            anderson_darling_exponential(&[1.0]),
            Err(StatError::TooFew { got: 1, .. })
        ));
        let e = anderson_darling_exponential(&[1.0, -2.0, 3.0]).unwrap_err();
        assert!(e.to_string().contains("-2") && e.to_string().contains("position 1"));
        assert!(anderson_darling_exponential(&[0.0, 0.0]).is_err());
    }

    #[test]
    fn power_law_fit_recovers_known_exponents_with_honest_errors() {
        // exact data
        let pts: Vec<(f64, f64)> = (0..20)
            .map(|k| {
                let x = 10f64.powf(-3.0 + 0.25 * k as f64);
                (x, 2.7 * x.powf(0.5))
            })
            .collect();
        let f = fit_power_law(&pts).unwrap();
        assert!((f.exponent - 0.5).abs() < 1e-12 && (f.prefactor - 2.7).abs() < 1e-10);
        // noisy data: the covariance error bar covers the truth about 68 % of the time
        let mut r = rng(11);
        let mut inside = 0;
        let trials = 400;
        for _ in 0..trials {
            let pts: Vec<(f64, f64)> = (0..15)
                .map(|k| {
                    let x = 10f64.powf(-2.0 + 0.3 * k as f64);
                    (x, 1.7 * x.powf(1.0) * 10f64.powf(0.05 * normal(&mut r)))
                })
                .collect();
            let f = fit_power_law(&pts).unwrap();
            assert!((f.exponent - 1.0).abs() < 6.0 * f.exponent_se + 1e-3);
            inside += ((f.exponent - 1.0).abs() < f.exponent_se) as usize;
        }
        let cover = inside as f64 / trials as f64;
        assert!((cover - 0.68).abs() < 0.08, "coverage {cover}");
        assert!(fit_power_law(&[(1.0, 1.0), (2.0, 2.0)]).is_err());
        assert!(fit_power_law(&[(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]).is_err());
    }

    #[test]
    fn fit_range_variation_finds_the_branch_exponents() {
        // F(x) = 2.7 x below the crossover, 1.7 x^0.5 above; noise 2 %
        let mut r = rng(5);
        let pts: Vec<(f64, f64)> = (0..60)
            .map(|k| {
                let x = 10f64.powf(-4.0 + 0.13 * k as f64);
                let y = 1.0 / (1.0 / (2.7 * x) + 1.0 / (1.7 * x.sqrt()));
                (x, y * (1.0 + 0.02 * normal(&mut r)))
            })
            .collect();
        let lo = fit_range_variation(&pts, (0.0, 1e-2), 200, 1).unwrap();
        let hi = fit_range_variation(&pts, (1e2, f64::INFINITY), 200, 1).unwrap();
        assert!((lo.fit.exponent - 1.0).abs() < 0.03, "{:?}", lo);
        assert!((hi.fit.exponent - 0.5).abs() < 0.03, "{:?}", hi);
        // widening the window into the crossover changes the exponent: a non-zero spread
        assert!(lo.exponent_spread > 0.0 && hi.exponent_spread > 0.0);
        assert!(lo.exponent_bootstrap_se > 0.0 && lo.exponent_bootstrap_se < 0.05);
    }

    #[test]
    fn bootstrap_is_seeded_and_estimates_the_standard_error() {
        let mut r = rng(3);
        let x: Vec<f64> = (0..400).map(|_| normal(&mut r)).collect();
        let a = bootstrap(&x, 500, 42, mean);
        let b = bootstrap(&x, 500, 42, mean);
        let c = bootstrap(&x, 500, 43, mean);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let se = std_dev(&a);
        let expect = std_dev(&x) / 20.0;
        assert!((se / expect - 1.0).abs() < 0.15, "{se} vs {expect}");
    }

    #[test]
    fn aleph_is_zero_for_a_perfect_collapse_and_grows_with_noise() {
        let f = |x: f64| 1.0 / (1.0 / (2.7 * x) + 1.0 / (1.7 * x.sqrt()));
        let ns: [f64; 7] = [16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0];
        let ps: Vec<f64> = (0..31).map(|k| 10f64.powf(-7.0 + k as f64 / 6.0)).collect();
        let make = |noise: f64, seed: u64| -> Vec<CollapsePoint> {
            let mut r = rng(seed);
            let mut v = Vec::new();
            for &n in &ns {
                for &p in &ps {
                    let y = f(n.powf(1.8) * p) / (n * n);
                    v.push(CollapsePoint {
                        n,
                        p,
                        y: y * 10f64.powf(noise * normal(&mut r)),
                    });
                }
            }
            v
        };
        let perfect = make(0.0, 1);
        let pts = |c: &[CollapsePoint], q: f64, rr: f64| -> Vec<(f64, f64)> {
            c.iter()
                .map(|c| (c.n.powf(rr) * c.p, c.n.powf(q) * c.y))
                .collect()
        };
        assert_eq!(collapse_aleph(&pts(&perfect, 2.0, 1.8)), 0.0);
        let a1 = collapse_aleph(&pts(&make(0.02, 2), 2.0, 1.8));
        let a2 = collapse_aleph(&pts(&make(0.1, 2), 2.0, 1.8));
        assert!(a1 > 0.0 && a2 > 2.0 * a1, "{a1} {a2}");
        // the wrong exponents collapse worse than the right ones
        let wrong = collapse_aleph(&pts(&perfect, 2.0, 2.0));
        assert!(wrong > 0.1, "{wrong}");
        let qs = [1.8, 1.9, 2.0, 2.1, 2.2];
        let rs = [1.6, 1.7, 1.8, 1.9, 2.0];
        let grid = collapse_grid(&make(0.01, 3), &qs, &rs);
        assert_eq!(grid.len(), 25);
        let best = best_collapse(&grid).unwrap();
        assert!(
            (best.0 - 2.0).abs() < 1e-9 && (best.1 - 1.8).abs() < 1e-9,
            "{best:?}"
        );
        // hand case: two points out of order overlap over the whole x-range
        let hand = collapse_aleph(&[(1.0, 10.0), (10.0, 1.0)]);
        assert!((hand - 1.0).abs() < 1e-12);
        assert_eq!(collapse_aleph(&[(1.0, 1.0)]), 0.0);
    }

    #[test]
    fn synthetic_extremal_ensembles_behave_as_the_paper_says() {
        let mut r = rng(9);
        // a pool of breaking strains (log-normal-ish)
        let pool: Vec<f64> = (0..50_000)
            .map(|_| 1e-3 * 10f64.powf(0.5 * normal(&mut r)))
            .collect();
        let nbk = 500;
        let uncorr = synthetic_extremal(&pool, nbk, 1000, SyntheticKind::Uncorrelated, 1);
        assert_eq!(
            uncorr,
            synthetic_extremal(&pool, nbk, 1000, SyntheticKind::Uncorrelated, 1)
        );
        let curve = minima_vs_pooled(&uncorr);
        // follows exp(−x) for uncorrelated systems
        for &(x, p) in curve.iter().step_by(50) {
            if x < 3.0 {
                assert!(
                    (p - (-x).exp()).abs() < 0.06,
                    "x {x}: {p} vs {}",
                    (-x).exp()
                );
            }
        }
        // γ_dist against the mean minimum: about 1 (the paper: 1.05 ± 0.04)
        let all: Vec<f64> = uncorr.iter().flatten().copied().collect();
        let gd = gamma_dist(&all, nbk as f64);
        let minima: Vec<f64> = uncorr
            .iter()
            .map(|s| s.iter().copied().fold(f64::INFINITY, f64::min))
            .collect();
        let ratio = gd / mean(&minima);
        assert!((0.9..1.2).contains(&ratio), "γ_dist/γbk = {ratio}");
        // value at x (interpolated on the curve)
        let at = |c: &[(f64, f64)], x0: f64| -> f64 {
            c.iter().find(|(x, _)| *x >= x0).map(|p| p.1).unwrap_or(0.0)
        };
        let scaled = minima_vs_pooled(&synthetic_extremal(
            &pool,
            nbk,
            1000,
            SyntheticKind::PerSystemScale,
            2,
        ));
        assert!(
            at(&scaled, 2.0) > 2.0 * (-2.0f64).exp(),
            "per-system scale decays slower"
        );
        let weak = minima_vs_pooled(&synthetic_extremal(
            &pool,
            nbk,
            1000,
            SyntheticKind::OneWeakContact { factor: 1e3 },
            3,
        ));
        assert!(
            at(&weak, 1.5) < 0.3 * (-1.5f64).exp(),
            "one weak contact decays faster"
        );
        // rescaling per system removes most of the per-system scale
        let resc = minima_vs_pooled(&rescale_per_system(&synthetic_extremal(
            &pool,
            nbk,
            1000,
            SyntheticKind::PerSystemScale,
            2,
        )));
        assert!(
            (at(&resc, 2.0) - (-2.0f64).exp()).abs() < (at(&scaled, 2.0) - (-2.0f64).exp()).abs()
        );
        assert!(gamma_dist(&pool, 0.5).is_nan());
    }

    #[test]
    fn chi2_survival_and_gamma_match_known_values() {
        // χ² critical values: df 1 at 5 %, df 2 at 1 %, df 5 at 1 % (tables)
        assert!((gamma_q(0.5, 3.841_458_820_694_124 / 2.0) - 0.05).abs() < 1e-10);
        assert!((gamma_q(1.0, 9.210_340_371_976_182 / 2.0) - 0.01).abs() < 1e-10);
        assert!((gamma_q(2.5, 15.086_272_469_388_99 / 2.0) - 0.01).abs() < 1e-10);
        assert_eq!(gamma_q(3.0, 0.0), 1.0);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn chi2_two_sample_sees_a_difference_and_not_a_relabelling() {
        let (c, df, p) = chi2_two_sample(&[50, 50], &[50, 50]);
        assert_eq!((c, df, p), (0.0, 1, 1.0));
        // 80/20 against 50/50 of 100 each: χ² = 19.78, df 1, p ≈ 8.7e-6
        let (c, df, p) = chi2_two_sample(&[80, 20], &[50, 50]);
        assert!(
            (c - 19.780_219_780_219_78).abs() < 1e-9 && df == 1,
            "{c} {df}"
        );
        assert!(p < 1e-4 && p > 1e-6, "{p}");
        // a category too small to test is merged away: nothing left to compare
        assert_eq!(chi2_two_sample(&[199, 1], &[198, 2]), (0.0, 0, 1.0));
    }
}
