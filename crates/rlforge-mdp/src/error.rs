//! The error type of rlforge-mdp: every way a model, a policy, a file or a solve can be wrong.

use thiserror::Error;

/// Everything that can go wrong when building, reading or solving an MDP.
///
/// Each variant names where the problem is (state, action, successor) and what was found,
/// so a user can fix the input without reading code.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum MdpError {
    /// The model has no states.
    #[error("the MDP has no states (expected at least 1)")]
    NoStates,
    /// The model has no actions at all.
    #[error("the MDP has no actions (expected at least 1)")]
    NoActions,
    /// A non-terminal state has an empty action set.
    #[error("state {state} is not terminal but has no actions (expected at least 1)")]
    EmptyActionSet {
        /// The state.
        state: usize,
    },
    /// A state index is outside `0..n_states`.
    #[error("{what}: state {state} is out of range (expected 0..{n_states})")]
    StateOutOfRange {
        /// Which field held the index.
        what: &'static str,
        /// The offending index.
        state: usize,
        /// The number of states.
        n_states: usize,
    },
    /// An action index is outside `0..n_actions`.
    #[error("{what}: action {action} is out of range (expected 0..{n_actions})")]
    ActionOutOfRange {
        /// Which field held the index.
        what: &'static str,
        /// The offending index.
        action: usize,
        /// The number of actions.
        n_actions: usize,
    },
    /// An action is not available in a state (per-state action sets).
    #[error("action {action} is not available in state {state} (available: {available:?})")]
    ActionNotAvailable {
        /// The state.
        state: usize,
        /// The action asked for.
        action: usize,
        /// The actions the state has.
        available: Vec<usize>,
    },
    /// The same (state, action) pair was declared twice where that is not allowed.
    #[error("state {state}, action {action} is declared twice")]
    DuplicateAction {
        /// The state.
        state: usize,
        /// The action.
        action: usize,
    },
    /// A transition probability is negative.
    #[error(
        "P(s'={next} | s={state}, a={action}) = {value} is negative (expected a probability in [0, 1])"
    )]
    NegativeProbability {
        /// The state.
        state: usize,
        /// The action.
        action: usize,
        /// The successor.
        next: usize,
        /// The probability found.
        value: f64,
    },
    /// A probability row does not sum to 1.
    #[error(
        "probabilities of state {state}, action {action} sum to {sum} (expected 1 within {tolerance:e})"
    )]
    RowSum {
        /// The state.
        state: usize,
        /// The action.
        action: usize,
        /// The sum found.
        sum: f64,
        /// The tolerance applied.
        tolerance: f64,
    },
    /// A NaN or infinite number somewhere in the model.
    #[error("{what} is {value} at {location} (expected a finite number)")]
    NonFinite {
        /// Which quantity (probability, reward, discount, start probability...).
        what: &'static str,
        /// Where, e.g. "s=3, a=1, s'=4".
        location: String,
        /// The value found.
        value: f64,
    },
    /// The discount is outside [0, 1].
    #[error("discount gamma = {value} is out of range (expected 0 <= gamma <= 1)")]
    Gamma {
        /// The discount given.
        value: f64,
    },
    /// Two arrays that must agree in size do not.
    #[error("{what}: shape mismatch (expected {expected}, found {found})")]
    ShapeMismatch {
        /// Which array.
        what: String,
        /// The expected shape.
        expected: String,
        /// The shape found.
        found: String,
    },
    /// A probability distribution (start distribution, policy row, belief) is invalid.
    #[error("{what} at {location}: {problem}")]
    BadDistribution {
        /// Which distribution.
        what: &'static str,
        /// Where.
        location: String,
        /// What is wrong, with the value.
        problem: String,
    },
    /// A parameter of a solver or of a construction is invalid.
    #[error("{name} = {value} is invalid (expected {expected})")]
    BadParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value given, as text.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// With gamma = 1 the policy never terminates from some state, so its values are infinite.
    #[error(
        "with gamma = 1 the policy does not reach a terminal state from state {state} \
         (its value is unbounded); use gamma < 1, a finite horizon, or a policy that terminates"
    )]
    NonTerminating {
        /// A state from which termination is not certain.
        state: usize,
    },
    /// An iterative method reached its iteration limit before meeting its stopping rule.
    #[error(
        "{method} did not converge in {iterations} iterations (residual {residual:e}, needed {target:e})"
    )]
    NotConverged {
        /// The method.
        method: &'static str,
        /// Iterations run.
        iterations: usize,
        /// The final residual.
        residual: f64,
        /// The residual the stopping rule needed.
        target: f64,
    },
    /// The linear system of exact evaluation is singular.
    #[error("the evaluation system (I - gamma P_pi) is singular at pivot {pivot}")]
    Singular {
        /// The pivot where elimination failed.
        pivot: usize,
    },
    /// A model is too large for the requested dense method.
    #[error(
        "{method} needs a dense {n}x{n} matrix ({bytes} bytes), above the limit of {limit} bytes"
    )]
    TooLarge {
        /// The method.
        method: &'static str,
        /// The number of states.
        n: usize,
        /// Bytes needed.
        bytes: usize,
        /// The limit.
        limit: usize,
    },
    /// A file could not be parsed.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or "<input>").
        path: String,
        /// What is wrong, with line/column where known.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// A model problem found while reading a file, with where in the file it is.
    ///
    /// `error` is the problem itself (the same variant [`crate::MdpBuilder`] would return);
    /// it is part of the message rather than a `source`, so an error chain prints it once.
    #[error("{path}: {location}: {error}")]
    InFile {
        /// The file (or "<input>").
        path: String,
        /// Where in the file, e.g. "`transition[3].next` (line 12)".
        location: String,
        /// The problem.
        error: Box<MdpError>,
    },
    /// A model problem found in an in-memory input array (pymdptoolbox's `P` or `R`), with
    /// the array's name: `error` is the problem itself, as [`crate::Mdp::from_csr`] or
    /// [`crate::MdpBuilder`] reports it.
    #[error("{array}: {error}")]
    InArray {
        /// The array, e.g. `"P"`, `"P[2].indptr"` or `"R"`.
        array: String,
        /// The problem.
        error: Box<MdpError>,
    },
    /// A grid-world map (see `docs/grid-format.md`) is invalid. `line` and `column` are
    /// 1-based; the column counts characters, not bytes.
    #[error("{path}:{line}:{column}: {problem}")]
    GridMap {
        /// The file (or "<input>").
        path: String,
        /// The line of the problem.
        line: usize,
        /// The column of the problem.
        column: usize,
        /// What is wrong.
        problem: GridMapProblem,
    },
}

/// Result alias of this crate.
pub type Result<T, E = MdpError> = std::result::Result<T, E>;

/// What is wrong in a grid-world map; carried by [`MdpError::GridMap`] with its position.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum GridMapProblem {
    /// The header never ends: no `---` line before the grid.
    #[error(
        "missing the `---` line that ends the header (expected `key = value` lines, then `---`, then the grid)"
    )]
    MissingSeparator,
    /// A header line is not `key = value`.
    #[error("expected `key = value` in the header, found {text:?}")]
    ExpectedKeyValue {
        /// The line's text.
        text: String,
    },
    /// A header key is not one the format defines.
    #[error("unknown header key {key:?} (expected one of: {expected})")]
    UnknownKey {
        /// The key found.
        key: String,
        /// The keys the format defines.
        expected: String,
    },
    /// A header key appears twice.
    #[error("header key {key:?} is given twice (first on line {first_line})")]
    DuplicateKey {
        /// The key.
        key: String,
        /// Where it was first given.
        first_line: usize,
    },
    /// A number does not parse.
    #[error("{key}: {text:?} is not a number (expected e.g. 0.9, -0.04, +1 or 1/3)")]
    BadNumber {
        /// The header key (or declaration) holding the number.
        key: String,
        /// The text found.
        text: String,
    },
    /// A probability is outside [0, 1].
    #[error("{key}: {value} is not a probability (expected 0 <= p <= 1)")]
    BadProbability {
        /// The header key holding the probability.
        key: String,
        /// The value found.
        value: f64,
    },
    /// A number is outside the range its key allows.
    #[error("{key} = {value} is out of range (expected {expected})")]
    OutOfRange {
        /// The header key.
        key: String,
        /// The value found.
        value: f64,
        /// The allowed range.
        expected: String,
    },
    /// The slip model is not one the format defines.
    #[error(
        "unknown slip model {text:?} (expected `none`, `perpendicular P`, `random P`, `other P` or `slippery`)"
    )]
    UnknownSlip {
        /// The text found.
        text: String,
    },
    /// The action order is not a permutation of the four directions.
    #[error(
        "actions = {text:?}: {problem} (expected up, right, down and left, each once, in any order)"
    )]
    BadActions {
        /// The text found.
        text: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A symbol declaration is malformed.
    #[error(
        "{key}: bad symbol declaration {text:?} (expected SYMBOL, SYMBOL:REWARD or SYMBOL:=REWARD, with a one-character symbol)"
    )]
    BadSymbolDecl {
        /// The header key (`terminal`, `free` or `reset`).
        key: String,
        /// The declaration found.
        text: String,
    },
    /// A declaration tries to redefine a built-in symbol.
    #[error("symbol {symbol:?} is built in ({meaning}) and cannot be declared")]
    ReservedSymbol {
        /// The symbol.
        symbol: char,
        /// What it already means.
        meaning: &'static str,
    },
    /// A symbol is declared twice.
    #[error("symbol {symbol:?} is declared twice (first on line {first_line})")]
    DuplicateSymbol {
        /// The symbol.
        symbol: char,
        /// Where it was first declared.
        first_line: usize,
    },
    /// A grid cell uses a symbol that is neither built in nor declared.
    #[error(
        "unknown cell symbol {symbol:?} (expected `.`, `#`, `S` or a symbol declared in `terminal`, `free` or `reset`)"
    )]
    UnknownSymbol {
        /// The symbol found.
        symbol: char,
    },
    /// A grid row is longer or shorter than the first.
    #[error("grid row {row} has {found} cells (expected {expected}, as in the first row)")]
    RaggedRow {
        /// The grid row, 1-based.
        row: usize,
        /// The first row's width.
        expected: usize,
        /// This row's width.
        found: usize,
    },
    /// Nothing follows the `---` line.
    #[error("the grid is empty (expected at least one row of cells after `---`)")]
    EmptyGrid,
    /// No cell is a start cell.
    #[error("the grid has no start cell `S` (expected at least one)")]
    NoStart,
}
