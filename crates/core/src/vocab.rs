//! The vocabulary every crate shares: the names of protocols, boundaries, searches, phases,
//! contact-change classes and stop reasons, defined once.
//!
//! Each word is a fieldless enum with one spelling, used on the command line, in study files,
//! in packing headers, in JSON and in every table; a string appears only at a file's boundary,
//! where [`std::str::FromStr`] (or serde) turns it back into the same type and refuses any
//! other spelling with an [`UnknownName`] that lists the accepted ones.
//!
//! ```
//! use jamkit_core::vocab::{Boundary, ChangeKind};
//! let b: Boundary = "fixed-pressure".parse().unwrap();
//! assert!(b.free_area() && !b.free_aspect());
//! assert_eq!(ChangeKind::MakeRattler.as_str(), "make_rattler");
//! assert!("sideways".parse::<Boundary>().unwrap_err().to_string().contains("fixed-area"));
//! ```

use std::fmt;

/// A name that is not in a vocabulary's list.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownName {
    /// What the name should have named (e.g. "boundary condition").
    pub what: &'static str,
    /// The name given.
    pub value: String,
    /// The accepted names.
    pub expected: &'static [&'static str],
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown {} '{}' (expected one of: {})",
            self.what,
            self.value,
            self.expected.join(", ")
        )
    }
}

impl std::error::Error for UnknownName {}

/// The name impls of a fieldless enum whose `as_str` is given by the `$s` names: `NAMES`,
/// `Display`, `FromStr`, serde by name and (feature `clap`) `clap::ValueEnum`.
macro_rules! named {
    ($name:ident ($what:literal) { $( $v:ident = $s:literal ),+ $(,)? }) => {
        impl $name {
            /// Every value, in a fixed order.
            pub const ALL: &'static [$name] = &[$($name::$v),+];
            /// The names of [`Self::ALL`], in the same order.
            pub const NAMES: &'static [&'static str] = &[$($s),+];

            /// The one spelling of this value: command line, files, JSON and tables.
            pub fn as_str(&self) -> &'static str {
                match self {
                    $($name::$v => $s,)+
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = $crate::vocab::UnknownName;
            fn from_str(s: &str) -> Result<Self, $crate::vocab::UnknownName> {
                match s {
                    $($s => Ok($name::$v),)+
                    _ => Err($crate::vocab::UnknownName {
                        what: $what,
                        value: s.to_owned(),
                        expected: Self::NAMES,
                    }),
                }
            }
        }

        impl ::serde::Serialize for $name {
            fn serialize<S: ::serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $name {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct Visit;
                impl ::serde::de::Visitor<'_> for Visit {
                    type Value = $name;
                    fn expecting(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                        write!(f, "a {} name (one of: {})", $what, $name::NAMES.join(", "))
                    }
                    fn visit_str<E: ::serde::de::Error>(self, v: &str) -> Result<$name, E> {
                        v.parse().map_err(E::custom)
                    }
                }
                d.deserialize_str(Visit)
            }
        }

        #[cfg(feature = "clap")]
        impl ::clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }
            fn to_possible_value(&self) -> Option<::clap::builder::PossibleValue> {
                Some(::clap::builder::PossibleValue::new(self.as_str()))
            }
        }
    };
}
pub(crate) use named;

/// A fieldless enum of the vocabulary with its [`named!`] impls.
macro_rules! vocabulary {
    (
        $(#[$m:meta])*
        $name:ident ($what:literal) {
            $( $(#[$vm:meta])* $v:ident = $s:literal ),+ $(,)?
        }
    ) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $( $(#[$vm])* $v, )+
        }
        named!($name ($what) { $( $v = $s ),+ });
    };
}

vocabulary! {
    /// What the box does while the packing is sheared (the physics is in
    /// `jamkit_sim::boundary`).
    #[derive(Default)]
    Boundary ("boundary condition") {
        /// Area and aspect fixed (the paper's protocol, the default).
        #[default]
        FixedArea = "fixed-area",
        /// The area relaxes so that P = P₀; aspect fixed.
        FixedPressure = "fixed-pressure",
        /// The aspect relaxes so that τ stays at its initial value; area fixed.
        FixedShearStress = "fixed-shear-stress",
        /// Both area and aspect relax: P = P₀ and τ = τ₀.
        FixedPressureAndShearStress = "fixed-pressure-and-shear-stress",
    }
}

impl Boundary {
    /// Whether the area relaxes (at P₀).
    pub fn free_area(&self) -> bool {
        matches!(
            self,
            Boundary::FixedPressure | Boundary::FixedPressureAndShearStress
        )
    }

    /// Whether the aspect relaxes (at τ₀).
    pub fn free_aspect(&self) -> bool {
        matches!(
            self,
            Boundary::FixedShearStress | Boundary::FixedPressureAndShearStress
        )
    }

    /// Number of free box degrees of freedom (0, 1 or 2).
    pub fn free_dofs(&self) -> usize {
        self.free_area() as usize + self.free_aspect() as usize
    }

    /// The minimal contact number of a rigid network of `n_nonrattlers` particles: 2N' − 1
    /// (the box's shear adds one constraint), or 2N' when the aspect is free too. 0 for an
    /// empty network.
    pub fn min_rigid_contacts(&self, n_nonrattlers: usize) -> usize {
        if n_nonrattlers == 0 {
            return 0;
        }
        2 * n_nonrattlers - 1 + self.free_aspect() as usize
    }
}

vocabulary! {
    /// The strain variable of a shear schedule (`--units`).
    StrainUnits ("strain unit") {
        /// The reference code's Δα = (1 + δ)·γ.
        DAlpha = "dalpha",
        /// Geometric strain γ = ΔLyx/Lyy.
        Gamma = "gamma",
    }
}

vocabulary! {
    /// How a search moves through strain towards the next contact change (`--search`, the
    /// study key `search`).
    #[derive(Default)]
    SearchMode ("search") {
        /// Step through the schedule (×first factor, then ×later factor) and bisect: the
        /// reference code's search.
        #[default]
        Step = "step",
        /// Jump from change to change on the linear-response prediction of the next one, with
        /// bisection as the fallback (`jamkit_sim::shear::event`).
        Event = "event",
    }
}

vocabulary! {
    /// What a relaxed strain step was for.
    ///
    /// Default (a row not yet filled in): `start`.
    #[derive(Default)]
    Phase ("phase") {
        /// The starting packing relaxed at γ = 0.
        #[default]
        Start = "start",
        /// The G0 probe.
        G0 = "g0",
        /// A step of the search schedule.
        Step = "step",
        /// A bisection probe.
        Bisect = "bisect",
        /// A probe placed by the linear-response prediction of the next change (event search).
        Predict = "predict",
        /// The modulus probe after a change.
        Modulus = "modulus",
        /// A step of fixed-strain stepping.
        Fixed = "fixed",
    }
}

vocabulary! {
    /// Class of a contact change.
    ///
    /// Default (a row not yet filled in): `break`.
    #[derive(Default)]
    ChangeKind ("contact-change class") {
        /// Contacts lost only (including a particle turning rattler).
        #[default]
        Break = "break",
        /// Contacts gained only, between particles that were already in the network.
        Make = "make",
        /// Contacts gained only, and a former rattler joins the network.
        MakeRattler = "make_rattler",
        /// Contacts both gained and lost.
        Mixed = "mixed",
    }
}

vocabulary! {
    /// Why a minimisation stopped.
    ///
    /// Default (a row not yet filled in): `max_iterations`, so that nothing unset claims
    /// convergence.
    #[derive(Default)]
    Termination ("termination") {
        /// Force (and stress) criteria met.
        Converged = "converged",
        /// Iteration budget used up before convergence.
        #[default]
        MaxIterations = "max_iterations",
        /// No overlapping pairs at fixed box, or only pairs whose overlap rounds to zero (no
        /// force): the packing is unjammed (U = 0 is an exact, trivial minimum). A free box
        /// never stops for this: P0 > 0 compresses it.
        NoContacts = "no_contacts",
        /// A non-finite number appeared in positions, forces or the box.
        NonFinite = "non_finite",
        /// The caller's stop condition returned true.
        Stopped = "stopped",
        /// A free box coordinate moved beyond its allowed excursion: no state holding the
        /// imposed stresses was found near the start.
        Unbounded = "unbounded",
    }
}

vocabulary! {
    /// Why a shear run ended. The termination of a relaxation that did not converge is kept
    /// beside it (`jamkit_sim::shear::ChangeRun::failed`).
    ///
    /// Default (a row not yet filled in): `not_converged`, so that nothing unset claims a
    /// completed run.
    #[derive(Default)]
    StopReason ("stop reason") {
        /// All requested changes found (or all fixed steps done).
        Completed = "completed",
        /// The schedule reached its maximum strain.
        MaxStrain = "max_strain",
        /// A change left a network that is no longer rigid.
        LostRigidity = "lost_rigidity",
        /// A relaxation did not converge; its state is not used.
        #[default]
        NotConverged = "not_converged",
        /// Under a free box the robust relaxation found no state holding the imposed stresses
        /// near the start (its box coordinates ran away): the stress-controlled packing flows.
        NoNearbyMinimum = "no_nearby_minimum",
    }
}

vocabulary! {
    /// A series of the stress table.
    ///
    /// Default (a row not yet filled in): `fit`.
    #[derive(Default)]
    Series ("stress series") {
        /// The relaxed states before the first change that the fit of G2, λ and Q uses.
        #[default]
        Fit = "fit",
        /// Fixed-strain steps.
        Steps = "steps",
    }
}

/// How the free-box stage reaches the target pressure P0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Protocol {
    /// The paper's protocol: minimise H = U + P0·A from the resolved random state.
    Direct,
    /// Minimise at `start` first (when it exceeds P0), then at pressures a decade apart down
    /// to P0, each from the previous packing. Much faster at low pressure (about 25× at
    /// N = 256, P0 = 1e-7 from 1e-4), but a different protocol: the decompressed packings are
    /// denser (φ about 0.006 higher at N = 256, P0 = 1e-7), so ensembles meant to compare with
    /// the paper use [`Protocol::Direct`].
    Ladder {
        /// The first pressure (k).
        start: crate::Real,
    },
    /// The paper's protocol with a second-order tail: FIRE from the resolved random state
    /// until the residuals fall below 1e-3, then Newton steps on H over particles and box
    /// (`jamkit_sim::enthalpy_newton::relax_hybrid`), returning to FIRE when the contact network
    /// changes. Ends in the same minimum as [`Protocol::Direct`] for almost every member (see
    /// the ignored test `hybrid_same_minimum` in `crates/sim/tests/create.rs`).
    Newton,
    /// Experimental (issue 18), not faster yet: the paper's protocol with the second-order
    /// method started inside FIRE's creep (`jamkit_sim::create::FAST_CREEP_START`) and going on
    /// through contact changes; if that phase fails, FIRE goes on and the rounds of
    /// [`Protocol::Newton`] follow. The same criteria and round-off floor, checked by FIRE on
    /// the final state. Whether it samples the direct protocol's ensemble is what
    /// `crates/sim/examples/ensemble_compare.rs` tests (measured in `ensemble_compare.md`).
    Fast,
}

impl Protocol {
    /// A short name for records: `direct`, `newton`, `fast` or `ladder(START)`.
    pub fn name(&self) -> String {
        match self {
            Protocol::Direct => "direct".into(),
            Protocol::Newton => "newton".into(),
            Protocol::Fast => "fast".into(),
            Protocol::Ladder { start } => format!("ladder({start:e})"),
        }
    }

    /// The protocol a [`Protocol::name`] names (`None` for anything else, or a ladder whose
    /// start is not a positive number).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "direct" => Some(Protocol::Direct),
            "newton" => Some(Protocol::Newton),
            "fast" => Some(Protocol::Fast),
            _ => {
                let start: crate::Real = name
                    .strip_prefix("ladder(")?
                    .strip_suffix(')')?
                    .parse()
                    .ok()?;
                (start.is_finite() && start > 0.0).then_some(Protocol::Ladder { start })
            }
        }
    }
}

/// The paper's protocol.
impl Default for Protocol {
    fn default() -> Self {
        Protocol::Direct
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl std::str::FromStr for Protocol {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, UnknownName> {
        Protocol::from_name(s).ok_or_else(|| UnknownName {
            what: "creation protocol",
            value: s.to_owned(),
            expected: &["direct", "newton", "fast", "ladder(START)"],
        })
    }
}

impl serde::Serialize for Protocol {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Protocol {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T>(all: &[T])
    where
        T: Copy + PartialEq + fmt::Debug + fmt::Display + std::str::FromStr<Err = UnknownName>,
        T: serde::Serialize + for<'de> serde::Deserialize<'de>,
    {
        for &v in all {
            let name = v.to_string();
            assert_eq!(name.parse::<T>().unwrap(), v);
            let json = serde_json::to_string(&v).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            assert_eq!(serde_json::from_str::<T>(&json).unwrap(), v);
        }
    }

    #[test]
    fn every_name_reads_back_as_its_value() {
        round_trip(Boundary::ALL);
        round_trip(StrainUnits::ALL);
        round_trip(SearchMode::ALL);
        round_trip(Phase::ALL);
        round_trip(ChangeKind::ALL);
        round_trip(Termination::ALL);
        round_trip(StopReason::ALL);
        round_trip(Series::ALL);
        round_trip(crate::Potential::ALL);
        round_trip(&[
            Protocol::Direct,
            Protocol::Newton,
            Protocol::Fast,
            Protocol::Ladder { start: 1e-4 },
        ]);
    }

    #[test]
    fn unknown_names_list_the_accepted_ones() {
        let e = "fixed".parse::<Boundary>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown boundary condition 'fixed' (expected one of: fixed-area, fixed-pressure, \
             fixed-shear-stress, fixed-pressure-and-shear-stress)"
        );
        let e = serde_json::from_str::<ChangeKind>("\"makes\"").unwrap_err();
        assert!(e.to_string().contains("make_rattler"), "{e}");
        let e = serde_json::from_str::<Phase>("5").unwrap_err();
        assert!(e.to_string().contains("a phase name"), "{e}");
    }

    #[test]
    fn rigidity_counts() {
        assert_eq!(Boundary::FixedArea.min_rigid_contacts(10), 19);
        assert_eq!(Boundary::FixedShearStress.min_rigid_contacts(10), 20);
        assert_eq!(Boundary::FixedPressure.min_rigid_contacts(0), 0);
        assert_eq!(
            Boundary::ALL
                .iter()
                .map(|b| b.free_dofs())
                .collect::<Vec<_>>(),
            [0, 1, 1, 2]
        );
    }
}
