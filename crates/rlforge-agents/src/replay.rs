//! The replay buffer of the off-policy agents (DQN): a fixed-capacity ring of transitions
//! `(obs, action, reward, next_obs, terminated)` with `f32` observations, sampled
//! uniformly with the agent's seeded [`Rng`], and a byte-exact state for checkpoints.
//!
//! # Truncation (SB3's `handle_timeout_termination`)
//! An env whose episode ends is reset within the same step (`SameStep` autoreset), so the
//! observation the vector env returns is already the next episode's first one. For every
//! finished env [`ReplayBuffer::add_step`] stores the episode's final observation (the
//! vector env's `final_observations`) as `next_obs`, and marks the transition terminated
//! only if the episode *terminated*: a truncated (time-limit) step still bootstraps from
//! `Q(final obs)` (SB3's `timeouts` in `ReplayBuffer`, SB3 issue #633). With
//! `handle_timeout_termination = false` truncations are stored as terminations (SB3's
//! behaviour without the flag).
//!
//! # Layout
//! Rows are stored flat, one transition per row, in the order they were added (env `0..n`
//! of each vector step in turn); once full, the oldest row is overwritten. SB3 lays its
//! buffer out as `[buffer_size / n_envs, n_envs]` and samples a position and an env; here
//! `buffer_size` is the number of transitions over all envs, sampled uniformly, which is
//! the same distribution when every env has contributed equally. The arrays grow as rows
//! arrive (a large `buffer_size` costs memory only once it is used).

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};
use serde::{Deserialize, Serialize};

use rlforge_core::{Rng, Status};
use rlforge_nn::io::{seal, verify};

use crate::error::{AgentsError, Result, invalid};

/// The metadata key of a replay-state file (a JSON [`ReplayHeader`]).
pub const REPLAY_KEY: &str = "rlforge.replay_state";

/// A fixed-capacity ring of transitions.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    /// The row the next transition is written to.
    pos: usize,
    /// Store truncations as non-terminal, bootstrapping from the final observation (true,
    /// SB3's default).
    pub handle_timeout_termination: bool,
}

/// One sampled minibatch, row-major (reused between samples: no allocation once sized).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Sampled rows of the buffer.
    pub indices: Vec<usize>,
    /// Observations, `[batch, obs_dim]`.
    pub obs: Vec<f32>,
    /// Actions, `[batch, action_dim]`.
    pub actions: Vec<f32>,
    /// Rewards, `[batch]`.
    pub rewards: Vec<f32>,
    /// Next observations (the final observation at an episode's end), `[batch, obs_dim]`.
    pub next_obs: Vec<f32>,
    /// 1 where the transition terminated (no bootstrap), else 0 (SB3's `dones`).
    pub terminated: Vec<f32>,
}

impl Batch {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// One stored transition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition<'a> {
    /// The observation acted in.
    pub obs: &'a [f32],
    /// The action taken.
    pub action: &'a [f32],
    /// The reward.
    pub reward: f32,
    /// The next observation (the final one at an episode's end).
    pub next_obs: &'a [f32],
    /// Whether the episode terminated there (no bootstrap).
    pub terminated: bool,
}

/// What a replay-state file records besides the arrays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayHeader {
    /// Capacity in transitions.
    pub capacity: usize,
    /// Observation values per row.
    pub obs_dim: usize,
    /// Action values per row.
    pub action_dim: usize,
    /// Rows stored.
    pub len: usize,
    /// The row the next transition is written to.
    pub pos: usize,
    /// [`ReplayBuffer::handle_timeout_termination`].
    pub handle_timeout_termination: bool,
    /// The caller's own record (e.g. the update the state belongs to), as JSON.
    pub extra: serde_json::Value,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions of `obs_dim` observation values and
    /// `action_dim` action values (all at least 1).
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        for (field, v) in [
            ("buffer_size", capacity),
            ("replay obs_dim", obs_dim),
            ("replay action_dim", action_dim),
        ] {
            if v == 0 {
                return Err(invalid(field, v, "at least 1"));
            }
        }
        Ok(Self {
            capacity,
            obs_dim,
            action_dim,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            pos: 0,
            handle_timeout_termination: true,
        })
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Whether the ring is full (the next row overwrites the oldest).
    pub fn is_full(&self) -> bool {
        self.len() == self.capacity
    }

    /// Observation values per row.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Row `i` of the buffer.
    pub fn row(&self, i: usize) -> Option<Transition<'_>> {
        (i < self.len()).then(|| {
            let (od, ad) = (self.obs_dim, self.action_dim);
            Transition {
                obs: &self.obs[i * od..(i + 1) * od],
                action: &self.actions[i * ad..(i + 1) * ad],
                reward: self.rewards[i],
                next_obs: &self.next_obs[i * od..(i + 1) * od],
                terminated: self.terminated[i],
            }
        })
    }

    /// Adds one transition (overwriting the oldest once full).
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        let (od, ad) = (self.obs_dim, self.action_dim);
        for (what, want, got) in [
            ("replay obs", od, obs.len()),
            ("replay action", ad, action.len()),
            ("replay next_obs", od, next_obs.len()),
        ] {
            if want != got {
                return Err(invalid(
                    what,
                    format!("{got} values"),
                    &format!("{want} values"),
                ));
            }
        }
        let i = self.pos;
        if i == self.len() {
            // Still growing: rows are appended in ring order.
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.terminated.push(terminated);
        } else {
            self.obs[i * od..(i + 1) * od].copy_from_slice(obs);
            self.next_obs[i * od..(i + 1) * od].copy_from_slice(next_obs);
            self.actions[i * ad..(i + 1) * ad].copy_from_slice(action);
            self.rewards[i] = reward;
            self.terminated[i] = terminated;
        }
        self.pos = (i + 1) % self.capacity;
        Ok(())
    }

    /// Adds the transitions of one vector-env step of `n = rewards.len()` envs: `obs` the
    /// observations acted in, `actions` the stored actions, then what the step returned
    /// (`next_obs` — the next episode's first observation for finished envs — and
    /// `final_obs`, read for finished envs only). See the module docs for truncation.
    pub fn add_step(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rewards: &[f64],
        statuses: &[Status],
        next_obs: &[f32],
        final_obs: &[f32],
    ) -> Result<()> {
        let (od, ad) = (self.obs_dim, self.action_dim);
        let n = rewards.len();
        if statuses.len() != n || obs.len() != n * od || next_obs.len() != n * od {
            return Err(invalid(
                "replay add_step",
                format!(
                    "{} statuses, {} obs and {} next_obs values for {n} rewards",
                    statuses.len(),
                    obs.len(),
                    next_obs.len()
                ),
                &format!("{n} statuses and {} values each", n * od),
            ));
        }
        for (i, &s) in statuses.iter().enumerate() {
            let next = if s.is_done() {
                final_obs.get(i * od..(i + 1) * od).ok_or_else(|| {
                    invalid(
                        "replay final_obs",
                        format!("{} values", final_obs.len()),
                        &format!("{} values", n * od),
                    )
                })?
            } else {
                &next_obs[i * od..(i + 1) * od]
            };
            let terminated =
                s.is_terminated() || (s.is_truncated() && !self.handle_timeout_termination);
            self.push(
                &obs[i * od..(i + 1) * od],
                &actions[i * ad..(i + 1) * ad],
                rewards[i] as f32,
                next,
                terminated,
            )?;
        }
        Ok(())
    }

    /// Samples `batch_size` rows uniformly with replacement from the stored ones (SB3's
    /// `np.random.randint(0, upper_bound, size=batch_size)`) into `out`.
    pub fn sample(&self, batch_size: usize, rng: &mut Rng, out: &mut Batch) -> Result<()> {
        let len = self.len();
        if len == 0 {
            return Err(invalid(
                "replay buffer",
                "empty",
                "at least one transition before sampling",
            ));
        }
        let (od, ad) = (self.obs_dim, self.action_dim);
        out.indices.clear();
        out.indices.extend((0..batch_size).map(|_| rng.index(len)));
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        for &i in &out.indices {
            out.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            out.actions
                .extend_from_slice(&self.actions[i * ad..(i + 1) * ad]);
            out.rewards.push(self.rewards[i]);
            out.terminated
                .push(if self.terminated[i] { 1.0 } else { 0.0 });
        }
        Ok(())
    }

    /// The buffer's exact state as sealed safetensors bytes (CRC-32 in the header, see
    /// [`rlforge_nn::io::seal`]): its arrays, plus the caller's `extra` 1-D `f32` tensors
    /// (e.g. a target network) and `extra_meta` (a JSON record). [`ReplayBuffer::from_bytes`]
    /// restores it bit for bit.
    pub fn to_bytes(
        &self,
        extra: &[(&str, &[f32])],
        extra_meta: serde_json::Value,
    ) -> Result<Vec<u8>> {
        let mem = Path::new("<memory>");
        let fmt = |e: &dyn std::fmt::Display| AgentsError::CheckpointFormat {
            path: mem.to_path_buf(),
            message: e.to_string(),
        };
        let header = ReplayHeader {
            capacity: self.capacity,
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            len: self.len(),
            pos: self.pos,
            handle_timeout_termination: self.handle_timeout_termination,
            extra: extra_meta,
        };
        let f32_bytes =
            |xs: &[f32]| -> Vec<u8> { xs.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let len = self.len();
        let mut data: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = vec![
            (
                "replay.obs".into(),
                Dtype::F32,
                vec![len, self.obs_dim],
                f32_bytes(&self.obs),
            ),
            (
                "replay.next_obs".into(),
                Dtype::F32,
                vec![len, self.obs_dim],
                f32_bytes(&self.next_obs),
            ),
            (
                "replay.actions".into(),
                Dtype::F32,
                vec![len, self.action_dim],
                f32_bytes(&self.actions),
            ),
            (
                "replay.rewards".into(),
                Dtype::F32,
                vec![len],
                f32_bytes(&self.rewards),
            ),
            (
                "replay.terminated".into(),
                Dtype::U8,
                vec![len],
                self.terminated.iter().map(|&t| t as u8).collect(),
            ),
        ];
        for (name, xs) in extra {
            data.push((
                (*name).to_owned(),
                Dtype::F32,
                vec![xs.len()],
                f32_bytes(xs),
            ));
        }
        let views = data
            .iter()
            .map(|(name, dtype, shape, bytes)| {
                TensorView::new(*dtype, shape.clone(), bytes)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| fmt(&e))
            })
            .collect::<Result<Vec<_>>>()?;
        let json = serde_json::to_string(&header).map_err(|e| fmt(&e))?;
        // One metadata key: a HashMap's order varies, so two would make the bytes vary.
        let meta = HashMap::from([(REPLAY_KEY.to_owned(), json)]);
        let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| fmt(&e))?;
        Ok(seal(&bytes)?)
    }

    /// Restores a buffer from [`ReplayBuffer::to_bytes`]'s bytes (named `path` in errors,
    /// checked against their CRC-32 first): the buffer, the extra tensors by name and the
    /// caller's record.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
    ) -> Result<(Self, HashMap<String, Vec<f32>>, serde_json::Value)> {
        let fmt = |m: String| AgentsError::CheckpointFormat {
            path: path.to_path_buf(),
            message: m,
        };
        verify(bytes, path, &[]).map_err(|e| match e {
            rlforge_nn::NnError::Format { message, .. } => fmt(message),
            other => other.into(),
        })?;
        let (_, meta) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| fmt(e.to_string()))?;
        let json = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(REPLAY_KEY))
            .ok_or_else(|| fmt(format!("no {REPLAY_KEY:?} metadata (not a replay state)")))?;
        let h: ReplayHeader = serde_json::from_str(json).map_err(|e| fmt(e.to_string()))?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| fmt(e.to_string()))?;
        let tensor = |name: &str, dtype: Dtype, shape: &[usize]| -> Result<Vec<u8>> {
            let t = st.tensor(name).map_err(|e| fmt(format!("{name}: {e}")))?;
            if t.dtype() != dtype || t.shape() != shape {
                return Err(fmt(format!(
                    "{name}: expected {dtype:?} {shape:?}, found {:?} {:?}",
                    t.dtype(),
                    t.shape()
                )));
            }
            Ok(t.data().to_vec())
        };
        let to_f32 = |b: Vec<u8>| -> Vec<f32> {
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let (len, od, ad) = (h.len, h.obs_dim, h.action_dim);
        let mut buf = ReplayBuffer::new(h.capacity, od, ad)?;
        if len > h.capacity || h.pos >= h.capacity || (len < h.capacity && h.pos != len) {
            return Err(fmt(format!(
                "inconsistent ring: len {len}, pos {}, capacity {}",
                h.pos, h.capacity
            )));
        }
        buf.obs = to_f32(tensor("replay.obs", Dtype::F32, &[len, od])?);
        buf.next_obs = to_f32(tensor("replay.next_obs", Dtype::F32, &[len, od])?);
        buf.actions = to_f32(tensor("replay.actions", Dtype::F32, &[len, ad])?);
        buf.rewards = to_f32(tensor("replay.rewards", Dtype::F32, &[len])?);
        buf.terminated = tensor("replay.terminated", Dtype::U8, &[len])?
            .into_iter()
            .map(|b| b != 0)
            .collect();
        buf.pos = h.pos;
        buf.handle_timeout_termination = h.handle_timeout_termination;
        let mut extra = HashMap::new();
        for (name, t) in st.tensors() {
            if !name.starts_with("replay.") && t.dtype() == Dtype::F32 {
                extra.insert(name, to_f32(t.data().to_vec()));
            }
        }
        Ok((buf, extra, h.extra))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filled(capacity: usize, rows: usize) -> ReplayBuffer {
        let mut b = ReplayBuffer::new(capacity, 2, 1).unwrap();
        for i in 0..rows {
            let x = i as f32;
            b.push(
                &[x, -x],
                &[(i % 3) as f32],
                0.5 * x,
                &[x + 1.0, -x - 1.0],
                i % 4 == 3,
            )
            .unwrap();
        }
        b
    }

    /// The ring keeps the newest `capacity` rows, overwriting the oldest in order.
    #[test]
    fn ring_overwrites_the_oldest_rows() {
        let b = filled(5, 12);
        assert_eq!((b.len(), b.pos), (5, 12 % 5));
        assert!(b.is_full());
        // Row r holds the newest transition i with i % 5 == r (i in 7..12).
        for r in 0..5 {
            let i = (7..12).find(|i| i % 5 == r).unwrap();
            let Transition {
                obs: o,
                action: a,
                reward: rew,
                next_obs: n,
                terminated: t,
            } = b.row(r).unwrap();
            assert_eq!(o, &[i as f32, -(i as f32)]);
            assert_eq!(a, &[(i % 3) as f32]);
            assert_eq!(rew, 0.5 * i as f32);
            assert_eq!(n, &[i as f32 + 1.0, -(i as f32) - 1.0]);
            assert_eq!(t, i % 4 == 3);
        }
        assert!(b.row(5).is_none());
        let e = ReplayBuffer::new(0, 2, 1).unwrap_err().to_string();
        assert!(e.contains("buffer_size = 0"), "{e}");
    }

    /// A finished env stores its final observation as `next_obs`; a truncation is not a
    /// termination unless `handle_timeout_termination` is off.
    #[test]
    fn truncation_stores_the_final_observation_and_is_not_terminal() {
        for handle in [true, false] {
            let mut b = ReplayBuffer::new(10, 1, 1).unwrap();
            b.handle_timeout_termination = handle;
            let statuses = [Status::Running, Status::Terminated, Status::Truncated];
            // next_obs holds the reset observations (100+) of finished envs.
            b.add_step(
                &[1.0, 2.0, 3.0],
                &[0.0, 1.0, 0.0],
                &[1.0, 2.0, 3.0],
                &statuses,
                &[11.0, 100.0, 101.0],
                &[-1.0, 12.0, 13.0],
            )
            .unwrap();
            let rows: Vec<_> = (0..3).map(|i| b.row(i).unwrap()).collect();
            assert_eq!(rows[0].next_obs, &[11.0]);
            assert_eq!(rows[1].next_obs, &[12.0]);
            assert_eq!(rows[2].next_obs, &[13.0]);
            assert!(!rows[0].terminated && rows[1].terminated);
            assert_eq!(rows[2].terminated, !handle);
        }
    }

    /// Sampling is a function of the generator, covers every stored row, and its counts
    /// are within 5 standard deviations of uniform.
    #[test]
    fn sampling_is_seeded_and_uniform() {
        let b = filled(50, 30);
        let (mut x, mut y) = (Batch::default(), Batch::default());
        b.sample(64, &mut Rng::seed_from_u64(3), &mut x).unwrap();
        b.sample(64, &mut Rng::seed_from_u64(3), &mut y).unwrap();
        assert_eq!(x, y);
        assert_eq!(x.obs.len(), 64 * 2);
        for (k, &i) in x.indices.iter().enumerate() {
            let t = b.row(i).unwrap();
            assert_eq!(&x.obs[2 * k..2 * k + 2], t.obs);
            assert_eq!(&x.next_obs[2 * k..2 * k + 2], t.next_obs);
            assert_eq!((x.actions[k], x.rewards[k]), (t.action[0], t.reward));
            assert_eq!(x.terminated[k], t.terminated as u8 as f32);
        }
        let mut rng = Rng::seed_from_u64(4);
        let mut counts = [0usize; 30];
        let draws = 30_000;
        for _ in 0..draws / 100 {
            b.sample(100, &mut rng, &mut x).unwrap();
            for &i in &x.indices {
                counts[i] += 1;
            }
        }
        let (p, n) = (1.0 / 30.0, draws as f64);
        let sd = (n * p * (1.0 - p)).sqrt();
        for c in counts {
            assert!((c as f64 - n * p).abs() < 5.0 * sd, "{counts:?}");
        }
        let empty = ReplayBuffer::new(4, 2, 1).unwrap();
        assert!(empty.sample(1, &mut rng, &mut x).is_err());
    }

    /// The byte state restores the buffer exactly (full and partly filled), with the extra
    /// tensors and record; a flipped byte is refused.
    #[test]
    fn byte_state_round_trips_exactly_and_refuses_corruption() {
        for b in [filled(5, 12), filled(8, 3)] {
            let extra = [1.5f32, -0.0, f32::MIN_POSITIVE];
            let meta = serde_json::json!({"update": 7});
            let bytes = b.to_bytes(&[("target", &extra)], meta.clone()).unwrap();
            let (c, ex, m) = ReplayBuffer::from_bytes(&bytes, Path::new("x")).unwrap();
            assert_eq!(c, b);
            assert_eq!(m, meta);
            let t = &ex["target"];
            assert!(
                t.iter()
                    .zip(&extra)
                    .all(|(p, q)| p.to_bits() == q.to_bits())
            );
            assert_eq!(c.to_bytes(&[("target", &extra)], meta).unwrap(), bytes);
            let mut bad = bytes.clone();
            let last = bad.len() - 1;
            bad[last] ^= 1;
            let e = ReplayBuffer::from_bytes(&bad, Path::new("x")).unwrap_err();
            assert!(e.to_string().contains("checksum"), "{e}");
        }
    }
}
