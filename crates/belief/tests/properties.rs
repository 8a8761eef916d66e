//! Property tests of the Finger filters on seeded random trajectories of random policies:
//! the fast filter (every kernel) equals the brute-force reference at every step, terminal
//! steps included, from the uniform start and from arbitrary priors; the true bumps stay in
//! the support; the mass sums to 1; impossible observations are typed errors exactly when the
//! reference finds no pre-image, and leave the belief unchanged; the generic tabular filter on
//! the Finger model as tables equals the Finger filter.

mod common;

use std::sync::OnceLock;

use belief::{
    BeliefError, FingerBelief, FingerTables, Kernel, N_CELLS, ReferenceFilter, TabularFilter, TabularPomdp,
};
use common::{Transition, rollout};
use finger_sim::{Action, FingerObs, N_START_STATES, Theta, legal_pairs};
use ndarray::Array2;
use proptest::prelude::*;
use rl_core::seed;

const REL_TOL: f64 = 1e-12;

fn kernels() -> Vec<Kernel> {
    Kernel::available()
}

fn weights() -> impl Strategy<Value = [u32; 4]> {
    prop::array::uniform4(0u32..8).prop_filter("some action has weight", |w| w.iter().sum::<u32>() > 0)
}

/// Same support, values within `REL_TOL`, mass 1.
fn check_same(fast: &FingerBelief, expected: &[f64], what: &str) -> Result<(), TestCaseError> {
    let got = fast.to_dense();
    for c in 0..N_CELLS {
        prop_assert_eq!(got[c] == 0.0, expected[c] == 0.0, "{}: support differs at cell {}", what, c);
        if expected[c] != 0.0 {
            let rel = (got[c] - expected[c]).abs() / expected[c];
            prop_assert!(rel <= REL_TOL, "{}: cell {} {} vs {}", what, c, got[c], expected[c]);
        }
    }
    let mass: f64 = fast.support().map(|(_, p)| p).sum();
    prop_assert!((mass - 1.0).abs() <= 1e-12, "{}: mass {}", what, mass);
    Ok(())
}

fn dense(grid: ndarray::ArrayView2<'_, f64>) -> Vec<f64> {
    grid.iter().copied().collect()
}

fn run_against_reference(
    kernel: Kernel,
    mut fast: FingerBelief,
    mut reference: ReferenceFilter,
    traj: &[Transition],
) -> Result<(), TestCaseError> {
    check_same(&fast, &dense(reference.grid()), "start")?;
    for (i, tr) in traj.iter().enumerate() {
        fast.update(tr.prev, tr.action, tr.next, tr.terminated).unwrap();
        reference.update(tr.prev, tr.action, tr.next, tr.terminated).unwrap();
        let what = format!(
            "{kernel:?} step {} of {} ({:?}, terminal {})",
            i + 1,
            traj.len(),
            tr.action,
            tr.terminated
        );
        check_same(&fast, &dense(reference.grid()), &what)?;
        prop_assert!(
            fast.prob(tr.state.bumps) > 0.0,
            "{}: true bumps {:?} outside the support",
            what,
            tr.state.bumps
        );
    }
    Ok(())
}

/// A random prior over the legal pairs, `density` of them non-zero, the true pair always.
fn random_prior(prior_seed: u64, density: f64, truth: finger_sim::BumpPair) -> Array2<f64> {
    let mut rng = seed::rng(prior_seed, &[]);
    let mut prior = Array2::zeros((41, 41));
    for p in legal_pairs() {
        if seed::unit_f64(&mut rng) < density || *p == truth {
            prior[[usize::from(p.left), usize::from(p.right)]] = 0.05 + seed::unit_f64(&mut rng);
        }
    }
    prior
}

fn tables() -> &'static FingerTables {
    static TABLES: OnceLock<FingerTables> = OnceLock::new();
    TABLES.get_or_init(|| FingerTables::build().unwrap())
}

fn marginal(tables: &FingerTables, filter: &TabularFilter<&TabularPomdp>) -> Vec<f64> {
    let mut out = vec![0.0; N_CELLS];
    for &s in filter.support() {
        let (state, _) = tables.state(s as usize).unwrap();
        out[state.bumps.cell()] += filter.prob(s as usize);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn the_fast_filter_equals_the_reference(start in 0..N_START_STATES, w in weights(), s in any::<u64>()) {
        let (start, traj) = rollout(start, w, s);
        let obs0 = FingerObs { theta: start.theta, cart: start.cart };
        for kernel in kernels() {
            let fast = FingerBelief::with_kernel(obs0, kernel).unwrap();
            run_against_reference(kernel, fast, ReferenceFilter::new(obs0).unwrap(), &traj)?;
        }
    }

    #[test]
    fn the_fast_filter_equals_the_reference_from_any_prior(
        start in 0..N_START_STATES,
        w in weights(),
        s in any::<u64>(),
        prior_seed in any::<u64>(),
        density in 0.02f64..1.0,
        uniform in any::<bool>(),
    ) {
        let (start, traj) = rollout(start, w, s);
        let obs0 = FingerObs { theta: start.theta, cart: start.cart };
        let mut prior = random_prior(prior_seed, density, start.bumps);
        if uniform {
            prior.mapv_inplace(|p| if p > 0.0 { 1.0 } else { 0.0 });
        }
        for kernel in kernels() {
            let mut fast = FingerBelief::with_kernel(obs0, kernel).unwrap();
            fast.set_prior_grid(obs0, prior.view()).unwrap();
            prop_assert_eq!(fast.is_uniform(), uniform);
            let reference = ReferenceFilter::with_prior(obs0, prior.view()).unwrap();
            run_against_reference(kernel, fast, reference, &traj)?;
        }
    }

    #[test]
    fn impossible_observations_are_errors_exactly_when_the_reference_finds_no_pre_image(
        start in 0..N_START_STATES,
        w in weights(),
        s in any::<u64>(),
        cut in 0usize..100,
        theta in 0usize..3,
        cart in 0u8..41,
        action in 0usize..4,
        terminated in any::<bool>(),
    ) {
        let (start, traj) = rollout(start, w, s);
        let obs0 = FingerObs { theta: start.theta, cart: start.cart };
        // Replay the non-terminal prefix, then try an arbitrary observation.
        let n = cut.min(traj.len() - 1);
        let next = FingerObs { theta: Theta::from_index(theta).unwrap(), cart };
        let action = Action::from_index(action).unwrap();
        for kernel in kernels() {
            let mut fast = FingerBelief::with_kernel(obs0, kernel).unwrap();
            let mut reference = ReferenceFilter::new(obs0).unwrap();
            for tr in &traj[..n] {
                fast.update(tr.prev, tr.action, tr.next, tr.terminated).unwrap();
                reference.update(tr.prev, tr.action, tr.next, tr.terminated).unwrap();
            }
            let before = fast.to_dense();
            let prev = fast.obs();
            match (fast.observe(action, next, terminated), reference.update(prev, action, next, terminated)) {
                (Ok(()), Ok(())) => check_same(&fast, &dense(reference.grid()), "possible observation")?,
                (Err(e), Err(_)) => {
                    let is_impossible = matches!(e, BeliefError::ImpossibleObservation { step, .. } if step == n as u32 + 1);
                    prop_assert!(is_impossible, "{e}");
                    prop_assert_eq!(fast.to_dense(), before);
                    prop_assert_eq!(fast.steps(), n as u32);
                    prop_assert_eq!(fast.obs(), prev);
                }
                (f, r) => prop_assert!(false, "{kernel:?}: fast {f:?}, reference {r:?}"),
            }
        }
    }

    #[test]
    fn the_tabular_filter_on_the_finger_tables_equals_the_finger_filter(
        start in 0..N_START_STATES,
        w in weights(),
        s in any::<u64>(),
    ) {
        let tables = tables();
        let (start, traj) = rollout(start, w, s);
        let obs0 = FingerObs { theta: start.theta, cart: start.cart };
        let mut fast = FingerBelief::new(obs0).unwrap();
        let mut tab = TabularFilter::new(tables.model());
        tab.set_belief(&tables.start_belief(obs0)).unwrap();
        check_same(&fast, &marginal(tables, &tab), "start")?;
        for (i, tr) in traj.iter().enumerate() {
            fast.update(tr.prev, tr.action, tr.next, tr.terminated).unwrap();
            tab.update(tr.action.index(), FingerTables::observation_index(tr.next, tr.terminated)).unwrap();
            check_same(&fast, &marginal(tables, &tab), &format!("step {}", i + 1))?;
            // The tabular posterior also knows (θ, x_c) exactly.
            for &k in tab.support() {
                let (state, ended) = tables.state(k as usize).unwrap();
                prop_assert_eq!((state.theta, state.cart, ended), (tr.next.theta, tr.next.cart, tr.terminated));
            }
        }
    }
}
