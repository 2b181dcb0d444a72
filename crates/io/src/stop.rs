//! Test-only stop points: a process that stores results one by one (a packing of `create`, a
//! step row or a change of `shear --out`, a member or a table set of `study`) can be made to
//! stop right after its k-th store, so that kill-and-resume tests are placed by the run's own
//! progress rather than by a timer racing it.
//!
//! * `JAMKIT_TEST_ABORT_AFTER=WHAT:K` aborts the process ([`std::process::abort`]: no
//!   destructors, no flushing, like `kill -9`) right after the K-th store of kind `WHAT` by
//!   this process;
//! * `JAMKIT_TEST_PAUSE_AFTER=WHAT:K` prints `jamkit: paused after WHAT K (pid P)` on stderr
//!   and blocks the storing thread for good (the process holds whatever it holds, its locks
//!   included, until it is killed).
//!
//! The kinds are the arguments of the [`stored`] calls: `packing`, `step`, `change`,
//! `member`, `set` and `lock` (a study task's directory lock taken). These variables are for
//! the test suite only; without them [`stored`] costs one atomic increment.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

/// The environment variable that aborts after a store.
pub const ABORT_VAR: &str = "JAMKIT_TEST_ABORT_AFTER";
/// The environment variable that pauses after a store.
pub const PAUSE_VAR: &str = "JAMKIT_TEST_PAUSE_AFTER";

/// A parsed stop point: the kind and the count at which to stop.
#[derive(Debug, PartialEq, Eq)]
struct Point {
    what: String,
    at: u64,
}

/// `WHAT:K` with K ≥ 1; `None` (with a warning) for anything else.
fn parse(var: &str, value: &str) -> Option<Point> {
    let parsed = value
        .split_once(':')
        .and_then(|(w, k)| Some((w.trim(), k.trim().parse::<u64>().ok()?)))
        .filter(|(w, k)| !w.is_empty() && *k >= 1);
    match parsed {
        Some((w, k)) => Some(Point {
            what: w.to_owned(),
            at: k,
        }),
        None => {
            eprintln!("warning: ${var} = {value:?} is not WHAT:K with K ≥ 1; ignored");
            None
        }
    }
}

struct Stops {
    abort: Option<Point>,
    pause: Option<Point>,
    /// Stores of the abort point's kind, and of the pause point's kind, so far.
    counts: [AtomicU64; 2],
}

fn stops() -> &'static Stops {
    static STOPS: OnceLock<Stops> = OnceLock::new();
    STOPS.get_or_init(|| {
        let read = |var: &str| std::env::var(var).ok().and_then(|v| parse(var, &v));
        Stops {
            abort: read(ABORT_VAR),
            pause: read(PAUSE_VAR),
            counts: [AtomicU64::new(0), AtomicU64::new(0)],
        }
    })
}

/// Record that a result of kind `what` was stored (see the module docs): aborts or pauses
/// the process if a test asked for it at this store; otherwise returns at once.
pub fn stored(what: &str) {
    let s = stops();
    for (k, point) in [&s.abort, &s.pause].into_iter().enumerate() {
        let Some(p) = point.as_ref().filter(|p| p.what == what) else {
            continue;
        };
        if s.counts[k].fetch_add(1, Ordering::SeqCst) + 1 != p.at {
            continue;
        }
        if k == 0 {
            std::process::abort();
        }
        eprintln!(
            "jamkit: paused after {what} {} (pid {})",
            p.at,
            std::process::id()
        );
        loop {
            std::thread::park();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_are_kind_and_a_positive_count() {
        assert_eq!(
            parse("V", "change:3"),
            Some(Point {
                what: "change".into(),
                at: 3
            })
        );
        assert_eq!(
            parse("V", " member : 1 "),
            Some(Point {
                what: "member".into(),
                at: 1
            })
        );
        for bad in ["change", "change:0", ":2", "change:-1", "change:x", ""] {
            assert_eq!(parse("V", bad), None, "{bad}");
        }
    }
}
