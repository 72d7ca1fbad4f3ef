//! Checkpoint files: everything a run needs to continue bit for bit, written atomically.
//!
//! Layout: `SACKPT01` magic, `u64` header length, the JSON header (config, counters, RNG
//! states, normaliser, env and agent state, tensor names and shapes), `u64` blob length, the
//! `f32` little-endian blob (parameters, then Adam moments), and an FNV-1a-64 checksum of all
//! preceding bytes. A truncated or corrupted file fails the checksum.

use crate::config::TrainConfig;
use sa_core::rng::Rng;
use sa_core::{ObsNormalizer, Space};
use sa_ppo::{AdamState, AgentState, NamedTensor};
use serde::{Deserialize, Serialize};
use std::path::Path;

const MAGIC: &[u8; 8] = b"SACKPT01";

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read checkpoint {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} is not a skill-action checkpoint (bad magic bytes)")]
    NotACheckpoint { path: String },
    #[error(
        "checkpoint {path} is truncated or corrupt ({what}); use an earlier checkpoint (RUN/checkpoints/previous.ckpt; `sa train --resume` falls back to it by itself) or retrain"
    )]
    Corrupt { path: String, what: String },
    #[error("checkpoint {path} does not fit: {what}")]
    Mismatch { path: String, what: String },
}

/// The training loop's counters and generators.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    pub global_step: u64,
    pub iteration: u64,
    pub episodes: u64,
    pub rng_policy: Rng,
    pub rng_update: Rng,
    /// The current (normalised) observations of every env.
    pub obs: Vec<f32>,
    pub normalizer: ObsNormalizer,
    pub envs: serde_json::Value,
}

/// A whole checkpoint in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub config: TrainConfig,
    pub obs_dim: usize,
    pub action_space: Space,
    pub state: LoopState,
    pub agent: AgentState,
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: u32,
    config: TrainConfig,
    obs_dim: usize,
    action_space: Space,
    state: LoopState,
    agent_extra: serde_json::Value,
    adam_step: u64,
    params: Vec<(String, Vec<usize>)>,
    /// Length of each parameter's Adam moments (0 = none yet).
    moments: Vec<usize>,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

impl Checkpoint {
    pub fn to_bytes(&self) -> Result<Vec<u8>, serde_json::Error> {
        let header = Header {
            format: 1,
            config: self.config.clone(),
            obs_dim: self.obs_dim,
            action_space: self.action_space.clone(),
            state: self.state.clone(),
            agent_extra: self.agent.extra.clone(),
            adam_step: self.agent.adam.step,
            params: self
                .agent
                .params
                .iter()
                .map(|p| (p.name.clone(), p.shape.clone()))
                .collect(),
            moments: self
                .agent
                .adam
                .moments
                .iter()
                .map(|m| m.as_ref().map_or(0, |(m, _)| m.len()))
                .collect(),
        };
        let header = serde_json::to_vec(&header)?;
        let mut blob: Vec<u8> = Vec::new();
        let mut put = |v: &[f32]| {
            for x in v {
                blob.extend_from_slice(&x.to_le_bytes());
            }
        };
        for p in &self.agent.params {
            put(&p.values);
        }
        for (m, v) in self.agent.adam.moments.iter().flatten() {
            put(m);
            put(v);
        }
        let mut out = Vec::with_capacity(header.len() + blob.len() + 32);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        out.extend_from_slice(&(blob.len() as u64).to_le_bytes());
        out.extend_from_slice(&blob);
        let sum = fnv1a(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        Ok(out)
    }

    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, CheckpointError> {
        let corrupt = |what: &str| CheckpointError::Corrupt {
            path: path.to_string(),
            what: what.to_string(),
        };
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint {
                path: path.to_string(),
            });
        }
        if bytes.len() < 8 + 8 + 8 + 8 {
            return Err(corrupt("file too short"));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        let sum = u64::from_le_bytes(sum.try_into().map_err(|_| corrupt("checksum"))?);
        if fnv1a(body) != sum {
            return Err(corrupt("checksum mismatch"));
        }
        let read_u64 = |at: usize| -> Result<usize, CheckpointError> {
            let b = body
                .get(at..at + 8)
                .ok_or_else(|| corrupt("length field"))?;
            Ok(u64::from_le_bytes(b.try_into().map_err(|_| corrupt("length field"))?) as usize)
        };
        let hlen = read_u64(8)?;
        let header_bytes = body.get(16..16 + hlen).ok_or_else(|| corrupt("header"))?;
        let header: Header =
            serde_json::from_slice(header_bytes).map_err(|e| corrupt(&format!("header: {e}")))?;
        let blen = read_u64(16 + hlen)?;
        let blob = body
            .get(24 + hlen..24 + hlen + blen)
            .ok_or_else(|| corrupt("tensor data"))?;
        let mut floats = blob
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        let mut take = |n: usize| -> Result<Vec<f32>, CheckpointError> {
            let v: Vec<f32> = floats.by_ref().take(n).collect();
            if v.len() == n {
                Ok(v)
            } else {
                Err(corrupt("tensor data shorter than its header says"))
            }
        };
        let mut params = Vec::new();
        for (name, shape) in &header.params {
            params.push(NamedTensor {
                name: name.clone(),
                shape: shape.clone(),
                values: take(shape.iter().product())?,
            });
        }
        let mut moments = Vec::new();
        for n in &header.moments {
            moments.push(if *n == 0 {
                None
            } else {
                Some((take(*n)?, take(*n)?))
            });
        }
        Ok(Checkpoint {
            config: header.config,
            obs_dim: header.obs_dim,
            action_space: header.action_space,
            state: header.state,
            agent: AgentState {
                params,
                adam: AdamState {
                    step: header.adam_step,
                    moments,
                },
                extra: header.agent_extra,
            },
        })
    }

    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|error| CheckpointError::Io {
            path: path.display().to_string(),
            error,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Write atomically: a temp file in the same directory, fsync, rename.
    /// Nothing is written if the state cannot be serialised: the last good file stays.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let bytes = self.to_bytes().map_err(std::io::Error::other)?;
        write_atomic(path, &bytes)
    }
}

/// Write `bytes` to `path` and fsync it ([`sa_run::write_durable`]). On failure the partial
/// file is removed, and the error names the path (a full disk says which file it could not write).
pub fn write_durable(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    sa_run::write_durable(path, bytes).map_err(Into::into)
}

/// Write `bytes` to `path` via `path.tmp` + rename, so a reader never sees a partial file
/// ([`sa_run::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    sa_run::write_atomic(path, bytes).map_err(Into::into)
}
