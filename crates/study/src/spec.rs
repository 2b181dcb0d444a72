//! The study definition: a TOML file (or the built-in default), its validation and its fixed
//! member order.
//!
//! ```toml
//! name = "first contact changes"
//! seed = 1                 # master seed; member k of (N, P0) uses a seed derived from it
//! n = [16, 32, 64]         # system sizes (even, 10 ≤ N ≤ 65536, each listed once)
//! pressure = [1e-2, 1e-4]  # target pressures P0 (k; positive, each listed once)
//! count = 8                # packings per (N, P0), at most 1,000,000
//! changes = 3              # contact changes to find per packing (0: no shear search)
//! response = true          # linear response of each packing and of each post-change state
//! search = "step"          # shear search: "step" (the reference code's schedule) or "event" (linear-response jumps, far fewer relaxations)
//! protocol = "direct"      # creation: "direct" (the paper's), "newton" (same minima, Newton tail), "fast" (experimental, issue 18) or "ladder" (faster at low P, denser)
//! ladder_start = 1e-4      # first pressure of the ladder (k)
//! potential = "harmonic"   # pair potential: "harmonic" (the paper's) or "hertzian"
//! to_strain = 0.0          # fixed-strain stepping to this γ (0: none) ...
//! steps = 0                # ... in this many steps
//! boundary = "fixed-area"  # shear boundary condition, or a list: every member's packing is
//!                          # sheared under each ("fixed-area", "fixed-pressure",
//!                          # "fixed-shear-stress", "fixed-pressure-and-shear-stress")
//! ```
//!
//! Instead of the grid `n` × `pressure`, a study may list its ensembles:
//! `ensembles = [[16, 1e-6], [1024, 1e-6], [1024, 1e-2]]` (N, P0 pairs).
//!
//! Unknown keys, wrong types, empty or duplicated grids and absurd sizes are refused with an
//! error naming the key and value. Members are ordered by N, then P0 (both as listed; or by
//! ensemble as listed), then index; array task I of C runs members I, I + C, I + 2C, … of that
//! order.

use crate::StudyError;
use jamkit_core::Potential;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Largest N a study accepts (memory of one member is a few kB per disk; the paper's largest
/// is 1024).
pub const MAX_N: usize = 65_536;
/// Largest `count` a study accepts.
pub const MAX_COUNT: u64 = 1_000_000;
/// Largest number of members of one study.
pub const MAX_MEMBERS: u64 = 10_000_000;
/// Largest `changes` a study accepts.
pub const MAX_CHANGES: usize = 10_000;
/// Largest `steps` a study accepts.
pub const MAX_STEPS: usize = 1_000_000;

/// How packings are created (see `jamkit_sim::create::Protocol`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProtocolName {
    /// The paper's protocol: minimise H = U + P0·A directly.
    Direct,
    /// First at `ladder_start`, then a decade at a time down to P0.
    Ladder,
    /// The paper's protocol with a Newton tail on the enthalpy (the same minima).
    Newton,
    /// Experimental: Newton through contact changes from within FIRE's creep (issue 18; not
    /// faster than `direct` yet, and denser at N = 256, P0 = 1e-7).
    Fast,
}

/// A study definition (see the module docs for the file format).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Title of the report.
    pub name: String,
    /// Master seed.
    #[serde(default = "one")]
    pub seed: u64,
    /// System sizes N of the grid.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub n: Vec<usize>,
    /// Target pressures P0 of the grid (k).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pressure: Vec<f64>,
    /// Explicit (N, P0) ensembles instead of the grid `n` × `pressure` (each entry exactly
    /// two values).
    #[serde(
        default,
        deserialize_with = "ensemble_pairs",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub ensembles: Vec<(usize, f64)>,
    /// Packings per (N, P0).
    pub count: u64,
    /// Contact changes per packing (0: no shear search).
    #[serde(default)]
    pub changes: usize,
    /// Linear response per packing and per post-change state.
    #[serde(default)]
    pub response: bool,
    /// Shear search mode.
    #[serde(default)]
    pub search: jamkit_sim::shear::SearchMode,
    /// Creation protocol.
    #[serde(default = "direct")]
    pub protocol: ProtocolName,
    /// First pressure of the ladder protocol (k).
    #[serde(default = "ladder_start")]
    pub ladder_start: f64,
    /// Pair potential of creation, shear and response (absent: harmonic, and not written, so
    /// harmonic studies' files stay as before the key).
    #[serde(default, skip_serializing_if = "is_harmonic")]
    pub potential: Potential,
    /// Fixed-strain stepping up to this geometric strain γ (0: none).
    #[serde(default)]
    pub to_strain: f64,
    /// Number of fixed strain steps (with `to_strain`).
    #[serde(default)]
    pub steps: usize,
    /// Shear boundary conditions (a name or a list in the file): the contact-change search of
    /// every member runs under each, in this order; the first is the member's primary one
    /// (its `packings` summary, the post-change linear response and the report's figures).
    #[serde(
        default = "fixed_area",
        deserialize_with = "one_or_many",
        skip_serializing_if = "is_fixed_area"
    )]
    pub boundary: Vec<jamkit_sim::Boundary>,
}

fn fixed_area() -> Vec<jamkit_sim::Boundary> {
    vec![jamkit_sim::Boundary::FixedArea]
}

fn is_fixed_area(b: &[jamkit_sim::Boundary]) -> bool {
    b == [jamkit_sim::Boundary::FixedArea]
}

/// `boundary = "fixed-area"` or `boundary = ["fixed-area", "fixed-pressure"]`; anything else
/// is refused saying what is expected (the valid names).
fn one_or_many<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Vec<jamkit_sim::Boundary>, D::Error> {
    use serde::de::{Error, SeqAccess, Visitor};
    struct Names;
    impl<'de> Visitor<'de> for Names {
        type Value = Vec<String>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a boundary condition name or a list of names (\"fixed-area\", \"fixed-pressure\", \"fixed-shear-stress\", \"fixed-pressure-and-shear-stress\")")
        }
        fn visit_str<E: Error>(self, v: &str) -> Result<Self::Value, E> {
            Ok(vec![v.to_owned()])
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut names = Vec::new();
            while let Some(n) = seq.next_element::<String>()? {
                names.push(n);
            }
            Ok(names)
        }
    }
    d.deserialize_any(Names)?
        .iter()
        .map(|n| n.parse().map_err(D::Error::custom))
        .collect()
}

fn is_harmonic(p: &Potential) -> bool {
    *p == Potential::Harmonic
}

/// `ensembles = [[16, 1e-6], [1024, 1e-2]]`: every entry is exactly [N, P0]; a third value
/// (say a count, which is the study's `count`) is refused, not ignored.
fn ensemble_pairs<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<(usize, f64)>, D::Error> {
    use serde::de::{Error, IgnoredAny, SeqAccess, Visitor};
    struct Pair(usize, f64);
    struct PairVisitor;
    impl<'de> Visitor<'de> for PairVisitor {
        type Value = Pair;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an ensemble [N, P0] (two values)")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Pair, A::Error> {
            let n: usize = seq
                .next_element()?
                .ok_or_else(|| A::Error::invalid_length(0, &self))?;
            let p: f64 = seq
                .next_element()?
                .ok_or_else(|| A::Error::invalid_length(1, &self))?;
            let mut len = 2;
            while seq.next_element::<IgnoredAny>()?.is_some() {
                len += 1;
            }
            if len > 2 {
                return Err(A::Error::custom(format!(
                    "an ensemble is [N, P0], two values; [{n}, {p}, …] has {len} (the number of packings per ensemble is the study's `count`)"
                )));
            }
            Ok(Pair(n, p))
        }
    }
    impl<'de> Deserialize<'de> for Pair {
        fn deserialize<D2: serde::Deserializer<'de>>(d: D2) -> Result<Self, D2::Error> {
            d.deserialize_seq(PairVisitor)
        }
    }
    Ok(Vec::<Pair>::deserialize(d)?
        .into_iter()
        .map(|p| (p.0, p.1))
        .collect())
}

fn direct() -> ProtocolName {
    ProtocolName::Direct
}

fn ladder_start() -> f64 {
    1e-4
}

fn one() -> u64 {
    1
}

/// The keys of one member: N, P0 and the member index (the seed is the study's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemberKey {
    /// Number of disks.
    pub n: usize,
    /// Target pressure (k).
    pub p0: f64,
    /// Index within the ensemble.
    pub index: u64,
}

impl Study {
    /// The built-in default study: both regimes N²P0 ≪ 1 and ≫ 1 (N = 16 … 256,
    /// P0 = 1e-6 … 1e-2), first changes with linear response, about four minutes on two cores (3 min 38 s measured).
    pub fn default_study() -> Self {
        Self {
            name: "jamkit default study".into(),
            seed: 1,
            n: vec![16, 32, 64, 128, 256],
            pressure: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6],
            ensembles: Vec::new(),
            count: 20,
            changes: 3,
            response: true,
            search: jamkit_sim::shear::SearchMode::Step,
            protocol: ProtocolName::Direct,
            ladder_start: ladder_start(),
            potential: Potential::Harmonic,
            to_strain: 0.0,
            steps: 0,
            boundary: fixed_area(),
        }
    }

    /// Check every field; errors name the key and the offending value.
    pub fn validate(&self) -> Result<(), StudyError> {
        let bad = |key: &str, message: String| StudyError::Invalid {
            key: key.to_owned(),
            message,
        };
        if !self.ensembles.is_empty() {
            if !self.n.is_empty() || !self.pressure.is_empty() {
                return Err(bad(
                    "ensembles",
                    "give either `ensembles` or the grid `n` × `pressure`, not both".into(),
                ));
            }
            for (k, &(n, p)) in self.ensembles.iter().enumerate() {
                check_n(n).map_err(|m| bad("ensembles", m))?;
                check_p(p).map_err(|m| bad("ensembles", m))?;
                if self.ensembles[..k].contains(&(n, p)) {
                    return Err(bad("ensembles", format!("lists [{n}, {p}] twice")));
                }
            }
        } else {
            if self.n.is_empty() {
                return Err(bad("n", "must list at least one system size".into()));
            }
            if self.pressure.is_empty() {
                return Err(bad("pressure", "must list at least one pressure".into()));
            }
            for (k, &n) in self.n.iter().enumerate() {
                check_n(n).map_err(|m| bad("n", m))?;
                if self.n[..k].contains(&n) {
                    return Err(bad("n", format!("lists {n} twice")));
                }
            }
            for (k, &p) in self.pressure.iter().enumerate() {
                check_p(p).map_err(|m| bad("pressure", m))?;
                if self.pressure[..k].contains(&p) {
                    return Err(bad("pressure", format!("lists {p} twice")));
                }
            }
        }
        if self.count == 0 {
            return Err(bad("count", "must be at least 1".into()));
        }
        if self.count > MAX_COUNT {
            return Err(bad("count", format!("{} exceeds {MAX_COUNT}", self.count)));
        }
        let members = (self.ensemble_list().len() as u64).saturating_mul(self.count);
        if members > MAX_MEMBERS {
            return Err(bad(
                "count",
                format!("the study would have {members} members, more than {MAX_MEMBERS}"),
            ));
        }
        if self.changes > MAX_CHANGES {
            return Err(bad(
                "changes",
                format!("{} exceeds {MAX_CHANGES}", self.changes),
            ));
        }
        {
            use jamkit_sim::create::{P0_MAX, P0_MIN};
            if !(P0_MIN..=P0_MAX).contains(&self.ladder_start) {
                return Err(bad(
                    "ladder_start",
                    format!(
                        "{} must lie in the model's pressure range [{P0_MIN:e}, {P0_MAX}] k, like every P0",
                        self.ladder_start
                    ),
                ));
            }
        }
        if !(self.to_strain.is_finite() && self.to_strain >= 0.0 && self.to_strain <= 1.0) {
            return Err(bad(
                "to_strain",
                format!("{} must lie in [0, 1]", self.to_strain),
            ));
        }
        if self.boundary.is_empty() {
            return Err(bad(
                "boundary",
                "the list is empty (give at least one boundary condition)".into(),
            ));
        }
        for (k, b) in self.boundary.iter().enumerate() {
            if self.boundary[..k].contains(b) {
                return Err(bad("boundary", format!("{b} is listed twice")));
            }
        }
        if self.steps > MAX_STEPS {
            return Err(bad("steps", format!("{} exceeds {MAX_STEPS}", self.steps)));
        }
        if (self.steps > 0) != (self.to_strain > 0.0) {
            return Err(bad(
                "steps",
                format!(
                    "fixed-strain stepping needs both `to_strain` > 0 and `steps` > 0 (got to_strain = {}, steps = {})",
                    self.to_strain, self.steps
                ),
            ));
        }
        Ok(())
    }

    /// Parse and validate a study from TOML text; errors name `file`.
    pub fn parse(text: &str, file: &str) -> Result<Self, StudyError> {
        let s: Study = toml::from_str(text).map_err(|e| StudyError::File {
            file: file.to_owned(),
            message: e.to_string(),
        })?;
        s.validate().map_err(|e| StudyError::File {
            file: file.to_owned(),
            message: e.to_string(),
        })?;
        Ok(s)
    }

    /// Read and validate a study file.
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::File {
            file: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The study as TOML (what `study.toml` of a study directory holds).
    pub fn to_toml(&self) -> String {
        // a struct of plain fields always serialises
        toml::to_string(self).unwrap_or_default()
    }

    /// Number of members.
    pub fn member_count(&self) -> u64 {
        self.ensemble_list().len() as u64 * self.count
    }

    /// The (N, P0) ensembles in study order: the grid by N then P0, or `ensembles` as listed.
    pub fn ensemble_list(&self) -> Vec<(usize, f64)> {
        if !self.ensembles.is_empty() {
            return self.ensembles.clone();
        }
        self.n
            .iter()
            .flat_map(|&n| self.pressure.iter().map(move |&p| (n, p)))
            .collect()
    }

    /// Every member, in the fixed order that array tasks split.
    pub fn members(&self) -> Vec<MemberKey> {
        let mut out = Vec::new();
        for (n, p0) in self.ensemble_list() {
            for index in 0..self.count {
                out.push(MemberKey { n, p0, index });
            }
        }
        out
    }

    /// The shear search mode.
    pub fn search_mode(&self) -> jamkit_sim::shear::SearchMode {
        self.search
    }

    /// The creation protocol.
    pub fn protocol(&self) -> jamkit_sim::create::Protocol {
        match self.protocol {
            ProtocolName::Direct => jamkit_sim::create::Protocol::Direct,
            ProtocolName::Newton => jamkit_sim::create::Protocol::Newton,
            ProtocolName::Fast => jamkit_sim::create::Protocol::Fast,
            ProtocolName::Ladder => jamkit_sim::create::Protocol::Ladder {
                start: self.ladder_start,
            },
        }
    }

    /// The file stem of a member: `N{n}-P{p0}-s{seed}-{index:05}`.
    pub fn member_name(&self, m: &MemberKey) -> String {
        format!("N{}-P{:e}-s{}-{:05}", m.n, m.p0, self.seed, m.index)
    }
}

/// Check one system size.
fn check_n(n: usize) -> Result<(), String> {
    if n > MAX_N {
        return Err(format!("{n} exceeds the largest N a study runs, {MAX_N}"));
    }
    jamkit_sim::create::CreateParams::new(n, 1e-3, 0, 0)
        .validate()
        .map_err(|e| format!("{n}: {e}"))
}

/// Check one pressure.
fn check_p(p: f64) -> Result<(), String> {
    jamkit_sim::create::CreateParams::new(16, p, 0, 0)
        .validate()
        .map_err(|e| format!("{p}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Study, StudyError> {
        Study::parse(text, "s.toml")
    }

    #[test]
    fn default_validates_and_round_trips() {
        let s = Study::default_study();
        s.validate().unwrap();
        assert_eq!(parse(&s.to_toml()).unwrap(), s);
        assert_eq!(s.members().len() as u64, s.member_count());
        let e = parse("name = \"x\"\nensembles = [[16, 1e-6], [1024, 1e-2]]\ncount = 2\n").unwrap();
        assert_eq!(e.member_count(), 4);
        assert_eq!(e.members()[2].n, 1024);
        assert_eq!(parse(&e.to_toml()).unwrap(), e);
    }

    #[test]
    fn boundary_is_one_name_or_a_list_and_round_trips() {
        let one = parse(
            "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = \"fixed-pressure\"\n",
        )
        .unwrap();
        assert_eq!(one.boundary, vec![jamkit_sim::Boundary::FixedPressure]);
        let many = parse("name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = [\"fixed-area\", \"fixed-shear-stress\"]\n").unwrap();
        assert_eq!(
            many.boundary,
            vec![
                jamkit_sim::Boundary::FixedArea,
                jamkit_sim::Boundary::FixedShearStress
            ]
        );
        assert_eq!(parse(&many.to_toml()).unwrap(), many);
        let default = parse("name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\n").unwrap();
        assert_eq!(default.boundary, vec![jamkit_sim::Boundary::FixedArea]);
        assert!(!default.to_toml().contains("boundary"));
    }

    #[test]
    fn bad_studies_name_the_key() {
        for (text, needle) in [
            (
                "name = \"x\"\nn = [16, 16]\npressure = [1e-3]\ncount = 1\n",
                "lists 16 twice",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3, 1e-3]\ncount = 1\n",
                "lists 0.001 twice",
            ),
            (
                "name = \"x\"\nn = [1000000000]\npressure = [1e-3]\ncount = 1\n",
                "exceeds the largest N",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1000000000000\n",
                "`count`",
            ),
            (
                "name = \"x\"\nn = []\npressure = [1e-3]\ncount = 1\n",
                "`n`",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = []\ncount = 1\n",
                "`pressure`",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nprotocol = \"slow\"\n",
                "unknown variant",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = \"fixed-volume\"\n",
                "unknown boundary condition 'fixed-volume'",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = [\"fixed-area\", \"fixed-area\"]\n",
                "fixed-area is listed twice",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = []\n",
                "`boundary`",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nsteps = 5\n",
                "`steps`",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nchanges = -1\n",
                "changes",
            ),
            (
                "name = \"x\"\nensembles = [[16, 1e-3], [16, 1e-3]]\ncount = 1\n",
                "twice",
            ),
            (
                "name = \"x\"\nn = [16]\nensembles = [[16, 1e-3]]\ncount = 1\n",
                "not both",
            ),
            (
                "name = \"x\"\nensembles = [[15, 1e-3]]\ncount = 1\n",
                "`ensembles`: 15",
            ),
            (
                "name = \"x\"\nensembles = [[16, 1e-2, 5]]\ncount = 1\n",
                "an ensemble is [N, P0], two values; [16, 0.01, …] has 3",
            ),
            (
                "name = \"x\"\nensembles = [[16]]\ncount = 1\n",
                "invalid length 1",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = 5\n",
                "expected a boundary condition name or a list of names",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nboundary = [5]\n",
                "invalid type: integer `5`",
            ),
            (
                "name = \"x\"\nn = [16]\npressure = [1e-3]\ncount = 1\nladder_start = 10.0\n",
                "model's pressure range",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("s.toml"), "{text}: {e}");
        }
    }
}
