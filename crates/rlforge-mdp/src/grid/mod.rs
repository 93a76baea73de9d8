//! Grid worlds: a plain-text map format, the textbook and Gymnasium presets, their exact
//! MDPs, and text renderings of value tables and policies laid out as the grid.
//!
//! The map format is specified in `docs/grid-format.md`; in short, `key = value` header
//! lines, a `---` line, then one line of cell symbols per grid row.
//!
//! # States
//! Every cell that is not a wall is a state, numbered row-major (top row first, left to right
//! inside a row) over the non-wall cells. With no walls — every Gymnasium toy-text grid — the
//! state of cell (row, col) is `row * n_cols + col`, Gymnasium's numbering. Rows and columns
//! are 0-based from the top-left corner; [`GridWorld::coords`] maps a state back to its cell.
//!
//! # Dynamics
//! An action is a direction; the map's slip model ([`Slip`]) turns it into a distribution over
//! the four actual directions. A move into a wall or off the border leaves the agent where it
//! is. The *landing cell* (the cell reached, or the same cell after a bump) decides what
//! happens:
//! - a free cell: the agent is there; reward `step_reward + r` (r = the cell's entry reward);
//! - a terminal cell: the agent is there and the episode ends; reward `step_reward + r`;
//! - a reset cell (CliffWalking's cliff): the agent is sent back to the start cell(s), chosen
//!   uniformly; reward `step_reward + r`.
//!
//! A declared reward written `=r` replaces `step_reward` instead of adding to it (the cliff's
//! −100 in place of the step's −1). Terminal states have no actions in the [`Mdp`] (their
//! value is 0), as everywhere in this crate.

mod parse;
mod presets;
mod render;

pub use presets::{preset, preset_source, presets, resolve_preset};
pub use render::{Glyphs, render_policy, render_policy_with, render_values};

use crate::error::{MdpError, Result};
use crate::model::{Mdp, MdpBuilder, Storage};

/// One of the four compass moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Towards row 0.
    Up,
    /// Towards the last column.
    Right,
    /// Towards the last row.
    Down,
    /// Towards column 0.
    Left,
}

impl Direction {
    /// The four directions clockwise from up; also the default action order of a map.
    pub const CLOCKWISE: [Direction; 4] = [
        Direction::Up,
        Direction::Right,
        Direction::Down,
        Direction::Left,
    ];

    /// Position in [`Direction::CLOCKWISE`] (up 0, right 1, down 2, left 3).
    pub fn index(self) -> usize {
        match self {
            Direction::Up => 0,
            Direction::Right => 1,
            Direction::Down => 2,
            Direction::Left => 3,
        }
    }

    /// The lower-case name used in map files and action labels.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Right => "right",
            Direction::Down => "down",
            Direction::Left => "left",
        }
    }

    /// Parses a name (`up`, `right`, `down`, `left`, any case).
    pub fn from_name(name: &str) -> Option<Self> {
        Direction::CLOCKWISE
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(name))
    }

    /// The (row, column) step of the move.
    pub fn delta(self) -> (isize, isize) {
        match self {
            Direction::Up => (-1, 0),
            Direction::Right => (0, 1),
            Direction::Down => (1, 0),
            Direction::Left => (0, -1),
        }
    }

    /// The direction a quarter turn clockwise.
    pub fn clockwise(self) -> Self {
        Direction::CLOCKWISE[(self.index() + 1) % 4]
    }

    /// The direction a quarter turn counter-clockwise.
    pub fn counter_clockwise(self) -> Self {
        Direction::CLOCKWISE[(self.index() + 3) % 4]
    }

    /// An arrow: ↑ → ↓ ←.
    pub fn arrow(self) -> char {
        ['↑', '→', '↓', '←'][self.index()]
    }

    /// A plain ASCII arrow: ^ > v <.
    pub fn ascii_arrow(self) -> char {
        ['^', '>', 'v', '<'][self.index()]
    }
}

/// How an intended move goes astray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Slip {
    /// Moves always go the intended way.
    None,
    /// The intended direction with probability `intended`, each perpendicular direction with
    /// (1 − intended)/2 (Russell & Norvig's 4x3 world: 0.8/0.1/0.1; Gymnasium's slippery
    /// FrozenLake and CliffWalking: 1/3 each).
    Perpendicular {
        /// Probability of the intended direction.
        intended: f64,
    },
    /// The intended direction with probability `intended`, otherwise a direction drawn
    /// uniformly from all four, so the intended one gets `intended + (1 − intended)/4` in
    /// total (the lecture's "80% intended, 20% random").
    Random {
        /// Probability of taking the intended direction before any random draw.
        intended: f64,
    },
    /// The intended direction with probability `intended`, otherwise one of the three other
    /// directions uniformly, (1 − intended)/3 each.
    Other {
        /// Probability of the intended direction.
        intended: f64,
    },
}

impl Slip {
    /// The probability of each actual direction, indexed by [`Direction::index`], when the
    /// agent intends `dir`.
    pub fn probabilities(self, dir: Direction) -> [f64; 4] {
        let mut p = [0.0; 4];
        match self {
            Slip::None => p[dir.index()] = 1.0,
            Slip::Perpendicular { intended } => {
                // (1 - p) / 2 exactly as Gymnasium's FrozenLake computes `fail_rate`, so the
                // tables agree to the last bit.
                let side = (1.0 - intended) / 2.0;
                p[dir.index()] = intended;
                p[dir.clockwise().index()] = side;
                p[dir.counter_clockwise().index()] = side;
            }
            Slip::Random { intended } => {
                let each = (1.0 - intended) / 4.0;
                p = [each; 4];
                p[dir.index()] = intended + each;
            }
            Slip::Other { intended } => {
                p = [(1.0 - intended) / 3.0; 4];
                p[dir.index()] = intended;
            }
        }
        p
    }

    /// The probability parameter, if the model has one.
    pub fn intended(self) -> Option<f64> {
        match self {
            Slip::None => None,
            Slip::Perpendicular { intended }
            | Slip::Random { intended }
            | Slip::Other { intended } => Some(intended),
        }
    }

    /// The keyword of the model in a map file.
    pub fn keyword(self) -> &'static str {
        match self {
            Slip::None => "none",
            Slip::Perpendicular { .. } => "perpendicular",
            Slip::Random { .. } => "random",
            Slip::Other { .. } => "other",
        }
    }

    fn validate(self) -> Result<()> {
        match self.intended() {
            Some(p) if !(p.is_finite() && (0.0..=1.0).contains(&p)) => {
                Err(MdpError::BadParameter {
                    name: "slip probability",
                    value: p.to_string(),
                    expected: "a probability 0 <= p <= 1".into(),
                })
            }
            _ => Ok(()),
        }
    }
}

/// What landing on a cell does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CellKind {
    /// An ordinary cell.
    Free,
    /// Blocks moves; not a state.
    Wall,
    /// Ends the episode.
    Terminal,
    /// Sends the agent back to the start cell(s) (CliffWalking's cliff); not terminal.
    Reset,
}

/// The reward of a transition that lands on a cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EntryReward {
    /// `step_reward + r` (written `SYM:r`, or just `SYM` for r = 0).
    Add(f64),
    /// Exactly `r`, in place of the step reward (written `SYM:=r`).
    Set(f64),
}

impl EntryReward {
    /// The transition reward given the map's step reward.
    pub fn total(self, step_reward: f64) -> f64 {
        match self {
            EntryReward::Add(r) => step_reward + r,
            EntryReward::Set(r) => r,
        }
    }

    /// The declared number r.
    pub fn value(self) -> f64 {
        match self {
            EntryReward::Add(r) | EntryReward::Set(r) => r,
        }
    }
}

/// The meaning of one cell symbol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellType {
    /// The character in the map.
    pub symbol: char,
    /// What landing on it does.
    pub kind: CellKind,
    /// The reward of landing on it.
    pub reward: EntryReward,
    /// Whether episodes start on it (only the built-in `S`).
    pub start: bool,
}

/// The symbols every map knows: `.` free, `#` wall, `S` start.
const BUILTIN_TYPES: [CellType; 3] = [
    CellType {
        symbol: '.',
        kind: CellKind::Free,
        reward: EntryReward::Add(0.0),
        start: false,
    },
    CellType {
        symbol: '#',
        kind: CellKind::Wall,
        reward: EntryReward::Add(0.0),
        start: false,
    },
    CellType {
        symbol: 'S',
        kind: CellKind::Free,
        reward: EntryReward::Add(0.0),
        start: true,
    },
];

/// A parsed grid-world map: layout, cell types, rewards, slip model, action order and
/// discount, with the state numbering precomputed. Build one with [`GridWorld::parse`],
/// [`GridWorld::from_file`] or [`preset`]; turn it into an exact model with
/// [`GridWorld::to_mdp`].
#[derive(Clone, Debug, PartialEq)]
pub struct GridWorld {
    name: String,
    n_rows: usize,
    n_cols: usize,
    /// The map's symbols, row-major.
    cells: Vec<char>,
    /// Built-in types first, then declared ones (terminal, free, reset; declaration order).
    types: Vec<CellType>,
    /// Index into `types` of each cell.
    cell_type: Vec<usize>,
    gamma: f64,
    step_reward: f64,
    slip: Slip,
    /// `actions[a]` is the direction of action `a`.
    actions: [Direction; 4],
    /// The state of each cell (`None` for walls).
    state_of_cell: Vec<Option<usize>>,
    /// The cell index (row * n_cols + col) of each state.
    cell_of_state: Vec<usize>,
    /// The start states, increasing.
    starts: Vec<usize>,
}

impl GridWorld {
    /// Assembles a world from validated parts and numbers its states.
    fn assemble(
        name: String,
        n_cols: usize,
        cells: Vec<char>,
        types: Vec<CellType>,
        gamma: f64,
        step_reward: f64,
        slip: Slip,
        actions: [Direction; 4],
    ) -> Self {
        let n_rows = cells.len() / n_cols.max(1);
        let cell_type: Vec<usize> = cells
            .iter()
            .map(|c| types.iter().position(|t| t.symbol == *c).unwrap_or(0))
            .collect();
        let mut state_of_cell = vec![None; cells.len()];
        let mut cell_of_state = Vec::new();
        let mut starts = Vec::new();
        for (i, &t) in cell_type.iter().enumerate() {
            if types[t].kind != CellKind::Wall {
                if types[t].start {
                    starts.push(cell_of_state.len());
                }
                state_of_cell[i] = Some(cell_of_state.len());
                cell_of_state.push(i);
            }
        }
        Self {
            name,
            n_rows,
            n_cols,
            cells,
            types,
            cell_type,
            gamma,
            step_reward,
            slip,
            actions,
            state_of_cell,
            cell_of_state,
            starts,
        }
    }

    /// Parses a map from text (errors name the input `<input>`).
    pub fn parse(text: &str) -> Result<Self> {
        parse::parse(text, "<input>")
    }

    /// Parses a map from text, naming `path` in errors.
    pub fn parse_source(text: &str, path: &str) -> Result<Self> {
        parse::parse(text, path)
    }

    /// Reads and parses a map file.
    pub fn from_file(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = crate::io::read_text(path)?;
        parse::parse(&text, &path.display().to_string())
    }

    /// The map in the text format; [`GridWorld::parse`] of it gives back an equal world.
    pub fn to_text(&self) -> String {
        parse::serialise(self)
    }

    /// The map's name (may be empty).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Number of grid rows.
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }
    /// Number of grid columns.
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }
    /// Number of states (non-wall cells).
    pub fn n_states(&self) -> usize {
        self.cell_of_state.len()
    }
    /// Number of actions (always 4).
    pub fn n_actions(&self) -> usize {
        4
    }
    /// The discount γ.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }
    /// The reward of every move.
    pub fn step_reward(&self) -> f64 {
        self.step_reward
    }
    /// The slip model.
    pub fn slip(&self) -> Slip {
        self.slip
    }
    /// The direction of each action index.
    pub fn actions(&self) -> [Direction; 4] {
        self.actions
    }
    /// The direction of action `a`, if `a < 4`.
    pub fn action_direction(&self, a: usize) -> Option<Direction> {
        self.actions.get(a).copied()
    }
    /// The action index that moves in `dir`.
    pub fn action_of(&self, dir: Direction) -> usize {
        self.actions.iter().position(|&d| d == dir).unwrap_or(0)
    }
    /// Action labels: the direction names in action order.
    pub fn action_labels(&self) -> Vec<String> {
        self.actions.iter().map(|d| d.name().to_string()).collect()
    }
    /// The cell types the map knows: built-ins `.`, `#`, `S`, then declared symbols.
    pub fn cell_types(&self) -> &[CellType] {
        &self.types
    }
    /// The symbol at (row, col), if inside the grid.
    pub fn symbol(&self, row: usize, col: usize) -> Option<char> {
        self.cell_index(row, col).map(|i| self.cells[i])
    }
    /// The type of the cell at (row, col), if inside the grid.
    pub fn cell_type(&self, row: usize, col: usize) -> Option<&CellType> {
        self.cell_index(row, col)
            .map(|i| &self.types[self.cell_type[i]])
    }
    /// The state of the cell at (row, col); `None` for walls and outside the grid.
    pub fn state_at(&self, row: usize, col: usize) -> Option<usize> {
        self.cell_index(row, col)
            .and_then(|i| self.state_of_cell[i])
    }
    /// The (row, col) of state `s`.
    pub fn coords(&self, s: usize) -> Option<(usize, usize)> {
        self.cell_of_state
            .get(s)
            .map(|&i| (i / self.n_cols, i % self.n_cols))
    }
    /// The type of state `s`'s cell.
    pub fn state_type(&self, s: usize) -> Option<&CellType> {
        self.cell_of_state
            .get(s)
            .map(|&i| &self.types[self.cell_type[i]])
    }
    /// Whether state `s` is terminal (false when out of range).
    pub fn is_terminal(&self, s: usize) -> bool {
        self.state_type(s)
            .is_some_and(|t| t.kind == CellKind::Terminal)
    }
    /// The start states, increasing; episodes start uniformly among them.
    pub fn start_states(&self) -> &[usize] {
        &self.starts
    }
    /// State labels `"(row,col)"`, 0-based.
    pub fn state_labels(&self) -> Vec<String> {
        (0..self.n_states())
            .filter_map(|s| self.coords(s))
            .map(|(r, c)| format!("({r},{c})"))
            .collect()
    }

    fn cell_index(&self, row: usize, col: usize) -> Option<usize> {
        (row < self.n_rows && col < self.n_cols).then(|| row * self.n_cols + col)
    }

    /// The same world with another name (trimmed; no `#` or line breaks).
    pub fn with_name(mut self, name: &str) -> Result<Self> {
        if name.contains(['#', '\n', '\r']) {
            return Err(MdpError::BadParameter {
                name: "grid name",
                value: format!("{name:?}"),
                expected: "text without `#` or line breaks".into(),
            });
        }
        self.name = name.trim().to_string();
        Ok(self)
    }
    /// The same world with another discount.
    pub fn with_gamma(mut self, gamma: f64) -> Result<Self> {
        crate::model::check_gamma(gamma)?;
        self.gamma = gamma;
        Ok(self)
    }
    /// The same world with another step reward.
    pub fn with_step_reward(mut self, step_reward: f64) -> Result<Self> {
        if !step_reward.is_finite() {
            return Err(MdpError::NonFinite {
                what: "step reward",
                location: "step_reward".into(),
                value: step_reward,
            });
        }
        self.step_reward = step_reward;
        Ok(self)
    }
    /// The same world with another slip model.
    pub fn with_slip(mut self, slip: Slip) -> Result<Self> {
        slip.validate()?;
        self.slip = slip;
        Ok(self)
    }

    /// Where a move in `dir` from cell (row, col) lands: the neighbour, or the same cell when
    /// the neighbour is a wall or outside the grid.
    fn land(&self, row: usize, col: usize, dir: Direction) -> usize {
        let (dr, dc) = dir.delta();
        let (r2, c2) = (row as isize + dr, col as isize + dc);
        let here = row * self.n_cols + col;
        if r2 < 0 || c2 < 0 || r2 as usize >= self.n_rows || c2 as usize >= self.n_cols {
            return here;
        }
        let there = r2 as usize * self.n_cols + c2 as usize;
        if self.types[self.cell_type[there]].kind == CellKind::Wall {
            here
        } else {
            there
        }
    }

    /// The outcomes of action `a` in state `s` as `(s', P, r)` with P > 0, equal
    /// `(s', r)` pairs merged, sorted by `s'`. Empty for a terminal state.
    pub fn transitions(&self, s: usize, a: usize) -> Result<Vec<(usize, f64, f64)>> {
        let n = self.n_states();
        if s >= n {
            return Err(MdpError::StateOutOfRange {
                what: "grid state",
                state: s,
                n_states: n,
            });
        }
        let Some(dir) = self.action_direction(a) else {
            return Err(MdpError::ActionOutOfRange {
                what: "grid action",
                action: a,
                n_actions: 4,
            });
        };
        let mut out = Vec::with_capacity(5);
        self.outcomes_into(s, dir, &mut out);
        Ok(out)
    }

    /// Fills `out` with the outcomes of moving `dir` from state `s < n_states` (see
    /// [`GridWorld::transitions`]).
    fn outcomes_into(&self, s: usize, dir: Direction, out: &mut Vec<(usize, f64, f64)>) {
        out.clear();
        let cell = self.cell_of_state[s];
        if self.types[self.cell_type[cell]].kind == CellKind::Terminal {
            return;
        }
        let (row, col) = (cell / self.n_cols, cell % self.n_cols);
        let probs = self.slip.probabilities(dir);
        let mut push = |s2: usize, p: f64, r: f64| match out
            .iter_mut()
            .find(|(t, _, q)| *t == s2 && *q == r)
        {
            Some(e) => e.1 += p,
            None => out.push((s2, p, r)),
        };
        for d in Direction::CLOCKWISE {
            let p = probs[d.index()];
            if p <= 0.0 {
                continue;
            }
            let landing = self.land(row, col, d);
            let ty = &self.types[self.cell_type[landing]];
            let r = ty.reward.total(self.step_reward);
            if ty.kind == CellKind::Reset {
                let k = self.starts.len() as f64;
                for &s0 in &self.starts {
                    push(s0, p / k, r);
                }
            } else if let Some(s2) = self.state_of_cell[landing] {
                // `land` never returns a wall, so this is every other kind.
                push(s2, p, r);
            }
        }
        out.sort_by_key(|e| e.0);
    }

    /// The exact MDP of the world (storage chosen automatically), with state labels
    /// `"(row,col)"` and action labels from the action order.
    pub fn to_mdp(&self) -> Result<Mdp> {
        self.to_mdp_with(Storage::Auto)
    }

    /// The exact MDP of the world in the given storage.
    pub fn to_mdp_with(&self, storage: Storage) -> Result<Mdp> {
        let n = self.n_states();
        let mut b = MdpBuilder::new(n, 4);
        b.gamma(self.gamma).storage(storage).reserve(n * 4 * 3);
        let mut start = vec![0.0; n];
        for &s0 in &self.starts {
            start[s0] = 1.0 / self.starts.len() as f64;
        }
        b.start(start);
        let mut buf = Vec::with_capacity(8);
        for s in 0..n {
            if self.is_terminal(s) {
                b.terminal(s);
                continue;
            }
            for (a, &dir) in self.actions.iter().enumerate() {
                self.outcomes_into(s, dir, &mut buf);
                for &(s2, p, r) in &buf {
                    b.transition(s, a, s2, p, r);
                }
            }
        }
        b.build()?
            .with_state_labels(self.state_labels())?
            .with_action_labels(self.action_labels())
    }
}

impl std::fmt::Display for GridWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.to_text())
    }
}

impl std::str::FromStr for GridWorld {
    type Err = MdpError;
    fn from_str(s: &str) -> Result<Self> {
        GridWorld::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_turns_and_names_round_trip() {
        for d in Direction::CLOCKWISE {
            assert_eq!(d.clockwise().counter_clockwise(), d);
            assert_eq!(
                d.clockwise().clockwise(),
                d.counter_clockwise().counter_clockwise()
            );
            assert_eq!(Direction::from_name(d.name()), Some(d));
            assert_eq!(Direction::from_name(&d.name().to_uppercase()), Some(d));
            let (dr, dc) = d.delta();
            let (cr, cc) = d.clockwise().delta();
            // A quarter turn is perpendicular: zero dot product.
            assert_eq!(dr * cr + dc * cc, 0);
        }
        assert_eq!(Direction::from_name("north"), None);
    }

    #[test]
    fn slip_probabilities_sum_to_one() {
        for slip in [
            Slip::None,
            Slip::Perpendicular { intended: 0.8 },
            Slip::Perpendicular {
                intended: 1.0 / 3.0,
            },
            Slip::Random { intended: 0.8 },
            Slip::Other { intended: 0.7 },
        ] {
            for d in Direction::CLOCKWISE {
                let p = slip.probabilities(d);
                assert!(
                    (p.iter().sum::<f64>() - 1.0).abs() < 1e-15,
                    "{slip:?} {d:?}"
                );
                assert!(p.iter().all(|&x| x >= 0.0));
            }
        }
        assert!(Slip::Random { intended: 1.5 }.validate().is_err());
        assert!(
            Slip::Perpendicular { intended: f64::NAN }
                .validate()
                .is_err()
        );
    }

    #[test]
    fn entry_reward_add_and_set() {
        assert_eq!(EntryReward::Add(1.0).total(-0.04), 0.96);
        assert_eq!(EntryReward::Set(-100.0).total(-1.0), -100.0);
    }
}
