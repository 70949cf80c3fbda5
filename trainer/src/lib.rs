//! Hierarchical SAC training of the ttfs compensators on the real plant and control core.
//!
//! `env` (tether and satellite environments), `replay`, `sac` (networks and update), `run`
//! (the loop, checkpoints, curves), `eval` and `export`.
pub mod env;
pub mod eval;
pub mod export;
pub mod frozen;
pub mod nn;
pub mod plot;
pub mod push;
pub mod replay;
pub mod rng;
pub mod run;
pub mod sac;
