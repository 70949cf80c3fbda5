//! Checkpoints with exact resume: the networks, Adam moments, temperature and replay buffer
//! as safetensors, with the RNG position and the run's progress (JSON) inside the same file,
//! written then renamed: one rename commits the whole checkpoint, so a crash at any point
//! resumes from the previous one or the new one, never from a mix. `checkpoint.json` is a
//! readable copy of the progress, written after.
use std::collections::HashMap;
use std::fs;
use std::path::Path;

use candle_core::{Device, Tensor};
use msgs::folder::train as files;
use serde::{Deserialize, Serialize};

use crate::curves::{EpisodeRow, EvalRow};
use crate::error::{io, read_text, RunError};
use crate::replay::Replay;
use crate::rng::{Rng, RngState};
use crate::sac::Sac;

pub use crate::error::RestoreError;

/// The state a checkpoint carries besides the tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Meta {
    pub(crate) total_steps: u64,
    pub(crate) episode: u64,
    pub(crate) rng_seed: Vec<u8>,
    pub(crate) rng_stream: u64,
    pub(crate) rng_word_pos: String,
    pub(crate) opt_steps: u64,
    /// Actor and temperature optimiser steps (absent in checkpoints from before the critic
    /// burn-in existed: then equal to `opt_steps`).
    #[serde(default)]
    pub(crate) actor_opt_steps: Option<u64>,
    pub(crate) updates: u64,
    pub(crate) replay_head: usize,
    pub(crate) replay_len: usize,
    pub(crate) curves: Vec<EpisodeRow>,
    pub(crate) evals: Vec<EvalRow>,
    pub(crate) best_reward: Option<f64>,
    pub(crate) update_seconds: f64,
    pub(crate) env_seconds: f64,
}

pub(crate) fn save_checkpoint(
    out: &Path,
    sac: &Sac,
    replay: &Replay,
    rng: &Rng,
    meta: &Meta,
) -> Result<(), RunError> {
    let mut t = sac.tensors()?;
    let dev = Device::Cpu;
    let n = replay.len;
    let (od, ad) = (replay.obs_dim, replay.act_dim);
    t.insert(
        "replay.obs".into(),
        Tensor::from_slice(&replay.obs, (n, od), &dev)?,
    );
    t.insert(
        "replay.act".into(),
        Tensor::from_slice(&replay.act, (n, ad), &dev)?,
    );
    t.insert(
        "replay.rew".into(),
        Tensor::from_slice(&replay.rew, n, &dev)?,
    );
    t.insert(
        "replay.next_obs".into(),
        Tensor::from_slice(&replay.next_obs, (n, od), &dev)?,
    );
    t.insert(
        "replay.done".into(),
        Tensor::from_slice(&replay.done, n, &dev)?,
    );
    let st = rng.state();
    let mut meta = meta.clone();
    meta.rng_seed = st.seed.to_vec();
    meta.rng_stream = st.stream;
    meta.rng_word_pos = st.word_pos.to_string();
    let text = serde_json::to_string(&meta).expect("meta serialises");
    t.insert(
        META_TENSOR.into(),
        Tensor::from_slice(text.as_bytes(), text.len(), &dev)?,
    );
    // Write-then-rename (synced) so an interrupted save never leaves a torn checkpoint: a crash
    // mid-write resumes from the previous one. A full disk fails naming the file.
    let tmp = out.join(files::CHECKPOINT_TMP);
    let _ = fs::remove_file(&tmp);
    candle_core::safetensors::save(&t, &tmp).map_err(|e| RunError::Io {
        path: tmp.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    io(&tmp, fs::File::open(&tmp).and_then(|f| f.sync_all()))?;
    let p = out.join(files::CHECKPOINT);
    io(&p, fs::rename(&tmp, &p))?;
    let p = out.join(files::CHECKPOINT_META);
    io(&p, msgs::file::write_atomic(&p, text.as_bytes()))
}

/// The tensor of `checkpoint.safetensors` holding the progress JSON (its UTF-8 bytes).
const META_TENSOR: &str = "checkpoint.meta";

pub(crate) fn load_checkpoint(
    out: &Path,
    sac: &mut Sac,
    replay: &mut Replay,
) -> Result<(Meta, Rng), RunError> {
    let p = out.join(files::CHECKPOINT);
    let t: HashMap<String, Tensor> = candle_core::safetensors::load(&p, &Device::Cpu)
        .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))?;
    // The progress saved with these tensors; a checkpoint from before it was kept inside
    // has it in checkpoint.json only.
    let (text, from) = match t.get(META_TENSOR) {
        Some(m) => {
            let bytes = m
                .to_vec1::<u8>()
                .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))?;
            let text = String::from_utf8(bytes).map_err(|e| {
                RunError::Checkpoint(format!(
                    "{}: `{META_TENSOR}` is not UTF-8: {e}",
                    p.display()
                ))
            })?;
            (text, p.clone())
        }
        None => {
            let j = out.join(files::CHECKPOINT_META);
            (io(&j, read_text(&j, msgs::file::MAX_RECORD_LEN))?, j)
        }
    };
    let meta: Meta = serde_json::from_str(&text)
        .map_err(|e| RunError::Checkpoint(format!("{}: {e}", from.display())))?;
    sac.restore(
        &t,
        meta.opt_steps,
        meta.actor_opt_steps.unwrap_or(meta.opt_steps),
        meta.updates,
    )
    .map_err(RunError::Restore)?;
    let get = |k: &str| -> Result<Vec<f32>, RunError> {
        t.get(k)
            .ok_or_else(|| RunError::Checkpoint(format!("no `{k}` in {}", p.display())))?
            .flatten_all()
            .and_then(|x| x.to_vec1::<f32>())
            .map_err(RunError::Tensor)
    };
    replay.obs = get("replay.obs")?;
    replay.act = get("replay.act")?;
    replay.rew = get("replay.rew")?;
    replay.next_obs = get("replay.next_obs")?;
    replay.done = get("replay.done")?;
    replay.len = meta.replay_len;
    replay.head = meta.replay_head;
    if replay.rew.len() != replay.len || replay.obs.len() != replay.len * replay.obs_dim {
        return Err(RunError::Checkpoint(
            "the replay buffer in the checkpoint does not match its metadata or the config's \
             observation size"
                .into(),
        ));
    }
    let seed: [u8; 32] = meta
        .rng_seed
        .clone()
        .try_into()
        .map_err(|_| RunError::Checkpoint("rng seed must be 32 bytes".into()))?;
    let word_pos = meta
        .rng_word_pos
        .parse::<u128>()
        .map_err(|e| RunError::Checkpoint(format!("rng position: {e}")))?;
    let rng = Rng::from_state(&RngState {
        seed,
        stream: meta.rng_stream,
        word_pos,
    });
    Ok((meta, rng))
}
