//! DRQN on environments with known answers: it learns to recall a cue only memory can recall
//! (and cannot with a one-step window), every transition of a sampled sequence carries its
//! own TD loss (checked against a brute-force per-step loss from per-prefix forward passes),
//! the targets read the target network at the online network's argmax one step later in the
//! same unroll, episode ends inside a sequence are masked and terminal transitions do not
//! bootstrap, truncation bootstraps and termination does not, a run is bit-reproducible from
//! its seed, a restored checkpoint (replay buffer included) continues it exactly, and with
//! validation on the run returns its best iterate after a later one collapses.

mod memory_envs;

use agents::drqn::{Drqn, DrqnConfig, SequenceBatch};
use agents::history::HistoryLen;
use agents::nn::HeadRows;
use agents::trainer::Trainer;
use agents::{Checkpoint, LstmQNet, SeqInput};
use memory_envs::{CueRecall, Endless};

fn small(history: HistoryLen) -> DrqnConfig {
    DrqnConfig {
        history,
        lstm_hidden: 32,
        q_hidden: vec![32],
        lr: 1e-3,
        envs: 16,
        learning_starts: 500,
        train_every: 8,
        target_update_every: 50,
        replay_capacity: 20_000,
        epsilon_decay_steps: 10_000,
        ..DrqnConfig::default()
    }
}

fn recall_trainer(config: DrqnConfig, seed: u64) -> Drqn<CueRecall> {
    Drqn::new(config, seed, Box::new(|| CueRecall::new(4, 4))).unwrap()
}

fn recall(history: HistoryLen, steps: u64) -> (f64, f64) {
    let mut t = recall_trainer(small(history), 1);
    let before = t.evaluate(400, 7, true).unwrap().success_rate;
    t.train_until(steps, &mut |_| {}).unwrap();
    (before, t.evaluate(400, 7, true).unwrap().success_rate)
}

#[test]
fn learns_to_recall_one_of_four_cues() {
    for history in [HistoryLen::Window(16), HistoryLen::Full] {
        let (before, after) = recall(history, 5_000);
        assert!(before < 0.5, "{history:?}: the untrained net already recalls: {before}");
        assert!(after >= 0.98, "{history:?}: recall {after}");
    }
}

#[test]
fn a_one_step_window_cannot_recall() {
    let (_, after) = recall(HistoryLen::Window(1), 5_000);
    assert!(after < 0.4, "recall {after} without memory (chance is 0.25)");
}

fn q_of(net: &mut LstmQNet, window: &[f32], width: usize) -> Vec<f32> {
    let input = SeqInput { x: window, steps: window.len() / width, batch: 1, init: None, masks: None };
    net.q_values(&input, HeadRows::Last).to_vec()
}

fn argmax(v: &[f32]) -> usize {
    (0..v.len()).fold(0, |b, i| if v[i] > v[b] { i } else { b })
}

/// `Q` at every step of a zero-state forward pass over `seq` (`[len, width]`).
fn q_all(net: &mut LstmQNet, seq: &[f32], width: usize) -> Vec<f32> {
    let input = SeqInput { x: seq, steps: seq.len() / width, batch: 1, init: None, masks: None };
    net.q_values(&input, HeadRows::All).to_vec()
}

/// The checks on a batch's layout: each sequence holds its transitions from its first row
/// (no burn-in here) up to one row before its end, nothing after, and a terminal transition
/// is its sequence's last.
fn check_layout(b: &SequenceBatch) {
    for j in 0..b.batch {
        let len = b.lens[j];
        assert!(len >= 2 && len <= b.steps, "sequence {j}: {len} rows of {}", b.steps);
        for k in 0..b.steps {
            let r = k * b.batch + j;
            let want = if k + 1 < len { 1.0 } else { 0.0 };
            assert_eq!(b.weights[r], want, "sequence {j} step {k} of {len}");
            if b.terminal[r] {
                assert_eq!(k + 2, len, "sequence {j}: a terminal transition at step {k} is not its last");
            }
        }
    }
}

#[test]
fn a_soft_target_moves_a_fraction_of_the_way_after_every_update() {
    let tau = 0.25;
    // Eight environments: one tick of the environments is one update's `train_every` (8).
    let config = DrqnConfig { target_tau: tau, envs: 8, ..small(HistoryLen::Window(16)) };
    let mut t = recall_trainer(config, 4);
    t.train_until(1_000, &mut |_| {}).unwrap();
    let params = |n: &LstmQNet| n.net().params().as_slice().to_vec();
    let (updates, before) = (t.updates(), params(t.target()));
    assert!(updates > 0);
    // One more update (train_every steps).
    t.train_until(t.env_steps() + 8, &mut |_| {}).unwrap();
    assert_eq!(t.updates(), updates + 1);
    let (online, after) = (params(t.online()), params(t.target()));
    let mut moved = 0;
    for ((b, o), a) in before.iter().zip(&online).zip(&after) {
        assert_eq!(*a, b + tau * (o - b));
        moved += usize::from(a != b);
    }
    assert!(moved > before.len() / 2, "only {moved} of {} target parameters moved", before.len());
    // With hard syncs the target stays put between syncs (every 50 updates in `small`).
    let mut hard = recall_trainer(DrqnConfig { envs: 8, ..small(HistoryLen::Window(16)) }, 4);
    hard.train_until(1_000, &mut |_| {}).unwrap();
    let before = params(hard.target());
    hard.train_until(hard.env_steps() + 8, &mut |_| {}).unwrap();
    assert!(!hard.updates().is_multiple_of(50));
    assert_eq!(params(hard.target()), before);
    assert!(DrqnConfig { target_tau: 1.5, ..DrqnConfig::default() }.validate().is_err());
}

#[test]
fn targets_read_the_target_network_at_the_online_argmax_one_step_later() {
    // The target network is never synchronised, so it stays at its initial weights while
    // the online one trains: the two disagree, and the targets say which was read.
    let config = DrqnConfig { target_update_every: u64::MAX, gamma: 0.9, ..small(HistoryLen::Window(16)) };
    let mut t = recall_trainer(config.clone(), 4);
    t.train_until(2_000, &mut |_| {}).unwrap();
    let (mut online, mut target) = (t.online().clone(), t.target().clone());
    let b = t.peek_batch();
    check_layout(&b);
    let width = 5 + 4;
    let (mut double, mut terminal, mut differs_from_online, mut differs_from_max_target) = (0, 0, 0, 0);
    for j in 0..b.batch {
        let seq = b.sequence(j);
        // Brute force: each next history `h'` as its own forward pass over the prefix.
        for k in 0..b.lens[j] - 1 {
            let r = k * b.batch + j;
            let prefix = &seq[..(k + 2) * width];
            let q_on = q_of(&mut online, prefix, width);
            let q_tg = q_of(&mut target, prefix, width);
            let want = if b.terminal[r] { b.rewards[r] } else { b.rewards[r] + 0.9 * q_tg[argmax(&q_on)] };
            assert!((b.targets[r] - want).abs() < 1e-5, "row {r}: target {} want {want}", b.targets[r]);
            if b.terminal[r] {
                terminal += 1;
            } else {
                double += 1;
                let online_max = b.rewards[r] + 0.9 * q_on[argmax(&q_on)];
                let target_max = b.rewards[r] + 0.9 * q_tg[argmax(&q_tg)];
                differs_from_online += usize::from((b.targets[r] - online_max).abs() > 1e-3);
                differs_from_max_target += usize::from((b.targets[r] - target_max).abs() > 1e-3);
            }
        }
    }
    // The check above would pass for any of the three rules if the networks agreed.
    assert!(
        double > 0 && terminal > 0 && differs_from_online > 0 && differs_from_max_target > 0,
        "{double} {terminal} {differs_from_online} {differs_from_max_target}"
    );
    // The sampling stream was not consumed: the run continues as if nothing was asked.
    let mut twin = recall_trainer(config, 4);
    twin.train_until(2_000, &mut |_| {}).unwrap();
    t.train_until(3_000, &mut |_| {}).unwrap();
    twin.train_until(3_000, &mut |_| {}).unwrap();
    assert_eq!(params(t.online()), params(twin.online()));
}

fn huber(x: f64) -> f64 {
    if x.abs() <= 1.0 { 0.5 * x * x } else { x.abs() - 0.5 }
}

fn grad_norm(t: &Drqn<CueRecall>) -> f64 {
    t.online().net().grads().as_slice().iter().map(|&g| f64::from(g) * f64::from(g)).sum::<f64>().sqrt()
}

#[test]
fn the_loss_is_the_mean_huber_error_over_every_step_of_every_sequence() {
    // Sequences longer than CueRecall's 6-step episodes, and burn-in on the longer episodes
    // of a delay-12 recall (14 steps): every sequence ends inside its window with an episode
    // end, some start after a burn-in.
    for (delay, burn_in, history) in
        [(4, 0, HistoryLen::Window(16)), (12, 0, HistoryLen::Window(16)), (12, 3, HistoryLen::Full)]
    {
        let config = DrqnConfig { sequence_len: 8, burn_in, ..small(history) };
        let mut t = Drqn::new(config, 3, Box::new(move || CueRecall::new(4, delay))).unwrap();
        t.train_until(1_500, &mut |_| {}).unwrap();
        let mut b = t.peek_batch();
        let mut online = t.online().clone();
        let width = 5 + 4;
        // Make the targets of this test's own choosing, so that each step's error is known.
        for (i, target) in b.targets.iter_mut().enumerate() {
            *target = (i % 7) as f32 * 0.4 - 1.0;
        }
        let (mut sum, mut count, mut burned) = (0.0f64, 0.0f64, 0);
        for j in 0..b.batch {
            let seq = b.sequence(j);
            let q = q_all(&mut online, &seq, width);
            for k in 0..b.lens[j] {
                let r = k * b.batch + j;
                if b.weights[r] == 0.0 {
                    // Burn-in rows come first, the final input last; nothing between.
                    assert!(k + 1 == b.lens[j] || k < burn_in, "delay {delay}: an unweighted row {k} inside");
                    burned += usize::from(k + 1 < b.lens[j]);
                    continue;
                }
                let x = f64::from(q[k * 4 + b.actions[r]]) - f64::from(b.targets[r]);
                sum += huber(x);
                count += 1.0;
            }
        }
        assert_eq!(burned > 0, burn_in > 0, "delay {delay} burn-in {burn_in}");
        let stats = t.loss_on(&b);
        let want = sum / count;
        assert!(
            (f64::from(stats.loss) - want).abs() < 1e-5 * want.max(1.0),
            "loss {} want {want}",
            stats.loss
        );
    }
}

#[test]
fn an_early_step_of_a_sequence_gets_a_gradient_and_a_masked_row_does_not() {
    let config = DrqnConfig { batch_size: 4, ..small(HistoryLen::Window(16)) };
    let mut t = recall_trainer(config, 6);
    t.train_until(1_000, &mut |_| {}).unwrap();
    let mut b = t.peek_batch();
    let mut online = t.online().clone();
    // Targets equal to the online Q of every taken action: zero loss, zero gradient.
    let input = SeqInput { x: &b.x, steps: b.steps, batch: b.batch, init: None, masks: None };
    let q = online.q_values(&input, HeadRows::All).to_vec();
    for r in 0..b.targets.len() {
        b.targets[r] = q[r * 4 + b.actions[r]];
    }
    assert_eq!(t.loss_on(&b).loss, 0.0);
    assert_eq!(grad_norm(&t), 0.0);
    // A wrong target on a masked row (past sequence 0's end) changes nothing.
    let mut masked = b.clone();
    let past = (b.lens[0]..b.steps).next().unwrap_or(b.lens[0] - 1);
    masked.targets[past * b.batch] += 5.0;
    assert_eq!(t.loss_on(&masked).loss, 0.0);
    assert_eq!(grad_norm(&t), 0.0);
    // A wrong target on the first step of sequence 0 only: a loss and a gradient.
    let mut early = b.clone();
    early.targets[0] += 0.5;
    let stats = t.loss_on(&early);
    assert!(stats.loss > 0.0 && grad_norm(&t) > 0.0, "loss {} grad {}", stats.loss, grad_norm(&t));
}

#[test]
fn truncation_bootstraps_and_termination_does_not() {
    // Reward 1 on each of 10 steps, γ = 0.9: Q(h_0, ·) is 10 when the 10th step truncates,
    // (1 − 0.9^10) / 0.1 = 6.51 when it terminates.
    for (terminates, want) in [(false, 10.0f32), (true, 6.513)] {
        let config = DrqnConfig { gamma: 0.9, target_update_every: 50, ..small(HistoryLen::Window(16)) };
        let mut t = Drqn::new(config, 2, Box::new(move || Endless::new(10, terminates))).unwrap();
        t.train_until(20_000, &mut |_| {}).unwrap();
        let mut net = t.online().clone();
        let first = [1.0f32, 0.0, 0.0];
        for q in q_of(&mut net, &first, 3) {
            assert!((q - want).abs() < 0.7, "terminates {terminates}: Q(h_0) = {q}, want {want}");
        }
    }
}

fn params(q: &LstmQNet) -> Vec<u32> {
    q.net().params().as_slice().iter().map(|x| x.to_bits()).collect()
}

#[test]
fn one_seed_gives_one_run_bit_for_bit() {
    for history in [HistoryLen::Window(16), HistoryLen::Full] {
        let run = |seed| {
            let mut t = recall_trainer(small(history), seed);
            t.train_until(2_000, &mut |_| {}).unwrap();
            let m: Vec<u64> = t.take_metrics().iter().map(|x| x.to_bits()).collect();
            (params(t.online()), params(t.target()), m, t.evaluate(50, 1, false).unwrap())
        };
        let (a, b, c) = (run(5), run(5), run(6));
        assert_eq!(a, b, "{history:?}");
        assert_ne!(a.0, c.0, "{history:?}");
    }
}

#[test]
fn a_restored_checkpoint_continues_the_run_exactly() {
    for history in [HistoryLen::Window(16), HistoryLen::Full] {
        let mut straight = recall_trainer(small(history), 9);
        straight.train_until(3_200, &mut |_| {}).unwrap();
        let mut first = recall_trainer(small(history), 9);
        // 1,504 steps: 94 decisions per environment, mid-episode (episodes are 6 steps).
        first.train_until(1_504, &mut |_| {}).unwrap();
        assert!(first.replay().transitions() > 0 && first.updates() > 0);
        let bytes = first.checkpoint().unwrap().to_bytes().unwrap();
        drop(first);
        let mut resumed = recall_trainer(small(history), 9);
        resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
        resumed.train_until(3_200, &mut |_| {}).unwrap();
        assert_eq!(params(resumed.online()), params(straight.online()), "{history:?}");
        assert_eq!(params(resumed.target()), params(straight.target()), "{history:?}");
        assert_eq!(resumed.evaluate(50, 2, false).unwrap(), straight.evaluate(50, 2, false).unwrap());
    }
}

#[test]
fn a_corrupted_replay_buffer_is_refused() {
    let mut t = recall_trainer(small(HistoryLen::Window(16)), 1);
    t.train_until(800, &mut |_| {}).unwrap();
    let mut ck = t.checkpoint().unwrap();
    let (_, mut acts) = ck.tensor("drqn/replay/actions").unwrap();
    acts[3] = 7.0; // not an action of a 4-action environment
    ck.put_tensor("drqn/replay/actions", &[acts.len()], &acts);
    let mut fresh = recall_trainer(small(HistoryLen::Window(16)), 1);
    let err = fresh.restore(&ck).unwrap_err().to_string();
    assert!(err.contains("not an action"), "{err}");
    assert_eq!(fresh.env_steps(), 0);
}

#[test]
fn impossible_configs_are_refused_by_name() {
    let bad = |c: DrqnConfig| Drqn::new(c, 0, Box::new(|| CueRecall::new(2, 4))).unwrap_err().to_string();
    assert!(bad(DrqnConfig { batch_size: 0, ..DrqnConfig::default() }).contains("drqn.batch_size"));
    assert!(bad(DrqnConfig { epsilon_end: 1.5, ..DrqnConfig::default() }).contains("drqn.epsilon_end"));
    assert!(bad(DrqnConfig { train_every: 0, ..DrqnConfig::default() }).contains("drqn.train_every"));
    assert!(bad(DrqnConfig { lr: -1.0, ..DrqnConfig::default() }).contains("drqn.lr"));
    assert!(bad(DrqnConfig { sequence_len: 0, ..DrqnConfig::default() }).contains("drqn.sequence_len"));
    let no_episodes = DrqnConfig { validation_every: 100, validation_episodes: 0, ..DrqnConfig::default() };
    assert!(bad(no_episodes).contains("drqn.validation_episodes"));
}

fn metric(t: &mut Drqn<CueRecall>, name: &str) -> f64 {
    let names = t.metric_names();
    t.take_metrics()[names.iter().position(|m| m == name).unwrap()]
}

#[test]
fn with_validation_the_run_returns_its_best_iterate() {
    let config =
        DrqnConfig { validation_every: 500, validation_episodes: 100, ..small(HistoryLen::Window(16)) };
    let mut t = recall_trainer(config.clone(), 1);
    let mut target = 0;
    while target < 8_000 {
        target += 500;
        t.train_until(target, &mut |_| {}).unwrap();
        if metric(&mut t, "charts/validation_success") == 1.0 {
            break;
        }
    }
    let good = t.best_step().expect("validated");
    assert_eq!(good, t.env_steps(), "a perfect iterate is the best");
    assert_eq!(params(t.policy()), params(t.online()));
    let good_bits = params(t.policy());
    // The same run after a collapse: every online parameter zeroed (Q is 0 everywhere, so the
    // greedy action is always the first, right a quarter of the time), and a learning rate
    // too small to recover in a few hundred steps.
    let mut ck = t.checkpoint().unwrap();
    for name in
        ck.tensor_names().filter(|n| n.starts_with("drqn/online/")).map(String::from).collect::<Vec<_>>()
    {
        let (shape, v) = ck.tensor(&name).unwrap();
        ck.put_tensor(&name, &shape, &vec![0.0; v.len()]);
    }
    let bytes = ck.to_bytes().unwrap();
    let stalled = DrqnConfig { lr: 1e-9, ..config };
    let mut w = recall_trainer(stalled.clone(), 1);
    w.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    assert_eq!(params(w.policy()), good_bits, "the best iterate survives a checkpoint");
    let next = w.env_steps() + 600;
    w.train_until(next, &mut |_| {}).unwrap();
    let later = metric(&mut w, "charts/validation_success");
    assert!(later < 0.5, "the zeroed network validates at {later}");
    assert_eq!(w.best_step(), Some(good));
    assert_eq!(params(w.policy()), good_bits, "the returned network is not the best iterate");
    assert_ne!(params(w.online()), good_bits);
    // `evaluate` plays the returned network, on any evaluation stream.
    let returned = w.evaluate(400, 1234, true).unwrap().success_rate;
    assert!(returned >= 0.98, "the best iterate evaluates at {returned}");
    // The checkpoint's `drqn/policy` (what a policy loader reads) is the best iterate, and a
    // resumed run continues exactly.
    let ck = w.checkpoint().unwrap();
    let mut loaded = w.policy().clone();
    ck.load_params("drqn/policy", loaded.net_mut().params_mut()).unwrap();
    assert_eq!(params(&loaded), good_bits);
    let bytes = ck.to_bytes().unwrap();
    let mut resumed = recall_trainer(stalled, 1);
    resumed.restore(&Checkpoint::from_bytes(&bytes).unwrap()).unwrap();
    assert_eq!(resumed.best_step(), Some(good));
    let next = w.env_steps() + 600;
    w.train_until(next, &mut |_| {}).unwrap();
    resumed.train_until(next, &mut |_| {}).unwrap();
    assert_eq!(params(resumed.online()), params(w.online()), "weights differ after resuming");
    assert_eq!(params(resumed.policy()), params(w.policy()));
}

#[test]
fn without_validation_the_online_network_is_returned() {
    let mut t = recall_trainer(small(HistoryLen::Window(16)), 3);
    t.train_until(1_000, &mut |_| {}).unwrap();
    assert_eq!(t.best_step(), None);
    assert!(metric(&mut t, "charts/validation_success").is_nan());
    let ck = t.checkpoint().unwrap();
    let mut loaded = t.online().clone();
    ck.load_params("drqn/policy", loaded.net_mut().params_mut()).unwrap();
    assert_eq!(params(&loaded), params(t.online()));
}

#[test]
fn validation_changes_nothing_in_training() {
    let plain = small(HistoryLen::Window(16));
    let validated = DrqnConfig { validation_every: 400, validation_episodes: 20, ..plain.clone() };
    let (mut a, mut b) = (recall_trainer(plain, 4), recall_trainer(validated, 4));
    a.train_until(2_400, &mut |_| {}).unwrap();
    b.train_until(2_400, &mut |_| {}).unwrap();
    assert!(b.best_step().is_some());
    assert_eq!(params(a.online()), params(b.online()));
    assert_eq!(params(a.target()), params(b.target()));
}

#[test]
fn a_value_range_clips_every_target_into_it() {
    let range = [0.0f32, 0.05];
    let config = DrqnConfig {
        target_update_every: u64::MAX,
        gamma: 0.9,
        value_range: Some(range),
        ..small(HistoryLen::Window(16))
    };
    let mut t = recall_trainer(config, 4);
    t.train_until(2_000, &mut |_| {}).unwrap();
    let (mut online, mut target) = (t.online().clone(), t.target().clone());
    let b = t.peek_batch();
    let width = 5 + 4;
    let mut clipped = 0;
    for j in 0..b.batch {
        let seq = b.sequence(j);
        for k in 0..b.lens[j] - 1 {
            let r = k * b.batch + j;
            let prefix = &seq[..(k + 2) * width];
            let q_on = q_of(&mut online, prefix, width);
            let q_tg = q_of(&mut target, prefix, width);
            let raw = if b.terminal[r] { b.rewards[r] } else { b.rewards[r] + 0.9 * q_tg[argmax(&q_on)] };
            let want = raw.clamp(range[0], range[1]);
            assert!((b.targets[r] - want).abs() < 1e-5, "row {r}: target {} want {want}", b.targets[r]);
            clipped += usize::from(raw != want);
        }
    }
    assert!(clipped > 0, "no target fell outside the range, so the clip was not tested");
    assert!(DrqnConfig { value_range: Some([1.0, 0.0]), ..DrqnConfig::default() }.validate().is_err());
}
