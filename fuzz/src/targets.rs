//! The body of every fuzz target: one plain function per parser of outside input.
//!
//! Each function takes the fuzzer's bytes, feeds them to the library function that reads that
//! kind of input (and to the code that consumes what it returns), and ignores errors: the
//! property is that nothing panics, overflows or loops. The `cargo fuzz` binaries in
//! `fuzz_targets/` are one line each around these functions, and the stable test
//! `crates/experiments/tests/fuzz_corpus.rs` includes this very file to replay the corpus and
//! the regression inputs, so this file must build on stable without libFuzzer.
//!
//! Text parsers get the bytes as UTF-8 (other bytes are skipped: the binaries read these files
//! with `read_to_string`, which refuses them before any parser runs). Where one target covers
//! several parsers, the first byte picks which.

use std::io::BufReader;
use std::path::Path;

use agents::checkpoint::Checkpoint;
use agents::params::{LayoutBuilder, Params};
use agents::{Optimizer, RmsProp, RmsPropConfig};
use belief::TabularFilter;
use belief::golden::{self, ReplayOptions};
use robot_ur5e::codec::{self, Context, ProtocolVersion, Sender};
use robot_ur5e::{dashboard, finger};

/// A target's body: it gets the fuzzer's bytes and panics on a bug.
pub type Target = fn(&[u8]);

/// Every target by name (the name of its `cargo fuzz` binary and of its corpus directory).
pub const TARGETS: &[(&str, Target)] = &[
    ("decode", decode),
    ("dashboard", dashboard),
    ("finger_udp", finger_udp),
    ("pomdp", pomdp),
    ("golden", golden),
    ("config", config),
    ("checkpoint", checkpoint),
    ("checkpoint_meta", checkpoint_meta),
    ("run_files", run_files),
];

/// RTDE: the first byte picks the context (sender and protocol version), the rest is a byte
/// stream decoded package by package. Decoding must never report using more bytes than it was
/// given, and every decoded package must encode back to bytes that decode and re-encode to the
/// same bytes.
pub fn decode(data: &[u8]) {
    let Some((&selector, mut buf)) = data.split_first() else { return };
    let ctx = Context {
        sender: if selector & 1 == 0 { Sender::Client } else { Sender::Server },
        version: if selector & 2 == 0 { ProtocolVersion::V1 } else { ProtocolVersion::V2 },
    };
    while let Ok(Some((pkg, used))) = codec::decode(buf, ctx) {
        assert!(used >= codec::HEADER_LEN && used <= buf.len());
        let mut again = Vec::new();
        if codec::encode(&pkg, &mut again).is_ok() {
            let (back, n) = codec::decode(&again, ctx).expect("re-encoded bytes decode").expect("complete");
            assert_eq!(n, again.len());
            // NaN frequencies compare unequal; compare the bytes instead.
            let mut twice = Vec::new();
            codec::encode(&back, &mut twice).expect("encodes");
            assert_eq!(again, twice);
        }
        buf = &buf[used..];
    }
}

/// The commands whose replies the Dashboard client checks.
const DASHBOARD_COMMANDS: [&str; 10] = [
    "power on",
    "power off",
    "brake release",
    "stop",
    "play",
    "pause",
    "load fuzz.urp",
    "unlock protective stop",
    "close safety popup",
    "robotmode",
];

/// Dashboard server: the bytes are what the server sent; every reply line is read the way the
/// client reads it and put through every reply check.
pub fn dashboard(data: &[u8]) {
    let mut reader = BufReader::new(data);
    // Each read takes at least one byte, so this ends.
    while let Ok(line) = dashboard::read_reply(&mut reader) {
        assert!(line.len() as u64 <= dashboard::MAX_REPLY);
        let _ = dashboard::parse_robot_mode(&line);
        let _ = dashboard::parse_safety_status(&line);
        let _ = dashboard::parse_remote_control(&line);
        let _ = dashboard::parse_polyscope_version(&line);
        for c in DASHBOARD_COMMANDS {
            let _ = dashboard::reply_means_success(c, &line);
        }
    }
}

/// The commands the finger bridge client sends.
const FINGER_COMMANDS: [&str; 5] = [
    "read_rdda_positions",
    "set_rdda_stiffness,0.200000,1.000000",
    "home_rdda",
    "init_rdda_stiffness",
    "zero",
];

/// Finger bridge: the first byte picks the request, the rest is the datagram that came back.
pub fn finger_udp(data: &[u8]) {
    let Some((&selector, datagram)) = data.split_first() else { return };
    let command = FINGER_COMMANDS[usize::from(selector) % FINGER_COMMANDS.len()];
    // The client reads at most 1024 bytes per datagram.
    let datagram = &datagram[..datagram.len().min(1024)];
    if let Some(reply) = finger::accept_reply(command, datagram)
        && let Some(p) = finger::parse_positions(&reply)
    {
        assert!(!p.is_empty() && p.len() <= 64 && p.iter().all(|x| x.is_finite()));
    }
}

/// Cassandra `.pomdp` text: parsed, then the filter it defines run on a few steps.
pub fn pomdp(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(file) = belief::parse_pomdp(text) else { return };
    let m = &file.model;
    let (n_s, n_a, n_o) = (m.n_states(), m.n_actions(), m.n_observations());
    if n_s > 0 && n_a > 0 && n_o > 0 {
        let _ = file.reward(n_a - 1, 0, n_s - 1, n_o - 1);
        let mut filter = TabularFilter::new(m);
        for step in 0..4 {
            if filter.update(step % n_a, step % n_o).is_err() {
                break;
            }
        }
    }
}

/// Golden JSONL: every line parsed, and the whole text replayed through the fast filter.
pub fn golden(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for line in text.lines() {
        let _ = golden::parse_episode(line);
    }
    let _ = golden::replay_text(text, &ReplayOptions::default());
}

/// Run configs: the first byte picks an agent (parsed over its defaults, overridden and
/// validated as `experiments train --config` does, then its policy read off the resolved
/// config), the robot's track file or its safety file; the rest is the user's JSON.
pub fn config(data: &[u8]) {
    use experiments::contract::Overrides;
    use experiments::registry::AGENTS;
    let Some((&selector, rest)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(rest) else { return };
    let pick = usize::from(selector) % (AGENTS.len() + 2);
    if let Some(agent) = AGENTS.get(pick) {
        let overrides = Overrides { steps: (selector & 0x40 != 0).then_some(4096), ..Overrides::default() };
        if let Ok(resolved) = agent.resolve_with(Some(text), "fuzz", &overrides) {
            let _ = resolved.hash();
            let _ = agent.policy(&resolved.json);
        }
    } else if pick == AGENTS.len() {
        if let Ok(track) = serde_json::from_str::<robot_ur5e::track::ControlScriptConfig>(text) {
            let _ = track.validate();
        }
    } else {
        let _ = robot_ur5e::safety::SafetyConfig::from_json(text);
    }
}

/// The parameter layout and optimiser the checkpoint targets load into.
fn small_net() -> (Params, RmsProp) {
    let mut b = LayoutBuilder::new();
    b.scoped("l", |b| {
        b.add("weight", &[2, 3]);
        b.add("bias", &[2]);
    });
    let params = Params::zeros(b.finish());
    let opt = RmsProp::new(RmsPropConfig::default(), params.layout().len()).expect("a valid default");
    (params, opt)
}

/// Everything a loader does with a checkpoint once it parsed.
fn use_checkpoint(ck: &Checkpoint) {
    for name in ck.tensor_names() {
        let (shape, values) = ck.tensor(name).expect("a listed tensor");
        assert_eq!(shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)), Some(values.len()));
    }
    for name in ck.manifest.rngs.keys() {
        let _ = ck.rng(name);
    }
    let (mut params, mut opt) = small_net();
    let _ = ck.load_params("net", &mut params);
    let _ = ck.load_optimizer("opt", &mut opt as &mut dyn Optimizer, &params);
    let _ = ck.rng("rng");
}

/// Checkpoints: safetensors bytes as a file holds them.
pub fn checkpoint(data: &[u8]) {
    if let Ok(ck) = Checkpoint::from_bytes(data) {
        use_checkpoint(&ck);
    }
}

/// Checkpoints: the metadata text (our JSON header) inside a well-formed safetensors file
/// holding the tensors [`small_net`] loads, so that the fuzzer spends its time on the header.
pub fn checkpoint_meta(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let tensors = [
        ("net/l.bias", 2),
        ("net/l.weight", 6),
        ("opt/square_avg/l.bias", 2),
        ("opt/square_avg/l.weight", 6),
    ];
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::json!({ "agents": text }));
    let mut offset = 0usize;
    for (name, n) in tensors {
        let shape = if n == 6 { serde_json::json!([2, 3]) } else { serde_json::json!([2]) };
        header.insert(
            name.into(),
            serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [offset, offset + 4 * n] }),
        );
        offset += 4 * n;
    }
    let mut head = serde_json::to_vec(&serde_json::Value::Object(header)).expect("serialises");
    while !head.len().is_multiple_of(8) {
        head.push(b' ');
    }
    let mut bytes = (head.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(&head);
    bytes.extend((0..offset / 4).flat_map(|i| (i as f32 * 0.25).to_le_bytes()));
    checkpoint(&bytes);
}

/// What `figures` and `merge-results` read from a run directory: `manifest.json`,
/// `config.json` and `curve.csv`, separated by NUL bytes in the input.
pub fn run_files(data: &[u8]) {
    use experiments::{curve, registry, results, run, stats};
    let Ok(text) = std::str::from_utf8(data) else { return };
    let mut parts = text.splitn(3, '\0');
    let (manifest, config, curve_text) =
        (parts.next().unwrap_or(""), parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let manifest = serde_json::from_str::<run::Manifest>(manifest).ok();
    let config = serde_json::from_str::<serde_json::Value>(config).ok();
    if let (Some(m), Some(c)) = (&manifest, &config) {
        let row = results::row_of(&m.agent, c);
        if let Some((agent, _)) = registry::row(&row) {
            let _ = agent.policy(c);
        }
        if let Some(i) = c.get("instance") {
            let _ = serde_json::from_value::<experiments::rocksample::Instance>(i.clone());
        }
    }
    if let Ok(c) = curve::parse(Path::new("curve.csv"), curve_text) {
        let points: Vec<(f64, f64)> = c.rows.iter().map(|r| (r.env_steps as f64, r.eval_success)).collect();
        let _ = stats::plateau(&points);
    }
}
