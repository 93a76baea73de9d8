//! Built-in grid worlds: the textbook 4x3 world, the lecture's 3x4 world, and Gymnasium's
//! FrozenLake and CliffWalking with their transition tables reproduced exactly.

use super::GridWorld;
use crate::error::{MdpError, Result};

/// Russell & Norvig, AIMA (3rd ed.) Fig. 17.1. In the book's (x, y) coordinates (x the
/// column from 1 at the left, y the row from 1 at the bottom) the wall is at (2,2), +1 at
/// (4,3), −1 at (4,2) and the start at (1,1); here row 0 is the top (y = 3).
const RUSSELL_NORVIG_4X3: &str = "\
# Russell & Norvig, AIMA 3rd ed., Fig. 17.1: the 4x3 world.
# Book coordinates (x, y) = (col + 1, 3 - row): wall (2,2), +1 at (4,3), -1 at (4,2), start (1,1).
name = russell-norvig-4x3
gamma = 1
step_reward = -0.04
slip = perpendicular 0.8
actions = up right down left
terminal = +:+1 -:-1
---
. . . +
. # . -
S . . .
";

/// The lecture deck's 3x4 world (diamond D, fire F). The slides give no layout beyond "a 3x4
/// grid world" with a wall, start (1,1), diamond and fire, so this is R&N's standard layout
/// read as 3 rows x 4 columns. "80% intended, 20% random" is read as: with 20% a uniformly
/// random direction among all four (which may be the intended one). The slides' worked V
/// uses a 0.9 factor, hence γ = 0.9.
const LECTURE_3X4: &str = "\
# The lecture's 3x4 world: diamond D (+1), fire F (-1), -0.01 a move,
# 80% intended, 20% a uniformly random direction; gamma 0.9 as in the slides' worked V.
name = lecture-3x4
gamma = 0.9
step_reward = -0.01
slip = random 0.8
actions = up right down left
terminal = D:+1 F:-1
---
. . . D
. # . F
S . . .
";

/// Gymnasium `FrozenLake-v1` (`MAPS[\"4x4\"]`), deterministic (`is_slippery=False`).
const FROZENLAKE_4X4: &str = "\
# Gymnasium FrozenLake-v1, map 4x4, is_slippery=False. Reward 1 on reaching G, else 0;
# holes H and the goal G end the episode. Gymnasium has no discount; 0.99 is ours.
name = frozenlake-4x4
gamma = 0.99
step_reward = 0
slip = none
actions = left down right up
terminal = G:+1 H
free = F
---
SFFF
FHFH
FFFH
HFFG
";

/// Gymnasium `FrozenLake-v1` (`MAPS[\"4x4\"]`), slippery (Gymnasium's default).
const FROZENLAKE_4X4_SLIPPERY: &str = "\
# Gymnasium FrozenLake-v1, map 4x4, is_slippery=True (the default): the intended direction
# or either perpendicular one, 1/3 each. Gymnasium has no discount; 0.99 is ours.
name = frozenlake-4x4-slippery
gamma = 0.99
step_reward = 0
slip = perpendicular 1/3
actions = left down right up
terminal = G:+1 H
free = F
---
SFFF
FHFH
FFFH
HFFG
";

/// Gymnasium `FrozenLake-v1` (`MAPS[\"8x8\"]`), deterministic.
const FROZENLAKE_8X8: &str = "\
# Gymnasium FrozenLake-v1, map 8x8, is_slippery=False. Gymnasium has no discount; 0.99 is ours.
name = frozenlake-8x8
gamma = 0.99
step_reward = 0
slip = none
actions = left down right up
terminal = G:+1 H
free = F
---
SFFFFFFF
FFFFFFFF
FFFHFFFF
FFFFFHFF
FFFHFFFF
FHHFFFHF
FHFFHFHF
FFFHFFFG
";

/// Gymnasium `FrozenLake8x8-v1`: `MAPS[\"8x8\"]`, slippery.
const FROZENLAKE_8X8_SLIPPERY: &str = "\
# Gymnasium FrozenLake8x8-v1 (map 8x8, is_slippery=True). Gymnasium has no discount; 0.99 is ours.
name = frozenlake-8x8-slippery
gamma = 0.99
step_reward = 0
slip = perpendicular 1/3
actions = left down right up
terminal = G:+1 H
free = F
---
SFFFFFFF
FFFFFFFF
FFFHFFFF
FFFFFHFF
FFFHFFFF
FHHFFFHF
FHFFHFHF
FFFHFFFG
";

/// Gymnasium `CliffWalking-v1` (Sutton & Barto Example 6.6).
const CLIFFWALKING: &str = "\
# Gymnasium CliffWalking-v1 (Sutton & Barto, Example 6.6): -1 a step; stepping into the
# cliff C gives -100 and sends the agent back to S (not terminal); G ends the episode.
# The cliff cells are states, as in Gymnasium (s = row * 12 + col), though never occupied.
# Gymnasium has no discount; 0.99 is ours (the optimal path is the same as with gamma 1).
name = cliffwalking
gamma = 0.99
step_reward = -1
slip = none
actions = up right down left
terminal = G
reset = C:=-100
---
............
............
............
SCCCCCCCCCCG
";

/// Gymnasium `CliffWalking-v1` with `is_slippery=True`.
const CLIFFWALKING_SLIPPERY: &str = "\
# Gymnasium CliffWalking-v1 with is_slippery=True: the intended direction or either
# perpendicular one, 1/3 each. Gymnasium has no discount; 0.99 is ours.
name = cliffwalking-slippery
gamma = 0.99
step_reward = -1
slip = perpendicular 1/3
actions = up right down left
terminal = G
reset = C:=-100
---
............
............
............
SCCCCCCCCCCG
";

/// Canonical names and map sources, in the order [`presets`] lists them.
const PRESETS: [(&str, &str); 8] = [
    ("russell-norvig-4x3", RUSSELL_NORVIG_4X3),
    ("lecture-3x4", LECTURE_3X4),
    ("frozenlake-4x4", FROZENLAKE_4X4),
    ("frozenlake-4x4-slippery", FROZENLAKE_4X4_SLIPPERY),
    ("frozenlake-8x8", FROZENLAKE_8X8),
    ("frozenlake-8x8-slippery", FROZENLAKE_8X8_SLIPPERY),
    ("cliffwalking", CLIFFWALKING),
    ("cliffwalking-slippery", CLIFFWALKING_SLIPPERY),
];

const NAMES: [&str; 8] = [
    PRESETS[0].0,
    PRESETS[1].0,
    PRESETS[2].0,
    PRESETS[3].0,
    PRESETS[4].0,
    PRESETS[5].0,
    PRESETS[6].0,
    PRESETS[7].0,
];

/// Other accepted names (after lower-casing and `_` → `-`), with the preset they mean.
/// Gymnasium ids map to Gymnasium's defaults: `FrozenLake-v1` is the slippery 4x4 lake.
const ALIASES: [(&str, &str); 16] = [
    ("russell-norvig", "russell-norvig-4x3"),
    ("rn-4x3", "russell-norvig-4x3"),
    ("aima-4x3", "russell-norvig-4x3"),
    ("4x3", "russell-norvig-4x3"),
    ("lecture", "lecture-3x4"),
    ("lecture3x4", "lecture-3x4"),
    ("frozenlake", "frozenlake-4x4-slippery"),
    ("frozenlake-v1", "frozenlake-4x4-slippery"),
    ("frozenlake-4x4-deterministic", "frozenlake-4x4"),
    ("frozenlake8x8", "frozenlake-8x8-slippery"),
    ("frozenlake8x8-v1", "frozenlake-8x8-slippery"),
    ("frozenlake-8x8-deterministic", "frozenlake-8x8"),
    ("cliffwalking-v1", "cliffwalking"),
    ("cliffwalking-v0", "cliffwalking"),
    ("cliff", "cliffwalking"),
    ("cliffwalking-slippery-v1", "cliffwalking-slippery"),
];

/// The canonical preset names.
pub fn presets() -> &'static [&'static str] {
    &NAMES
}

/// The canonical name of a preset name or alias (case-insensitive, `_` same as `-`).
pub fn resolve_preset(name: &str) -> Option<&'static str> {
    let key = name.trim().to_ascii_lowercase().replace('_', "-");
    NAMES
        .iter()
        .copied()
        .find(|n| *n == key)
        .or_else(|| ALIASES.iter().find(|(a, _)| *a == key).map(|(_, n)| *n))
}

/// The map text of a preset, e.g. to print or save and edit.
pub fn preset_source(name: &str) -> Result<&'static str> {
    let canonical = resolve_preset(name).ok_or_else(|| unknown(name))?;
    PRESETS
        .iter()
        .find(|(n, _)| *n == canonical)
        .map(|(_, src)| *src)
        .ok_or_else(|| unknown(name))
}

/// A built-in grid world by name or alias; see [`presets`].
pub fn preset(name: &str) -> Result<GridWorld> {
    let canonical = resolve_preset(name).ok_or_else(|| unknown(name))?;
    GridWorld::parse_source(preset_source(canonical)?, &format!("<preset {canonical}>"))
}

fn unknown(name: &str) -> MdpError {
    let aliases: Vec<&str> = ALIASES.iter().map(|(a, _)| *a).collect();
    MdpError::BadParameter {
        name: "grid preset",
        value: format!("{name:?}"),
        expected: format!(
            "one of {} (aliases: {})",
            NAMES.join(", "),
            aliases.join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_and_builds() {
        for name in presets() {
            let g = preset(name).unwrap();
            assert_eq!(g.name(), *name);
            g.to_mdp().unwrap();
        }
    }

    #[test]
    fn aliases_resolve_to_presets() {
        for (alias, target) in ALIASES {
            assert_eq!(resolve_preset(alias), Some(target));
            assert!(NAMES.contains(&target));
        }
        assert_eq!(
            resolve_preset("FrozenLake_8x8_Slippery"),
            Some("frozenlake-8x8-slippery")
        );
        assert_eq!(resolve_preset("CliffWalking-v1"), Some("cliffwalking"));
        assert!(matches!(preset("nope"), Err(MdpError::BadParameter { .. })));
    }
}
