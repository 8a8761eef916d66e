//! The recorded update sequences the belief benches replay: the 9,119 steps of the golden
//! file (150 episodes of 10 behaviour policies), and a cursor that runs any number of updates
//! over them, resetting (untimed) at episode starts. `belief.rs` (criterion) and `gate.rs`
//! (the benchmark gate's pairs) share them.

use std::time::Duration;

use belief::FingerBelief;
use belief::golden::parse_episode;
use finger_sim::{Action, FingerEnv, FingerObs};

#[derive(Clone, Copy, Debug)]
pub struct Update {
    pub prev: FingerObs,
    pub action: Action,
    pub next: FingerObs,
    pub terminated: bool,
}

pub struct Episode {
    pub start: FingerObs,
    pub updates: Vec<Update>,
    /// Support size before each update (for the floor).
    pub support_before: Vec<usize>,
}

pub fn recorded_episodes() -> Vec<Episode> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/golden/finger_golden_a.jsonl");
    let text = std::fs::read_to_string(path).expect("the golden file is in the repository");
    let mut out = Vec::new();
    for line in text.lines() {
        let ep = parse_episode(line).expect("golden line parses");
        let mut env = FingerEnv::new();
        let start = env.reset_to(ep.start).expect("golden start is legal");
        let mut belief = FingerBelief::new(start).expect("start observation is valid");
        let mut updates = Vec::new();
        let mut support_before = Vec::new();
        for st in &ep.steps {
            let prev = env.obs();
            let step = env.step_action(st.a).expect("golden step is legal");
            let u = Update { prev, action: st.a, next: step.obs, terminated: step.terminated };
            support_before.push(belief.support_len());
            belief.update(u.prev, u.action, u.next, u.terminated).expect("golden observation is possible");
            updates.push(u);
        }
        out.push(Episode { start, updates, support_before });
    }
    out
}

/// Runs `iters` updates from a cursor over the episodes, resetting (untimed) at episode starts;
/// `now` is the clock the updates are timed on.
#[derive(Default)]
pub struct Cursor {
    episode: usize,
    step: usize,
}

impl Cursor {
    pub fn run<S, R, U>(
        &mut self,
        episodes: &[Episode],
        iters: u64,
        state: &mut S,
        mut reset: R,
        mut update: U,
        now: fn() -> Duration,
    ) -> Duration
    where
        R: FnMut(&mut S, &Episode),
        U: FnMut(&mut S, &Episode, usize),
    {
        let mut left = iters;
        let mut elapsed = Duration::ZERO;
        while left > 0 {
            let ep = &episodes[self.episode];
            if self.step == 0 {
                reset(state, ep);
            }
            let n = (ep.updates.len() - self.step).min(left as usize);
            let t0 = now();
            for k in self.step..self.step + n {
                update(state, ep, k);
            }
            elapsed += now().saturating_sub(t0);
            left -= n as u64;
            self.step += n;
            if self.step == ep.updates.len() {
                self.step = 0;
                self.episode = (self.episode + 1) % episodes.len();
            }
        }
        elapsed
    }
}
