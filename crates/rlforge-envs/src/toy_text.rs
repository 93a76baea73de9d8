//! Tabular MDPs as environments ([`MdpEnv`]) and Gymnasium's toy-text suite built on it:
//! FrozenLake, CliffWalking and Taxi, with Gymnasium's transition tables and ansi frames.
//!
//! # Semantics
//! * The state is an index into an [`Mdp`]. `reset` draws it from the model's start
//!   distribution and `step` draws a successor of the (state, action) row, both as
//!   Gymnasium's `categorical_sample` does: one `random()` from the env's NumPy
//!   [`Generator`] and the first index whose running sum (`np.cumsum`) exceeds it, index 0
//!   if none does. The successors are scanned in the order of Gymnasium's `P[s][a]` lists
//!   for FrozenLake, CliffWalking and rainy Taxi (duplicates and zero-probability entries
//!   included), in the model's order (by next state) for other models. Entering a terminal
//!   state ends the episode with [`Status::Terminated`].
//! * Observations ([`ObsEncoding`]): the state index (`Discrete(S)`, Gymnasium's encoding),
//!   a one-hot `Box(0, 1, (S,))`, or the grid cell `(row, col)` of a grid world as a `Box` or
//!   a `MultiDiscrete([rows, cols])`.
//! * Per-state action sets: the action space is `Discrete(A)` over the model's global action
//!   set; an action a state does not offer is an error ([`CoreError::Env`]) naming the actions
//!   it does offer. Every Gymnasium toy-text env offers all actions everywhere.
//! * Stepping in a terminal state (only possible without `OrderEnforcing`) behaves as
//!   Gymnasium's toy-text envs do: the agent stays, reward 0, `Terminated` again.
//!
//! # Fidelity
//! The dynamics equal Gymnasium 1.4's `env.unwrapped.P` tables: FrozenLake and CliffWalking
//! come from the grid presets of `rlforge_mdp::grid`, Taxi is rebuilt here from the rules of
//! `gymnasium/envs/toy_text/taxi.py` (`_build_dry_transitions`); the integration test
//! `tests/toy_text.rs` compares every row with the committed Gymnasium dumps. The random
//! streams are Gymnasium's too: the env's generator is `np_random(seed)`
//! ([`Generator::unseeded`] before the first seeded reset), and every reset and step draws
//! what Gymnasium's does, so seeded episodes equal Gymnasium's
//! (`tests/gymnasium_episodes.rs`).

use std::fmt::Write as _;
use std::sync::Arc;

use rlforge_core::error::check_len;
use rlforge_core::numpy_random::Generator;
use rlforge_core::{ActionRef, CoreError, Env, Info, Render, RenderMode, Space, Status, StepInfo};
use rlforge_mdp::grid::{CellKind, Direction, GridWorld, Slip};
use rlforge_mdp::{Mdp, MdpBuilder, MdpError};

use crate::error::EnvsError;
use crate::render::{GridPalette, RgbFrame, render_grid, render_taxi_frame};

const ANSI_ONLY: &[RenderMode] = &[RenderMode::Ansi];
const ANSI_AND_RGB: &[RenderMode] = &[RenderMode::Ansi, RenderMode::RgbArray];

/// How an [`MdpEnv`] encodes its state as an observation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ObsEncoding {
    /// The state index, `Discrete(n_states)` (Gymnasium's toy-text encoding).
    #[default]
    Index,
    /// A one-hot vector, `Box(0, 1, (n_states,), f32)`.
    OneHot,
    /// The grid cell `(row, col)` as `Box([0, 0], [rows - 1, cols - 1], f32)` (grid worlds).
    CoordsBox,
    /// The grid cell `(row, col)` as `MultiDiscrete([rows, cols])` (grid worlds).
    CoordsMultiDiscrete,
}

/// How an [`MdpEnv`] draws its ansi frame.
#[derive(Clone, Debug, PartialEq)]
enum TextStyle {
    /// `state <label> (last action <label>)`.
    Generic,
    /// A grid world's map with the agent's cell highlighted.
    Grid,
    /// Gymnasium FrozenLake's `_render_text`.
    FrozenLake,
    /// Gymnasium CliffWalking's `_render_text`.
    CliffWalking,
    /// Gymnasium Taxi's `_render_text`.
    Taxi,
}

/// A tabular [`Mdp`] as an [`Env`]. See the [module docs](self) for the semantics.
#[derive(Clone, Debug)]
pub struct MdpEnv {
    mdp: Arc<Mdp>,
    /// The grid world behind the model, for cell coordinates and map rendering.
    grid: Option<Arc<GridWorld>>,
    encoding: ObsEncoding,
    style: TextStyle,
    name: String,
    state: usize,
    last_action: Option<usize>,
    rng: Generator,
    /// The successor lists `categorical_sample` scans.
    sampler: Arc<Categorical>,
    /// Taxi's `fickle_passenger` option, if on.
    fickle: Option<Fickle>,
    observation_space: Space,
    action_space: Space,
}

/// Gymnasium Taxi's fickle passenger: armed at reset with `probability`, it changes the
/// destination once, on the first move with the passenger aboard.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Fickle {
    probability: f64,
    armed: bool,
}

/// Options of Gymnasium's Taxi-v4 (`gym.make("Taxi-v4", is_rainy=..., ...)`); the defaults
/// are the plain Taxi-v3 dynamics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaxiOptions {
    /// Moves go in the intended direction with `rainy_probability`, else to either lateral
    /// side (`(1 - p) / 2` each; a move blocked by a wall or the edge does not drift).
    pub is_rainy: bool,
    /// Probability of the intended move when rainy (0.8).
    pub rainy_probability: f64,
    /// With `fickle_probability` (drawn at reset) the passenger picks another destination,
    /// uniformly among the other three, on the first move after being picked up.
    pub fickle_passenger: bool,
    /// Probability that the passenger is fickle in an episode (0.3).
    pub fickle_probability: f64,
}

impl Default for TaxiOptions {
    fn default() -> Self {
        Self {
            is_rainy: false,
            rainy_probability: 0.8,
            fickle_passenger: false,
            fickle_probability: 0.3,
        }
    }
}

/// Gymnasium's `categorical_sample(probs, np_random)`: `argmax(cumsum(probs) > random())`,
/// over running sums already taken; index 0 when no sum exceeds the draw (NumPy's `argmax`
/// of all-false), as round-off below 1 can make happen.
#[inline]
fn categorical_index(cumsum: impl Iterator<Item = f64>, rng: &mut Generator) -> usize {
    let u = rng.random();
    cumsum
        .enumerate()
        .find(|&(_, c)| c > u)
        .map_or(0, |(i, _)| i)
}

/// One entry of a Gymnasium `P[s][a]` list: the running sum of the probabilities up to and
/// including it, the next state and the reward.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Outcome {
    cumsum: f64,
    next: usize,
    reward: f64,
}

/// The successor lists that [`MdpEnv`] samples from, indexed by model row, in Gymnasium's
/// order where the env is one of Gymnasium's; and the running sums of the start
/// distribution (`initial_state_distrib`, all states in index order).
#[derive(Debug, PartialEq)]
struct Categorical {
    rows: Vec<Box<[Outcome]>>,
    start: Box<[f64]>,
}

impl Categorical {
    /// Lists from `order(s, a)`, the `(probability, next, reward)` entries of Gymnasium's
    /// list, or the model's own successors where it gives `None`.
    fn build(
        mdp: &Mdp,
        order: impl Fn(usize, usize) -> Option<Vec<(f64, usize, f64)>>,
    ) -> Categorical {
        let mut rows = vec![Box::default(); mdp.n_rows()];
        for s in 0..mdp.n_states() {
            for a in mdp.actions(s).collect::<Vec<_>>() {
                let Some(row) = mdp.row(s, a) else { continue };
                let entries = order(s, a).unwrap_or_else(|| {
                    let succ = mdp.successors(row);
                    succ.into_iter().map(|(n, p, r)| (p, n, r)).collect()
                });
                let mut acc = 0.0;
                rows[row] = entries
                    .into_iter()
                    .map(|(p, next, reward)| {
                        acc += p;
                        Outcome {
                            cumsum: acc,
                            next,
                            reward,
                        }
                    })
                    .collect();
            }
        }
        let mut acc = 0.0;
        let start = mdp
            .start()
            .iter()
            .map(|&p| {
                acc += p;
                acc
            })
            .collect();
        Categorical { rows, start }
    }

    /// The start state.
    fn sample_start(&self, rng: &mut Generator) -> usize {
        categorical_index(self.start.iter().copied(), rng)
    }

    /// `(next, reward)` of `row`.
    fn sample(&self, row: usize, rng: &mut Generator) -> (usize, f64) {
        let list = &self.rows[row];
        let i = categorical_index(list.iter().map(|o| o.cumsum), rng);
        list.get(i).map_or((0, 0.0), |o| (o.next, o.reward))
    }
}

/// Gymnasium's `P[s][a]` list of a slippery FrozenLake or CliffWalking grid: the three
/// directions `(a - 1) % 4, a, (a + 1) % 4` in the env's own action numbering (FrozenLake:
/// left, down, right, up, so clockwise first; CliffWalking: up, right, down, left, so
/// counter-clockwise first), each landing where a slip-free move would.
fn slippery_grid_order(
    grid: &GridWorld,
    still: &GridWorld,
    style: &TextStyle,
    s: usize,
    a: usize,
) -> Option<Vec<(f64, usize, f64)>> {
    let Slip::Perpendicular { .. } = grid.slip() else {
        return None;
    };
    let dir = grid.action_direction(a)?;
    let probs = grid.slip().probabilities(dir);
    let (first, last) = match style {
        TextStyle::FrozenLake => (dir.clockwise(), dir.counter_clockwise()),
        TextStyle::CliffWalking => (dir.counter_clockwise(), dir.clockwise()),
        _ => return None,
    };
    // The slip-free move's one outcome `(next, reward)`: the same next state can come with
    // different rewards (CliffWalking's start: staying, -1, or the cliff, -100).
    let land = |d: Direction| -> Option<(usize, f64)> {
        let t = still.transitions(s, still.action_of(d)).ok()?;
        (t.len() == 1).then(|| (t[0].0, t[0].2))
    };
    [first, dir, last]
        .into_iter()
        .map(|d| {
            // cliffwalking.py: `1 / len(deltas)` for all three; frozen_lake.py:
            // `success_rate` for the intended move, `(1 - success_rate) / 2` for the others.
            let p = match style {
                TextStyle::CliffWalking => 1.0 / 3.0,
                _ => probs[d.index()],
            };
            let (next, reward) = land(d)?;
            Some((p, next, reward))
        })
        .collect()
}

fn mdp_error(name: &str, e: MdpError) -> EnvsError {
    EnvsError::InvalidParam {
        id: name.to_owned(),
        field: "model".to_owned(),
        value: e.to_string(),
        expected: "a valid tabular MDP".to_owned(),
    }
}

impl MdpEnv {
    /// The model as an env with index observations and generic text rendering.
    pub fn new(mdp: Mdp) -> Result<Self, EnvsError> {
        Self::from_arc(Arc::new(mdp))
    }

    /// Like [`new`](Self::new), sharing the model (cheap clones for vector envs).
    pub fn from_arc(mdp: Arc<Mdp>) -> Result<Self, EnvsError> {
        let observation_space = Space::discrete(mdp.n_states() as u64)?;
        let action_space = Space::discrete(mdp.n_actions() as u64)?;
        let sampler = Arc::new(Categorical::build(&mdp, |_, _| None));
        Ok(Self {
            mdp,
            grid: None,
            encoding: ObsEncoding::Index,
            style: TextStyle::Generic,
            name: "MdpEnv".to_owned(),
            state: 0,
            last_action: None,
            rng: Generator::unseeded(),
            sampler,
            fickle: None,
            observation_space,
            action_space,
        })
    }

    /// A grid world's exact model as an env; renders the map with the agent on it.
    pub fn from_grid(grid: &GridWorld) -> Result<Self, EnvsError> {
        let mdp = grid.to_mdp().map_err(|e| mdp_error(grid.name(), e))?;
        let mut env = Self::new(mdp)?;
        env.grid = Some(Arc::new(grid.clone()));
        env.style = TextStyle::Grid;
        env.name = grid.name().to_owned();
        Ok(env)
    }

    /// Gymnasium `FrozenLake-v1` with `map_name` `"4x4"` or `"8x8"` and `is_slippery`
    /// (Gymnasium's default is slippery: the intended direction or either perpendicular
    /// one, 1/3 each). Reward 1 on reaching G; holes and the goal end the episode.
    pub fn frozen_lake(map_name: &str, is_slippery: bool) -> Result<Self, EnvsError> {
        let preset = match (map_name, is_slippery) {
            ("4x4", false) => "frozenlake-4x4",
            ("4x4", true) => "frozenlake-4x4-slippery",
            ("8x8", false) => "frozenlake-8x8",
            ("8x8", true) => "frozenlake-8x8-slippery",
            _ => {
                return Err(EnvsError::InvalidParam {
                    id: "FrozenLake-v1".to_owned(),
                    field: "map_name".to_owned(),
                    value: format!("{map_name:?}"),
                    expected: "\"4x4\" or \"8x8\"".to_owned(),
                });
            }
        };
        Self::from_preset(preset, TextStyle::FrozenLake, "FrozenLake-v1")
    }

    /// Gymnasium `CliffWalking-v1` (Sutton & Barto Example 6.6): -1 a step; stepping into
    /// the cliff gives -100 and returns the agent to the start (not terminal); the goal
    /// ends the episode. `is_slippery` as in Gymnasium's `CliffWalkingSlippery-v1`.
    pub fn cliff_walking(is_slippery: bool) -> Result<Self, EnvsError> {
        let preset = if is_slippery {
            "cliffwalking-slippery"
        } else {
            "cliffwalking"
        };
        Self::from_preset(preset, TextStyle::CliffWalking, "CliffWalking-v1")
    }

    fn from_preset(preset: &str, style: TextStyle, name: &str) -> Result<Self, EnvsError> {
        let grid = rlforge_mdp::grid::preset(preset).map_err(|e| mdp_error(name, e))?;
        let mut env = Self::from_grid(&grid)?;
        env.style = style;
        env.name = name.to_owned();
        if grid.slip() != Slip::None {
            let still = grid.clone().with_slip(Slip::None)?;
            let style = env.style.clone();
            env.sampler = Arc::new(Categorical::build(&env.mdp, |s, a| {
                slippery_grid_order(&grid, &still, &style, s, a)
            }));
        }
        Ok(env)
    }

    /// Gymnasium `Taxi-v3`/`Taxi-v4` without rain or a fickle passenger (Dietterich 2000):
    /// 500 states `((row * 5 + col) * 5 + passenger) * 4 + destination`, 6 actions (south,
    /// north, east, west, pickup, dropoff), -1 a step, -10 for an illegal pickup or dropoff,
    /// +20 and termination for delivering the passenger.
    pub fn taxi() -> Result<Self, EnvsError> {
        let mut env = Self::new(taxi_mdp().map_err(|e| mdp_error("Taxi-v3", e))?)?;
        env.style = TextStyle::Taxi;
        env.name = "Taxi-v3".to_owned();
        Ok(env)
    }

    /// Gymnasium 1.4 `Taxi-v4` with its options ([`TaxiOptions`], `envs/toy_text/taxi.py`).
    /// The model ([`mdp`](Self::mdp)) holds the rainy dynamics; the fickle passenger is not
    /// Markov in the 500 states (it depends on a draw at reset) and lives in the env.
    pub fn taxi_with(opts: TaxiOptions) -> Result<Self, EnvsError> {
        for (field, p) in [
            ("rainy_probability", opts.rainy_probability),
            ("fickle_probability", opts.fickle_probability),
        ] {
            if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
                return Err(EnvsError::InvalidParam {
                    id: "Taxi-v4".to_owned(),
                    field: field.to_owned(),
                    value: p.to_string(),
                    expected: "a probability in [0, 1]".to_owned(),
                });
            }
        }
        let rainy = opts.is_rainy.then_some(opts.rainy_probability);
        let mut env = Self::new(taxi_mdp_with(rainy).map_err(|e| mdp_error("Taxi-v4", e))?)?;
        if let Some(p) = rainy {
            env.sampler = Arc::new(Categorical::build(&env.mdp, |s, a| {
                let (row, col, pass, dest) = taxi_decode(s);
                Some(
                    taxi_rainy_transitions(row, col, pass, dest, a, p)
                        .into_iter()
                        .map(|(q, next, r, _)| (q, next, r))
                        .collect(),
                )
            }));
        }
        env.style = TextStyle::Taxi;
        env.name = "Taxi-v4".to_owned();
        env.fickle = opts.fickle_passenger.then_some(Fickle {
            probability: opts.fickle_probability,
            armed: false,
        });
        Ok(env)
    }

    /// A grid preset of `rlforge_mdp::grid` (e.g. `"lecture-3x4"`) with `encoding`.
    pub fn grid_preset(preset: &str, encoding: ObsEncoding) -> Result<Self, EnvsError> {
        let grid = rlforge_mdp::grid::preset(preset)?;
        Self::from_grid(&grid)?.with_encoding(encoding)
    }

    /// Chooses the observation encoding; the coordinate encodings need a grid world.
    pub fn with_encoding(mut self, encoding: ObsEncoding) -> Result<Self, EnvsError> {
        let n = self.mdp.n_states();
        let grid_shape = self.grid.as_ref().map(|g| (g.n_rows(), g.n_cols()));
        self.observation_space = match (encoding, grid_shape) {
            (ObsEncoding::Index, _) => Space::discrete(n as u64)?,
            (ObsEncoding::OneHot, _) => Space::box_uniform(0.0, 1.0, &[n])?,
            (ObsEncoding::CoordsBox, Some((r, c))) => {
                Space::box_f32(&[0.0, 0.0], &[(r - 1) as f32, (c - 1) as f32])?
            }
            (ObsEncoding::CoordsMultiDiscrete, Some((r, c))) => {
                Space::multi_discrete(&[r as u64, c as u64])?
            }
            (_, None) => {
                return Err(EnvsError::InvalidParam {
                    id: self.name.clone(),
                    field: "encoding".to_owned(),
                    value: format!("{encoding:?}"),
                    expected: "Index or OneHot (coordinates need a grid world)".to_owned(),
                });
            }
        };
        self.encoding = encoding;
        Ok(self)
    }

    /// The model.
    pub fn mdp(&self) -> &Mdp {
        &self.mdp
    }

    /// The grid world behind the model, if any.
    pub fn grid(&self) -> Option<&GridWorld> {
        self.grid.as_deref()
    }

    /// Whether anything is random: a start distribution over several states or a row with
    /// several successors (CliffWalking-v1 is not: its episodes ignore the seed).
    pub fn is_stochastic(&self) -> bool {
        let m = &*self.mdp;
        m.start().iter().filter(|&&p| p > 0.0).count() > 1
            || (0..m.n_rows()).any(|r| m.successors(r).len() > 1)
    }

    /// The observation encoding.
    pub fn encoding(&self) -> ObsEncoding {
        self.encoding
    }

    /// The current state index.
    pub fn state(&self) -> usize {
        self.state
    }

    /// Puts the agent in state `s` (as assigning Gymnasium's `env.unwrapped.s`).
    pub fn set_state(&mut self, s: usize) -> Result<(), EnvsError> {
        if s >= self.mdp.n_states() {
            return Err(EnvsError::InvalidParam {
                id: self.name.clone(),
                field: "state".to_owned(),
                value: s.to_string(),
                expected: format!("a state index below {}", self.mdp.n_states()),
            });
        }
        self.state = s;
        Ok(())
    }

    /// The last action taken (`None` right after a reset).
    pub fn last_action(&self) -> Option<usize> {
        self.last_action
    }

    /// Sets the last action shown by the ansi frame (as Gymnasium's `lastaction`).
    pub fn set_last_action(&mut self, a: Option<usize>) {
        self.last_action = a;
    }

    /// Writes the observation of the current state.
    fn write_obs(&self, obs: &mut [f32]) -> Result<(), CoreError> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        match self.encoding {
            ObsEncoding::Index => obs[0] = self.state as f32,
            ObsEncoding::OneHot => {
                obs.fill(0.0);
                obs[self.state] = 1.0;
            }
            ObsEncoding::CoordsBox | ObsEncoding::CoordsMultiDiscrete => {
                let (r, c) = self
                    .grid
                    .as_ref()
                    .and_then(|g| g.coords(self.state))
                    .ok_or_else(|| CoreError::Env {
                        env: self.name.clone(),
                        reason: format!("state {} has no grid cell", self.state),
                    })?;
                obs[0] = r as f32;
                obs[1] = c as f32;
            }
        }
        Ok(())
    }

    /// The `rgb_array` picture of the current state: the grid with the agent
    /// ([`render_grid`]; FrozenLake and CliffWalking in their own palettes) or Taxi's map
    /// ([`render_taxi_frame`]). Errors for a model without a grid.
    pub fn render_frame(&self) -> Result<RgbFrame, EnvsError> {
        if self.style == TextStyle::Taxi {
            return render_taxi_frame(self.state);
        }
        let Some(g) = self.grid.as_deref() else {
            return Err(EnvsError::NotAnImage { mode: "ansi" });
        };
        let palette = match self.style {
            TextStyle::FrozenLake => GridPalette::FrozenLake,
            TextStyle::CliffWalking => GridPalette::CliffWalking,
            _ => GridPalette::Generic,
        };
        render_grid(g, g.coords(self.state), palette)
    }

    /// The ansi frame of the current state.
    pub fn render_text(&self) -> String {
        match self.style {
            TextStyle::FrozenLake => self.render_frozen_lake(),
            TextStyle::CliffWalking => self.render_cliff_walking(),
            TextStyle::Taxi => render_taxi(self.state, self.last_action),
            TextStyle::Grid => self.render_grid(),
            TextStyle::Generic => self.render_generic(),
        }
    }

    fn action_label(&self, a: usize) -> String {
        self.mdp
            .action_labels()
            .get(a)
            .cloned()
            .unwrap_or_else(|| a.to_string())
    }

    fn render_generic(&self) -> String {
        let label = self
            .mdp
            .state_labels()
            .and_then(|l| l.get(self.state))
            .map(|l| format!(" ({l})"))
            .unwrap_or_default();
        let mut out = format!("state {}{label}", self.state);
        if self.mdp.is_terminal(self.state) {
            out.push_str(" [terminal]");
        }
        if let Some(a) = self.last_action {
            let _ = write!(out, "  (action {})", self.action_label(a));
        }
        out.push('\n');
        out
    }

    /// The map with the agent's cell replaced by `@`, then the last action.
    fn render_grid(&self) -> String {
        let Some(g) = self.grid.as_deref() else {
            return self.render_generic();
        };
        let here = g.coords(self.state);
        let mut out = String::new();
        for r in 0..g.n_rows() {
            for c in 0..g.n_cols() {
                if here == Some((r, c)) {
                    out.push('@');
                } else {
                    out.push(g.symbol(r, c).unwrap_or('?'));
                }
            }
            out.push('\n');
        }
        if let Some(a) = self.last_action {
            let _ = writeln!(out, "  ({})", self.action_label(a));
        }
        out
    }

    fn render_frozen_lake(&self) -> String {
        let Some(g) = self.grid.as_deref() else {
            return self.render_generic();
        };
        let mut out = String::new();
        match self.last_action {
            Some(a) => {
                let name = ["Left", "Down", "Right", "Up"]
                    .get(a)
                    .copied()
                    .unwrap_or("?");
                let _ = writeln!(out, "  ({name})");
            }
            None => out.push('\n'),
        }
        let here = g.coords(self.state);
        for r in 0..g.n_rows() {
            for c in 0..g.n_cols() {
                let ch = g.symbol(r, c).unwrap_or('?').to_string();
                if here == Some((r, c)) {
                    out.push_str(&colorize(&ch, RED, false, true));
                } else {
                    out.push_str(&ch);
                }
            }
            out.push('\n');
        }
        out
    }

    fn render_cliff_walking(&self) -> String {
        let Some(g) = self.grid.as_deref() else {
            return self.render_generic();
        };
        let here = g.coords(self.state);
        let (nr, nc) = (g.n_rows(), g.n_cols());
        let mut out = String::new();
        for r in 0..nr {
            for c in 0..nc {
                let kind = g.cell_type(r, c).map(|t| t.kind);
                let mut cell = if here == Some((r, c)) {
                    " x "
                } else if kind == Some(CellKind::Terminal) {
                    " T "
                } else if kind == Some(CellKind::Reset) {
                    " C "
                } else {
                    " o "
                };
                if c == 0 {
                    cell = cell.trim_start();
                }
                if c == nc - 1 {
                    cell = cell.trim_end();
                }
                out.push_str(cell);
                if c == nc - 1 {
                    out.push('\n');
                }
            }
        }
        out.push('\n');
        out
    }
}

impl Env for MdpEnv {
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset_into(
        &mut self,
        seed: Option<u64>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<()> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        if let Some(seed) = seed {
            self.rng = Generator::new(u128::from(seed));
        }
        self.state = self.sampler.sample_start(&mut self.rng);
        self.last_action = None;
        if let Some(f) = &mut self.fickle {
            // taxi.py: `self.np_random.random() < self.fickle_probability`, after the start.
            f.armed = self.rng.random() < f.probability;
        }
        self.write_obs(obs)
    }

    #[inline]
    fn step_into(
        &mut self,
        action: ActionRef<'_>,
        obs: &mut [f32],
        _info: &mut Info,
    ) -> rlforge_core::error::Result<StepInfo> {
        check_len(
            "observation",
            obs.len(),
            self.observation_space.buffer_len(),
        )?;
        let a = action.discrete()?;
        if a < 0 || a as u64 >= self.mdp.n_actions() as u64 {
            return Err(CoreError::ActionOutOfSpace {
                action: a.to_string(),
                space: self.action_space.to_string(),
            });
        }
        let a = a as usize;
        if self.mdp.is_terminal(self.state) {
            // Gymnasium's toy-text terminal states loop on themselves with reward 0; their
            // one-entry `P[s][a]` list still costs `categorical_sample` its draw.
            self.rng.random();
            self.last_action = Some(a);
            self.write_obs(obs)?;
            return Ok(StepInfo::new(0.0, Status::Terminated));
        }
        let Some(row) = self.mdp.row(self.state, a) else {
            return Err(CoreError::Env {
                env: self.name.clone(),
                reason: format!(
                    "action {a} is not available in state {}; available actions: {:?}",
                    self.state,
                    self.mdp.actions(self.state).collect::<Vec<_>>()
                ),
            });
        };
        let (mut next, reward) = self.sampler.sample(row, &mut self.rng);
        if let Some(f) = &mut self.fickle {
            // taxi.py `step`: the first move with the passenger aboard may change the
            // destination, uniformly among the other three.
            let (r0, c0, p0, d0) = taxi_decode(self.state);
            let (r1, c1, p1, _) = taxi_decode(next);
            if f.armed && p0 == 4 && (r1, c1) != (r0, c0) {
                f.armed = false;
                let others: Vec<usize> = (0..4).filter(|&d| d != d0).collect();
                // `np_random.choice(others)` draws `integers(0, 3)`.
                next = taxi_encode(r1, c1, p1, others[self.rng.integers_below(3) as usize]);
            }
        }
        self.state = next;
        self.last_action = Some(a);
        self.write_obs(obs)?;
        let terminated = self.mdp.is_terminal(next);
        Ok(StepInfo::new(reward, Status::from_flags(terminated, false)))
    }

    fn render_modes(&self) -> &[RenderMode] {
        if self.grid.is_some() || self.style == TextStyle::Taxi {
            ANSI_AND_RGB
        } else {
            ANSI_ONLY
        }
    }

    fn render(&mut self, mode: RenderMode) -> rlforge_core::error::Result<Render> {
        match mode {
            RenderMode::Ansi => Ok(Render::Ansi(self.render_text())),
            RenderMode::RgbArray if self.render_modes().contains(&mode) => self
                .render_frame()
                .map(Render::from)
                .map_err(|e| CoreError::Env {
                    env: self.name.clone(),
                    reason: e.to_string(),
                }),
            other => Err(rlforge_core::env::unsupported_render_mode(
                other,
                self.render_modes(),
            )),
        }
    }
}

// --- Gymnasium's `utils.colorize` --------------------------------------------------------

const RED: u8 = 31;
const GREEN: u8 = 32;
const YELLOW: u8 = 33;
const BLUE: u8 = 34;
const MAGENTA: u8 = 35;

/// `gymnasium.utils.colorize`: `ESC[<color (+10 if highlight)>[;1]m text ESC[0m`.
fn colorize(text: &str, color: u8, bold: bool, highlight: bool) -> String {
    let num = if highlight { color + 10 } else { color };
    let bold = if bold { ";1" } else { "" };
    format!("\x1b[{num}{bold}m{text}\x1b[0m")
}

// --- Taxi ----------------------------------------------------------------------------------

/// Gymnasium's Taxi map: `:` is an open side, `|` a wall.
const TAXI_MAP: [&str; 7] = [
    "+---------+",
    "|R: | : :G|",
    "| : | : : |",
    "| : : : : |",
    "| | : | : |",
    "|Y| : |B: |",
    "+---------+",
];

/// The four pick-up/drop-off locations R, G, Y, B as (row, col).
pub const TAXI_LOCS: [(usize, usize); 4] = [(0, 0), (0, 4), (4, 0), (4, 3)];

/// Taxi action names, in action order.
pub const TAXI_ACTIONS: [&str; 6] = ["south", "north", "east", "west", "pickup", "dropoff"];

/// `taxi.encode`: `((row * 5 + col) * 5 + passenger) * 4 + destination`.
pub fn taxi_encode(row: usize, col: usize, pass: usize, dest: usize) -> usize {
    ((row * 5 + col) * 5 + pass) * 4 + dest
}

/// `taxi.decode`: `(row, col, passenger, destination)`; passenger 4 means in the taxi.
pub fn taxi_decode(s: usize) -> (usize, usize, usize, usize) {
    (s / 100, (s / 20) % 5, (s / 4) % 5, s % 4)
}

fn taxi_map_byte(r: usize, c: usize) -> u8 {
    TAXI_MAP[r].as_bytes()[c]
}

/// One deterministic Taxi transition (`_build_dry_transitions`): `(next, reward, terminated)`.
fn taxi_transition(
    row: usize,
    col: usize,
    pass: usize,
    dest: usize,
    action: usize,
) -> (usize, f64, bool) {
    let loc = (row, col);
    let (mut nr, mut nc, mut np) = (row, col, pass);
    let mut reward = -1.0;
    let mut terminated = false;
    match action {
        0 => nr = (row + 1).min(4),
        1 => nr = row.saturating_sub(1),
        // East/west only through a `:` in the map (the taxi.py `if action == 2 and ...`).
        2 if taxi_map_byte(1 + row, 2 * col + 2) == b':' => nc = (col + 1).min(4),
        3 if taxi_map_byte(1 + row, 2 * col) == b':' => nc = col.saturating_sub(1),
        4 => {
            if pass < 4 && loc == TAXI_LOCS[pass] {
                np = 4;
            } else {
                reward = -10.0;
            }
        }
        5 => {
            if pass == 4 && loc == TAXI_LOCS[dest] {
                np = dest;
                terminated = true;
                reward = 20.0;
            } else if let Some(i) = TAXI_LOCS
                .iter()
                .position(|&l| l == loc)
                .filter(|_| pass == 4)
            {
                np = i;
            } else {
                reward = -10.0;
            }
        }
        _ => {}
    }
    (taxi_encode(nr, nc, np, dest), reward, terminated)
}

/// Gymnasium Taxi's model. The 100 states with the passenger at its destination are
/// terminal: a successful dropoff is the only way into them (checked against Gymnasium's
/// table in `tests/toy_text.rs`), and Gymnasium's episode ends there. Start: uniform over the
/// 300 states with the passenger waiting at a location other than the destination.
pub fn taxi_mdp() -> Result<Mdp, MdpError> {
    taxi_mdp_with(None)
}

/// `taxi.py`'s `_calc_new_position`: a lateral drift by `(dr, dc)`, clamped to the grid;
/// east/west drifts check the wall on the new cell's far side, as Gymnasium does.
fn taxi_drift(row: usize, col: usize, (dr, dc): (i64, i64)) -> (usize, usize) {
    let nr = (row as i64 + dr).clamp(0, 4) as usize;
    let nc = (col as i64 + dc).clamp(0, 4) as usize;
    if dc == 1 && taxi_map_byte(1 + nr, 2 * nc) != b':' {
        return (row, col);
    }
    if dc == -1 && taxi_map_byte(1 + nr, 2 * nc + 2) != b':' {
        return (row, col);
    }
    (nr, nc)
}

/// `taxi.py`'s `_build_rainy_transitions`: `(probability, next, reward, terminated)`.
fn taxi_rainy_transitions(
    row: usize,
    col: usize,
    pass: usize,
    dest: usize,
    action: usize,
    p: f64,
) -> Vec<(f64, usize, f64, bool)> {
    // (forward, left, right) for south, north, east, west.
    const MOVES: [[(i64, i64); 3]; 4] = [
        [(1, 0), (0, 1), (0, -1)],
        [(-1, 0), (0, -1), (0, 1)],
        [(0, 1), (-1, 0), (1, 0)],
        [(0, -1), (1, 0), (-1, 0)],
    ];
    if action >= 4 {
        let (next, r, t) = taxi_transition(row, col, pass, dest, action);
        return vec![(1.0, next, r, t)];
    }
    let possible = match action {
        0 => row < 4,
        1 => row > 0,
        2 => taxi_map_byte(1 + row, 2 * col + 2) == b':',
        _ => taxi_map_byte(1 + row, 2 * col) == b':',
    };
    let (mut fwd, mut left, mut right) = ((row, col), (row, col), (row, col));
    if possible {
        let [(dr, dc), l, r] = MOVES[action];
        fwd = (
            (row as i64 + dr).clamp(0, 4) as usize,
            (col as i64 + dc).clamp(0, 4) as usize,
        );
        left = taxi_drift(row, col, l);
        right = taxi_drift(row, col, r);
    }
    let lateral = (1.0 - p) / 2.0;
    [(p, fwd), (lateral, left), (lateral, right)]
        .into_iter()
        .map(|(q, (r, c))| (q, taxi_encode(r, c, pass, dest), -1.0, false))
        .collect()
}

/// Taxi's model, rainy with that probability of the intended move if `rainy` is set.
pub fn taxi_mdp_with(rainy: Option<f64>) -> Result<Mdp, MdpError> {
    let mut b = MdpBuilder::new(500, 6);
    b.reserve(6 * 400);
    let mut start = vec![0.0; 500];
    for s in 0..500 {
        let (row, col, pass, dest) = taxi_decode(s);
        if pass == dest {
            b.terminal(s);
            continue;
        }
        if pass < 4 {
            start[s] = 1.0;
        }
        for a in 0..6 {
            match rainy {
                None => {
                    let (next, r, _) = taxi_transition(row, col, pass, dest, a);
                    b.transition(s, a, next, 1.0, r);
                }
                Some(p) => {
                    for (q, next, r, _) in taxi_rainy_transitions(row, col, pass, dest, a, p) {
                        // Gymnasium keeps zero-probability entries; they are never drawn.
                        if q > 0.0 {
                            b.transition(s, a, next, q, r);
                        }
                    }
                }
            }
        }
    }
    let total: f64 = start.iter().sum();
    start.iter_mut().for_each(|p| *p /= total);
    b.start(start);
    b.build()?
        .with_action_labels(TAXI_ACTIONS.iter().map(|s| (*s).to_owned()).collect())
}

/// Gymnasium Taxi's `_render_text` for state `s` after `last_action`.
fn render_taxi(s: usize, last_action: Option<usize>) -> String {
    let mut out: Vec<Vec<String>> = TAXI_MAP
        .iter()
        .map(|l| l.chars().map(|c| c.to_string()).collect())
        .collect();
    let (row, col, pass, dest) = taxi_decode(s);
    let taxi = (1 + row, 2 * col + 1);
    if pass < 4 {
        out[taxi.0][taxi.1] = colorize(&out[taxi.0][taxi.1], YELLOW, false, true);
        let (pi, pj) = TAXI_LOCS[pass];
        out[1 + pi][2 * pj + 1] = colorize(&out[1 + pi][2 * pj + 1], BLUE, true, false);
    } else {
        let cell = &out[taxi.0][taxi.1];
        let cell = if cell == " " { "_" } else { cell.as_str() };
        out[taxi.0][taxi.1] = colorize(cell, GREEN, false, true);
    }
    let (di, dj) = TAXI_LOCS[dest];
    out[1 + di][2 * dj + 1] = colorize(&out[1 + di][2 * dj + 1], MAGENTA, false, false);
    let mut text = out
        .iter()
        .map(|r| r.concat())
        .collect::<Vec<_>>()
        .join("\n");
    text.push('\n');
    match last_action {
        Some(a) => {
            let names = ["South", "North", "East", "West", "Pickup", "Dropoff"];
            let _ = writeln!(text, "  ({})", names.get(a).copied().unwrap_or("?"));
        }
        None => text.push('\n'),
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taxi_codec_round_trips() {
        for s in 0..500 {
            let (r, c, p, d) = taxi_decode(s);
            assert_eq!(taxi_encode(r, c, p, d), s);
        }
    }

    #[test]
    fn taxi_walls_block_east_west() {
        // Row 0, col 1 has a wall on its east side ("R: | : :G|").
        let (next, r, t) = taxi_transition(0, 1, 0, 1, 2);
        assert_eq!((next, r, t), (taxi_encode(0, 1, 0, 1), -1.0, false));
        // Delivering at the destination ends the episode with +20.
        let (next, r, t) = taxi_transition(0, 4, 4, 1, 5);
        assert_eq!((next, r, t), (taxi_encode(0, 4, 1, 1), 20.0, true));
    }

    #[test]
    fn terminal_state_loops_with_zero_reward() {
        let mut env = MdpEnv::frozen_lake("4x4", false).unwrap();
        env.reset(Some(0)).unwrap();
        env.set_state(5).unwrap(); // a hole
        let s = env.step(ActionRef::Discrete(2)).unwrap();
        assert_eq!(
            (s.obs[0], s.reward, s.status),
            (5.0, 0.0, Status::Terminated)
        );
    }

    #[test]
    fn unavailable_action_names_the_offered_ones() {
        let mut b = MdpBuilder::new(2, 2);
        b.transition(0, 1, 1, 1.0, 1.0).terminal(1).start_state(0);
        let mut env = MdpEnv::new(b.build().unwrap()).unwrap();
        env.reset(Some(1)).unwrap();
        let err = env.step(ActionRef::Discrete(0)).unwrap_err().to_string();
        assert!(
            err.contains("not available in state 0") && err.contains("[1]"),
            "{err}"
        );
        assert!(env.step(ActionRef::Discrete(2)).is_err());
        let s = env.step(ActionRef::Discrete(1)).unwrap();
        assert_eq!((s.reward, s.status), (1.0, Status::Terminated));
    }

    #[test]
    fn encodings_have_matching_spaces() {
        let base = MdpEnv::frozen_lake("4x4", true).unwrap();
        for enc in [
            ObsEncoding::Index,
            ObsEncoding::OneHot,
            ObsEncoding::CoordsBox,
            ObsEncoding::CoordsMultiDiscrete,
        ] {
            let mut env = base.clone().with_encoding(enc).unwrap();
            let (obs, _) = env.reset(Some(2)).unwrap();
            assert!(
                env.observation_space().contains_buffer(&obs),
                "{enc:?}: {obs:?}"
            );
            for _ in 0..20 {
                let s = env.step(ActionRef::Discrete(1)).unwrap();
                assert!(env.observation_space().contains_buffer(&s.obs), "{enc:?}");
                if s.status.is_done() {
                    break;
                }
            }
        }
        let taxi = MdpEnv::taxi().unwrap();
        assert!(taxi.with_encoding(ObsEncoding::CoordsBox).is_err());
    }

    #[test]
    fn rgb_frames_follow_the_agent() {
        use rlforge_core::Render;
        let mut lake = MdpEnv::frozen_lake("4x4", false).unwrap();
        assert!(lake.render_modes().contains(&RenderMode::RgbArray));
        lake.reset(Some(0)).unwrap();
        let before = RgbFrame::try_from(lake.render(RenderMode::RgbArray).unwrap()).unwrap();
        assert_eq!((before.width, before.height), (256, 256));
        // Right from the start (0, 0) to (0, 1): the token leaves tile (0, 0) for (0, 1).
        lake.step(ActionRef::Discrete(2)).unwrap();
        let after = RgbFrame::try_from(lake.render(RenderMode::RgbArray).unwrap()).unwrap();
        let tile = |f: &RgbFrame, r: u32, c: u32| -> Vec<[u8; 3]> {
            (0..64 * 64)
                .filter_map(|i| f.pixel(c * 64 + i % 64, r * 64 + i / 64))
                .collect()
        };
        assert_ne!(tile(&before, 0, 0), tile(&after, 0, 0));
        assert_ne!(tile(&before, 0, 1), tile(&after, 0, 1));
        assert_eq!(tile(&before, 3, 3), tile(&after, 3, 3));
        let mut taxi = MdpEnv::taxi().unwrap();
        taxi.reset(Some(0)).unwrap();
        let Render::RgbArray { width, height, .. } = taxi.render(RenderMode::RgbArray).unwrap()
        else {
            panic!("taxi renders an image");
        };
        assert_eq!((width, height), (550, 350));
        let mut b = MdpBuilder::new(2, 1);
        b.transition(0, 0, 1, 1.0, 1.0).terminal(1).start_state(0);
        let mut bare = MdpEnv::new(b.build().unwrap()).unwrap();
        assert!(bare.render(RenderMode::RgbArray).is_err());
    }
}
