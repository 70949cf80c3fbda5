//! Hierarchical SAC training of the ttfs compensators on the real plant and control core.
//!
//! `env` (tether and satellite environments), `replay`, `sac` (networks and update), `config`
//! (a run's settings), `dispersion` (episodes drawn from a campaign spec), `run` (the loop), `curves`, `checkpoint`, `evaluation` (during
//! training), `bench`, `eval` (`trainer eval`: the four-way comparison) and `export`.
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod curves;
pub mod dispersion;
pub mod env;
pub mod eval;
pub mod evaluation;
pub mod export;
pub mod frozen;
pub mod nn;
pub mod plot;
pub mod push;
pub mod replay;
pub mod rng;
pub mod run;
pub mod sac;
