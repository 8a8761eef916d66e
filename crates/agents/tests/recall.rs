//! A task only a recurrent net can solve: a cue (one of 4) is shown on the first of 8 steps,
//! then only noise; on the last step a query flag asks for the cue. A memoryless policy on
//! the last input is at chance (25 %). The LSTM policy, trained with cross-entropy on the last
//! step of each window (the BC/DAgger update), must reach ≥ 99 % on fresh sequences, within
//! a few seconds of a release build. (Seeds 1–8 all pass within 2.5 s here; at 10 steps some
//! seeds plateau for thousands of updates, in PyTorch too: the forget gate starts at σ(0) = ½.)

use agents::kernels::Backend;
use agents::nn::{HeadRows, LstmState};
use agents::{Adam, AdamConfig, LstmPolicy, Optimizer, RecurrentShape, SeqInput, policy};
use rand_pcg::Pcg64;
use rl_core::seed;

const STEPS: usize = 8;
const N_CUES: usize = 4;

/// A batch of sequences `[STEPS, batch, 6]`: dims 0..4 the cue one-hot at step 0, dim 4 noise
/// in `[0, 1)` at every step, dim 5 the query flag at the last step.
fn batch(rng: &mut Pcg64, batch: usize) -> (Vec<f32>, Vec<usize>) {
    let mut x = vec![0.0f32; STEPS * batch * 6];
    let cues: Vec<usize> = (0..batch).map(|_| seed::below(rng, N_CUES as u64) as usize).collect();
    for t in 0..STEPS {
        for (b, &cue) in cues.iter().enumerate() {
            let row = &mut x[(t * batch + b) * 6..(t * batch + b + 1) * 6];
            if t == 0 {
                row[cue] = 1.0;
            }
            row[4] = seed::unit_f32(rng);
            if t == STEPS - 1 {
                row[5] = 1.0;
            }
        }
    }
    (x, cues)
}

/// Trains on the task and returns the greedy accuracy on 1,000 fresh sequences. With
/// `memory == false` the state is reset before every step (all masks 0), which makes the same
/// network memoryless.
fn train_and_evaluate(memory: bool, max_updates: usize) -> (f64, usize) {
    let shape = RecurrentShape { hidden: 32, head_hidden: vec![32], ..RecurrentShape::default() };
    let mut net = LstmPolicy::new(&shape, &mut seed::rng(1, &[seed::streams::INIT]), Backend::Auto).unwrap();
    let mut opt =
        Adam::new(AdamConfig { lr: 3e-3, ..AdamConfig::default() }, net.net().params().as_slice().len())
            .unwrap();
    let mut data = seed::rng(1, &[seed::streams::BATCH]);
    let batch_size = 64;
    let zeros = vec![0.0f32; STEPS * batch_size];
    let masks = (!memory).then_some(&zeros[..]);
    let mut updates = 0;
    while updates < max_updates {
        let (x, y) = batch(&mut data, batch_size);
        let input = SeqInput { x: &x, steps: STEPS, batch: batch_size, init: None, masks };
        let stats = net.bc_loss_and_grad(&input, HeadRows::Last, &y, None);
        let (p, g) = net.net_mut().params_and_grads();
        opt.step(p, g);
        updates += 1;
        if updates % 100 == 0 && stats.accuracy == 1.0 && stats.loss < 0.02 {
            break;
        }
    }
    // Evaluate acting one step at a time with a carried state (the way a DAgger learner runs
    // in the environment), greedily.
    let mut eval = seed::rng(1, &[seed::streams::EVAL]);
    let n = 1000;
    let (x, y) = batch(&mut eval, n);
    let mut state = LstmState::zeros(n, 32);
    let step_masks = vec![0.0f32; n];
    let mut logits = Vec::new();
    for t in 0..STEPS {
        let m = (!memory).then_some(&step_masks[..]);
        logits = net.act(&x[t * n * 6..(t + 1) * n * 6], &mut state, m).to_vec();
    }
    let correct =
        logits.chunks_exact(4).zip(&y).filter(|(row, cue)| policy::argmax(row) == Some(**cue)).count();
    (correct as f64 / n as f64, updates)
}

#[test]
fn lstm_policy_recalls_a_cue_seven_steps_back() {
    let started = std::time::Instant::now();
    let (accuracy, updates) = train_and_evaluate(true, 4000);
    assert!(
        accuracy >= 0.99,
        "recall accuracy {accuracy} after {updates} updates ({:.1} s)",
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn without_memory_the_task_is_at_chance() {
    // The same network and training with the state reset at every step cannot beat guessing:
    // what the recurrent test measures is memory.
    let (accuracy, _) = train_and_evaluate(false, 300);
    assert!(accuracy < 0.35, "memoryless accuracy {accuracy}");
}
