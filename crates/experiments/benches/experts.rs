//! Training throughput of the two experts: `experts/pomdp_a3c_1worker` and
//! `experts/mdp_a3c_1worker` time one worker's A3C for one chunk of environment steps
//! (acting, belief updates, n-step targets, the A2C update on the shared parameters), with the
//! shapes of the validated configs (`configs/full/*.json`). Throughput is in environment
//! steps, so criterion reports steps per second; the 2-worker figure of a real run is in
//! `docs/results/experts.md`.

use agents::Trainer;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use experiments::registry;
use std::path::Path;

/// Steps per measured iteration: 8 rollouts of the full configs' worker (8 envs x 20 steps).
const CHUNK: u64 = 8 * 8 * 20;

fn trainer(agent: &str) -> Box<dyn Trainer> {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join("full").join(format!("{agent}.json"));
    let text = std::fs::read_to_string(&path).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    // One worker: a benchmark measures one thread's work, not the machine's scheduling.
    json["a3c"]["workers"] = serde_json::json!(1);
    let a = registry::find(agent).unwrap();
    let resolved = a.resolve(Some(&json.to_string()), &path.display().to_string(), None).unwrap();
    a.build(&resolved.json, 0, None).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("experts");
    group.sample_size(10);
    group.throughput(Throughput::Elements(CHUNK));
    for (name, agent) in [("pomdp_a3c_1worker", "pomdp-expert"), ("mdp_a3c_1worker", "mdp-expert")] {
        let mut t = trainer(agent);
        group.bench_function(name, |b| {
            b.iter(|| {
                let target = t.env_steps() + CHUNK;
                t.train_until(target, &mut |_| {}).unwrap();
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
