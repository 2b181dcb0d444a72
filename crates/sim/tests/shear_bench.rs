//! Timing of the contact-change search (`cargo test --profile ci -p jamkit-sim --test
//! shear_bench -- --ignored --nocapture`). The reference code needs about 1.5 s (N = 64) and
//! 9 s (N = 256) at P = 1e-3 for the first change, and 3.3 s for three changes at N = 16.

use jamkit_sim::shear::bench_shear;

#[test]
#[ignore]
fn bench_contact_change_search() {
    for (n, p0, changes) in [(16, 1e-3, 3), (64, 1e-3, 1), (256, 1e-3, 1), (256, 1e-4, 1)] {
        let mut total = 0.0;
        let mut relax = 0;
        let members = 5;
        for index in 0..members {
            let b = bench_shear(n, p0, 1, index, changes).unwrap();
            total += b.seconds;
            relax += b.relaxations;
            if b.changes != changes {
                println!(
                    "  N = {n}, member {index}: {} change(s), {:?}",
                    b.changes, b.stop
                );
            }
        }
        println!(
            "N = {n:4}, P = {p0:.0e}, {changes} change(s): {:.4} s per packing ({} relaxations)",
            total / members as f64,
            relax / members as usize
        );
    }
}
