//! Text renderings laid out as the grid: a value table and a policy of arrows, like the
//! textbook figures (R&N Fig. 17.2(a) and 17.3).

use super::parse::signed;
use super::{CellKind, GridWorld};
use crate::error::{MdpError, Result};

/// Which arrows [`render_policy_with`] draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Glyphs {
    /// ↑ → ↓ ← (and `·` for a state with no action).
    #[default]
    Unicode,
    /// ^ > v < (and `.` for a state with no action), for terminals without Unicode.
    Ascii,
}

fn check_len(what: &str, grid: &GridWorld, found: usize) -> Result<()> {
    if found != grid.n_states() {
        return Err(MdpError::ShapeMismatch {
            what: what.to_string(),
            expected: format!("{} entries (one per grid state)", grid.n_states()),
            found: found.to_string(),
        });
    }
    Ok(())
}

/// Lays out equal-width cells right-aligned, two spaces apart, one line per grid row.
fn layout(grid: &GridWorld, cells: &[String]) -> String {
    let width = cells.iter().map(|c| c.chars().count()).max().unwrap_or(1);
    let mut out = String::new();
    for row in cells.chunks(grid.n_cols().max(1)) {
        let line: Vec<String> = row
            .iter()
            .map(|c| format!("{}{c}", " ".repeat(width - c.chars().count())))
            .collect();
        out += line.join("  ").trim_end();
        out.push('\n');
    }
    out
}

/// The value table `v` (one value per state) laid out as the grid with `decimals` decimals:
/// walls as `####`, terminal cells as their declared reward in brackets (`[+1]`), since a
/// terminal state's value is 0 by definition, and reset cells (CliffWalking's cliff) as a
/// strip of their symbol (`CCCC`), since the agent is never left standing on one.
///
/// ```
/// let g = rlforge_mdp::grid::preset("russell-norvig-4x3").unwrap();
/// let v = vec![0.5; g.n_states()];
/// let text = rlforge_mdp::grid::render_values(&g, &v, 2).unwrap();
/// assert_eq!(text.lines().next().unwrap(), "0.50  0.50  0.50  [+1]");
/// ```
pub fn render_values(grid: &GridWorld, v: &[f64], decimals: usize) -> Result<String> {
    check_len("value table", grid, v.len())?;
    let mut cells = Vec::with_capacity(grid.n_rows() * grid.n_cols());
    for r in 0..grid.n_rows() {
        for c in 0..grid.n_cols() {
            let text = match (grid.state_at(r, c), grid.cell_type(r, c)) {
                (Some(_), Some(t)) if t.kind == CellKind::Terminal => {
                    format!("[{}]", signed(t.reward.value()))
                }
                (Some(s), _) => {
                    let x = format!("{:.*}", decimals, v[s]);
                    // "-0.000" reads as a sign that is not there.
                    if x.starts_with('-') && x[1..].chars().all(|ch| ch == '0' || ch == '.') {
                        x[1..].to_string()
                    } else {
                        x
                    }
                }
                _ => String::new(),
            };
            cells.push(text);
        }
    }
    let width = cells
        .iter()
        .map(|c| c.chars().count())
        .max()
        .unwrap_or(1)
        .max(4);
    for (i, cell) in cells.iter_mut().enumerate() {
        let ty = &grid.types[grid.cell_type[i]];
        // Walls, and reset cells (the agent never stays on one), as a strip of their symbol.
        if matches!(ty.kind, CellKind::Wall | CellKind::Reset) {
            *cell = ty.symbol.to_string().repeat(width);
        }
    }
    Ok(layout(grid, &cells))
}

/// The policy (one action or `None` per state, as solvers return it) as a grid of Unicode
/// arrows; walls `#`, terminal and reset cells their map symbol.
pub fn render_policy(grid: &GridWorld, policy: &[Option<usize>]) -> Result<String> {
    render_policy_with(grid, policy, Glyphs::Unicode)
}

/// The policy as a grid of arrows drawn with `glyphs`.
///
/// ```
/// use rlforge_mdp::grid::{Glyphs, preset, render_policy_with};
/// let g = preset("lecture-3x4").unwrap();
/// let right = g.action_of(rlforge_mdp::grid::Direction::Right);
/// let pi = vec![Some(right); g.n_states()];
/// let text = render_policy_with(&g, &pi, Glyphs::Ascii).unwrap();
/// assert_eq!(text.lines().nth(1).unwrap(), ">  #  >  F");
/// ```
pub fn render_policy_with(
    grid: &GridWorld,
    policy: &[Option<usize>],
    glyphs: Glyphs,
) -> Result<String> {
    check_len("policy", grid, policy.len())?;
    let mut cells = Vec::with_capacity(grid.n_rows() * grid.n_cols());
    for r in 0..grid.n_rows() {
        for c in 0..grid.n_cols() {
            let symbol = grid.symbol(r, c).unwrap_or(' ');
            let text = match grid.state_at(r, c) {
                None => '#',
                Some(s)
                    if grid.state_type(s).is_some_and(|t| {
                        matches!(t.kind, CellKind::Terminal | CellKind::Reset)
                    }) =>
                {
                    symbol
                }
                Some(s) => match policy[s] {
                    None => match glyphs {
                        Glyphs::Unicode => '·',
                        Glyphs::Ascii => '.',
                    },
                    Some(a) => {
                        let d = grid.action_direction(a).ok_or(MdpError::ActionOutOfRange {
                            what: "policy action",
                            action: a,
                            n_actions: 4,
                        })?;
                        match glyphs {
                            Glyphs::Unicode => d.arrow(),
                            Glyphs::Ascii => d.ascii_arrow(),
                        }
                    }
                },
            };
            cells.push(text.to_string());
        }
    }
    Ok(layout(grid, &cells))
}
