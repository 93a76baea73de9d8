//! MDP files: the `rlforge-mdp/1` schema, written by hand or by [`write_mdp`], in JSON or TOML.
//!
//! One serde schema ([`MdpFile`]) is read from `.json` or `.toml` files, chosen by extension.
//! `docs/mdp-format.md` documents it with examples; in short:
//!
//! ```toml
//! format = "rlforge-mdp/1"
//! gamma = 0.9
//! states = ["start", "middle", "goal"]   # or a count: states = 3
//! actions = ["left", "right"]            # or a count: actions = 2
//! terminal = ["goal"]
//! start_state = "start"                   # or start = [1.0, 0.0, 0.0]
//!
//! [[transition]]
//! s = "start"
//! a = "right"
//! next = [["middle", 0.8], ["start", 0.2]]   # [s', p] or [s', p, r(s,a,s')]
//! reward = -0.04                               # r(s,a), added to every successor
//!
//! [[transition]]
//! s = "middle"
//! a = "right"
//! to = "goal"          # shorthand for next = [["goal", 1.0]]
//! reward = 1.0
//! ```
//!
//! # Rewards
//! The reward of a transition s --a--> s' is the sum of the three optional parts:
//! `r` in the successor entry (r(s,a,s')), the transition's `reward` (r(s,a)), and
//! `state_reward[s]` (r(s), received on every step *taken from* s, whatever the action and
//! successor; this is pymdptoolbox's meaning of a reward vector of shape (S,)). A terminal
//! state is never left, so a non-zero `state_reward` there is an error.
//!
//! # Errors
//! Syntax and type errors carry the file, the field path (`transition[3].next[1]`) and the
//! parser's line and column. Model errors (a row not summing to 1, a negative probability...)
//! are [`MdpError::InFile`] values wrapping the variant [`MdpBuilder`] would return, located by
//! field path and line. [`check_file`] lists every problem of a file; [`read_mdp`] stops at
//! the first.
//!
//! The model is checked once, by [`MdpBuilder::build_or_problems`]: this module checks only
//! the file's own rules (the format tag, unique names, references to states and actions, the
//! shapes of `start` and `state_reward`, one table per (state, action) with one of `next` and
//! `to`) and maps the [`Site`] of each builder problem back to the field it came from.

use crate::error::{MdpError, Result};
use crate::model::{Mdp, MdpBuilder, Site, Storage, action_out_of_range, state_out_of_range};
use serde::de::{self, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::Path;

/// The value of the `format` field of every file this module reads and writes.
pub const FORMAT_TAG: &str = "rlforge-mdp/1";

/// At most this many (state, action) pairs: [`MdpBuilder`] keeps an index table of S x A
/// entries, so a file declaring more is refused before anything that large is allocated.
pub use crate::model::MAX_STATE_ACTION_PAIRS;

/// [`check_file`] lists at most this many problems, then one line counting the rest.
pub const MAX_REPORTED_PROBLEMS: usize = 200;

/// The syntax of an MDP file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// JSON (`.json`).
    Json,
    /// TOML (`.toml`).
    Toml,
}

impl Format {
    /// The format of a path, from its extension (`.json` or `.toml`, any case).
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("json") => Ok(Format::Json),
            Some("toml") => Ok(Format::Toml),
            _ => Err(MdpError::Parse {
                path: path.display().to_string(),
                message: format!(
                    "cannot tell the file format from the extension {:?} (expected .json or .toml)",
                    path.extension()
                        .map(|e| e.to_string_lossy().into_owned())
                        .unwrap_or_default()
                ),
            }),
        }
    }

    /// The file extension of this format, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Toml => "toml",
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The schema
// ---------------------------------------------------------------------------------------------

/// A state or an action, named by its index or by its name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Ref {
    /// A 0-based index.
    Index(usize),
    /// A name from the `states` or `actions` list.
    Name(String),
}

impl fmt::Display for Ref {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Ref::Index(i) => write!(f, "{i}"),
            Ref::Name(n) => write!(f, "{n:?}"),
        }
    }
}

impl Serialize for Ref {
    fn serialize<S: Serializer>(&self, ser: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Ref::Index(i) => ser.serialize_u64(*i as u64),
            Ref::Name(n) => ser.serialize_str(n),
        }
    }
}

impl<'de> Deserialize<'de> for Ref {
    fn deserialize<D: Deserializer<'de>>(de: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Ref;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an index (an integer >= 0) or a name (a string)")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Ref, E> {
                usize::try_from(v)
                    .map(Ref::Index)
                    .map_err(|_| E::invalid_value(de::Unexpected::Unsigned(v), &self))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Ref, E> {
                if v < 0 {
                    return Err(E::invalid_value(de::Unexpected::Signed(v), &self));
                }
                self.visit_u64(v as u64)
            }
            fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<Ref, E> {
                Ok(Ref::Name(v.to_string()))
            }
        }
        de.deserialize_any(V)
    }
}

/// A number of states or actions, or the list of their names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Names {
    /// `n` unnamed items, referred to by index.
    Count(usize),
    /// Named items, referred to by index or name; names must be unique.
    List(Vec<String>),
}

impl Names {
    fn len(&self) -> usize {
        match self {
            Names::Count(n) => *n,
            Names::List(v) => v.len(),
        }
    }
}

impl Serialize for Names {
    fn serialize<S: Serializer>(&self, ser: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Names::Count(n) => ser.serialize_u64(*n as u64),
            Names::List(v) => v.serialize(ser),
        }
    }
}

impl<'de> Deserialize<'de> for Names {
    fn deserialize<D: Deserializer<'de>>(de: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Names;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a count (an integer >= 0) or a list of names (strings)")
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Names, E> {
                usize::try_from(v)
                    .map(Names::Count)
                    .map_err(|_| E::invalid_value(de::Unexpected::Unsigned(v), &self))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Names, E> {
                if v < 0 {
                    return Err(E::invalid_value(de::Unexpected::Signed(v), &self));
                }
                self.visit_u64(v as u64)
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Names, A::Error> {
                let mut v = Vec::new();
                while let Some(name) = seq.next_element::<String>()? {
                    v.push(name);
                }
                Ok(Names::List(v))
            }
        }
        de.deserialize_any(V)
    }
}

/// One successor of a transition: `[s', p]`, `[s', p, r]` or `{ to = s', p = .., r = .. }`.
#[derive(Clone, Debug, PartialEq)]
pub struct Successor {
    /// The next state s'.
    pub to: Ref,
    /// P(s' | s, a).
    pub p: f64,
    /// r(s, a, s') (0 when omitted).
    pub r: f64,
}

impl Serialize for Successor {
    fn serialize<S: Serializer>(&self, ser: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        // `[s', p]` when the reward is +0.0 exactly, so -0.0 still round-trips.
        let short = self.r.to_bits() == 0f64.to_bits();
        let mut t = ser.serialize_tuple(if short { 2 } else { 3 })?;
        t.serialize_element(&self.to)?;
        t.serialize_element(&self.p)?;
        if !short {
            t.serialize_element(&self.r)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Successor {
    fn deserialize<D: Deserializer<'de>>(de: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Successor;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(
                    "a successor [s', p] or [s', p, r], or a table { to = s', p = .., r = .. }",
                )
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Successor, A::Error> {
                let to: Ref = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                let p: f64 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                let r: f64 = seq.next_element()?.unwrap_or(0.0);
                if seq.next_element::<IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Successor { to, p, r })
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<Successor, A::Error> {
                let (mut to, mut p, mut r) = (None, None, None);
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "to" if to.is_none() => to = Some(map.next_value::<Ref>()?),
                        "p" if p.is_none() => p = Some(map.next_value::<f64>()?),
                        "r" if r.is_none() => r = Some(map.next_value::<f64>()?),
                        "to" | "p" | "r" => return Err(de::Error::duplicate_field("to/p/r")),
                        other => return Err(de::Error::unknown_field(other, &["to", "p", "r"])),
                    }
                }
                Ok(Successor {
                    to: to.ok_or_else(|| de::Error::missing_field("to"))?,
                    p: p.ok_or_else(|| de::Error::missing_field("p"))?,
                    r: r.unwrap_or(0.0),
                })
            }
        }
        de.deserialize_any(V)
    }
}

/// The successors of one (state, action) pair: a `[[transition]]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionSpec {
    /// The state s.
    pub s: Ref,
    /// The action a.
    pub a: Ref,
    /// The successors with their probabilities (and rewards). Exactly one of `next` and `to`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub next: Option<Vec<Successor>>,
    /// Shorthand for a deterministic transition: `to = s'` means `next = [[s', 1.0]]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<Ref>,
    /// r(s, a), added to the reward of every successor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward: Option<f64>,
}

/// The whole file: the `rlforge-mdp/1` schema (see the module docs and `docs/mdp-format.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdpFile {
    /// Must be [`FORMAT_TAG`].
    pub format: String,
    /// Free text for the reader of the file; not part of the model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The discount γ, in [0, 1].
    pub gamma: f64,
    /// The number of states, or their names.
    pub states: Names,
    /// The number of actions, or their names.
    pub actions: Names,
    /// Terminal states: entering one ends the episode; they have no transitions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub terminal: Vec<Ref>,
    /// The start distribution, one probability per state. At most one of `start` and
    /// `start_state`; with neither, episodes start uniformly over the non-terminal states.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Vec<f64>>,
    /// The single start state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_state: Option<Ref>,
    /// r(s), one per state, received on every step taken from s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_reward: Option<Vec<f64>>,
    /// The transitions, one table per available (state, action) pair.
    #[serde(
        default,
        rename = "transition",
        alias = "transitions",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub transitions: Vec<TransitionSpec>,
}

// ---------------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------------

/// Byte offsets of the file's top-level fields and transitions, for line numbers in model
/// errors (serde only locates syntax and type errors).
#[derive(Debug, Default)]
struct Spans {
    fields: HashMap<&'static str, usize>,
    transitions: Vec<usize>,
    /// Byte offsets of the newlines.
    newlines: Vec<usize>,
}

#[derive(Deserialize)]
struct TomlSpans {
    #[serde(default, alias = "transitions")]
    transition: Vec<toml::Spanned<IgnoredAny>>,
    gamma: Option<toml::Spanned<IgnoredAny>>,
    states: Option<toml::Spanned<IgnoredAny>>,
    actions: Option<toml::Spanned<IgnoredAny>>,
    terminal: Option<toml::Spanned<IgnoredAny>>,
    start: Option<toml::Spanned<IgnoredAny>>,
    start_state: Option<toml::Spanned<IgnoredAny>>,
    state_reward: Option<toml::Spanned<IgnoredAny>>,
    format: Option<toml::Spanned<IgnoredAny>>,
}

#[derive(Deserialize)]
struct JsonSpans<'a> {
    #[serde(default, borrow, alias = "transitions")]
    transition: Vec<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    gamma: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    states: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    actions: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    terminal: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    start: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    start_state: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    state_reward: Option<&'a serde_json::value::RawValue>,
    #[serde(borrow)]
    format: Option<&'a serde_json::value::RawValue>,
}

fn spans(text: &str, format: Format) -> Spans {
    let mut out = Spans {
        newlines: text
            .bytes()
            .enumerate()
            .filter(|(_, b)| *b == b'\n')
            .map(|(i, _)| i)
            .collect(),
        ..Spans::default()
    };
    match format {
        Format::Toml => {
            let Ok(t) = toml::from_str::<TomlSpans>(text) else {
                return out;
            };
            out.transitions = t.transition.iter().map(|s| s.span().start).collect();
            let fields = [
                ("gamma", &t.gamma),
                ("states", &t.states),
                ("actions", &t.actions),
                ("terminal", &t.terminal),
                ("start", &t.start),
                ("start_state", &t.start_state),
                ("state_reward", &t.state_reward),
                ("format", &t.format),
            ];
            for (name, s) in fields {
                if let Some(s) = s {
                    out.fields.insert(name, s.span().start);
                }
            }
        }
        Format::Json => {
            let Ok(j) = serde_json::from_str::<JsonSpans<'_>>(text) else {
                return out;
            };
            // A borrowed RawValue is a slice of `text`, so its offset is a pointer difference.
            let off = |r: &serde_json::value::RawValue| {
                r.get().as_ptr() as usize - text.as_ptr() as usize
            };
            out.transitions = j.transition.iter().map(|r| off(r)).collect();
            let fields = [
                ("gamma", j.gamma),
                ("states", j.states),
                ("actions", j.actions),
                ("terminal", j.terminal),
                ("start", j.start),
                ("start_state", j.start_state),
                ("state_reward", j.state_reward),
                ("format", j.format),
            ];
            for (name, r) in fields {
                if let Some(r) = r {
                    out.fields.insert(name, off(r));
                }
            }
        }
    }
    out
}

impl Spans {
    /// 1-based line of a byte offset.
    fn line_of(&self, offset: usize) -> usize {
        self.newlines.partition_point(|&n| n < offset) + 1
    }
    /// A top-level field, with its line where known: "`gamma` (line 2)".
    fn field(&self, name: &'static str) -> String {
        match self.fields.get(name) {
            Some(&o) => format!("`{name}` (line {})", self.line_of(o)),
            None => format!("`{name}`"),
        }
    }
    /// A part of the `k`-th transition table, with the table's line where known.
    fn transition(&self, k: usize, sub: &str) -> String {
        match self.transitions.get(k) {
            Some(&o) => format!("`transition[{k}]{sub}` (line {})", self.line_of(o)),
            None => format!("`transition[{k}]{sub}`"),
        }
    }
}

/// Parses the schema, with the field path and the parser's position in the message.
fn parse_file(text: &str, format: Format, path: &str) -> Result<MdpFile> {
    let message = match format {
        Format::Json => {
            let mut de = serde_json::Deserializer::from_str(text);
            match serde_path_to_error::deserialize::<_, MdpFile>(&mut de) {
                Ok(f) => match de.end() {
                    Ok(()) => return Ok(f),
                    Err(e) => e.to_string(),
                },
                Err(e) => with_path(e.path().to_string(), e.into_inner().to_string()),
            }
        }
        Format::Toml => match toml::Deserializer::parse(text) {
            Err(e) => e.to_string(),
            Ok(de) => match serde_path_to_error::deserialize::<_, MdpFile>(de) {
                Ok(f) => return Ok(f),
                Err(e) => with_path(e.path().to_string(), e.into_inner().to_string()),
            },
        },
    };
    Err(MdpError::Parse {
        path: path.to_string(),
        message: message.trim_end().to_string(),
    })
}

fn with_path(field: String, message: String) -> String {
    if field.is_empty() || field == "." {
        message
    } else {
        format!("in `{field}`: {message}")
    }
}

/// Where in a file a problem is. The order of the variants (and of [`Part`]) is the order
/// [`check_str`] lists problems in: the header fields, then the transitions in file order,
/// then the states without actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Place {
    Format,
    States,
    Actions,
    Gamma,
    /// The `i`-th entry of `terminal`.
    Terminal(usize),
    StartState,
    Start,
    StateReward,
    /// A part of the `k`-th `[[transition]]` table.
    Transition(usize, Part),
    /// A state's action set, reported at `states`.
    ActionSet,
    /// The model as a whole (what no field locates).
    Model,
}

/// A part of one `[[transition]]` table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Part {
    /// The table itself: its state or action reference, or its shape.
    Table,
    /// The table repeats the (state, action) of the table with this index.
    Duplicate(usize),
    /// `s`.
    State,
    /// `reward`.
    Reward,
    /// The `j`-th successor (`next[j]`, or `to`).
    Successor(usize),
    /// The successors together (`next` or `to`): their sum.
    Successors,
}

fn location(place: Place, file: &MdpFile, spans: &Spans) -> String {
    match place {
        Place::Format => spans.field("format"),
        Place::States | Place::ActionSet => spans.field("states"),
        Place::Actions => spans.field("actions"),
        Place::Gamma => spans.field("gamma"),
        Place::Terminal(i) => format!("{}[{i}]", spans.field("terminal")),
        Place::StartState => spans.field("start_state"),
        Place::Start => spans.field("start"),
        Place::StateReward => spans.field("state_reward"),
        Place::Model => "model".into(),
        Place::Transition(k, part) => {
            let next = file.transitions.get(k).is_some_and(|t| t.next.is_some());
            let list = if next { ".next" } else { ".to" };
            match part {
                Part::Table => spans.transition(k, ""),
                Part::Duplicate(first) => format!(
                    "{} (first declared in transition[{first}])",
                    spans.transition(k, "")
                ),
                Part::State => spans.transition(k, ".s"),
                Part::Reward => spans.transition(k, ".reward"),
                Part::Successor(j) if next => spans.transition(k, &format!(".next[{j}]")),
                Part::Successor(_) | Part::Successors => spans.transition(k, list),
            }
        }
    }
}

/// Name → index for a `states` or `actions` list; reports duplicate names.
fn name_table(
    names: &Names,
    what: &'static str,
    place: Place,
    found: &mut Vec<(Place, MdpError)>,
) -> HashMap<String, usize> {
    let mut map = HashMap::new();
    if let Names::List(list) = names {
        for (i, n) in list.iter().enumerate() {
            if let Some(&first) = map.get(n) {
                found.push((
                    place,
                    MdpError::BadParameter {
                        name: what,
                        value: format!("{n:?} at index {first} and {i}"),
                        expected: "unique names".into(),
                    },
                ));
            } else {
                map.insert(n.clone(), i);
            }
        }
    }
    map
}

/// The index a reference names: an index below `n`, or a name of the list.
fn resolve(
    r: &Ref,
    names: &HashMap<String, usize>,
    n: usize,
    what: &'static str,
    kind: &'static str,
) -> std::result::Result<usize, MdpError> {
    match r {
        Ref::Index(i) if *i < n => Ok(*i),
        Ref::Index(i) if kind == "state" => Err(state_out_of_range(what, *i, n)),
        Ref::Index(i) => Err(action_out_of_range(what, *i, n)),
        Ref::Name(name) => names
            .get(name)
            .copied()
            .ok_or_else(|| MdpError::BadParameter {
                name: what,
                value: format!("{name:?}"),
                expected: if names.is_empty() {
                    format!("an {kind} index in 0..{n} (the {kind}s have no names)")
                } else {
                    let mut known: Vec<(&String, &usize)> = names.iter().collect();
                    known.sort_by_key(|(_, i)| **i);
                    let shown: Vec<String> = known
                        .iter()
                        .take(20)
                        .map(|(k, _)| format!("{k:?}"))
                        .collect();
                    let more = if known.len() > 20 { ", ..." } else { "" };
                    format!(
                        "an {kind} index in 0..{n} or one of the {kind} names [{}{more}]",
                        shown.join(", ")
                    )
                },
            }),
    }
}

/// Where each builder input of a file came from, to place the builder's problems.
#[derive(Default)]
struct Origins {
    /// Per `terminal` call: the index in `terminal`.
    terminal: Vec<usize>,
    /// Per `transition` call: the table and the successor.
    entries: Vec<(usize, usize)>,
    /// Per `action` call: the table.
    actions: Vec<usize>,
    /// Per `reward_sa` call: the table.
    rewards: Vec<usize>,
    /// The table of each (state, action) row.
    rows: HashMap<(usize, usize), usize>,
    /// States with a table the builder did not get (its action, `next` or `to` is wrong):
    /// "no actions" there would repeat that problem.
    partial_states: HashSet<usize>,
    /// Rows with a successor the builder did not get: their sum would repeat that problem.
    partial_rows: HashSet<(usize, usize)>,
    /// Whether the file gives the start as a distribution (else as a state).
    start_is_distribution: bool,
}

impl Origins {
    /// The place of a builder problem, or `None` for one that only repeats a file problem.
    fn place(&self, site: Site) -> Option<Place> {
        let table =
            |k: Option<&usize>, part| k.map_or(Place::Model, |&k| Place::Transition(k, part));
        Some(match site {
            Site::NStates => Place::States,
            Site::NActions => Place::Actions,
            Site::Gamma => Place::Gamma,
            Site::Terminal(i) => self
                .terminal
                .get(i)
                .map_or(Place::Model, |&t| Place::Terminal(t)),
            Site::Transition(i) => self.entries.get(i).map_or(Place::Model, |&(k, j)| {
                Place::Transition(k, Part::Successor(j))
            }),
            Site::Action(i) => table(self.actions.get(i), Part::Table),
            Site::RewardSa(i) => table(self.rewards.get(i), Part::Reward),
            Site::RowState { state, action } => table(self.rows.get(&(state, action)), Part::State),
            Site::RowSuccessors { state, action }
                if self.partial_rows.contains(&(state, action)) =>
            {
                return None;
            }
            Site::RowSuccessors { state, action } => {
                table(self.rows.get(&(state, action)), Part::Successors)
            }
            Site::State(s) if self.partial_states.contains(&s) => return None,
            Site::State(_) => Place::ActionSet,
            Site::Start if self.start_is_distribution => Place::Start,
            Site::Start => Place::StartState,
            // (A file cannot set the tolerance.)
            Site::Tolerance => Place::Model,
        })
    }
}

/// The model of a parsed file, or every problem of it with its place (in no order).
///
/// The file's own rules are checked here: the format tag, unique names, references that
/// name no state or action, the shapes of `start` and `state_reward`, one table per
/// (state, action) with exactly one of `next` and `to`. Everything else is
/// [`MdpBuilder`]'s: its problems are placed through [`Origins`].
fn model_of(file: &MdpFile, storage: Storage) -> std::result::Result<Mdp, Vec<(Place, MdpError)>> {
    let mut found = Vec::new();
    if file.format != FORMAT_TAG {
        found.push((
            Place::Format,
            MdpError::BadParameter {
                name: "format",
                value: format!("{:?}", file.format),
                expected: format!("{FORMAT_TAG:?}"),
            },
        ));
    }
    let (ns, na) = (file.states.len(), file.actions.len());
    // Refused before the name tables and the builder's S x A tables are made.
    if ns.saturating_mul(na) > MAX_STATE_ACTION_PAIRS {
        found.push((
            Place::States,
            MdpError::BadParameter {
                name: "states * actions",
                value: format!("{ns} * {na}"),
                expected: format!("at most {MAX_STATE_ACTION_PAIRS} (state, action) pairs"),
            },
        ));
        return Err(found);
    }
    let mut b = MdpBuilder::new(ns, na);
    b.gamma(file.gamma).storage(storage);
    let mut origins = Origins {
        start_is_distribution: file.start.is_some(),
        ..Origins::default()
    };
    // With no states or no actions nothing can be resolved: the builder says so alone.
    if ns > 0 && na > 0 {
        add_model(file, &mut b, &mut origins, &mut found);
    }
    let mdp = match b.build_or_problems() {
        Ok(mdp) => Some(mdp),
        Err(problems) => {
            found.extend(
                problems
                    .into_iter()
                    .filter_map(|p| Some((origins.place(p.site)?, p.error))),
            );
            None
        }
    };
    let (Some(mut mdp), true) = (mdp, found.is_empty()) else {
        return Err(found);
    };
    let model = |e: MdpError| vec![(Place::Model, e)];
    if let Names::List(names) = &file.states {
        mdp = mdp.with_state_labels(names.clone()).map_err(model)?;
    }
    if let Names::List(names) = &file.actions {
        mdp = mdp.with_action_labels(names.clone()).map_err(model)?;
    }
    Ok(mdp)
}

/// Gives the builder the file's model, resolving its references; records where each input
/// came from and every problem of the file's own rules.
fn add_model(
    file: &MdpFile,
    b: &mut MdpBuilder,
    origins: &mut Origins,
    found: &mut Vec<(Place, MdpError)>,
) {
    let (ns, na) = (file.states.len(), file.actions.len());
    let state_names = name_table(&file.states, "states", Place::States, found);
    let action_names = name_table(&file.actions, "actions", Place::Actions, found);
    let state = |r: &Ref, what| resolve(r, &state_names, ns, what, "state");

    let mut terminal = HashSet::new();
    for (i, t) in file.terminal.iter().enumerate() {
        match state(t, "terminal") {
            Ok(s) => {
                b.terminal(s);
                origins.terminal.push(i);
                terminal.insert(s);
            }
            Err(e) => found.push((Place::Terminal(i), e)),
        }
    }

    if file.start.is_some() && file.start_state.is_some() {
        found.push((
            Place::StartState,
            MdpError::BadParameter {
                name: "start_state",
                value: "given together with `start`".into(),
                expected: "at most one of `start` (a distribution) and `start_state`".into(),
            },
        ));
    } else if let Some(r) = &file.start_state {
        match state(r, "start state") {
            Ok(s) => {
                b.start_state(s);
            }
            Err(e) => found.push((Place::StartState, e)),
        }
    }
    match &file.start {
        Some(d) if d.len() != ns => found.push((
            Place::Start,
            MdpError::ShapeMismatch {
                what: "start distribution".into(),
                expected: format!("{ns} probabilities (one per state)"),
                found: d.len().to_string(),
            },
        )),
        Some(d) => {
            b.start(d.clone());
        }
        None => {}
    }

    // State rewards r(s): a file's notion (the builder has r(s,a)), added to each row's r(s,a).
    let mut state_reward = Vec::new();
    if let Some(r) = &file.state_reward {
        if r.len() != ns {
            found.push((
                Place::StateReward,
                MdpError::ShapeMismatch {
                    what: "state_reward".into(),
                    expected: format!("{ns} rewards (one per state)"),
                    found: r.len().to_string(),
                },
            ));
        } else {
            for (s, &v) in r.iter().enumerate() {
                let problem = if !v.is_finite() {
                    Some(MdpError::NonFinite {
                        what: "state reward r(s)",
                        location: format!("s={s}"),
                        value: v,
                    })
                } else if v != 0.0 && terminal.contains(&s) {
                    Some(MdpError::BadParameter {
                        name: "state_reward",
                        value: format!("{v} for terminal state {s}"),
                        expected:
                            "0 for a terminal state (it is never left; put the reward on the \
                                   transitions entering it)"
                                .into(),
                    })
                } else {
                    None
                };
                match problem {
                    Some(e) => {
                        found.push((Place::StateReward, e));
                        state_reward.push(0.0);
                    }
                    None => state_reward.push(v),
                }
            }
        }
    }

    let mut reserve = 0;
    for t in &file.transitions {
        reserve += t.next.as_ref().map_or(1, Vec::len);
    }
    b.reserve(reserve);
    for (k, t) in file.transitions.iter().enumerate() {
        let (s, a) = match (
            state(&t.s, "transition state"),
            resolve(&t.a, &action_names, na, "transition action", "action"),
        ) {
            (Ok(s), Ok(a)) => (s, a),
            (s, a) => {
                if let Ok(s) = s {
                    origins.partial_states.insert(s);
                }
                for e in [s.err(), a.err()].into_iter().flatten() {
                    found.push((Place::Transition(k, Part::Table), e));
                }
                continue;
            }
        };
        if let Some(&first) = origins.rows.get(&(s, a)) {
            found.push((
                Place::Transition(k, Part::Duplicate(first)),
                MdpError::DuplicateAction {
                    state: s,
                    action: a,
                },
            ));
            continue;
        }
        origins.rows.insert((s, a), k);
        let to;
        let successors: &[Successor] = match (&t.next, &t.to) {
            (Some(next), None) => next,
            (None, Some(r)) => {
                to = [Successor {
                    to: r.clone(),
                    p: 1.0,
                    r: 0.0,
                }];
                &to
            }
            (next, _) => {
                origins.partial_states.insert(s);
                found.push((
                    Place::Transition(k, Part::Table),
                    MdpError::BadParameter {
                        name: "transition",
                        value: format!(
                            "s={s}, a={a} with {}",
                            if next.is_some() {
                                "both `next` and `to`"
                            } else {
                                "neither `next` nor `to`"
                            }
                        ),
                        expected:
                            "exactly one of `next` (a list of successors) and `to` (one successor)"
                                .into(),
                    },
                ));
                continue;
            }
        };
        b.action(s, a);
        origins.actions.push(k);
        let reward = t.reward.unwrap_or(0.0) + state_reward.get(s).copied().unwrap_or(0.0);
        if reward != 0.0 {
            b.reward_sa(s, a, reward);
            origins.rewards.push(k);
        }
        for (j, e) in successors.iter().enumerate() {
            match state(&e.to, "transition next state") {
                Ok(s2) => {
                    b.transition(s, a, s2, e.p, e.r);
                    origins.entries.push((k, j));
                }
                Err(err) => {
                    origins.partial_rows.insert((s, a));
                    found.push((Place::Transition(k, Part::Successor(j)), err));
                }
            }
        }
    }
}

/// Every problem of a text: a parse error alone, or all model errors in file order (at most
/// [`MAX_REPORTED_PROBLEMS`], then one counting the rest). Empty when valid.
fn problems_of(
    text: &str,
    format: Format,
    path: &str,
    storage: Storage,
) -> (Option<Mdp>, Vec<MdpError>) {
    let file = match parse_file(text, format, path) {
        Ok(f) => f,
        Err(e) => return (None, vec![e]),
    };
    let mut found = match model_of(&file, storage) {
        Ok(mdp) => return (Some(mdp), Vec::new()),
        Err(found) => found,
    };
    // A stable sort: problems of one place keep the order they were found in.
    found.sort_by_key(|(place, _)| *place);
    // Spans are computed only now: a valid file is parsed once.
    let spans = spans(text, format);
    let mut list: Vec<MdpError> = found
        .iter()
        .take(MAX_REPORTED_PROBLEMS)
        .map(|(place, e)| MdpError::InFile {
            path: path.to_string(),
            location: location(*place, &file, &spans),
            error: Box::new(e.clone()),
        })
        .collect();
    if found.len() > MAX_REPORTED_PROBLEMS {
        list.push(MdpError::Parse {
            path: path.to_string(),
            message: format!(
                "{} more problems not listed (only the first {MAX_REPORTED_PROBLEMS} are shown)",
                found.len() - MAX_REPORTED_PROBLEMS
            ),
        });
    }
    (None, list)
}
/// Parses a model from text in the given format (storage chosen automatically).
pub fn from_str(text: &str, format: Format) -> Result<Mdp> {
    from_str_with(text, format, Storage::Auto)
}

/// Parses a model from text in the given format into the given storage.
pub fn from_str_with(text: &str, format: Format, storage: Storage) -> Result<Mdp> {
    parse_text(text, format, "<input>", storage)
}

fn parse_text(text: &str, format: Format, path: &str, storage: Storage) -> Result<Mdp> {
    match problems_of(text, format, path, storage) {
        (Some(mdp), _) => Ok(mdp),
        (None, mut errors) if !errors.is_empty() => Err(errors.swap_remove(0)),
        (None, _) => Err(MdpError::Parse {
            path: path.to_string(),
            message: "invalid model".into(),
        }),
    }
}

/// The text of a file, or an [`MdpError::Io`] naming it.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| MdpError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Reads a model file (`.json` or `.toml`), storage chosen automatically. Returns the first
/// problem; [`check_file`] lists them all.
pub fn read_mdp(path: impl AsRef<Path>) -> Result<Mdp> {
    read_mdp_with(path, Storage::Auto)
}

/// Reads a model file into the given storage.
pub fn read_mdp_with(path: impl AsRef<Path>, storage: Storage) -> Result<Mdp> {
    let path = path.as_ref();
    let format = Format::from_path(path)?;
    let text = read_text(path)?;
    parse_text(&text, format, &path.display().to_string(), storage)
}

/// Every problem of a model file, in file order (at most [`MAX_REPORTED_PROBLEMS`] of them,
/// then one counting the rest): an I/O or syntax error alone, or all model errors, each an
/// [`MdpError::InFile`]. Empty when the file is a valid model.
pub fn check_file(path: impl AsRef<Path>) -> Vec<MdpError> {
    let path = path.as_ref();
    let format = match Format::from_path(path) {
        Ok(f) => f,
        Err(e) => return vec![e],
    };
    match read_text(path) {
        Ok(text) => check_str(&text, format, &path.display().to_string()),
        Err(e) => vec![e],
    }
}

/// Every problem of a model text; `origin` names it in messages (a path, or "<input>").
pub fn check_str(text: &str, format: Format, origin: &str) -> Vec<MdpError> {
    problems_of(text, format, origin, Storage::Auto).1
}

// ---------------------------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------------------------

fn unique(labels: &[String], what: &'static str) -> Result<()> {
    let mut seen = HashMap::new();
    for (i, l) in labels.iter().enumerate() {
        if let Some(first) = seen.insert(l.as_str(), i) {
            return Err(MdpError::BadParameter {
                name: what,
                value: format!("{l:?} at index {first} and {i}"),
                expected: "unique names (a file refers to states and actions by name)".into(),
            });
        }
    }
    Ok(())
}

/// The file form of a model: names where the model has labels, one `[[transition]]` per row
/// with its successors and their full rewards r(s,a,s'), the start distribution only when it
/// is not the default.
pub fn to_file(mdp: &Mdp) -> Result<MdpFile> {
    let ns = mdp.n_states();
    let state_labels = mdp.state_labels();
    if let Some(l) = state_labels {
        unique(l, "state_labels")?;
    }
    let actions = mdp.action_labels();
    let default_actions = actions.iter().enumerate().all(|(i, l)| *l == i.to_string());
    if !default_actions {
        unique(actions, "action_labels")?;
    }
    let sref = |s: usize| match state_labels {
        Some(l) => Ref::Name(l[s].clone()),
        None => Ref::Index(s),
    };
    let aref = |a: usize| {
        if default_actions {
            Ref::Index(a)
        } else {
            Ref::Name(actions[a].clone())
        }
    };
    let terminal: Vec<usize> = (0..ns).filter(|&s| mdp.is_terminal(s)).collect();
    // The builder's default start: uniform over the non-terminal states.
    let live = ns - terminal.len();
    let default_start: Vec<f64> = if live == 0 {
        vec![1.0 / ns as f64; ns]
    } else {
        (0..ns)
            .map(|s| {
                if mdp.is_terminal(s) {
                    0.0
                } else {
                    1.0 / live as f64
                }
            })
            .collect()
    };
    let start = mdp.start();
    let bits_eq = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
    let one_hot = start.iter().position(|&p| p == 1.0).filter(|&i| {
        start.iter().enumerate().all(|(j, &p)| {
            if j == i {
                p.to_bits() == 1f64.to_bits()
            } else {
                p.to_bits() == 0
            }
        })
    });
    let (start_dist, start_state) = if bits_eq(start, &default_start) {
        (None, None)
    } else if let Some(s0) = one_hot {
        (None, Some(sref(s0)))
    } else {
        (Some(start.to_vec()), None)
    };
    let mut transitions = Vec::with_capacity(mdp.n_rows());
    for s in 0..ns {
        for row in mdp.rows(s) {
            let next = mdp
                .successors(row)
                .into_iter()
                .map(|(s2, p, r)| Successor { to: sref(s2), p, r })
                .collect();
            transitions.push(TransitionSpec {
                s: sref(s),
                a: aref(mdp.row_action(row)),
                next: Some(next),
                to: None,
                reward: None,
            });
        }
    }
    Ok(MdpFile {
        format: FORMAT_TAG.to_string(),
        description: None,
        gamma: mdp.gamma(),
        states: match state_labels {
            Some(l) => Names::List(l.to_vec()),
            None => Names::Count(ns),
        },
        actions: if default_actions {
            Names::Count(mdp.n_actions())
        } else {
            Names::List(actions.to_vec())
        },
        terminal: terminal.into_iter().map(sref).collect(),
        start: start_dist,
        start_state,
        state_reward: None,
        transitions,
    })
}

/// The text of a model in the given format; reading it back gives the same model.
pub fn to_string(mdp: &Mdp, format: Format) -> Result<String> {
    let file = to_file(mdp)?;
    file_to_string(&file, format)
}

/// The text of a file value in the given format.
pub fn file_to_string(file: &MdpFile, format: Format) -> Result<String> {
    let ser_err = |e: String| MdpError::Parse {
        path: "<output>".into(),
        message: e,
    };
    match format {
        Format::Toml => toml_pretty(file).map_err(|e| ser_err(e.to_string())),
        Format::Json => json_pretty(file).map_err(|e| ser_err(e.to_string())),
    }
}

/// TOML with a blank line before each `[[transition]]` table: the head, then each table
/// serialised on its own (so no text inside a string can be mistaken for a header).
fn toml_pretty(file: &MdpFile) -> std::result::Result<String, toml::ser::Error> {
    let head = MdpFile {
        format: file.format.clone(),
        description: file.description.clone(),
        gamma: file.gamma,
        states: file.states.clone(),
        actions: file.actions.clone(),
        terminal: file.terminal.clone(),
        start: file.start.clone(),
        start_state: file.start_state.clone(),
        state_reward: file.state_reward.clone(),
        transitions: Vec::new(),
    };
    let mut out = toml::to_string(&head)?;
    for t in &file.transitions {
        out.push_str("\n[[transition]]\n");
        out.push_str(&toml::to_string(t)?);
    }
    Ok(out)
}

/// JSON with one top-level field per line and one transition per line: `serde_json`'s pretty
/// printer puts every number of `next` on its own line, which no one can read.
fn json_pretty(file: &MdpFile) -> serde_json::Result<String> {
    use serde_json::to_string as j;
    let mut fields: Vec<(&str, String)> = vec![("format", j(&file.format)?)];
    if let Some(d) = &file.description {
        fields.push(("description", j(d)?));
    }
    fields.push(("gamma", j(&file.gamma)?));
    fields.push(("states", j(&file.states)?));
    fields.push(("actions", j(&file.actions)?));
    if !file.terminal.is_empty() {
        fields.push(("terminal", j(&file.terminal)?));
    }
    if let Some(s) = &file.start {
        fields.push(("start", j(s)?));
    }
    if let Some(s) = &file.start_state {
        fields.push(("start_state", j(s)?));
    }
    if let Some(r) = &file.state_reward {
        fields.push(("state_reward", j(r)?));
    }
    let mut t = String::from("[");
    for (i, tr) in file.transitions.iter().enumerate() {
        t.push_str(if i == 0 { "\n    " } else { ",\n    " });
        t.push_str(&j(tr)?);
    }
    t.push_str(if file.transitions.is_empty() {
        "]"
    } else {
        "\n  ]"
    });
    fields.push(("transition", t));
    let mut out = String::from("{\n");
    for (i, (k, v)) in fields.iter().enumerate() {
        out.push_str(&format!(
            "  \"{k}\": {v}{}\n",
            if i + 1 < fields.len() { "," } else { "" }
        ));
    }
    out.push_str("}\n");
    Ok(out)
}

/// Writes a model to `path` (format from the extension) atomically.
pub fn write_mdp(mdp: &Mdp, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let format = Format::from_path(path)?;
    let text = to_string(mdp, format)?;
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, fsync, rename,
/// then fsync of the directory, so a reader sees the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    rlforge_core::fs::write_atomic(path, bytes).map_err(|e| MdpError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
format = "rlforge-mdp/1"
gamma = 0.9
states = ["start", "middle", "goal"]
actions = ["left", "right"]
terminal = ["goal"]
start_state = "start"
state_reward = [-0.5, 0.0, 0.0]

[[transition]]
s = "start"
a = "right"
next = [["middle", 0.8], ["start", 0.2, 1.0]]
reward = -0.04

[[transition]]
s = "start"
a = 0
to = "start"

[[transition]]
s = 1
a = "right"
next = [{ to = "goal", p = 1.0, r = 10.0 }]

[[transition]]
s = "middle"
a = "left"
to = 0
"#;

    #[test]
    fn example_reads_with_all_three_reward_kinds() {
        let m = from_str(EXAMPLE, Format::Toml).unwrap();
        assert_eq!((m.n_states(), m.n_actions(), m.n_rows()), (3, 2, 4));
        assert!(m.is_terminal(2));
        assert_eq!(m.start(), &[1.0, 0.0, 0.0]);
        let row = m.row(0, 1).unwrap();
        // r(0,right,middle) = 0 - 0.04 - 0.5; r(0,right,start) = 1 - 0.04 - 0.5.
        let mut succ = m.successors(row);
        succ.sort_by_key(|t| t.0);
        assert_eq!(succ.len(), 2);
        assert!((succ[0].2 - (1.0 - 0.54)).abs() < 1e-15);
        assert!((succ[1].2 - (-0.54)).abs() < 1e-15);
        let expected_r = 0.8 * -0.54 + 0.2 * 0.46;
        assert!((m.expected_reward(row) - expected_r).abs() < 1e-15);
        assert_eq!(m.successors(m.row(0, 0).unwrap()), vec![(0, 1.0, -0.5)]);
        assert_eq!(m.successors(m.row(1, 1).unwrap()), vec![(2, 1.0, 10.0)]);
        assert_eq!(m.state_labels().unwrap()[1], "middle");
        assert_eq!(
            m.action_labels(),
            &["left".to_string(), "right".to_string()]
        );
    }

    #[test]
    fn line_numbers_point_at_the_transition() {
        let bad = EXAMPLE.replace("[\"start\", 0.2, 1.0]", "[\"start\", 0.3, 1.0]");
        let errs = check_str(&bad, Format::Toml, "x.toml");
        assert_eq!(errs.len(), 1, "{errs:?}");
        let line = bad.lines().position(|l| l.contains("0.3, 1.0")).unwrap() + 1;
        let msg = errs[0].to_string();
        assert!(msg.starts_with("x.toml: `transition[0].next`"), "{msg}");
        // The span of a [[transition]] table starts at its header or its first key: either way
        // within the four lines of the table.
        let reported: usize = msg
            .split("(line ")
            .nth(1)
            .unwrap()
            .split(')')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            reported + 4 >= line && reported <= line,
            "{msg} vs line {line}"
        );
    }

    #[test]
    fn format_from_extension() {
        assert_eq!(
            Format::from_path(Path::new("a/b.JSON")).unwrap(),
            Format::Json
        );
        assert_eq!(
            Format::from_path(Path::new("b.toml")).unwrap(),
            Format::Toml
        );
        assert!(matches!(
            Format::from_path(Path::new("b.yaml")),
            Err(MdpError::Parse { .. })
        ));
    }
}
