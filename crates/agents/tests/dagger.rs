//! DAgger on a task where only memory helps (cue recall): it recovers the expert with a
//! window or a carried state, cannot with a window shorter than the delay, labels exactly the
//! states it visited, gives the learner on expert-controlled steps the history it would have
//! built alone, is bit-reproducible from one seed, and resumes exactly from a checkpoint.

mod cue_recall;

use agents::Checkpoint;
use agents::dagger::{
    BcScratch, BetaSchedule, Dagger, DaggerConfig, EpisodeRecord, NoExpert, Targets, bc_update,
};
use agents::history::{History, HistoryLen, window_ending_at, write_batch};
use agents::history_policy::{HistoryMemory, HistoryScratch, head_outputs};
use agents::nn::HeadRows;
use agents::trainer::Trainer;
use agents::{Adam, AdamConfig, AgentsError, LstmPolicy, SeqInput};
use cue_recall::{CueExpert, CueRecall, expert_action};
use rl_core::{Env, Observation, Privileged};

const N_CUES: usize = 4;
const DELAY: usize = 5;

fn small(history: HistoryLen) -> DaggerConfig {
    DaggerConfig {
        history,
        hidden: 32,
        head_hidden: vec![32],
        episodes_per_iter: 32,
        epochs_per_iter: 4.0,
        max_updates_per_iter: 60,
        batch_size: 64,
        lr: 3e-3,
        ..DaggerConfig::default()
    }
}

fn trainer(config: DaggerConfig, seed: u64) -> Dagger<CueRecall, CueExpert> {
    Dagger::new(config, seed, Box::new(|| CueRecall::new(N_CUES, DELAY)), CueExpert::default()).unwrap()
}

/// Trains until the greedy learner solves 200 episodes or `max_iterations` pass; returns the
/// greedy success over 1,000 fresh episodes and the iterations used.
fn learn(config: DaggerConfig, seed: u64, max_iterations: u64) -> (f64, u64) {
    let mut t = trainer(config, seed);
    while t.iteration() < max_iterations {
        t.iterate().unwrap();
        if t.iteration().is_multiple_of(5) && t.evaluate(200, 77, true).unwrap().success_rate == 1.0 {
            break;
        }
    }
    (t.evaluate(1000, 1234, true).unwrap().success_rate, t.iteration())
}

#[test]
fn recovers_the_expert_from_a_16_step_window() {
    let started = std::time::Instant::now();
    let (success, iterations) = learn(small(HistoryLen::Window(16)), 1, 60);
    assert!(
        success >= 0.99,
        "success {success} after {iterations} iterations ({:.1} s)",
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn recovers_the_expert_with_a_carried_state() {
    let (success, iterations) = learn(small(HistoryLen::Full), 2, 60);
    assert!(success >= 0.99, "success {success} after {iterations} iterations");
}

#[test]
fn a_window_shorter_than_the_delay_stays_at_chance() {
    // The query is 6 steps after the cue: a 3-step window never holds both, so no amount of
    // data helps (what the window tests measure is memory, not luck).
    let (success, _) = learn(small(HistoryLen::Window(3)), 1, 10);
    assert!(success < 0.4, "success {success} with a window that cannot hold the cue");
}

/// Replays a recorded episode: the privileged vector before every decision, and the history
/// the learner builds from the observations and the executed actions alone.
fn replay(record: &EpisodeRecord) -> (Vec<Vec<f32>>, History) {
    let mut env = CueRecall::new(N_CUES, DELAY);
    let spec = env.spec();
    let mut feats = vec![0.0; spec.obs_dim];
    env.reset(Some(record.seed)).unwrap().write_features(&mut feats);
    let mut history = History::new(spec.obs_dim, spec.n_actions, spec.max_steps + 1);
    history.reset(&feats);
    let mut privileged = Vec::new();
    for (t, &a) in record.actions.iter().enumerate() {
        let mut p = vec![0.0; env.privileged_dim()];
        env.write_privileged(&mut p);
        privileged.push(p);
        let step = env.step(a).unwrap();
        if t + 1 < record.actions.len() {
            assert!(!step.done(), "the replay ended early");
            step.obs.write_features(&mut feats);
            history.push(a, &feats);
        } else {
            assert!(step.done(), "the replay did not end where the record did");
        }
    }
    (privileged, history)
}

#[test]
fn labels_are_the_experts_actions_at_exactly_the_visited_states() {
    let mut t = Dagger::new(
        DaggerConfig { episodes_per_iter: 8, ..small(HistoryLen::Window(16)) },
        9,
        Box::new(|| CueRecall::new(N_CUES, DELAY)),
        CueExpert { record: true, ..CueExpert::default() },
    )
    .unwrap();
    // Iteration 0 is the expert alone (β = 1), iteration 1 a mixture (β = 0.5).
    let mut all = Vec::new();
    for _ in 0..2 {
        let queries_before = expert_queries(&t);
        let records = t.iterate().unwrap();
        let queries = t.expert().queries[queries_before..].to_vec();
        // The lock-step order of the queries: step by step, the running episodes in order.
        let replays: Vec<_> = records.iter().map(replay).collect();
        let longest = records.iter().map(|r| r.actions.len()).max().unwrap();
        let mut expected = Vec::new();
        for step in 0..longest {
            for (privileged, _) in &replays {
                if let Some(p) = privileged.get(step) {
                    expected.push(p.clone());
                }
            }
        }
        assert_eq!(queries, expected, "the expert was asked about other states than those visited");
        for (r, (privileged, _)) in records.iter().zip(&replays) {
            let want: Vec<usize> = privileged.iter().map(|p| expert_action(p)).collect();
            assert_eq!(r.labels, want);
            for (k, &acted) in r.expert_acted.iter().enumerate() {
                if acted {
                    assert_eq!(r.actions[k], r.labels[k], "an expert step executed another action");
                }
            }
        }
        all.extend(records);
    }
    assert!(all.iter().flat_map(|r| &r.expert_acted).any(|&e| !e), "the learner never acted");
    // The dataset holds every episode of both iterations, in order, with those labels.
    let d = t.dataset();
    assert_eq!(d.episodes(), all.len());
    for (i, r) in all.iter().enumerate() {
        let labels: Vec<usize> = d.episode(i).1.iter().map(|&y| y as usize).collect();
        assert_eq!(labels, r.labels);
    }
}

fn expert_queries(t: &Dagger<CueRecall, CueExpert>) -> usize {
    t.expert().queries.len()
}

/// The learner's logits at the last step of `history` when it has read only that history,
/// the way training reads it.
fn logits_alone(learner: &mut LstmPolicy, mode: HistoryLen, history: &[f32], width: usize) -> Vec<f32> {
    let window = match mode {
        HistoryLen::Window(n) => &history[history.len().saturating_sub(n * width)..],
        HistoryLen::Full => history,
    };
    let input = SeqInput { x: window, steps: window.len() / width, batch: 1, init: None, masks: None };
    learner.logits(&input, HeadRows::Last).to_vec()
}

#[test]
fn on_expert_steps_the_learner_reads_the_history_it_would_have_built_alone() {
    for mode in [HistoryLen::Full, HistoryLen::Window(4)] {
        let mut t = trainer(DaggerConfig { episodes_per_iter: 8, ..small(mode) }, 4);
        t.iterate().unwrap(); // β = 1: the expert alone
        let mut before = t.learner().clone();
        let records = t.iterate().unwrap(); // β = 0.5: both act
        let d = t.dataset();
        let width = d.width();
        let first = d.episodes() - records.len();
        let (mut expert_steps, mut checked) = (0, 0);
        for (i, r) in records.iter().enumerate() {
            let (_, history) = replay(r);
            // The rows stored for training are exactly the history built from observations and
            // executed actions, whoever chose them.
            assert_eq!(d.episode(first + i).0, history.steps(), "{mode:?}: episode {i}");
            for (k, z) in r.learner_logits.iter().enumerate() {
                expert_steps += usize::from(r.expert_acted[k]);
                let Some(z) = z else { continue };
                let want = logits_alone(&mut before, mode, &history.steps()[..(k + 1) * width], width);
                for (a, b) in z.iter().zip(&want) {
                    assert!(
                        (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                        "{mode:?}: episode {i}, step {k}: {z:?} vs {want:?}"
                    );
                }
                checked += 1;
            }
        }
        assert!(expert_steps > 0 && checked > 0, "{mode:?}: nothing was checked");
        if mode == HistoryLen::Full {
            // With a carried state the learner reads every step, expert-controlled ones too.
            let all: usize = records.iter().map(|r| r.actions.len()).sum();
            assert_eq!(checked, all);
        }
    }
}

#[test]
fn the_carried_state_is_the_one_built_from_the_history_alone() {
    // A memory fed step by step (what acting does) against one forward pass over the same
    // history (what training does), on an untrained but perturbed network.
    let t = trainer(small(HistoryLen::Full), 3);
    let mut learner = t.learner().clone();
    let mut rng = rl_core::seed::rng(8, &[]);
    for p in learner.net_mut().params_mut().as_mut_slice() {
        *p += 0.3 * (rl_core::seed::unit_f32(&mut rng) - 0.5);
    }
    let obs = |t: usize| vec![(t % 3) as f32 * 0.5, 0.0, 1.0, 0.0, (t % 2) as f32];
    let mut m = HistoryMemory::new(&obs(0), N_CUES, 32, 16);
    let mut scratch = HistoryScratch::default();
    for step in 0..10 {
        if step > 0 {
            m.push(step % N_CUES, &obs(step));
        }
        let got = head_outputs(learner.net_mut(), HistoryLen::Full, &mut [&mut m], &mut scratch).to_vec();
        let width = m.history().width();
        let want = logits_alone(&mut learner, HistoryLen::Full, m.history().steps(), width);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "step {step}: {got:?} vs {want:?}");
        }
    }
}

fn bits(t: &Dagger<CueRecall, CueExpert>) -> Vec<u32> {
    t.learner().net().params().as_slice().iter().map(|x| x.to_bits()).collect()
}

#[test]
fn one_seed_gives_the_same_bits() {
    let run = |seed| {
        let mut t = trainer(small(HistoryLen::Window(16)), seed);
        t.train_until(600, &mut |_| {}).unwrap();
        let m: Vec<u64> = t.take_metrics().iter().map(|v| v.to_bits()).collect();
        (bits(&t), m, t.evaluate(100, 3, false).unwrap(), t.dataset().clone())
    };
    let (a, b) = (run(5), run(5));
    assert!(a == b, "two runs from seed 5 differ");
    assert_ne!(a.0, run(6).0, "another seed gives the same weights");
}

#[test]
fn resumes_exactly_from_a_checkpoint() {
    for mode in [HistoryLen::Window(16), HistoryLen::Full] {
        let config = DaggerConfig { beta: BetaSchedule::Linear { rounds: 3 }, ..small(mode) };
        let mut straight = trainer(config.clone(), 11);
        for _ in 0..3 {
            straight.iterate().unwrap();
        }
        let mut first = trainer(config.clone(), 11);
        for _ in 0..2 {
            first.iterate().unwrap();
        }
        let bytes = first.checkpoint().unwrap().to_bytes().unwrap();
        drop(first);
        let mut resumed = trainer(config.clone(), 11);
        resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
        assert_eq!(resumed.iteration(), 2);
        resumed.iterate().unwrap();
        assert_eq!(bits(&resumed), bits(&straight), "{mode:?}: weights differ after resuming");
        assert_eq!(resumed.dataset(), straight.dataset());
        assert_eq!(resumed.env_steps(), straight.env_steps());
        // A checkpoint of another run is refused and leaves the trainer as it was.
        let mut other = trainer(config, 12);
        let before = bits(&other);
        assert!(other.restore(&Checkpoint::from_bytes(&bytes).unwrap()).is_err());
        assert_eq!(bits(&other), before);
    }
}

#[test]
fn a_trainer_without_its_expert_evaluates_a_checkpoint_as_the_run_did_and_refuses_to_train() {
    for mode in [HistoryLen::Window(16), HistoryLen::Full] {
        let mut run = trainer(small(mode), 5);
        for _ in 0..3 {
            run.iterate().unwrap();
        }
        let ck = Checkpoint::from_bytes(&run.checkpoint().unwrap().to_bytes().unwrap()).unwrap();
        let mut alone =
            Dagger::new(small(mode), 5, Box::new(|| CueRecall::new(N_CUES, DELAY)), NoExpert).unwrap();
        alone.restore(&ck).unwrap();
        assert_eq!(alone.evaluate(300, 99, true).unwrap(), run.evaluate(300, 99, true).unwrap(), "{mode:?}");
        assert_eq!(
            alone.evaluate(300, 99, false).unwrap(),
            run.evaluate(300, 99, false).unwrap(),
            "{mode:?}"
        );
        assert!(matches!(alone.iterate(), Err(AgentsError::NoExpert)), "{mode:?}");
        // Nor does it give a distribution to train towards.
        let distill = DaggerConfig { targets: Targets::Distribution, ..small(mode) };
        let mut alone =
            Dagger::new(distill, 5, Box::new(|| CueRecall::new(N_CUES, DELAY)), NoExpert).unwrap();
        assert!(matches!(alone.iterate(), Err(AgentsError::NoExpert)), "{mode:?}");
    }
}

#[test]
fn a_fresh_checkpoint_with_an_empty_dataset_round_trips() {
    let t = trainer(small(HistoryLen::Window(16)), 1);
    let bytes = t.checkpoint().unwrap().to_bytes().unwrap();
    let mut u = trainer(small(HistoryLen::Window(16)), 1);
    u.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    assert!(u.dataset().is_empty());
}

#[test]
fn metrics_follow_the_schedule() {
    let mut t = trainer(small(HistoryLen::Window(16)), 1);
    let names = t.metric_names();
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    t.iterate().unwrap();
    let m = t.take_metrics();
    assert_eq!(m.len(), names.len());
    assert_eq!(m[at("charts/beta")], 1.0);
    assert_eq!(m[at("charts/expert_fraction")], 1.0);
    assert!(m[at("charts/learner_agreement")].is_nan(), "the learner did not act at β = 1");
    assert_eq!(m[at("charts/dataset_steps")], t.dataset().len() as f64);
    assert_eq!(t.dataset().len() as u64, t.env_steps(), "every step is a labelled decision");
    t.iterate().unwrap();
    let m = t.take_metrics();
    assert_eq!(m[at("charts/beta")], 0.5);
    let f = m[at("charts/expert_fraction")];
    assert!((0.35..0.65).contains(&f), "expert fraction {f} at β = 0.5");
    assert!(m[at("charts/learner_agreement")].is_finite());
}

#[test]
fn a_prefix_trains_its_decisions_as_their_own_windows_would() {
    // The gradient of one update over every unit of a dataset (prefixes with a head on every
    // step, later windows on their last) is the gradient of the mean cross-entropy over every
    // decision read through its own window: the reference, one padded batch of windows.
    let mut t = trainer(DaggerConfig { episodes_per_iter: 6, ..small(HistoryLen::Window(4)) }, 21);
    t.iterate().unwrap();
    t.iterate().unwrap();
    let d = t.dataset().clone();
    let mut rng = rl_core::seed::rng(2, &[]);
    let mut learner = t.learner().clone();
    for p in learner.net_mut().params_mut().as_mut_slice() {
        *p += 0.2 * (rl_core::seed::unit_f32(&mut rng) - 0.5);
    }
    for mode in [HistoryLen::Window(4), HistoryLen::Window(16), HistoryLen::Full] {
        let units = d.units(mode);
        assert_eq!(units.iter().map(|&u| d.unit_decisions(mode, u)).sum::<usize>(), d.len());
        let mut ours = learner.clone();
        let mut adam = Adam::new(AdamConfig::default(), ours.net().params().as_slice().len()).unwrap();
        let stats =
            bc_update(&mut ours, &mut adam, 0.0, mode, &d, &units, &mut BcScratch::default()).unwrap();
        assert_eq!(stats.decisions, d.len());
        let accuracy = agents::dagger::dataset_accuracy(&mut learner.clone(), mode, &d);
        assert!(
            (accuracy - f64::from(stats.accuracy)).abs() < 1e-6,
            "{mode:?}: {accuracy} vs {}",
            stats.accuracy
        );
        let width = d.width();
        let (mut windows, mut targets) = (Vec::new(), Vec::new());
        for e in 0..d.episodes() {
            let (rows, labels) = d.episode(e);
            for (k, &y) in labels.iter().enumerate() {
                windows.push(window_ending_at(rows, width, k, mode.window()));
                targets.push(y as usize);
            }
        }
        let steps = windows.iter().map(|w| w.len() / width).max().unwrap();
        let mut x = vec![0.0; steps * windows.len() * width];
        let mut masks = vec![0.0; steps * windows.len()];
        write_batch(&windows, width, steps, &mut x, &mut masks);
        let input = SeqInput { x: &x, steps, batch: windows.len(), init: None, masks: Some(&masks) };
        let mut reference = learner.clone();
        let want = reference.bc_loss_and_grad(&input, HeadRows::Last, &targets, None);
        assert!((stats.loss - want.loss).abs() < 1e-5, "{mode:?}: loss {} vs {}", stats.loss, want.loss);
        assert!((stats.accuracy - want.accuracy).abs() < 1e-6, "{mode:?}");
        let (g, r) = (ours.net().grads().as_slice(), reference.net().grads().as_slice());
        let scale = r.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for (i, (a, b)) in g.iter().zip(r).enumerate() {
            assert!((a - b).abs() <= 1e-4 * scale, "{mode:?}: gradient {i}: {a} vs {b} (largest {scale})");
        }
    }
}

fn policy_bits(t: &Dagger<CueRecall, CueExpert>) -> Vec<u32> {
    t.policy().net().params().as_slice().iter().map(|x| x.to_bits()).collect()
}

fn metric(t: &mut Dagger<CueRecall, CueExpert>, name: &str) -> f64 {
    let names = t.metric_names();
    t.take_metrics()[names.iter().position(|m| m == name).unwrap()]
}

#[test]
fn returns_the_best_iterate_when_a_later_one_is_worse() {
    let config = DaggerConfig { validation_episodes: 100, ..small(HistoryLen::Window(16)) };
    let mut t = trainer(config.clone(), 1);
    while t.iteration() < 60 {
        t.iterate().unwrap();
        if metric(&mut t, "charts/validation_success") == 1.0 {
            break;
        }
    }
    let good = t.iteration();
    assert_eq!(t.best_iteration(), Some(good), "a perfect iterate is the best");
    assert_eq!(policy_bits(&t), bits(&t));
    let good_bits = policy_bits(&t);
    // Continue the same run with a learning rate no network survives: the later iterates are
    // worse, and the run keeps returning the good one.
    let bytes = t.checkpoint().unwrap().to_bytes().unwrap();
    let wrecking = DaggerConfig { lr: 10.0, max_grad_norm: 0.0, ..config };
    let mut w = trainer(wrecking.clone(), 1);
    w.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    assert_eq!(policy_bits(&w), good_bits, "the best iterate survives a checkpoint");
    w.iterate().unwrap();
    w.iterate().unwrap();
    let later = metric(&mut w, "charts/validation_success");
    assert!(later < 0.6, "the wrecked iterate still validates at {later}");
    assert_eq!(w.best_iteration(), Some(good));
    assert_eq!(policy_bits(&w), good_bits, "the returned policy is not the best iterate");
    assert_ne!(bits(&w), good_bits, "training went on from the newest iterate");
    // `evaluate` (the final evaluation, its own stream) plays the returned policy.
    let returned = w.evaluate(500, 1234, true).unwrap().success_rate;
    let mut newest = w.learner().clone();
    let make = || CueRecall::new(N_CUES, DELAY);
    let newest =
        agents::dagger::evaluate_learner(&mut newest, HistoryLen::Window(16), &make, 500, 1234, true)
            .unwrap()
            .success_rate;
    assert!(returned >= 0.99 && newest < 0.6, "returned {returned}, newest {newest}");
    // A checkpoint stores both (the returned policy as `dagger/learner`, the one a policy
    // loader reads), and a resumed run continues exactly.
    let ck = w.checkpoint().unwrap();
    let mut loaded = w.policy().clone();
    ck.load_params("dagger/learner", loaded.net_mut().params_mut()).unwrap();
    assert_eq!(loaded.net().params().as_slice(), w.policy().net().params().as_slice());
    let bytes = ck.to_bytes().unwrap();
    let mut resumed = trainer(wrecking, 1);
    resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    assert_eq!((policy_bits(&resumed), bits(&resumed)), (policy_bits(&w), bits(&w)));
    assert_eq!(resumed.best_iteration(), Some(good));
    w.iterate().unwrap();
    resumed.iterate().unwrap();
    assert_eq!(bits(&resumed), bits(&w), "weights differ after resuming");
    assert_eq!(policy_bits(&resumed), policy_bits(&w));
}

#[test]
fn without_validation_the_newest_iterate_is_returned() {
    let mut t = trainer(small(HistoryLen::Window(16)), 3);
    t.iterate().unwrap();
    assert_eq!(t.best_iteration(), None);
    assert_eq!(policy_bits(&t), bits(&t));
    assert!(metric(&mut t, "charts/validation_success").is_nan());
    let ck = t.checkpoint().unwrap();
    assert!(ck.tensor_names().all(|n| !n.starts_with("dagger/iterate")), "no second copy without validation");
    let n_actions = t.learner().net().config().heads[0].d_out;
    assert_eq!(&agents::dagger::Dataset::from_checkpoint(&ck, n_actions).unwrap(), t.dataset());
}

#[test]
fn validation_episodes_are_not_the_evaluation_episodes() {
    // The experiments crate evaluates with the run's seed as the evaluation seed.
    for root in [0, 1, 2, 7] {
        let t = trainer(DaggerConfig { validation_episodes: 10, ..small(HistoryLen::Window(16)) }, root);
        let v = t.validation_seed();
        let eval: std::collections::HashSet<u64> =
            (0..100_000).map(|i| agents::trainer::eval_episode_seed(root, i)).collect();
        assert!((0..10_000).all(|k| !eval.contains(&agents::trainer::eval_episode_seed(v, k))));
    }
}

#[test]
fn rollouts_are_cut_at_rollout_steps_and_evaluation_is_not() {
    // Cue-recall episodes run `DELAY + 2` steps; cut at 3, every rollout stops there and only
    // those 3 labelled steps enter the dataset.
    let cut = 3;
    let mut t = trainer(DaggerConfig { rollout_steps: Some(cut), ..small(HistoryLen::Window(16)) }, 5);
    for _ in 0..2 {
        let records = t.iterate().unwrap();
        assert!(
            records.iter().all(|r| r.actions.len() == cut && !r.terminated),
            "a rollout was not cut at {cut}"
        );
    }
    let episodes = 2 * small(HistoryLen::Window(16)).episodes_per_iter;
    assert_eq!(t.dataset().episodes(), episodes);
    assert_eq!(t.dataset().len(), episodes * cut);
    assert_eq!(t.env_steps(), (episodes * cut) as u64);
    // The cut never reached the query, so the learner cannot have been taught the answer, and
    // evaluation still plays whole episodes (a cut one would end with no success at all).
    let stats = t.evaluate(200, 3, true).unwrap();
    assert_eq!(stats.mean_length, (DELAY + 2) as f64);
}

#[test]
fn distribution_targets_of_a_one_hot_expert_train_exactly_as_action_targets() {
    for mode in [HistoryLen::Window(16), HistoryLen::Full] {
        let run = |targets| {
            let mut t = trainer(DaggerConfig { targets, ..small(mode) }, 4);
            for _ in 0..3 {
                t.iterate().unwrap();
            }
            t
        };
        let (hard, soft) = (run(Targets::Action), run(Targets::Distribution));
        assert_eq!(soft.dataset().distribution_width(), Some(N_CUES));
        assert_eq!(hard.dataset().distribution_width(), None);
        assert_eq!(
            policy_bits(&hard),
            policy_bits(&soft),
            "{mode:?}: one-hot distributions trained differently"
        );
    }
}

#[test]
fn the_learner_matches_the_experts_distribution_and_still_recovers_it() {
    // The expert puts 0.7 on the right cue: trained to its distribution, the learner's most
    // likely action is still the expert's, and its probability of it is near 0.7, not the
    // near-certainty that hard labels teach.
    let expert = CueExpert { confidence: Some(0.7), ..CueExpert::default() };
    let config = DaggerConfig { targets: Targets::Distribution, ..small(HistoryLen::Window(16)) };
    let mut t = Dagger::new(config, 3, Box::new(|| CueRecall::new(N_CUES, DELAY)), expert).unwrap();
    for _ in 0..25 {
        t.iterate().unwrap();
    }
    assert!(t.evaluate(500, 21, true).unwrap().success_rate >= 0.99);
    // The learner's probability of the expert's action at the query, over the dataset.
    let d = t.dataset();
    let (mut sum, mut count) = (0.0f64, 0usize);
    let mut learner = t.learner().clone();
    for e in 0..d.episodes().min(64) {
        let (rows, labels) = d.episode(e);
        let width = d.width();
        let steps = labels.len();
        let input = agents::SeqInput { x: rows, steps, batch: 1, init: None, masks: None };
        let logits = learner.logits(&input, HeadRows::All).to_vec();
        let last = &logits[(steps - 1) * N_CUES..steps * N_CUES];
        let mut p = [0.0f32; N_CUES];
        agents::policy::softmax(last, &mut p);
        sum += f64::from(p[labels[steps - 1] as usize]);
        count += 1;
        assert_eq!(rows.len(), steps * width);
    }
    let mean = sum / count as f64;
    assert!((mean - 0.7).abs() < 0.1, "the learner gives the expert's action {mean:.3} at the query");
}

#[test]
fn a_checkpoint_with_distributions_resumes_exactly_and_a_hard_label_run_refuses_it() {
    let expert = || CueExpert { confidence: Some(0.8), ..CueExpert::default() };
    let config = DaggerConfig { targets: Targets::Distribution, ..small(HistoryLen::Window(16)) };
    let make = |config: DaggerConfig| {
        Dagger::new(config, 8, Box::new(|| CueRecall::new(N_CUES, DELAY)), expert()).unwrap()
    };
    let mut straight = make(config.clone());
    for _ in 0..3 {
        straight.iterate().unwrap();
    }
    let mut first = make(config.clone());
    for _ in 0..2 {
        first.iterate().unwrap();
    }
    let bytes = first.checkpoint().unwrap().to_bytes().unwrap();
    let mut resumed = make(config.clone());
    resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    resumed.iterate().unwrap();
    assert_eq!(policy_bits(&resumed), policy_bits(&straight));
    assert_eq!(resumed.dataset(), straight.dataset());
    let mut hard = make(DaggerConfig { targets: Targets::Action, ..config });
    assert!(hard.restore(&Checkpoint::from_bytes(&bytes).unwrap()).is_err());
}

/// The state head's prediction at every decision of `episode` of the learner's dataset,
/// read through the window the learner reads there.
fn state_predictions(t: &Dagger<CueRecall, CueExpert>, episode: usize, window: usize) -> Vec<Vec<f32>> {
    let mut net = t.learner().net().clone();
    let head = net.head_index(agents::models::STATE_HEAD).unwrap();
    let d = t.dataset();
    let (rows, labels) = d.episode(episode);
    let width = d.width();
    (0..labels.len())
        .map(|end| {
            let start = (end + 1).saturating_sub(window);
            let steps = end + 1 - start;
            net.forward_seq(&rows[start * width..(end + 1) * width], steps, 1, None, None, HeadRows::Last);
            net.seq_output(head).to_vec()
        })
        .collect()
}

#[test]
fn the_state_head_learns_the_posterior_mean_of_the_privileged_features() {
    // With a 3-step window the cue is in view for the first 3 decisions only. The state head
    // is trained on the true cue (one-hot) at every step, so its best prediction is the cue
    // while the window shows it and the prior (1/4 each) once it has left the window.
    let config = DaggerConfig { state_prediction: 1.0, ..small(HistoryLen::Window(3)) };
    let mut t = trainer(config, 2);
    for _ in 0..30 {
        t.iterate().unwrap();
    }
    assert_eq!(t.dataset().privileged_width(), Some(N_CUES + 1));
    let (mut seen, mut unseen) = (Vec::new(), Vec::new());
    for e in 0..40 {
        let whole = agents::dagger::Unit { episode: e as u32, end: (DELAY + 1) as u32 };
        let privileged = t.dataset().window_privileged(HistoryLen::Full, whole).unwrap();
        let cue = privileged[..N_CUES].iter().position(|&v| v == 1.0).unwrap();
        for (step, p) in state_predictions(&t, e, 3).iter().enumerate() {
            if step < 3 {
                seen.push(f64::from(p[cue]));
            } else {
                unseen.push(f64::from(p[cue]));
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&seen) > 0.9, "the cue in view is predicted at {:.3}", mean(&seen));
    assert!((mean(&unseen) - 0.25).abs() < 0.05, "the cue out of view is predicted at {:.3}", mean(&unseen));
}

#[test]
fn a_checkpoint_with_privileged_features_resumes_exactly_and_the_policy_reads_without_the_head() {
    let config = DaggerConfig { state_prediction: 0.5, ..small(HistoryLen::Window(16)) };
    let mut straight = trainer(config.clone(), 6);
    for _ in 0..3 {
        straight.iterate().unwrap();
    }
    let mut first = trainer(config.clone(), 6);
    for _ in 0..2 {
        first.iterate().unwrap();
    }
    let bytes = first.checkpoint().unwrap().to_bytes().unwrap();
    let mut resumed = trainer(config.clone(), 6);
    resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    resumed.iterate().unwrap();
    assert_eq!(policy_bits(&resumed), policy_bits(&straight));
    assert_eq!(resumed.dataset(), straight.dataset());
    let mut without = trainer(DaggerConfig { state_prediction: 0.0, ..config }, 6);
    assert!(without.restore(&Checkpoint::from_bytes(&bytes).unwrap()).is_err());
    // A policy of the plain shape reads the learner's policy parameters by name and acts
    // exactly as the learner with its state head does.
    let ck = straight.checkpoint().unwrap();
    let shape = small(HistoryLen::Window(16)).shape(N_CUES + 1, N_CUES);
    let mut plain =
        LstmPolicy::new(&shape, &mut rl_core::seed::rng_from_seed(0), agents::kernels::Backend::Auto)
            .unwrap();
    ck.load_params(&format!("{}/learner", agents::dagger::PREFIX), plain.net_mut().params_mut()).unwrap();
    let mut with_head = straight.learner().clone();
    let (rows, labels) = straight.dataset().episode(0);
    let input = SeqInput { x: rows, steps: labels.len(), batch: 1, init: None, masks: None };
    assert_eq!(
        plain.logits(&input, HeadRows::All).to_vec(),
        with_head.logits(&input, HeadRows::All).to_vec()
    );
}
