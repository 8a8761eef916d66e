//! Padded, masked batches of history windows give each row exactly what its own window alone
//! gives: the padding never reaches the output.

use agents::history::{History, write_batch};
use agents::kernels::Backend;
use agents::nn::HeadRows;
use agents::{LstmPolicy, RecurrentShape, SeqInput};
use rl_core::seed;

#[test]
fn padding_does_not_reach_the_output() {
    let shape = RecurrentShape { hidden: 16, head_hidden: vec![16], ..RecurrentShape::default() };
    let mut net = LstmPolicy::new(&shape, &mut seed::rng(5, &[seed::streams::INIT]), Backend::Auto).unwrap();
    let mut rng = seed::rng(6, &[]);
    // The initial LSTM biases are zero, and a zero state fed zero inputs stays zero: perturb
    // every parameter so that padding would show if the masks did not erase it.
    for p in net.net_mut().params_mut().as_mut_slice() {
        *p += 0.2 * (seed::unit_f32(&mut rng) - 0.5);
    }
    let mut histories = Vec::new();
    for len in [5usize, 1, 3, 16] {
        let mut h = History::new(2, 4, 16);
        let obs = |rng: &mut seed::Pcg64| [seed::unit_f32(rng), seed::unit_f32(rng)];
        h.reset(&obs(&mut rng));
        for _ in 1..len {
            let a = seed::below(&mut rng, 4) as usize;
            h.push(a, &obs(&mut rng));
        }
        histories.push(h);
    }
    let width = histories[0].width();
    let windows: Vec<&[f32]> = histories.iter().map(|h| h.window(Some(16))).collect();
    let steps = 16;
    let mut x = vec![0.0; steps * windows.len() * width];
    let mut masks = vec![0.0; steps * windows.len()];
    assert!(write_batch(&windows, width, steps, &mut x, &mut masks));
    let input = SeqInput { x: &x, steps, batch: windows.len(), init: None, masks: Some(&masks) };
    let batched = net.logits(&input, HeadRows::Last).to_vec();
    for (b, w) in windows.iter().enumerate() {
        let alone = SeqInput { x: w, steps: w.len() / width, batch: 1, init: None, masks: None };
        let own = net.logits(&alone, HeadRows::Last).to_vec();
        for (i, (p, q)) in batched[b * 4..(b + 1) * 4].iter().zip(&own).enumerate() {
            assert!((p - q).abs() <= 1e-5 * (1.0 + q.abs()), "row {b}, logit {i}: {p} vs {q}");
        }
    }
}
