//! Reading and writing the grid-world text format (`docs/grid-format.md`).

use super::{BUILTIN_TYPES, CellKind, CellType, Direction, EntryReward, GridWorld, Slip};
use crate::error::{GridMapProblem, MdpError, Result};

/// The header keys the format defines, in the order `serialise` writes them.
const KEYS: [&str; 8] = [
    "name",
    "gamma",
    "step_reward",
    "slip",
    "actions",
    "terminal",
    "free",
    "reset",
];

/// A position in the input: 1-based line and character column.
#[derive(Clone, Copy, Debug)]
struct Pos {
    line: usize,
    column: usize,
}

struct Parser<'a> {
    path: &'a str,
}

impl Parser<'_> {
    fn err(&self, at: Pos, problem: GridMapProblem) -> MdpError {
        MdpError::GridMap {
            path: self.path.to_string(),
            line: at.line,
            column: at.column,
            problem,
        }
    }
}

/// The 1-based character column of byte offset `byte` in `line`.
fn column(line: &str, byte: usize) -> usize {
    line[..byte].chars().count() + 1
}

/// Whitespace-separated tokens of `text` (a slice of `line` starting at byte `base`), each
/// with its position.
fn tokens<'a>(line_no: usize, line: &str, text: &'a str, base: usize) -> Vec<(Pos, &'a str)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in text
        .char_indices()
        .chain(std::iter::once((text.len(), ' ')))
    {
        match (c.is_whitespace(), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((
                    Pos {
                        line: line_no,
                        column: column(line, base + s),
                    },
                    &text[s..i],
                ));
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// A finite number: a decimal (`0.9`, `-0.04`, `+1`, `1e-3`) or a fraction `a/b`.
fn number(text: &str) -> Option<f64> {
    let v = match text.split_once('/') {
        Some((a, b)) => {
            let (a, b) = (a.parse::<f64>().ok()?, b.parse::<f64>().ok()?);
            if b == 0.0 {
                return None;
            }
            a / b
        }
        None => text.parse::<f64>().ok()?,
    };
    v.is_finite().then_some(v)
}

/// Values of the header, as parsed so far.
struct Header {
    name: String,
    gamma: f64,
    step_reward: f64,
    slip: Slip,
    actions: [Direction; 4],
    /// Declared types with the line of their declaration.
    declared: Vec<(CellType, usize)>,
}

/// Parses a map; `path` names the input in errors.
pub(super) fn parse(text: &str, path: &str) -> Result<GridWorld> {
    let p = Parser { path };
    let mut h = Header {
        name: String::new(),
        gamma: 1.0,
        step_reward: 0.0,
        slip: Slip::None,
        actions: Direction::CLOCKWISE,
        declared: Vec::new(),
    };
    let mut seen: Vec<(&str, usize)> = Vec::new();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let mut separator = None;
    let mut last_line = 0;
    for (n, line) in lines.by_ref() {
        last_line = n;
        // In the header `#` starts a comment.
        let body = line.split_once('#').map_or(line, |(b, _)| b);
        let trimmed = body.trim();
        if trimmed.is_empty() {
            continue;
        }
        let first = body.len() - body.trim_start().len();
        if trimmed.len() >= 3 && trimmed.chars().all(|c| c == '-') {
            separator = Some(n);
            break;
        }
        let Some((k, v)) = body.split_once('=') else {
            return Err(p.err(
                Pos {
                    line: n,
                    column: column(line, first),
                },
                GridMapProblem::ExpectedKeyValue {
                    text: trimmed.to_string(),
                },
            ));
        };
        let key = k.trim();
        let key_pos = Pos {
            line: n,
            column: column(line, first),
        };
        let Some(&known) = KEYS.iter().find(|&&kk| kk == key) else {
            return Err(p.err(
                key_pos,
                GridMapProblem::UnknownKey {
                    key: key.to_string(),
                    expected: KEYS.join(", "),
                },
            ));
        };
        if let Some(&(_, first_line)) = seen.iter().find(|(kk, _)| *kk == known) {
            return Err(p.err(
                key_pos,
                GridMapProblem::DuplicateKey {
                    key: key.to_string(),
                    first_line,
                },
            ));
        }
        seen.push((known, n));
        let vbase = k.len() + 1;
        let vstart = vbase + (v.len() - v.trim_start().len());
        let value_pos = Pos {
            line: n,
            column: column(line, vstart),
        };
        let toks = tokens(n, line, v, vbase);
        p.header_value(&mut h, known, v.trim(), value_pos, &toks)?;
    }
    let Some(sep_line) = separator else {
        return Err(p.err(
            Pos {
                line: last_line.max(1),
                column: 1,
            },
            GridMapProblem::MissingSeparator,
        ));
    };

    // Canonical type order: built-ins, then terminal, free and reset declarations, each in
    // declaration order, so a written-and-reread world compares equal.
    let rank = |k: CellKind| match k {
        CellKind::Terminal => 0,
        CellKind::Free => 1,
        _ => 2,
    };
    let mut declared = h.declared;
    declared.sort_by_key(|(t, _)| rank(t.kind));
    let mut types: Vec<CellType> = BUILTIN_TYPES.to_vec();
    types.extend(declared.iter().map(|(t, _)| *t));

    // The grid: every non-whitespace character is a cell; blank lines are skipped.
    let mut cells = Vec::new();
    let mut width = None;
    let mut first_row_line = None;
    let mut grid_row = 0;
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        grid_row += 1;
        first_row_line.get_or_insert(n);
        let mut count = 0;
        let mut last_col = 0;
        // Columns count characters; enumerate them rather than re-count each prefix.
        for (i, c) in line.chars().enumerate().filter(|(_, c)| !c.is_whitespace()) {
            let pos = Pos {
                line: n,
                column: i + 1,
            };
            if width.is_some_and(|w| count == w) {
                let found = line.chars().filter(|c| !c.is_whitespace()).count();
                return Err(p.err(
                    pos,
                    GridMapProblem::RaggedRow {
                        row: grid_row,
                        expected: count,
                        found,
                    },
                ));
            }
            if !types.iter().any(|t| t.symbol == c) {
                return Err(p.err(pos, GridMapProblem::UnknownSymbol { symbol: c }));
            }
            cells.push(c);
            count += 1;
            last_col = pos.column;
        }
        match width {
            None => width = Some(count),
            Some(w) if count < w => {
                return Err(p.err(
                    Pos {
                        line: n,
                        column: last_col + 1,
                    },
                    GridMapProblem::RaggedRow {
                        row: grid_row,
                        expected: w,
                        found: count,
                    },
                ));
            }
            Some(_) => {}
        }
    }
    let (Some(width), Some(first_row_line)) = (width, first_row_line) else {
        return Err(p.err(
            Pos {
                line: sep_line,
                column: 1,
            },
            GridMapProblem::EmptyGrid,
        ));
    };
    if !cells
        .iter()
        .any(|&c| types.iter().any(|t| t.symbol == c && t.start))
    {
        return Err(p.err(
            Pos {
                line: first_row_line,
                column: 1,
            },
            GridMapProblem::NoStart,
        ));
    }
    Ok(GridWorld::assemble(
        h.name,
        width,
        cells,
        types,
        h.gamma,
        h.step_reward,
        h.slip,
        h.actions,
    ))
}

impl Parser<'_> {
    fn number(&self, key: &str, pos: Pos, text: &str) -> Result<f64> {
        number(text).ok_or_else(|| {
            self.err(
                pos,
                GridMapProblem::BadNumber {
                    key: key.to_string(),
                    text: text.to_string(),
                },
            )
        })
    }

    fn probability(&self, key: &str, pos: Pos, text: &str) -> Result<f64> {
        let v = self.number(key, pos, text)?;
        if !(0.0..=1.0).contains(&v) {
            return Err(self.err(
                pos,
                GridMapProblem::BadProbability {
                    key: key.to_string(),
                    value: v,
                },
            ));
        }
        Ok(v)
    }

    fn header_value(
        &self,
        h: &mut Header,
        key: &'static str,
        value: &str,
        pos: Pos,
        toks: &[(Pos, &str)],
    ) -> Result<()> {
        match key {
            "name" => h.name = value.to_string(),
            "gamma" => {
                let g = self.number(key, pos, value)?;
                if !(0.0..=1.0).contains(&g) {
                    return Err(self.err(
                        pos,
                        GridMapProblem::OutOfRange {
                            key: key.to_string(),
                            value: g,
                            expected: "0 <= gamma <= 1".into(),
                        },
                    ));
                }
                h.gamma = g;
            }
            "step_reward" => h.step_reward = self.number(key, pos, value)?,
            "slip" => h.slip = self.slip(pos, value, toks)?,
            "actions" => h.actions = self.actions(pos, value, toks)?,
            _ => {
                let kind = match key {
                    "terminal" => CellKind::Terminal,
                    "free" => CellKind::Free,
                    _ => CellKind::Reset,
                };
                for &(tpos, tok) in toks {
                    let t = self.declaration(key, kind, tpos, tok)?;
                    if let Some((_, first_line)) =
                        h.declared.iter().find(|(d, _)| d.symbol == t.symbol)
                    {
                        return Err(self.err(
                            tpos,
                            GridMapProblem::DuplicateSymbol {
                                symbol: t.symbol,
                                first_line: *first_line,
                            },
                        ));
                    }
                    h.declared.push((t, tpos.line));
                }
            }
        }
        Ok(())
    }

    fn slip(&self, pos: Pos, value: &str, toks: &[(Pos, &str)]) -> Result<Slip> {
        let bad = || {
            self.err(
                pos,
                GridMapProblem::UnknownSlip {
                    text: value.to_string(),
                },
            )
        };
        let kw = toks.first().map(|t| t.1.to_ascii_lowercase());
        match (kw.as_deref(), toks.len()) {
            (Some("none"), 1) => Ok(Slip::None),
            // Gymnasium's slippery FrozenLake / CliffWalking: 1/3 intended, 1/3 each side.
            (Some("slippery"), 1) => Ok(Slip::Perpendicular {
                intended: 1.0 / 3.0,
            }),
            (Some(kind @ ("perpendicular" | "random" | "other")), 2) => {
                let (ppos, ptext) = toks[1];
                let intended = self.probability("slip", ppos, ptext)?;
                Ok(match kind {
                    "perpendicular" => Slip::Perpendicular { intended },
                    "random" => Slip::Random { intended },
                    _ => Slip::Other { intended },
                })
            }
            _ => Err(bad()),
        }
    }

    fn actions(&self, pos: Pos, value: &str, toks: &[(Pos, &str)]) -> Result<[Direction; 4]> {
        let bad = |at: Pos, problem: String| {
            self.err(
                at,
                GridMapProblem::BadActions {
                    text: value.to_string(),
                    problem,
                },
            )
        };
        let mut out = Vec::with_capacity(4);
        for &(tpos, tok) in toks {
            let d = Direction::from_name(tok)
                .ok_or_else(|| bad(tpos, format!("{tok:?} is not a direction")))?;
            if out.contains(&d) {
                return Err(bad(tpos, format!("{} appears twice", d.name())));
            }
            out.push(d);
        }
        <[Direction; 4]>::try_from(out)
            .map_err(|v| bad(pos, format!("found {} directions", v.len())))
    }

    fn declaration(&self, key: &str, kind: CellKind, pos: Pos, tok: &str) -> Result<CellType> {
        let bad = || {
            self.err(
                pos,
                GridMapProblem::BadSymbolDecl {
                    key: key.to_string(),
                    text: tok.to_string(),
                },
            )
        };
        let mut chars = tok.chars();
        let symbol = chars.next().ok_or_else(bad)?;
        let rest = chars.as_str();
        let reward = if rest.is_empty() {
            EntryReward::Add(0.0)
        } else {
            let r = rest.strip_prefix(':').ok_or_else(bad)?;
            let rpos = Pos {
                line: pos.line,
                column: pos.column + 2,
            };
            let what = format!("{key} {symbol}");
            match r.strip_prefix('=') {
                Some(v) => EntryReward::Set(self.number(
                    &what,
                    Pos {
                        column: rpos.column + 1,
                        ..rpos
                    },
                    v,
                )?),
                None => EntryReward::Add(self.number(&what, rpos, r)?),
            }
        };
        if let Some(b) = BUILTIN_TYPES.iter().find(|b| b.symbol == symbol) {
            let meaning = match (b.kind, b.start) {
                (CellKind::Wall, _) => "wall",
                (_, true) => "start cell",
                _ => "free cell",
            };
            return Err(self.err(pos, GridMapProblem::ReservedSymbol { symbol, meaning }));
        }
        Ok(CellType {
            symbol,
            kind,
            reward,
            start: false,
        })
    }
}

/// `+r` for positive numbers, `r` otherwise (Rust's shortest round-trip form).
pub(super) fn signed(r: f64) -> String {
    if r > 0.0 {
        format!("+{r}")
    } else {
        format!("{r}")
    }
}

fn declaration_text(t: &CellType) -> String {
    match t.reward {
        EntryReward::Add(0.0) => t.symbol.to_string(),
        EntryReward::Add(r) => format!("{}:{}", t.symbol, signed(r)),
        EntryReward::Set(r) => format!("{}:={r}", t.symbol),
    }
}

/// Writes the world in the text format; every number is written in its shortest form that
/// reads back to the same `f64`.
pub(super) fn serialise(g: &GridWorld) -> String {
    let mut s = String::from("# rlforge grid world (format: docs/grid-format.md)\n");
    if !g.name.is_empty() {
        s += &format!("name = {}\n", g.name);
    }
    s += &format!("gamma = {}\n", g.gamma);
    s += &format!("step_reward = {}\n", g.step_reward);
    s += &match g.slip.intended() {
        None => "slip = none\n".to_string(),
        Some(p) => format!("slip = {} {p}\n", g.slip.keyword()),
    };
    let names: Vec<&str> = g.actions.iter().map(|d| d.name()).collect();
    s += &format!("actions = {}\n", names.join(" "));
    for (key, kind) in [
        ("terminal", CellKind::Terminal),
        ("free", CellKind::Free),
        ("reset", CellKind::Reset),
    ] {
        let decl: Vec<String> = g.types[BUILTIN_TYPES.len()..]
            .iter()
            .filter(|t| t.kind == kind)
            .map(declaration_text)
            .collect();
        if !decl.is_empty() {
            s += &format!("{key} = {}\n", decl.join(" "));
        }
    }
    s += "---\n";
    for row in g.cells.chunks(g.n_cols.max(1)) {
        let r: Vec<String> = row.iter().map(|c| c.to_string()).collect();
        s += &r.join(" ");
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_accept_decimals_signs_and_fractions() {
        assert_eq!(number("0.9"), Some(0.9));
        assert_eq!(number("+1"), Some(1.0));
        assert_eq!(number("-0.04"), Some(-0.04));
        assert_eq!(number("1/3"), Some(1.0 / 3.0));
        assert_eq!(number("1e-3"), Some(0.001));
        assert_eq!(number("1/0"), None);
        assert_eq!(number("inf"), None);
        assert_eq!(number("NaN"), None);
        assert_eq!(number("0.8x"), None);
    }

    #[test]
    fn tokens_report_character_columns() {
        let line = "é = ab  c";
        let t = tokens(1, line, &line[4..], 4);
        let cols: Vec<(usize, &str)> = t.iter().map(|(p, s)| (p.column, *s)).collect();
        // 'é' is two bytes but one column.
        assert_eq!(cols, vec![(5, "ab"), (9, "c")]);
    }

    #[test]
    fn signed_numbers_read_back() {
        for r in [1.0, -0.04, 0.1 + 0.2, -100.0, 1e-300] {
            assert_eq!(number(&signed(r)), Some(r));
        }
    }
}
