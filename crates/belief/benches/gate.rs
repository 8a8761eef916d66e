//! The benchmark gate's pairs in this crate: the sparse SIMD filter against the brute-force
//! Eq. 1 reference and against the plain sparse loop, each on the recorded update sequences
//! (`common/episodes.rs`), timed in alternation by `bench-pair` so that both sides of a ratio
//! see the same machine. `cargo xtask bench-gate` runs this and reads its records;
//! `bench-floors.json` holds the floors.

use std::hint::black_box;

use belief::{FingerBelief, Kernel, ReferenceFilter};
use bench_pair::{Pair, Timed};
use episodes::{Cursor, Episode, recorded_episodes};

#[path = "common/episodes.rs"]
#[allow(dead_code)] // the support sizes are for `belief.rs`'s floor bench
mod episodes;

/// `FingerBelief` with `kernel`, replaying the episodes from a cursor of its own.
fn fast(episodes: &[Episode], kernel: Kernel) -> Timed<'_> {
    let mut belief = FingerBelief::with_kernel(episodes[0].start, kernel).expect("kernel available");
    let mut cursor = Cursor::default();
    Box::new(move |n| {
        cursor.run(
            episodes,
            n,
            &mut belief,
            |b, ep| b.reset(ep.start).expect("start is valid"),
            |b, ep, k| {
                let u = ep.updates[k];
                b.update(u.prev, u.action, black_box(u.next), u.terminated).expect("possible");
            },
            bench_pair::now,
        )
    })
}

fn reference(episodes: &[Episode]) -> Timed<'_> {
    let mut filter = ReferenceFilter::new(episodes[0].start).expect("valid start");
    let mut cursor = Cursor::default();
    Box::new(move |n| {
        cursor.run(
            episodes,
            n,
            &mut filter,
            |f, ep| *f = ReferenceFilter::new(ep.start).expect("valid start"),
            |f, ep, k| {
                let u = ep.updates[k];
                f.update(u.prev, u.action, black_box(u.next), u.terminated).expect("possible");
            },
            bench_pair::now,
        )
    })
}

fn main() {
    if let Err(e) = isa::check_override() {
        panic!("{e}");
    }
    eprintln!("belief gate on {}, kernel {:?}", isa::describe(), Kernel::detect());
    let episodes = recorded_episodes();
    let pairs = vec![
        Pair::timed(
            "belief/finger_fast",
            "belief/finger_reference",
            fast(&episodes, Kernel::detect()),
            reference(&episodes),
        ),
        Pair::timed(
            "belief/finger_fast",
            "belief/finger_scalar_sparse",
            fast(&episodes, Kernel::detect()),
            fast(&episodes, Kernel::Plain),
        ),
    ];
    bench_pair::main(env!("CARGO_PKG_NAME"), pairs);
}
