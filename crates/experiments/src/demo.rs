//! `experiments demo`: one episode of the scripted sweep, printed step by step with the size of
//! the exact belief's support, and a small map of the belief at the start and at the end.
//!
//! The scripted policy is the classic solution of the domain: sweep left with a soft finger
//! to the wall, sweep right, and push (stiff, rightwards) on the second bump met. It needs no
//! learning, so the demo shows the domain itself.

use anyhow::{Result, bail};
use belief::{BeliefEnv, FingerBelief};
use experiments::scripted::Sweep;
use finger_sim::BumpPair;
use rl_core::Env;

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Seed of the episode's start state.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// The belief as a small map, rows `x_l` and columns `x_r` over the box that holds the support
/// and the true bumps, each character a block of at most 2 × 2 cells (so that the map stays
/// within 18 lines): `X` the block of the true bumps, `#` `+` `-` `:` the largest probability
/// in the block relative to the largest overall (above 3/4, 1/2, 1/4, 0), `.` legal pairs the
/// belief has ruled out.
fn belief_map(belief: &FingerBelief, truth: BumpPair) -> String {
    let cells: Vec<(BumpPair, f64)> = belief.support().collect();
    let max = cells.iter().map(|c| c.1).fold(0.0, f64::max);
    let (mut l0, mut l1, mut r0, mut r1) = (truth.left, truth.left, truth.right, truth.right);
    for (p, _) in &cells {
        (l0, l1, r0, r1) = (l0.min(p.left), l1.max(p.left), r0.min(p.right), r1.max(p.right));
    }
    let block = if (l1 - l0).max(r1 - r0) >= 18 { 2 } else { 1 };
    let mut out = format!(
        "belief: {} cells; rows x_l {l0}..={l1}, columns x_r {r0}..={r1}, {block} x {block} cells per character\n",
        cells.len()
    );
    for l in (l0..=l1).step_by(block) {
        out.push_str(&format!("{l:>4} "));
        for r in (r0..=r1).step_by(block) {
            let pairs: Vec<BumpPair> = (l..(l + block as u8).min(l1 + 1))
                .flat_map(|bl| {
                    (r..(r + block as u8).min(r1 + 1)).map(move |br| BumpPair { left: bl, right: br })
                })
                .collect();
            let p = pairs.iter().map(|&q| belief.prob(q)).fold(0.0, f64::max);
            out.push(match p / max {
                _ if pairs.contains(&truth) && belief.prob(truth) > 0.0 => 'X',
                x if x > 0.75 => '#',
                x if x > 0.5 => '+',
                x if x > 0.25 => '-',
                x if x > 0.0 => ':',
                _ if pairs.iter().any(|q| q.is_legal()) => '.',
                _ => ' ',
            });
        }
        out.push('\n');
    }
    out
}

pub fn run(args: &DemoArgs) -> Result<()> {
    let mut env = BeliefEnv::new();
    let mut obs = env.reset(Some(args.seed))?;
    let s = env.sim().state();
    println!("start: cart {}, bumps (hidden) left {} right {}", s.cart, s.bumps.left, s.bumps.right);
    print!("{}", belief_map(env.belief(), s.bumps));
    let mut policy = Sweep::default();
    loop {
        let a = policy.act(obs.theta, obs.cart);
        let step = env.step_action(a)?;
        println!(
            "t={:>3} {:<9} -> theta {:<4} cart {:>2}   belief support {:>3}",
            env.sim().steps(),
            format!("{a:?}"),
            format!("{:?}", step.obs.theta),
            step.obs.cart,
            env.belief().support_len()
        );
        obs = step.obs;
        if step.terminated || step.truncated {
            let outcome = if step.reward > 0.0 {
                "success"
            } else if step.terminated {
                "fail"
            } else {
                "timeout"
            };
            print!("{}", belief_map(env.belief(), env.sim().state().bumps));
            println!("{outcome} after {} steps", env.sim().steps());
            if step.reward <= 0.0 {
                bail!("the scripted sweep did not succeed");
            }
            return Ok(());
        }
    }
}
