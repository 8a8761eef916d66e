//! The paper's domain: a finger on a cart finds two hidden bumps by touch and pushes the right
//! one to the right (`finger-sim`). Its agents are in [`crate::experts`], [`crate::dagger`] and
//! [`crate::baselines`]; its table is `results.md` and its figure the paper's Fig. 2.

use anyhow::Result;

use crate::contract::{Domain, Measure, ReferenceValue};

/// The Finger domain.
#[derive(Debug)]
pub struct Finger;

/// The Finger domain, as its agents' entries name it.
pub static FINGER: Finger = Finger;

impl Domain for Finger {
    fn name(&self) -> &'static str {
        "finger"
    }
    fn about(&self) -> &'static str {
        "the paper's finger on a cart, two hidden bumps (Nguyen et al., 2020); measured by the success rate"
    }
    fn measure(&self) -> Measure {
        Measure::SuccessRate
    }
    fn recipes(&self) -> &'static str {
        "full"
    }
    fn quick_recipes(&self) -> Option<&'static str> {
        Some("quick")
    }
    fn figure(&self) -> &'static str {
        "fig2"
    }
    fn problem(&self, _config: &serde_json::Value) -> Result<String> {
        Ok("Finger".to_string())
    }
    fn references(&self, _config: &serde_json::Value) -> Result<Vec<ReferenceValue>> {
        // The paper's figure compares its rows with the experts' levels, which are runs.
        Ok(Vec::new())
    }
    fn experts_as_references(&self) -> bool {
        true
    }
}
