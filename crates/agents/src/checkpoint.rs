//! Checkpoints: one safetensors file holding weights, optimiser statistics and a JSON
//! [`Manifest`] (config, commit, step counters, every RNG stream's position).
//!
//! The library works on bytes ([`Checkpoint::to_bytes`], [`Checkpoint::from_bytes`]): only
//! the binaries touch the file system. Tensors are `F32`, named `<prefix>/<parameter>` for
//! weights and `<prefix>/<buffer>/<parameter>` for optimiser statistics (`square_avg`,
//! `exp_avg`, …), with the parameters' PyTorch shapes, so the file opens in any safetensors
//! reader. The manifest sits in the header's `__metadata__` with a format tag; a file
//! without our tag, a truncated one or one with a tensor of the wrong shape is a typed
//! [`AgentsError`], never a panic. The header also holds a digest of every tensor's bytes
//! (64-bit FNV-1a), so that a file whose data was damaged after it was written (a flipped
//! bit, a block of zeros) is refused, naming the tensor, instead of loading wrong weights; a
//! file without digests (written before they were added) is read unchecked.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};

use rand_pcg::Pcg64;
use safetensors::tensor::{Dtype, SafeTensors, View};
use serde::{Deserialize, Serialize};

use crate::error::{AgentsError, Result};
use crate::optim::Optimizer;
use crate::params::Params;

/// The format tag this version writes and reads.
pub const FORMAT: &str = "finger-pomdp/agents-checkpoint/1";

/// The `__metadata__` key holding our header.
const META_KEY: &str = "agents";

/// The header stored under [`META_KEY`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    manifest: Manifest,
    /// [`digest`] of each tensor's bytes, by name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    digests: BTreeMap<String, String>,
}

/// 64-bit FNV-1a of `bytes`, in hex: enough to catch damage, not meant to resist an attacker.
fn digest(bytes: &[u8]) -> String {
    let h = bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3));
    format!("{h:016x}")
}

/// Just the format tag of a [`Header`].
#[derive(Deserialize)]
struct Tag {
    format: String,
}

/// What an optimiser was, besides its buffers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerRecord {
    /// [`Optimizer::kind`].
    pub kind: String,
    /// [`Optimizer::steps`].
    pub steps: u64,
    /// [`Optimizer::learning_rate`] when saved.
    pub lr: f32,
}

/// The JSON side of a checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The resolved configuration of the run (any JSON the caller chooses).
    pub config: serde_json::Value,
    /// The commit the run was built from, if known.
    pub commit: Option<String>,
    /// Step counters (`env_steps`, `updates`, …).
    pub counters: BTreeMap<String, u64>,
    /// RNG streams by name, at their position when saved.
    pub rngs: BTreeMap<String, Pcg64>,
    /// Optimisers by prefix.
    pub optimizers: BTreeMap<String, OptimizerRecord>,
}

#[derive(Clone, Debug, PartialEq)]
struct Entry {
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for &Entry {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

fn to_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A checkpoint being written or just read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checkpoint {
    /// The manifest.
    pub manifest: Manifest,
    tensors: BTreeMap<String, Entry>,
}

impl Checkpoint {
    /// An empty checkpoint.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a raw `f32` tensor.
    ///
    /// # Panics
    /// If `values.len()` is not the product of `shape`.
    pub fn put_tensor(&mut self, name: &str, shape: &[usize], values: &[f32]) {
        assert_eq!(
            values.len(),
            shape.iter().product::<usize>(),
            "tensor {name}: values do not fill {shape:?}"
        );
        self.tensors.insert(name.to_string(), Entry { shape: shape.to_vec(), bytes: to_bytes(values) });
    }

    /// Names of the tensors held, sorted.
    pub fn tensor_names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    /// Reads an `f32` tensor: its shape and values.
    pub fn tensor(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let e = self.tensors.get(name).ok_or_else(|| AgentsError::MissingTensor { name: name.into() })?;
        let values = e.bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        Ok((e.shape.clone(), values))
    }

    /// Adds every parameter of `params` as `<prefix>/<name>`.
    pub fn put_params(&mut self, prefix: &str, params: &Params) {
        for (info, v) in params.iter() {
            self.put_tensor(&format!("{prefix}/{}", info.name), &info.shape, v);
        }
    }

    /// Loads `<prefix>/<name>` into every parameter of `params`, checking shapes.
    pub fn load_params(&self, prefix: &str, params: &mut Params) -> Result<()> {
        let layout = params.layout().clone();
        for info in layout.params() {
            let name = format!("{prefix}/{}", info.name);
            let v = self.checked(&name, &info.shape)?;
            params.get_mut(info.id).copy_from_slice(&v);
        }
        Ok(())
    }

    fn checked(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (found, v) = self.tensor(name)?;
        if found != shape {
            return Err(AgentsError::TensorMismatch {
                name: name.into(),
                expected: format!("F32 {shape:?}"),
                found: format!("F32 {found:?}"),
            });
        }
        Ok(v)
    }

    /// Adds an optimiser's buffers (one tensor per buffer and parameter, with the
    /// parameter's shape) and its record, under `prefix`; `params` gives the layout.
    pub fn put_optimizer(&mut self, prefix: &str, optimizer: &dyn Optimizer, params: &Params) {
        for (buf, values) in optimizer.buffers() {
            for info in params.layout().params() {
                self.put_tensor(
                    &format!("{prefix}/{buf}/{}", info.name),
                    &info.shape,
                    &values[info.id.range()],
                );
            }
        }
        self.manifest.optimizers.insert(
            prefix.to_string(),
            OptimizerRecord {
                kind: optimizer.kind().to_string(),
                steps: optimizer.steps(),
                lr: optimizer.learning_rate(),
            },
        );
    }

    /// Restores an optimiser saved with [`Checkpoint::put_optimizer`] (buffers, step count
    /// and learning rate); `params` gives the layout.
    pub fn load_optimizer(&self, prefix: &str, optimizer: &mut dyn Optimizer, params: &Params) -> Result<()> {
        let record = self
            .manifest
            .optimizers
            .get(prefix)
            .ok_or_else(|| AgentsError::MissingTensor { name: format!("{prefix} (optimiser record)") })?;
        if record.kind != optimizer.kind() {
            return Err(AgentsError::TensorMismatch {
                name: prefix.into(),
                expected: format!("optimiser {}", optimizer.kind()),
                found: format!("optimiser {}", record.kind),
            });
        }
        let layout = params.layout().clone();
        // Read everything first so that a failure leaves the optimiser untouched.
        let mut loaded = Vec::new();
        for (buf, values) in optimizer.buffers() {
            if values.len() != layout.len() {
                return Err(AgentsError::TensorMismatch {
                    name: format!("{prefix}/{buf}"),
                    expected: format!("{} values", values.len()),
                    found: format!("a layout of {} values", layout.len()),
                });
            }
            let mut all = vec![0.0f32; layout.len()];
            for info in layout.params() {
                let v = self.checked(&format!("{prefix}/{buf}/{}", info.name), &info.shape)?;
                all[info.id.range()].copy_from_slice(&v);
            }
            loaded.push(all);
        }
        for ((_, dst), src) in optimizer.buffers_mut().into_iter().zip(loaded) {
            dst.copy_from_slice(&src);
        }
        optimizer.set_steps(record.steps);
        optimizer.set_learning_rate(record.lr);
        Ok(())
    }

    /// Records an RNG stream's position.
    pub fn put_rng(&mut self, name: &str, rng: &Pcg64) {
        self.manifest.rngs.insert(name.to_string(), rng.clone());
    }

    /// The RNG stream saved as `name`.
    pub fn rng(&self, name: &str) -> Result<Pcg64> {
        self.manifest
            .rngs
            .get(name)
            .cloned()
            .ok_or_else(|| AgentsError::MissingTensor { name: format!("{name} (RNG stream)") })
    }

    /// Serialises to safetensors bytes. The same checkpoint always gives the same bytes: the
    /// tensors are sorted by name, and the header metadata is a single key (safetensors writes
    /// its metadata map in hash order, so two keys could come out in either order).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let digests = self.tensors.iter().map(|(k, v)| (k.clone(), digest(&v.bytes))).collect();
        let header = Header { format: FORMAT.to_string(), manifest: self.manifest.clone(), digests };
        let meta = HashMap::from([(META_KEY.to_string(), serde_json::to_string(&header)?)]);
        safetensors::serialize(self.tensors.iter().map(|(k, v)| (k.as_str(), v)), Some(meta))
            .map_err(|e| AgentsError::NotACheckpoint { reason: e.to_string() })
    }

    /// Parses safetensors bytes written by [`Checkpoint::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| AgentsError::NotACheckpoint { reason: e.to_string() })?;
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| AgentsError::NotACheckpoint { reason: e.to_string() })?;
        let info = meta.metadata().clone().unwrap_or_default();
        let Some(text) = info.get(META_KEY) else {
            return Err(AgentsError::ForeignCheckpoint { found: None, expected: FORMAT });
        };
        // Read the tag on its own first, so that a file of another version is reported as
        // foreign rather than as a manifest that does not parse.
        let tag: Tag = serde_json::from_str(text)?;
        if tag.format != FORMAT {
            return Err(AgentsError::ForeignCheckpoint { found: Some(tag.format), expected: FORMAT });
        }
        let header: Header = serde_json::from_str(text)?;
        if let Some(missing) = header.digests.keys().find(|k| st.tensor(k).is_err()) {
            return Err(AgentsError::NotACheckpoint {
                reason: format!("tensor {missing} is in the digests but not in the file"),
            });
        }
        let mut tensors = BTreeMap::new();
        for (name, view) in st.iter() {
            if view.dtype() != Dtype::F32 {
                return Err(AgentsError::TensorMismatch {
                    name: name.into(),
                    expected: "F32".into(),
                    found: format!("{:?}", view.dtype()),
                });
            }
            if let Some(expected) = header.digests.get(name) {
                let found = digest(view.data());
                if &found != expected {
                    return Err(AgentsError::DamagedTensor {
                        name: name.to_string(),
                        expected: expected.clone(),
                        found,
                    });
                }
            }
            tensors.insert(
                name.to_string(),
                Entry { shape: view.shape().to_vec(), bytes: view.data().to_vec() },
            );
        }
        Ok(Self { manifest: header.manifest, tensors })
    }
}
