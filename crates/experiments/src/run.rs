//! Run directories: the resolved config, the commit, the curve and the checkpoints of one run.
//!
//! Layout of `<out>/`:
//! - `config.json`: the resolved config (defaults merged with the user's file and flags);
//! - `manifest.json`: agent, seed, commit, status, counters, final evaluation;
//! - `curve.csv`: the learning curve ([`crate::curve`]);
//! - `checkpoint/`: the latest checkpoint, one file (`latest.safetensors`).
//!
//! Every file here but the curve is written whole through [`crate::durable::write`], so that a
//! kill at any instant leaves each one as it was before or as it is after; the curve is
//! appended row by row and repaired on resumption ([`crate::curve`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::durable;

/// Whether a run finished.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Started (and possibly interrupted).
    Running,
    /// Reached its step budget and wrote its final evaluation.
    Complete,
}

/// The final evaluation of a run, also what `experiments eval` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// The agent's name (`pomdp-expert`, `dagger-pomdp`, ...).
    pub agent: String,
    /// Fraction of evaluation episodes that pushed the right bump right.
    pub success_rate: f64,
    /// Mean episode length.
    pub mean_length: f64,
    /// Number of evaluation episodes.
    pub episodes: u64,
    /// The seed of the evaluation stream.
    pub seed: u64,
    /// Whether actions were the policy's argmax (true) or sampled.
    pub greedy: bool,
    /// The trainer's metrics of the evaluation itself (names under `eval/`, such as a
    /// RockSample run's `eval/discounted_return`); none for the Finger agents, whose manifests
    /// do not have the field.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub metrics: std::collections::BTreeMap<String, f64>,
}

/// What `manifest.json` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The agent's name.
    pub agent: String,
    /// The run's root seed.
    pub seed: u64,
    /// What built the binary that started the run: its commit, with `-dirty-<hash>` when the
    /// compiled sources differed from it ([`crate::provenance::BUILD`]).
    pub commit: String,
    /// A hash of the resolved config, for caches.
    pub config_hash: String,
    /// Whether the run finished.
    pub status: Status,
    /// Environment steps consumed so far.
    pub env_steps: u64,
    /// Training wall time so far, summed over resumed sessions.
    pub wall_s: f64,
    /// The final evaluation, once complete.
    pub final_eval: Option<EvalSummary>,
    /// The expert run an imitation agent learned from (`--expert`), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expert: Option<String>,
    /// Where the training wall time `wall_s` went, by phase, summed over resumed sessions;
    /// what no phase claimed is `wall_s` minus their sum (absent in runs recorded before
    /// phases were timed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<agents::profile::PhaseTimes>,
    /// Seconds the final evaluation took (outside `wall_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_eval_s: Option<f64>,
}

/// A run directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// Creates a fresh run directory; refuses one that already holds a run.
    pub fn create<C: Serialize>(root: &Path, agent: &str, seed: u64, config: &C) -> Result<RunDir> {
        if root.join("manifest.json").exists() {
            bail!(
                "{} already holds a run: use --resume {0} to continue it, or another --out",
                root.display()
            );
        }
        std::fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
        let config_json = serde_json::to_string_pretty(config)?;
        durable::write(&root.join("config.json"), config_json.as_bytes())?;
        let run = RunDir { root: root.to_path_buf() };
        run.write_manifest(&Manifest {
            agent: agent.to_string(),
            seed,
            commit: crate::provenance::BUILD.commit.to_string(),
            config_hash: fnv_hex(config_json.as_bytes()),
            status: Status::Running,
            env_steps: 0,
            wall_s: 0.0,
            final_eval: None,
            expert: None,
            profile: None,
            final_eval_s: None,
        })?;
        Ok(run)
    }

    /// Opens an existing run directory.
    pub fn open(root: &Path) -> Result<RunDir> {
        let run = RunDir { root: root.to_path_buf() };
        run.manifest()?;
        Ok(run)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The learning curve's path.
    pub fn curve_path(&self) -> PathBuf {
        self.root.join("curve.csv")
    }

    /// The checkpoint directory.
    pub fn checkpoint_dir(&self) -> PathBuf {
        self.root.join("checkpoint")
    }

    /// Reads the manifest.
    pub fn manifest(&self) -> Result<Manifest> {
        let p = self.root.join("manifest.json");
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
    }

    /// Replaces the manifest ([`durable::write`]: the old one or the new one, never half).
    pub fn write_manifest(&self, m: &Manifest) -> Result<()> {
        durable::write(&self.root.join("manifest.json"), serde_json::to_string_pretty(m)?.as_bytes())
    }

    /// Reads the resolved config.
    pub fn config<C: DeserializeOwned>(&self) -> Result<C> {
        let p = self.root.join("config.json");
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
    }
}

/// The checkpoint file of a run.
pub fn checkpoint_path(run: &RunDir) -> std::path::PathBuf {
    run.checkpoint_dir().join("latest.safetensors")
}

/// Reads a run's checkpoint.
pub fn read_checkpoint(run: &RunDir) -> Result<agents::Checkpoint> {
    let path = checkpoint_path(run);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    agents::Checkpoint::from_bytes(&bytes).with_context(|| format!("reading {}", path.display()))
}

/// The actor-critic of an A3C expert run (the parameters `a3c/shared` of its latest
/// checkpoint) in a network of `shape`, which the caller reads from the run's config: what
/// every domain's DAgger and policy loaders share.
pub fn load_a3c_net(run: &RunDir, shape: &agents::MlpShape) -> Result<agents::MlpActorCritic> {
    // The initial values are overwritten by the checkpoint; any stream will do.
    let mut rng = rl_core::seed::rng(0, &[]);
    let mut net = agents::MlpActorCritic::new(shape, &mut rng, agents::kernels::Backend::Auto)?;
    read_checkpoint(run)?
        .load_params(&format!("{}/shared", agents::a3c::PREFIX), net.net_mut().params_mut())
        .with_context(|| format!("loading the expert's weights from {}", run.path().display()))?;
    Ok(net)
}

/// FNV-1a 64 of some bytes, as 16 hex digits (a cache key, not a security measure).
pub fn fnv_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Loads a config: the defaults of `C`, overridden field by field by the JSON file if given.
///
/// `C` must be `#[serde(default, deny_unknown_fields)]`: an unknown field is refused with its
/// name and position.
pub fn load_config<C: DeserializeOwned + Default>(path: Option<&Path>) -> Result<C> {
    match path {
        None => Ok(C::default()),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading config {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("config {}", p.display()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, Serialize, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Demo {
        lr: f64,
        steps: u64,
    }

    #[test]
    fn configs_refuse_unknown_fields_by_name() {
        let dir = std::env::temp_dir().join(format!("cfg-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.json");
        std::fs::write(&p, r#"{"lr": 0.5}"#).unwrap();
        assert_eq!(load_config::<Demo>(Some(&p)).unwrap(), Demo { lr: 0.5, steps: 0 });
        std::fs::write(&p, r#"{"lr": 0.5, "stpes": 3}"#).unwrap();
        let err = format!("{:#}", load_config::<Demo>(Some(&p)).unwrap_err());
        assert!(err.contains("unknown field `stpes`"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn run_dirs_round_trip_and_refuse_overwrites() {
        let dir = std::env::temp_dir().join(format!("run-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let run = RunDir::create(&dir, "mdp-expert", 3, &Demo { lr: 1.0, steps: 2 }).unwrap();
        assert_eq!(run.manifest().unwrap().seed, 3);
        assert_eq!(run.config::<Demo>().unwrap(), Demo { lr: 1.0, steps: 2 });
        assert!(RunDir::create(&dir, "mdp-expert", 3, &Demo::default()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
