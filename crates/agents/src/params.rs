//! Parameters as one flat `f32` buffer with a stable, named layout.
//!
//! A network registers its tensors in a fixed order when it is built ([`LayoutBuilder`]);
//! their names follow PyTorch (`lstm.weight_ih_l0`, `actor.0.weight`, …), weights are
//! `[out, in]` row-major as in `nn.Linear`. Values ([`Params`]) and gradients ([`Grads`]) are
//! flat buffers over the same [`Layout`], so that:
//! - optimisers, gradient clipping and checkpoints walk the parameters in one fixed order
//!   (never a hash-map order), which makes every reduction over them deterministic;
//! - an A3C worker pulls the shared parameters with one copy and pushes its gradients as one
//!   slice.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A handle to one tensor inside a flat buffer: where it starts and how long it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId {
    /// Index in the layout (registration order).
    pub index: usize,
    /// First element in the flat buffer.
    pub offset: usize,
    /// Number of elements.
    pub len: usize,
}

impl ParamId {
    /// The element range of this tensor in a flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len
    }
}

/// One named tensor of a [`Layout`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamInfo {
    /// The full dotted name (the checkpoint key).
    pub name: String,
    /// The shape, PyTorch's convention (`[out, in]` for a weight).
    pub shape: Vec<usize>,
    /// Where it lives in the flat buffer.
    pub id: ParamId,
}

/// The ordered list of a network's tensors.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Layout {
    params: Vec<ParamInfo>,
    len: usize,
}

impl Layout {
    /// Total number of `f32` values.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the layout holds no values.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The tensors in registration order.
    pub fn params(&self) -> &[ParamInfo] {
        &self.params
    }

    /// The tensor called `name`.
    pub fn find(&self, name: &str) -> Option<&ParamInfo> {
        self.params.iter().find(|p| p.name == name)
    }
}

/// Registers tensors in order, under a stack of name prefixes (`candle_nn::VarBuilder::pp`
/// style).
#[derive(Debug, Default)]
pub struct LayoutBuilder {
    layout: Layout,
    prefix: Vec<String>,
}

impl LayoutBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Runs `f` with `name` pushed onto the prefix.
    pub fn scoped<T>(&mut self, name: &str, f: impl FnOnce(&mut Self) -> T) -> T {
        self.prefix.push(name.to_string());
        let out = f(self);
        self.prefix.pop();
        out
    }

    /// Registers a tensor `name` of `shape` under the current prefix.
    ///
    /// # Panics
    /// If the full name is already registered (a bug in a network's constructor).
    pub fn add(&mut self, name: &str, shape: &[usize]) -> ParamId {
        let mut full = self.prefix.join(".");
        if !full.is_empty() {
            full.push('.');
        }
        full.push_str(name);
        assert!(self.layout.find(&full).is_none(), "parameter {full} registered twice");
        let len = shape.iter().product();
        let id = ParamId { index: self.layout.params.len(), offset: self.layout.len, len };
        self.layout.params.push(ParamInfo { name: full, shape: shape.to_vec(), id });
        self.layout.len += len;
        id
    }

    /// The finished layout.
    pub fn finish(self) -> Arc<Layout> {
        Arc::new(self.layout)
    }
}

/// Source of version stamps: unique across every buffer of the process, so a derived cache
/// (packed weights) stamped with a version is valid exactly while its source still has it.
static NEXT_VERSION: AtomicU64 = AtomicU64::new(1);

fn fresh_version() -> u64 {
    NEXT_VERSION.fetch_add(1, Ordering::Relaxed)
}

/// A flat buffer of values over a [`Layout`]: the parameters of a network, or their gradients.
#[derive(Debug)]
pub struct ParamBuf {
    layout: Arc<Layout>,
    values: Vec<f32>,
    version: u64,
}

/// Parameter values.
pub type Params = ParamBuf;
/// Gradients, with the layout of the parameters they belong to.
pub type Grads = ParamBuf;

impl Clone for ParamBuf {
    fn clone(&self) -> Self {
        Self { layout: self.layout.clone(), values: self.values.clone(), version: fresh_version() }
    }
}

impl PartialEq for ParamBuf {
    /// Same layout and the same values bit for bit (so `NaN == NaN` here).
    fn eq(&self, other: &Self) -> bool {
        self.layout == other.layout
            && self.values.len() == other.values.len()
            && self.values.iter().zip(&other.values).all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

impl ParamBuf {
    /// Zeros over `layout`.
    pub fn zeros(layout: Arc<Layout>) -> Self {
        let values = vec![0.0; layout.len()];
        Self { layout, values, version: fresh_version() }
    }

    /// The layout.
    pub fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    /// All values, in layout order.
    pub fn as_slice(&self) -> &[f32] {
        &self.values
    }

    /// All values, mutably; gives the buffer a new version (derived caches are rebuilt).
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        self.version = fresh_version();
        &mut self.values
    }

    /// The version stamp: changes on every mutable access.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// One tensor's values.
    pub fn get(&self, id: ParamId) -> &[f32] {
        &self.values[id.range()]
    }

    /// One tensor's values, mutably (a new version, like [`ParamBuf::as_mut_slice`]).
    pub fn get_mut(&mut self, id: ParamId) -> &mut [f32] {
        self.version = fresh_version();
        &mut self.values[id.range()]
    }

    /// The values of the tensor called `name`.
    pub fn by_name(&self, name: &str) -> Option<&[f32]> {
        self.layout.find(name).map(|p| self.get(p.id))
    }

    /// `(info, values)` for every tensor, in layout order.
    pub fn iter(&self) -> impl Iterator<Item = (&ParamInfo, &[f32])> {
        self.layout.params().iter().map(|p| (p, &self.values[p.id.range()]))
    }

    /// Copies all values from `other`.
    ///
    /// # Panics
    /// If the layouts differ.
    pub fn copy_from(&mut self, other: &ParamBuf) {
        assert!(
            Arc::ptr_eq(&self.layout, &other.layout) || self.layout == other.layout,
            "copy between buffers of different layouts"
        );
        self.as_mut_slice().copy_from_slice(&other.values);
    }

    /// Sets every value to zero.
    pub fn zero(&mut self) {
        self.as_mut_slice().fill(0.0);
    }

    /// Whether every value is finite.
    pub fn all_finite(&self) -> bool {
        self.values.iter().all(|v| v.is_finite())
    }

    /// The values as candle tensors, by name, in layout order.
    pub fn to_tensors(
        &self,
        device: &candle_core::Device,
    ) -> candle_core::Result<Vec<(String, candle_core::Tensor)>> {
        self.iter()
            .map(|(info, v)| {
                candle_core::Tensor::from_slice(v, info.shape.as_slice(), device)
                    .map(|t| (info.name.clone(), t))
            })
            .collect()
    }

    /// A `candle_nn::VarMap` holding copies of the values, so that stock candle layers
    /// (`candle_nn::lstm`, `candle_nn::linear`) can be built on the same weights through a
    /// `VarBuilder`.
    pub fn to_var_map(&self, device: &candle_core::Device) -> candle_core::Result<candle_nn::VarMap> {
        let map = candle_nn::VarMap::new();
        {
            let mut data =
                map.data().lock().map_err(|_| candle_core::Error::Msg("VarMap lock poisoned".into()))?;
            for (name, t) in self.to_tensors(device)? {
                data.insert(name, candle_core::Var::from_tensor(&t)?);
            }
        }
        Ok(map)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_offsets_and_versions() {
        let mut b = LayoutBuilder::new();
        let w = b.scoped("actor", |b| b.scoped("0", |b| b.add("weight", &[3, 2])));
        let bias = b.scoped("actor", |b| b.add("bias", &[3]));
        let layout = b.finish();
        assert_eq!(layout.params()[0].name, "actor.0.weight");
        assert_eq!(layout.params()[1].name, "actor.bias");
        assert_eq!((w.offset, w.len, bias.offset, bias.len), (0, 6, 6, 3));
        let mut p = Params::zeros(layout);
        let v0 = p.version();
        p.get_mut(bias).fill(1.0);
        assert_ne!(p.version(), v0);
        assert_eq!(p.by_name("actor.bias"), Some(&[1.0, 1.0, 1.0][..]));
        let q = p.clone();
        assert_eq!(p, q);
        assert_ne!(p.version(), q.version(), "a clone is a different buffer with its own version");
    }
}
