//! Comparison of the events of two contact-change searches of one packing (the event-driven
//! and the stepping search): shared by `tests/shear_event.rs` and `examples/event_compare.rs`.

use jamkit_core::Real;
use jamkit_sim::shear::ChangeEvent;

/// How the events of two runs compare, up to the first difference (after a difference the
/// searches are referenced to different networks, so later events are not comparable).
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Events that agree: same class, same pairs made and broken, overlapping brackets.
    pub agreed: usize,
    /// The first difference, described; `None` if every compared event agreed.
    pub difference: Option<String>,
    /// Index (0-based) of the first differing event.
    pub at: Option<usize>,
}

/// Whether brackets [b1, a1] and [b2, a2] (Δα) overlap, allowing `tol` relative.
pub fn overlap(b1: Real, a1: Real, b2: Real, a2: Real, tol: Real) -> bool {
    b1.max(b2) <= a1.min(a2) * (1.0 + tol)
}

/// Compare `a` (event search) with `b` (stepping search) over the events both have.
pub fn compare(a: &[ChangeEvent], b: &[ChangeEvent], tol: Real) -> Comparison {
    let mut agreed = 0;
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let same_pairs = x.change.made == y.change.made && x.change.broken == y.change.broken;
        let same_kind = x.change.kind == y.change.kind;
        let brackets = overlap(
            x.before.dalpha,
            x.after.dalpha,
            y.before.dalpha,
            y.after.dalpha,
            tol,
        );
        if same_pairs && same_kind && brackets {
            agreed += 1;
            continue;
        }
        return Comparison {
            agreed,
            difference: Some(format!(
                "change {}: event {} +{:?} -{:?} in [{:.12e}, {:.12e}], step {} +{:?} -{:?} in [{:.12e}, {:.12e}]",
                k + 1,
                x.change.kind.as_str(),
                x.change.made,
                x.change.broken,
                x.before.dalpha,
                x.after.dalpha,
                y.change.kind.as_str(),
                y.change.made,
                y.change.broken,
                y.before.dalpha,
                y.after.dalpha
            )),
            at: Some(k),
        };
    }
    Comparison {
        agreed,
        difference: None,
        at: None,
    }
}
