//! Layers with hand-written forward and backward passes: [`Linear`], [`Mlp`], [`Lstm`], and
//! the two network shapes built from them, [`RecurrentNet`] (an LSTM with heads on its hidden
//! state) and [`MlpNet`] (an MLP trunk with heads).

mod linear;
mod lstm;
mod net;

pub use linear::{Linear, Mlp, MlpCache, NARROW_IN, PackCache, SMALL_OUT};
pub use lstm::{Lstm, LstmCache, LstmInit, LstmState, LstmStepScratch};
pub use net::{HeadConfig, HeadRows, MlpNet, MlpNetConfig, RecurrentNet, RecurrentNetConfig};
