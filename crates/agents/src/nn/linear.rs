//! [`Linear`] layers and tanh [`Mlp`]s over a flat parameter buffer: forward passes that
//! keep their activations in a reusable [`MlpCache`], and explicit backward passes.
//!
//! Nothing here allocates once the caches have reached their working size: every buffer is a
//! `Vec` that is resized in place (a no-op at a steady shape) and overwritten.

use rand_pcg::Pcg64;

use crate::init;
use crate::kernels::gemm::{NR, PackedB, View, gemm, gemm_nt_dot, gemm_packed};
use crate::kernels::{Backend, act, col_sums, fill_rows};
use crate::params::{Grads, LayoutBuilder, ParamId, Params};

/// Output widths up to this use dot products against the unpacked weight (policy, value and
/// Q heads); wider layers use the packed GEMM.
pub const SMALL_OUT: usize = 8;

/// `y = x Wᵀ + b`, PyTorch's `nn.Linear` (`weight: [out, in]`, `bias: [out]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Linear {
    /// Input width.
    pub d_in: usize,
    /// Output width.
    pub d_out: usize,
    /// `weight`, `[d_out, d_in]`.
    pub weight: ParamId,
    /// `bias`, `[d_out]`.
    pub bias: ParamId,
}

/// Packed copies of weights, rebuilt when the parameters change: the forward `Wᵀ` panels of
/// every wide layer, and the backward `W` panels of the recurrent weight (used by every step
/// of a backward pass through time).
#[derive(Debug, Default, Clone)]
pub struct PackCache {
    version: u64,
    fwd: Vec<PackedB>,
    /// Plain row-major `Wᵀ` of the narrow-input weights (`in ≤` [`NARROW_IN`]).
    narrow: Vec<Vec<f32>>,
    bwd_version: u64,
    bwd: PackedB,
}

/// Input widths up to this are projected row by row, skipping zero inputs
/// ([`crate::kernels::sparse_projection`]), instead of by GEMM.
pub const NARROW_IN: usize = 16;

impl PackCache {
    /// Repacks every weight in `weights` (`(id, out, in)`) unless `params` still has the
    /// version the packs were built from.
    pub fn refresh(&mut self, params: &Params, weights: impl Iterator<Item = (ParamId, usize, usize)>) {
        if self.version == params.version() {
            return;
        }
        let n_params = params.layout().params().len();
        if self.fwd.len() != n_params {
            self.fwd.resize_with(n_params, PackedB::new);
        }
        if self.narrow.len() != n_params {
            self.narrow.resize_with(n_params, Vec::new);
        }
        for (id, d_out, d_in) in weights {
            // A narrow weight is also kept plain (it is small): the LSTM's `W_hh` of a small
            // hidden width is narrow but multiplies a dense state through the packed GEMM.
            if d_in <= NARROW_IN {
                let w = params.get(id);
                let t = &mut self.narrow[id.index];
                t.resize(d_in * d_out, 0.0);
                for o in 0..d_out {
                    for i in 0..d_in {
                        t[i * d_out + o] = w[o * d_in + i];
                    }
                }
            }
            self.fwd[id.index].pack_transposed(params.get(id), d_out, d_in);
        }
        self.version = params.version();
    }

    /// The row-major `Wᵀ` of a narrow-input weight `id` (`in × out`).
    ///
    /// # Panics
    /// If `id` was not a narrow weight of the last refresh.
    pub fn narrow_t(&self, id: ParamId) -> &[f32] {
        &self.narrow[id.index]
    }

    /// The packed `Wᵀ` of weight `id`.
    ///
    /// # Panics
    /// If `id` was not among the weights of the last refresh.
    pub fn fwd(&self, id: ParamId) -> &PackedB {
        &self.fwd[id.index]
    }

    /// The packed `W` (for `dY · W`) of weight `id`, `[out, in]`, rebuilt if `params` changed
    /// since it was packed. One such pack is kept (the LSTM's `W_hh`).
    pub fn bwd(&mut self, params: &Params, id: ParamId, d_out: usize, d_in: usize) -> &PackedB {
        if self.bwd_version != params.version() || self.bwd.k() != d_out || self.bwd.n() != d_in {
            self.bwd.pack(View::row_major(params.get(id), d_out, d_in));
            self.bwd_version = params.version();
        }
        &self.bwd
    }

    /// Forgets the packs (the next refresh rebuilds them).
    pub fn invalidate(&mut self) {
        self.version = 0;
        self.bwd_version = 0;
    }
}

impl Linear {
    /// Registers `weight` and `bias` under the builder's current prefix.
    pub fn register(b: &mut LayoutBuilder, d_in: usize, d_out: usize) -> Self {
        let weight = b.add("weight", &[d_out, d_in]);
        let bias = b.add("bias", &[d_out]);
        Self { d_in, d_out, weight, bias }
    }

    /// Orthogonal weight times `gain`, zero bias (the authors' ikostrikov-style `init_`).
    pub fn init(&self, p: &mut Params, gain: f32, rng: &mut Pcg64) {
        init::orthogonal(p.get_mut(self.weight), self.d_out, self.d_in, gain, rng);
        p.get_mut(self.bias).fill(0.0);
    }

    /// Whether the forward pass reads a packed weight.
    pub fn uses_pack(&self) -> bool {
        self.d_out > SMALL_OUT
    }

    /// `y = x Wᵀ + b` for `rows` rows.
    ///
    /// # Panics
    /// On buffer lengths that do not match `rows`, or a stale `packs`.
    pub fn forward(
        &self,
        p: &Params,
        packs: &PackCache,
        x: &[f32],
        rows: usize,
        y: &mut [f32],
        backend: Backend,
    ) {
        if self.uses_pack() && self.d_in <= NARROW_IN {
            crate::kernels::sparse_projection(
                backend,
                y,
                p.get(self.bias),
                x,
                self.d_in,
                packs.narrow_t(self.weight),
            );
            return;
        }
        fill_rows(y, p.get(self.bias), rows);
        if self.uses_pack() {
            gemm_packed(
                y,
                self.d_out,
                View::row_major(x, rows, self.d_in),
                packs.fwd(self.weight),
                true,
                backend,
            );
        } else {
            gemm_nt_dot(y, self.d_out, x, rows, self.d_in, p.get(self.weight), self.d_out, true, backend);
        }
    }

    /// Adds (`accumulate`) or writes `dW = dyᵀ x` and `db = Σ dy` into `g`, and writes (or
    /// adds, when its flag is set) `dx = dy W` if asked.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        p: &Params,
        x: &[f32],
        rows: usize,
        dy: &[f32],
        g: &mut Grads,
        accumulate: bool,
        dx: Option<(&mut [f32], bool)>,
        scratch: &mut Vec<f32>,
        backend: Backend,
    ) {
        weight_grad(g.get_mut(self.weight), dy, x, rows, self.d_out, self.d_in, scratch, accumulate, backend);
        col_sums(g.get_mut(self.bias), dy, rows, self.d_out, accumulate);
        if let Some((dx, accumulate)) = dx {
            gemm(
                dx,
                self.d_in,
                View::row_major(dy, rows, self.d_out),
                View::row_major(p.get(self.weight), self.d_out, self.d_in),
                accumulate,
                backend,
            );
        }
    }
}

/// `dW (+)= dyᵀ x` for `dW: [d_out, d_in]`, `dy: [rows, d_out]`, `x: [rows, d_in]`.
///
/// A narrow input (the LSTM's 6 features) is computed the other way round, `dWᵀ = xᵀ dy`, so
/// that the GEMM's 32-wide strips run along the long `d_out` side instead of masking 26 of
/// 32 lanes; the result is then added transposed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn weight_grad(
    dw: &mut [f32],
    dy: &[f32],
    x: &[f32],
    rows: usize,
    d_out: usize,
    d_in: usize,
    scratch: &mut Vec<f32>,
    accumulate: bool,
    backend: Backend,
) {
    if d_in < NR && d_out > d_in {
        scratch.resize(d_in * d_out, 0.0);
        gemm(
            scratch,
            d_out,
            View::transposed(x, rows, d_in),
            View::row_major(dy, rows, d_out),
            false,
            backend,
        );
        for i in 0..d_out {
            for j in 0..d_in {
                let v = scratch[j * d_out + i];
                let w = &mut dw[i * d_in + j];
                *w = if accumulate { *w + v } else { v };
            }
        }
    } else {
        gemm(
            dw,
            d_in,
            View::transposed(dy, rows, d_out),
            View::row_major(x, rows, d_in),
            accumulate,
            backend,
        );
    }
}

/// A stack of [`Linear`] layers with `tanh` between them (and after the last one when
/// `final_tanh`), named like PyTorch's `nn.Sequential` (`0.weight`, `2.weight`, …).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
    /// Whether the output also goes through `tanh` (a trunk) or stays linear (a head).
    pub final_tanh: bool,
}

/// Activations and scratch of one [`Mlp`], reused across calls.
#[derive(Debug, Default, Clone)]
pub struct MlpCache {
    outs: Vec<Vec<f32>>,
    d_cur: Vec<f32>,
    d_next: Vec<f32>,
    scratch: Vec<f32>,
    rows: usize,
}

impl MlpCache {
    /// Rows of the last forward pass.
    pub fn rows(&self) -> usize {
        self.rows
    }
}

impl Mlp {
    /// Registers layers of widths `sizes = [d_in, h1, …, d_out]` under the current prefix.
    ///
    /// # Panics
    /// If `sizes` has fewer than two entries.
    pub fn register(b: &mut LayoutBuilder, sizes: &[usize], final_tanh: bool) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs an input and an output width");
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(l, w)| b.scoped(&(2 * l).to_string(), |b| Linear::register(b, w[0], w[1])))
            .collect();
        Self { layers, final_tanh }
    }

    /// Input width.
    pub fn d_in(&self) -> usize {
        self.layers[0].d_in
    }

    /// Output width.
    pub fn d_out(&self) -> usize {
        self.layers[self.layers.len() - 1].d_out
    }

    /// Hidden layers get `hidden_gain`; the last layer gets `out_gain` (or `hidden_gain` when
    /// it is followed by `tanh`).
    pub fn init(&self, p: &mut Params, hidden_gain: f32, out_gain: f32, rng: &mut Pcg64) {
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let gain = if l == last && !self.final_tanh { out_gain } else { hidden_gain };
            layer.init(p, gain, rng);
        }
    }

    /// Sets this MLP's gradients in `g` to zero (a head left out of an overwriting backward).
    pub fn zero_grads(&self, g: &mut Grads) {
        for l in &self.layers {
            g.get_mut(l.weight).fill(0.0);
            g.get_mut(l.bias).fill(0.0);
        }
    }

    /// `(weight, out, in)` of the layers that read packed weights.
    pub fn packed_weights(&self) -> impl Iterator<Item = (ParamId, usize, usize)> + '_ {
        self.layers.iter().filter(|l| l.uses_pack()).map(|l| (l.weight, l.d_out, l.d_in))
    }

    /// The forward pass over `rows` rows of `x`; the output is [`Mlp::output`].
    pub fn forward(
        &self,
        p: &Params,
        packs: &PackCache,
        x: &[f32],
        rows: usize,
        cache: &mut MlpCache,
        backend: Backend,
    ) {
        let n = self.layers.len();
        cache.outs.resize_with(n, Vec::new);
        cache.rows = rows;
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, rest) = cache.outs.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &before[l - 1] };
            let out = &mut rest[0];
            out.resize(rows * layer.d_out, 0.0);
            layer.forward(p, packs, input, rows, out, backend);
            if l + 1 < n || self.final_tanh {
                act::tanh_inplace(backend, out);
            }
        }
    }

    /// The output of the last forward pass, `rows × d_out`.
    pub fn output<'a>(&self, cache: &'a MlpCache) -> &'a [f32] {
        &cache.outs[self.layers.len() - 1]
    }

    /// The backward pass of the last forward pass on `x`: adds (`accumulate`) or writes the
    /// parameter gradients into `g`, and writes (or adds) `dx` if asked.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        p: &Params,
        x: &[f32],
        cache: &mut MlpCache,
        dout: &[f32],
        g: &mut Grads,
        accumulate: bool,
        dx: Option<(&mut [f32], bool)>,
        backend: Backend,
    ) {
        let n = self.layers.len();
        let rows = cache.rows;
        let MlpCache { outs, d_cur, d_next, scratch, .. } = cache;
        d_cur.clear();
        d_cur.extend_from_slice(dout);
        if self.final_tanh {
            act::tanh_backward_inplace(backend, d_cur, &outs[n - 1]);
        }
        let mut dx = dx;
        for l in (0..n).rev() {
            let layer = &self.layers[l];
            let input: &[f32] = if l == 0 { x } else { &outs[l - 1] };
            if l > 0 {
                d_next.resize(rows * layer.d_in, 0.0);
                layer.backward(
                    p,
                    input,
                    rows,
                    d_cur,
                    g,
                    accumulate,
                    Some((d_next.as_mut_slice(), false)),
                    scratch,
                    backend,
                );
                act::tanh_backward_inplace(backend, d_next, &outs[l - 1]);
                std::mem::swap(d_cur, d_next);
            } else {
                layer.backward(p, input, rows, d_cur, g, accumulate, dx.take(), scratch, backend);
            }
        }
    }
}
