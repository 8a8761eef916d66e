//! The reference implementation: the networks of [`crate::nn`] rebuilt from stock candle
//! layers (`candle_nn::lstm`, `candle_nn::linear`) on the same weights, with candle's
//! autograd, plus an RMSprop written as a `candle_nn::Optimizer` and gradient clipping on a
//! `GradStore`.
//!
//! This is what a straightforward candle port looks like. The tests check every
//! hand-written gradient against it, and the `stock/...` benchmarks time it on the same
//! shapes as the hand-written passes. It is not meant for training runs: it is several times
//! slower (see `docs/results/training-core-bench.md`).
//!
//! Thread count: candle's CPU matmul asks `gemm` for `RAYON_NUM_THREADS` threads (read on
//! every call by `candle_core::utils::get_num_threads`, defaulting to the number of physical
//! cores). Set `RAYON_NUM_THREADS=1` in the environment of a process that runs these paths
//! next to other workers; the hand-written paths never start a thread.

use candle_core::backprop::GradStore;
use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{LSTMConfig, Module, RNN, VarBuilder, VarMap};

use crate::error::Result;
use crate::loss::A2cCoefs;
use crate::nn::{HeadRows, MlpNet, RecurrentNet};
use crate::optim::RmsPropConfig;
use crate::params::{Grads, Layout, Params};

/// The variables of a [`VarMap`] in the order of `layout` (never the map's hash order).
fn ordered_vars(map: &VarMap, layout: &Layout) -> Result<Vec<Var>> {
    let data = map.data().lock().map_err(|_| candle_core::Error::Msg("VarMap lock poisoned".into()))?;
    layout
        .params()
        .iter()
        .map(|p| {
            data.get(&p.name)
                .cloned()
                .ok_or_else(|| candle_core::Error::Msg(format!("VarMap has no {}", p.name)).into())
        })
        .collect()
}

/// Gathers the gradients of `vars` (in layout order) into a flat [`Grads`]; a variable with
/// no gradient gets zeros.
pub fn flat_grads(grads: &GradStore, vars: &[Var], layout: &std::sync::Arc<Layout>) -> Result<Grads> {
    let mut out = Grads::zeros(layout.clone());
    for (var, info) in vars.iter().zip(layout.params()) {
        if let Some(g) = grads.get(var.as_tensor()) {
            let v: Vec<f32> = g.flatten_all()?.to_vec1()?;
            out.get_mut(info.id).copy_from_slice(&v);
        }
    }
    Ok(out)
}

/// Copies the current values of `vars` (layout order) into a flat [`Params`].
pub fn flat_params(vars: &[Var], layout: &std::sync::Arc<Layout>) -> Result<Params> {
    let mut out = Params::zeros(layout.clone());
    for (var, info) in vars.iter().zip(layout.params()) {
        let v: Vec<f32> = var.as_tensor().flatten_all()?.to_vec1()?;
        out.get_mut(info.id).copy_from_slice(&v);
    }
    Ok(out)
}

/// A stock MLP head or trunk: linear layers with `tanh` between (and after the last one when
/// `final_tanh`).
#[derive(Debug, Clone)]
pub struct StockMlp {
    layers: Vec<candle_nn::Linear>,
    final_tanh: bool,
}

impl StockMlp {
    fn new(vb: VarBuilder<'_>, sizes: &[usize], final_tanh: bool) -> Result<Self> {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(l, w)| candle_nn::linear(w[0], w[1], vb.pp((2 * l).to_string())))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { layers, final_tanh })
    }

    /// The forward pass.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let n = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate() {
            h = layer.forward(&h)?;
            if l + 1 < n || self.final_tanh {
                h = h.tanh()?;
            }
        }
        Ok(h)
    }
}

fn head_sizes(d_in: usize, hidden: &[usize], d_out: usize) -> Vec<usize> {
    let mut s = vec![d_in];
    s.extend_from_slice(hidden);
    s.push(d_out);
    s
}

/// A [`RecurrentNet`] rebuilt from `candle_nn::lstm` and `candle_nn::linear`.
#[derive(Debug)]
pub struct StockRecurrentNet {
    layout: std::sync::Arc<Layout>,
    vars: Vec<Var>,
    lstm: candle_nn::LSTM,
    heads: Vec<StockMlp>,
    hidden: usize,
    device: Device,
}

impl StockRecurrentNet {
    /// The stock layers on a copy of `net`'s current weights.
    pub fn from_net(net: &RecurrentNet) -> Result<Self> {
        let device = Device::Cpu;
        let map = net.params().to_var_map(&device)?;
        let vb = VarBuilder::from_varmap(&map, DType::F32, &device);
        let cfg = net.config();
        let lstm = candle_nn::lstm(cfg.d_in, cfg.hidden, LSTMConfig::default(), vb.pp("lstm"))?;
        let heads = cfg
            .heads
            .iter()
            .map(|h| StockMlp::new(vb.pp(&h.name), &head_sizes(cfg.hidden, &h.hidden, h.d_out), false))
            .collect::<Result<Vec<_>>>()?;
        let vars = ordered_vars(&map, net.layout())?;
        Ok(Self { layout: net.layout().clone(), vars, lstm, heads, hidden: cfg.hidden, device })
    }

    /// The variables, in layout order (what an optimiser steps).
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// The layout of the network it was built from.
    pub fn layout(&self) -> &std::sync::Arc<Layout> {
        &self.layout
    }

    /// The device (the CPU).
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The forward pass over `x` (`[T, B, d_in]`) from `init` (`(h, c)`, zeros if `None`) with
    /// masks `[T, B]` multiplied into the state before each step, as in the reference
    /// PyTorch benchmark. Returns each head's output on the selected rows and the final state.
    pub fn forward_seq(
        &self,
        x: &Tensor,
        init: Option<(&Tensor, &Tensor)>,
        masks: Option<&Tensor>,
        rows: HeadRows,
    ) -> Result<(Vec<Tensor>, (Tensor, Tensor))> {
        let (t, b, _) = x.dims3()?;
        let (mut h, mut c) = match init {
            Some((h, c)) => (h.clone(), c.clone()),
            None => {
                let z = Tensor::zeros((b, self.hidden), DType::F32, &self.device)?;
                (z.clone(), z)
            }
        };
        let mut hs = Vec::with_capacity(t);
        for s in 0..t {
            if let Some(m) = masks {
                let m = m.get(s)?.unsqueeze(1)?;
                h = h.broadcast_mul(&m)?;
                c = c.broadcast_mul(&m)?;
            }
            let st = self.lstm.step(&x.get(s)?, &candle_nn::rnn::LSTMState::new(h, c))?;
            h = st.h().clone();
            c = st.c().clone();
            hs.push(h.clone());
        }
        let feat = match rows {
            HeadRows::All => Tensor::cat(&hs, 0)?,
            HeadRows::Last => h.clone(),
        };
        let outs = self.heads.iter().map(|head| head.forward(&feat)).collect::<Result<Vec<_>>>()?;
        Ok((outs, (h, c)))
    }

    /// One acting step (no gradient needed, but candle records it anyway).
    pub fn step(
        &self,
        x: &Tensor,
        h: &Tensor,
        c: &Tensor,
        heads: &[usize],
    ) -> Result<(Vec<Tensor>, (Tensor, Tensor))> {
        let st = self.lstm.step(x, &candle_nn::rnn::LSTMState::new(h.clone(), c.clone()))?;
        let outs = heads.iter().map(|&i| self.heads[i].forward(st.h())).collect::<Result<Vec<_>>>()?;
        Ok((outs, (st.h().clone(), st.c().clone())))
    }
}

/// An [`MlpNet`] rebuilt from `candle_nn::linear`.
#[derive(Debug)]
pub struct StockMlpNet {
    layout: std::sync::Arc<Layout>,
    vars: Vec<Var>,
    trunk: Option<StockMlp>,
    heads: Vec<StockMlp>,
}

impl StockMlpNet {
    /// The stock layers on a copy of `net`'s current weights.
    pub fn from_net(net: &MlpNet) -> Result<Self> {
        let device = Device::Cpu;
        let map = net.params().to_var_map(&device)?;
        let vb = VarBuilder::from_varmap(&map, DType::F32, &device);
        let cfg = net.config();
        let trunk = if cfg.trunk.is_empty() {
            None
        } else {
            Some(StockMlp::new(
                vb.pp("trunk"),
                &head_sizes(cfg.d_in, &cfg.trunk[..cfg.trunk.len() - 1], cfg.trunk[cfg.trunk.len() - 1]),
                true,
            )?)
        };
        let feat = cfg.trunk.last().copied().unwrap_or(cfg.d_in);
        let heads = cfg
            .heads
            .iter()
            .map(|h| StockMlp::new(vb.pp(&h.name), &head_sizes(feat, &h.hidden, h.d_out), false))
            .collect::<Result<Vec<_>>>()?;
        let vars = ordered_vars(&map, net.layout())?;
        Ok(Self { layout: net.layout().clone(), vars, trunk, heads })
    }

    /// The variables, in layout order.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// The layout of the network it was built from.
    pub fn layout(&self) -> &std::sync::Arc<Layout> {
        &self.layout
    }

    /// Every head's output on `x` (`[rows, d_in]`).
    pub fn forward(&self, x: &Tensor) -> Result<Vec<Tensor>> {
        let feat = match &self.trunk {
            Some(t) => t.forward(x)?,
            None => x.clone(),
        };
        self.heads.iter().map(|h| h.forward(&feat)).collect()
    }
}

/// The A2C loss of the reference benchmark on candle tensors (`actions` as `u32`).
pub fn a2c_loss(
    logits: &Tensor,
    values: &Tensor,
    actions: &Tensor,
    returns: &Tensor,
    coefs: A2cCoefs,
) -> Result<Tensor> {
    let logp = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let p = logp.exp()?;
    let act_logp = logp.gather(&actions.unsqueeze(1)?, 1)?.squeeze(1)?;
    let values = values.flatten_all()?;
    let adv = (returns - &values)?;
    let pg = (adv.detach() * act_logp)?.mean_all()?.neg()?;
    let vloss = adv.sqr()?.mean_all()?;
    let ent = (p * &logp)?.sum(1)?.mean_all()?.neg()?;
    let loss = ((pg + (vloss * f64::from(coefs.value))?)? - (ent * f64::from(coefs.entropy))?)?;
    Ok(loss)
}

/// `torch.nn.utils.clip_grad_norm_` on a `GradStore`: rescales the gradients of `vars` when
/// their global norm exceeds `max_norm`; returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut GradStore, vars: &[Var], max_norm: f32) -> Result<f32> {
    let mut total = 0.0f64;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            total += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
        }
    }
    let norm = total.sqrt();
    let coef = f64::from(max_norm) / (norm + 1e-6);
    if coef < 1.0 {
        for v in vars {
            if let Some(g) = grads.get(v.as_tensor()) {
                let scaled = (g * coef)?;
                grads.insert(v.as_tensor(), scaled);
            }
        }
    }
    Ok(norm as f32)
}

/// `torch.optim.RMSprop` as a `candle_nn::Optimizer` (candle-nn ships only SGD and AdamW).
#[derive(Debug)]
pub struct StockRmsProp {
    vars: Vec<Var>,
    square_avg: Vec<Tensor>,
    config: RmsPropConfig,
}

impl candle_nn::Optimizer for StockRmsProp {
    type Config = RmsPropConfig;

    fn new(vars: Vec<Var>, config: RmsPropConfig) -> candle_core::Result<Self> {
        let square_avg =
            vars.iter().map(|v| v.as_tensor().zeros_like()).collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Self { vars, square_avg, config })
    }

    fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        let c = self.config;
        for (var, sq) in self.vars.iter().zip(self.square_avg.iter_mut()) {
            if let Some(g) = grads.get(var.as_tensor()) {
                *sq = ((&*sq * f64::from(c.alpha))? + (g.sqr()? * f64::from(1.0 - c.alpha))?)?;
                let avg = (sq.sqrt()? + f64::from(c.eps))?;
                let upd = ((g / avg)? * f64::from(c.lr))?;
                var.set(&(var.as_tensor() - upd)?)?;
            }
        }
        Ok(())
    }

    fn learning_rate(&self) -> f64 {
        f64::from(self.config.lr)
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.config.lr = lr as f32;
    }
}
