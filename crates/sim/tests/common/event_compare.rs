//! Comparison of the events of two contact-change searches of one packing (the event-driven
//! and the stepping search): shared by `tests/shear_event.rs` and `examples/event_compare.rs`.

use jamkit_core::Real;
use jamkit_sim::shear::event::{ProbeCounts, Unpredicted};
use jamkit_sim::shear::{ChangeEvent, ChangeRun, Phase, ShearObserver, StepRecord};
use jamkit_sim::SimError;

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

/// Keeps the relaxed packing just after each change and counts the relaxed steps by phase.
#[derive(Default)]
pub struct Tally {
    /// The relaxed packing just after each change, in order.
    pub after: Vec<jamkit_core::Packing>,
    /// Relaxations by phase, indexed as [`PHASES`].
    pub phases: [usize; 7],
}

/// The phases of the steps, in the order of [`Tally::phases`].
pub const PHASES: [Phase; 7] = [
    Phase::Start,
    Phase::G0,
    Phase::Step,
    Phase::Bisect,
    Phase::Predict,
    Phase::Modulus,
    Phase::Fixed,
];

impl Tally {
    /// Relaxations of phase `p`.
    pub fn of(&self, p: Phase) -> usize {
        self.phases[PHASES.iter().position(|&q| q == p).unwrap()]
    }
}

impl ShearObserver for Tally {
    fn step(&mut self, s: &StepRecord) -> Result<(), SimError> {
        self.phases[PHASES.iter().position(|&q| q == s.phase).unwrap()] += 1;
        Ok(())
    }
    fn event(&mut self, _: &ChangeEvent, after: &jamkit_core::Packing) -> Result<(), SimError> {
        self.after.push(after.clone());
        Ok(())
    }
}

/// Relaxations of many runs of both searches, by purpose, for the breakdown table.
#[derive(Default)]
pub struct Breakdown {
    /// Changes found by the event and the stepping search.
    pub changes: [usize; 2],
    /// Start, G0 and modulus relaxations of the event and the stepping search.
    pub shared: [[usize; 3]; 2],
    /// The stepping search's steps and bisection probes.
    pub step_probes: [usize; 2],
    /// The event search's probes by purpose.
    pub event: ProbeCounts,
    /// Total relaxations of the event and the stepping search.
    pub total: [usize; 2],
    /// Linear-response predictions of the event search.
    pub predictions: usize,
}

impl Breakdown {
    /// Add one packing's two runs with their tallies.
    pub fn add(&mut self, ev: &ChangeRun, et: &Tally, st: &ChangeRun, stt: &Tally) {
        for (m, (run, t)) in [(ev, et), (st, stt)].into_iter().enumerate() {
            self.changes[m] += run.events.len();
            self.total[m] += run.relaxations;
            for (k, p) in [Phase::Start, Phase::G0, Phase::Modulus]
                .into_iter()
                .enumerate()
            {
                self.shared[m][k] += t.of(p);
            }
        }
        self.step_probes[0] += stt.of(Phase::Step);
        self.step_probes[1] += stt.of(Phase::Bisect);
        self.event.add(&ev.event_probes);
        self.predictions += ev.predictions;
    }

    /// Search-only relaxations (total minus start, G0 and modulus probes) of search `m` (0 event,
    /// 1 stepping).
    pub fn search_only(&self, m: usize) -> usize {
        self.total[m] - self.shared[m].iter().sum::<usize>()
    }

    /// The table: relaxations per change by purpose, and the ratios total and search-only.
    pub fn table(&self) -> String {
        let per = |r: usize, m: usize| r as Real / self.changes[m].max(1) as Real;
        let mut out = String::new();
        let mut row = |name: &str, e: Option<usize>, s: Option<usize>| {
            let f = |v: Option<usize>, m: usize| {
                v.map_or("-".to_string(), |v| format!("{:.3}", per(v, m)))
            };
            out.push_str(&format!("  {name:<34} {:>9} {:>9}\n", f(e, 0), f(s, 1)));
        };
        row("relaxations per change", None, None);
        for (k, name) in [
            "start (both)",
            "G0 probe (both)",
            "modulus probe (stepping only)",
        ]
        .iter()
        .enumerate()
        {
            row(name, Some(self.shared[0][k]), Some(self.shared[1][k]));
        }
        row("step", None, Some(self.step_probes[0]));
        row("bisect", None, Some(self.step_probes[1]));
        for (k, p) in ProbeCounts::PURPOSES.iter().enumerate() {
            let name = format!(
                "event {} ({} showed a change)",
                p.as_str(),
                self.event.changed[k]
            );
            row(&name, Some(self.event.probes[k]), None);
        }
        row(
            "search only",
            Some(self.search_only(0)),
            Some(self.search_only(1)),
        );
        row("total", Some(self.total[0]), Some(self.total[1]));
        for c in Unpredicted::ALL {
            let k = c.index();
            out.push_str(&format!(
                "  bisected: {:<12} {:>4} searches, {:>5} bisections ({:.3} per change)\n",
                c.as_str(),
                self.event.unpredicted[k],
                self.event.unpredicted_bisections[k],
                per(self.event.unpredicted_bisections[k], 0)
            ));
        }
        let ratio = |a: Real, b: Real| a / b;
        out.push_str(&format!(
            "  changes found: event {}, step {}; linear-response predictions per change (event) {:.2}, curvature solves (responses of displaced states, no relaxations) {:.2}\n",
            self.changes[0],
            self.changes[1],
            per(self.predictions, 0),
            per(self.event.curvature_solves, 0)
        ));
        out.push_str(&format!(
            "  ratio step/event of relaxations per change: total {:.2}, search only {:.2}\n",
            ratio(per(self.total[1], 1), per(self.total[0], 0)),
            ratio(per(self.search_only(1), 1), per(self.search_only(0), 0))
        ));
        out
    }
}
