//! [`RockBelief`] against `belief`'s generic [`TabularFilter`], which knows nothing of
//! RockSample: the model written out as tables (every (cell, configuration) state plus the
//! terminal state; observations (cell, reading) plus "ended"), and, for RockSample(4,4), the
//! same model written as a Cassandra `.pomdp` file and read back by `belief::parse_pomdp`.

mod common;

use std::fmt::Write;

use belief::{Csr, TabularFilter, TabularPomdp, parse_pomdp};
use common::{close, rollout, standard};
use rock_sample::{Action, Reading, RockBelief, RockSample, State};

struct Tables {
    model: TabularPomdp,
    rewards: Vec<Vec<f64>>,
}

fn n_states(m: &RockSample) -> usize {
    m.n_cells() * m.n_configs() + 1
}

fn state_index(m: &RockSample, s: Option<State>) -> usize {
    match s {
        Some(s) => m.cell(s.pos) * m.n_configs() + s.rocks as usize,
        None => n_states(m) - 1,
    }
}

fn state_of(m: &RockSample, i: usize) -> Option<State> {
    (i < n_states(m) - 1)
        .then(|| State { pos: m.pos_of_cell(i / m.n_configs()), rocks: (i % m.n_configs()) as u32 })
}

/// Per action and state: the next state, the observation row, the reward.
struct Rows {
    next: Vec<Vec<usize>>,
    obs: Vec<Vec<Vec<(usize, f64)>>>,
    rewards: Vec<Vec<f64>>,
}

fn rows(m: &RockSample) -> Rows {
    let ended = m.n_cells() * 3;
    let actions: Vec<Action> = (0..m.n_actions()).map(|a| Action::from_index(a, m.k()).unwrap()).collect();
    let mut next = Vec::new();
    let mut obs = Vec::new();
    let mut rewards = Vec::new();
    for &a in &actions {
        let mut t = Vec::new();
        let mut o = Vec::new();
        let mut r = Vec::new();
        for i in 0..n_states(m) {
            match state_of(m, i) {
                Some(s) => {
                    let tr = m.transition(s, a);
                    t.push(state_index(m, tr.next));
                    r.push(tr.reward);
                    let base = m.cell(s.pos) * 3;
                    o.push(
                        Reading::ALL
                            .iter()
                            .map(|&rd| (base + rd.index(), m.reading_prob(s, a, rd)))
                            .filter(|(_, p)| *p > 0.0)
                            .collect(),
                    );
                }
                None => {
                    t.push(i);
                    r.push(0.0);
                    o.push(vec![(ended, 1.0)]);
                }
            }
        }
        next.push(t);
        obs.push(o);
        rewards.push(r);
    }
    Rows { next, obs, rewards }
}

fn start(m: &RockSample) -> Vec<f64> {
    let mut b = vec![0.0; n_states(m)];
    for c in 0..m.n_configs() {
        b[state_index(m, Some(State { pos: m.start(), rocks: c as u32 }))] = 1.0 / m.n_configs() as f64;
    }
    b
}

fn tables(m: &RockSample) -> Tables {
    let Rows { next, obs, rewards } = rows(m);
    let n = n_states(m);
    let transitions =
        next.iter().map(|t| Csr::from_rows(n, t.iter().map(|&j| [(j, 1.0)])).unwrap()).collect();
    let observations = obs.iter().map(|o| Csr::from_rows(m.n_cells() * 3 + 1, o.clone()).unwrap()).collect();
    let model = TabularPomdp::new(n, m.n_cells() * 3 + 1, transitions, observations, start(m)).unwrap();
    Tables { model, rewards }
}

/// The model in Cassandra's format, every entry written out by index.
fn pomdp_text(m: &RockSample) -> String {
    let Rows { next, obs, rewards } = rows(m);
    let mut s = String::new();
    writeln!(s, "discount: {}\nvalues: reward", m.discount()).unwrap();
    writeln!(s, "states: {}\nactions: {}\nobservations: {}", n_states(m), m.n_actions(), m.n_cells() * 3 + 1)
        .unwrap();
    let b: Vec<String> = start(m).iter().map(|p| format!("{p}")).collect();
    writeln!(s, "start: {}", b.join(" ")).unwrap();
    for a in 0..m.n_actions() {
        for i in 0..n_states(m) {
            writeln!(s, "T: {a} : {i} : {} 1.0", next[a][i]).unwrap();
            for &(o, p) in &obs[a][i] {
                writeln!(s, "O: {a} : {i} : {o} {p:?}").unwrap();
            }
            if rewards[a][i] != 0.0 {
                writeln!(s, "R: {a} : {i} : * : * {}", rewards[a][i]).unwrap();
            }
        }
    }
    s
}

/// The tabular belief marginalised over cells (the fast filter's configuration belief).
fn configs(m: &RockSample, f: &TabularFilter<&TabularPomdp>) -> (Vec<f64>, f64) {
    let mut out = vec![0.0; m.n_configs()];
    for i in 0..n_states(m) - 1 {
        out[i % m.n_configs()] += f.prob(i);
    }
    (out, f.prob(n_states(m) - 1))
}

fn obs_index(m: &RockSample, o: &common::Observed) -> usize {
    if o.terminated { m.n_cells() * 3 } else { m.cell(o.pos) * 3 + o.reading.index() }
}

fn run(m: &RockSample, tables: &TabularPomdp, episodes: u64, p_illegal: f64) {
    for e in 0..episodes {
        let (_, traj) = rollout(m, 1_000 + e, 60, p_illegal);
        let mut fast = RockBelief::new(m);
        let mut tab = TabularFilter::new(tables);
        for (t, o) in traj.iter().enumerate() {
            fast.update(o.action, o.pos, o.reading, o.terminated).unwrap();
            tab.update(o.action.index(m.k()), obs_index(m, o)).unwrap();
            let (tab_configs, ended) = configs(m, &tab);
            if o.terminated {
                assert!(fast.is_ended() && ended == 1.0, "episode {e} step {t}");
                continue;
            }
            assert_eq!(ended, 0.0);
            for (c, (a, b)) in fast.probs().iter().zip(&tab_configs).enumerate() {
                assert!(close(*a, *b, 1e-12), "episode {e} step {t} config {c}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn the_fast_filter_equals_the_tabular_filter_on_the_standard_instances() {
    for m in standard() {
        let t = tables(&m);
        run(&m, &t.model, if m.k() == 8 { 15 } else { 40 }, 0.02);
    }
}

#[test]
fn the_pomdp_file_of_rocksample_4_4_reads_back_as_the_same_model() {
    let m = RockSample::instance_4_4();
    let t = tables(&m);
    let file = parse_pomdp(&pomdp_text(&m)).unwrap();
    assert_eq!(file.discount, 0.95);
    assert_eq!(file.model, t.model);
    for a in 0..m.n_actions() {
        for s in 0..n_states(&m) {
            assert_eq!(file.reward(a, s, 0, 0), t.rewards[a][s], "R({a}, {s})");
        }
    }
    run(&m, &file.model, 20, 0.02);
}
