//! QMDP on the classic models, against the values `pomdp_classics::Qmdp` gives on the same
//! files (docs/results/pomdp-files.md), and on a model small enough to solve by hand.

use std::path::Path;
use std::sync::Arc;

use pomdp_env::{PomdpModel, Qmdp, qmdp_returns};

fn classic(name: &str) -> Arc<PomdpModel> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pomdp-classics/models").join(name);
    Arc::new(PomdpModel::parse(&std::fs::read_to_string(p).unwrap()).unwrap())
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn the_start_bounds_are_the_classics_tables() {
    // The QMDP bound at the start of our files, as the project's other QMDP (on the
    // generator's own model) computes it: 189.00, 0.8193 and 1.1407.
    for (file, want, tol) in
        [("tiger.pomdp", 189.0, 0.005), ("tag.pomdp", 0.8193, 5e-5), ("hallway2.pomdp", 1.1407, 5e-5)]
    {
        let m = classic(file);
        let q = Qmdp::solve(&m, 1e-10, 10_000);
        assert!(q.residual() <= 1e-10, "{file}: {} after {}", q.residual(), q.iterations());
        let got = q.start_bound(&m);
        assert!((got - want).abs() <= tol, "{file}: {got} against {want}");
    }
}

#[test]
fn the_policy_scores_what_the_classics_simulation_scored() {
    // Our other simulation of the same policy: Tiger 19.61 (19.02 – 20.20), Tag −16.93
    // (−17.07 – −16.79) and Hallway2 0.096 (0.092 – 0.100) over 10,000 runs of 200 steps;
    // fewer runs here, wider bands.
    let cases = [
        ("tiger.pomdp", 18.4, 20.8, 2000),
        ("tag.pomdp", -17.6, -16.3, 1000),
        ("hallway2.pomdp", 0.07, 0.12, 2000),
    ];
    for (file, lo, hi, episodes) in cases {
        let m = classic(file);
        let q = Qmdp::solve(&m, 1e-10, 10_000);
        let r = qmdp_returns(&m, &q, 200, episodes, 7).unwrap();
        assert_eq!(r.len(), episodes as usize);
        let got = mean(&r);
        assert!((lo..=hi).contains(&got), "{file}: {got}");
        // Seeded: the same episodes again.
        assert_eq!(r, qmdp_returns(&m, &q, 200, episodes, 7).unwrap());
    }
}

#[test]
fn one_state_and_an_absorbing_end_are_solved_exactly() {
    // One state, two actions paying 1 and 2 for ever: Q(s, a) = r_a + γ · 2 / (1 − γ).
    let text = "discount: 0.9\nvalues: reward\nstates: 1\nactions: 2\nobservations: 1\n\
                T: * identity\nO: * : * : * 1.0\nR: 0 : * : * : * 1\nR: 1 : * : * : * 2\n";
    let m = PomdpModel::parse(text).unwrap();
    let q = Qmdp::solve(&m, 1e-12, 100_000);
    assert!((q.q(0, 1) - 20.0).abs() < 1e-9 && (q.q(0, 0) - 19.0).abs() < 1e-9, "{q:?}");
    // Two states: action 1 pays 5 and moves to a state that ends the episode (reward 0, no
    // way out); action 0 pays 1 and stays. Q(0, 0) = 1 + 0.5 · 5 = 3.5, Q(0, 1) = 5.
    let text = "discount: 0.5\nvalues: reward\nstates: 2\nactions: 2\nobservations: 1\nstart: 1 0\n\
                T: 0 identity\nT: 1 : 0 : 1 1.0\nT: 1 : 1 : 1 1.0\nO: * : * : * 1.0\nR: 0 : 0 : * : * 1\nR: 1 : 0 : * : * 5\n";
    let m = Arc::new(PomdpModel::parse(text).unwrap());
    let q = Qmdp::solve(&m, 1e-12, 100_000);
    assert!((q.q(0, 0) - 3.5).abs() < 1e-9 && (q.q(0, 1) - 5.0).abs() < 1e-9, "{q:?}");
    assert_eq!(q.start_bound(&m), 5.0);
    // Its policy takes the 5 at once and the episode ends there.
    assert_eq!(qmdp_returns(&m, &q, 10, 3, 0).unwrap(), [5.0, 5.0, 5.0]);
}
