//! The grid-world map format: round trips, every parse error with its position, wall and
//! border moves, each slip model's probabilities, rewards, state numbering and labels.

use proptest::prelude::*;
use rlforge_mdp::error::GridMapProblem;
use rlforge_mdp::grid::{self, CellKind, Direction, EntryReward, GridWorld, Slip};
use rlforge_mdp::{MdpError, Storage};

const TOL: f64 = 1e-15;

fn maps_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/maps")
}

/// The successors of (state at rc, action moving `dir`) as ((row, col), p, r), sorted.
fn outcomes(g: &GridWorld, rc: (usize, usize), dir: Direction) -> Vec<((usize, usize), f64, f64)> {
    let s = g.state_at(rc.0, rc.1).expect("a state");
    let mut out: Vec<_> = g
        .transitions(s, g.action_of(dir))
        .unwrap()
        .into_iter()
        .map(|(s2, p, r)| (g.coords(s2).unwrap(), p, r))
        .collect();
    out.sort_by_key(|a| a.0);
    out
}

fn assert_outcomes(got: &[((usize, usize), f64, f64)], want: &[((usize, usize), f64, f64)]) {
    assert_eq!(got.len(), want.len(), "got {got:?}, want {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.0, w.0, "got {got:?}, want {want:?}");
        assert!(
            (g.1 - w.1).abs() < TOL,
            "probability: got {got:?}, want {want:?}"
        );
        assert!(
            (g.2 - w.2).abs() < TOL,
            "reward: got {got:?}, want {want:?}"
        );
    }
}

/// A map using every feature of the format.
const FULL: &str = "\
# every feature
name = two rooms   # a comment after a value
gamma = 0.95
step_reward = -0.5
slip = other 0.7
actions = left down right up
terminal = G:+10 H:=-3 T
free = F X:+0.25
reset = C:=-20 R
---
S . # . G
. X # F H
. . . C T
R . . . S
";

#[test]
fn full_map_parses_with_every_field() {
    let g = GridWorld::parse(FULL).unwrap();
    assert_eq!(g.name(), "two rooms");
    assert_eq!((g.n_rows(), g.n_cols()), (4, 5));
    assert_eq!(g.gamma(), 0.95);
    assert_eq!(g.step_reward(), -0.5);
    assert_eq!(g.slip(), Slip::Other { intended: 0.7 });
    assert_eq!(
        g.actions(),
        [
            Direction::Left,
            Direction::Down,
            Direction::Right,
            Direction::Up
        ]
    );
    assert_eq!(g.action_labels(), vec!["left", "down", "right", "up"]);
    // 20 cells, 2 walls.
    assert_eq!(g.n_states(), 18);
    let ty = |r, c| *g.cell_type(r, c).unwrap();
    assert_eq!(ty(0, 4).kind, CellKind::Terminal);
    assert_eq!(ty(0, 4).reward, EntryReward::Add(10.0));
    assert_eq!(ty(1, 4).reward, EntryReward::Set(-3.0));
    assert_eq!(ty(2, 4).reward, EntryReward::Add(0.0));
    assert_eq!(ty(1, 1).kind, CellKind::Free);
    assert_eq!(ty(1, 1).reward, EntryReward::Add(0.25));
    assert_eq!(ty(2, 3).kind, CellKind::Reset);
    assert_eq!(ty(2, 3).reward, EntryReward::Set(-20.0));
    assert_eq!(ty(0, 2).kind, CellKind::Wall);
    assert!(ty(0, 0).start && ty(3, 4).start);
    assert_eq!(g.start_states(), &[0, 17]);
}

#[test]
fn presets_and_full_map_round_trip_through_text() {
    let mut worlds: Vec<GridWorld> = grid::presets()
        .iter()
        .map(|n| grid::preset(n).unwrap())
        .collect();
    worlds.push(GridWorld::parse(FULL).unwrap());
    for g in worlds {
        let text = g.to_text();
        let back = GridWorld::parse(&text).unwrap();
        assert_eq!(back, g, "{text}");
        assert_eq!(back.to_text(), text);
        assert_eq!(text.parse::<GridWorld>().unwrap(), g);
        assert_eq!(format!("{g}"), text);
    }
}

#[test]
fn compact_and_spaced_rows_are_the_same_map() {
    let spaced = "---\nS . #\n. . .\n";
    let compact = "---\nS.#\n...\n\n";
    assert_eq!(
        GridWorld::parse(spaced).unwrap(),
        GridWorld::parse(compact).unwrap()
    );
}

#[test]
fn defaults_without_header_keys() {
    let g = GridWorld::parse("---\nS.\n").unwrap();
    assert_eq!(g.name(), "");
    assert_eq!(g.gamma(), 1.0);
    assert_eq!(g.step_reward(), 0.0);
    assert_eq!(g.slip(), Slip::None);
    assert_eq!(g.actions(), Direction::CLOCKWISE);
}

#[test]
fn slippery_keyword_and_fraction_mean_gymnasium_one_third() {
    let a = GridWorld::parse("slip = slippery\n---\nS.\n").unwrap();
    let b = GridWorld::parse("slip = perpendicular 1/3\n---\nS.\n").unwrap();
    assert_eq!(
        a.slip(),
        Slip::Perpendicular {
            intended: 1.0 / 3.0
        }
    );
    assert_eq!(a, b);
}

/// Parses `text` and returns the error's line, column and problem.
fn parse_err(text: &str) -> (usize, usize, GridMapProblem) {
    match GridWorld::parse(text) {
        Err(MdpError::GridMap {
            path,
            line,
            column,
            problem,
        }) => {
            assert_eq!(path, "<input>");
            (line, column, problem)
        }
        other => panic!("expected a GridMap error for {text:?}, got {other:?}"),
    }
}

#[test]
fn each_parse_error_names_line_column_and_problem() {
    use GridMapProblem as P;
    let cases: Vec<(&str, usize, usize, P)> = vec![
        (
            "gamma = 1\nS.\n",
            2,
            1,
            P::ExpectedKeyValue { text: "S.".into() },
        ),
        ("name = x\n", 1, 1, P::MissingSeparator),
        (
            "gamma = 0.9\n  colour = red\n---\nS\n",
            2,
            3,
            P::UnknownKey {
                key: "colour".into(),
                expected: "name, gamma, step_reward, slip, actions, terminal, free, reset".into(),
            },
        ),
        (
            "gamma = 0.9\ngamma = 0.8\n---\nS\n",
            2,
            1,
            P::DuplicateKey {
                key: "gamma".into(),
                first_line: 1,
            },
        ),
        (
            "gamma =  0.9x\n---\nS\n",
            1,
            10,
            P::BadNumber {
                key: "gamma".into(),
                text: "0.9x".into(),
            },
        ),
        (
            "gamma = 1.5\n---\nS\n",
            1,
            9,
            P::OutOfRange {
                key: "gamma".into(),
                value: 1.5,
                expected: "0 <= gamma <= 1".into(),
            },
        ),
        (
            "step_reward = inf\n---\nS\n",
            1,
            15,
            P::BadNumber {
                key: "step_reward".into(),
                text: "inf".into(),
            },
        ),
        (
            "slip = random 1.2\n---\nS\n",
            1,
            15,
            P::BadProbability {
                key: "slip".into(),
                value: 1.2,
            },
        ),
        (
            "slip = perpendicular -0.1\n---\nS\n",
            1,
            22,
            P::BadProbability {
                key: "slip".into(),
                value: -0.1,
            },
        ),
        (
            "slip = sideways 0.8\n---\nS\n",
            1,
            8,
            P::UnknownSlip {
                text: "sideways 0.8".into(),
            },
        ),
        (
            "slip = random\n---\nS\n",
            1,
            8,
            P::UnknownSlip {
                text: "random".into(),
            },
        ),
        (
            "actions = up right down west\n---\nS\n",
            1,
            25,
            P::BadActions {
                text: "up right down west".into(),
                problem: "\"west\" is not a direction".into(),
            },
        ),
        (
            "actions = up right up left\n---\nS\n",
            1,
            20,
            P::BadActions {
                text: "up right up left".into(),
                problem: "up appears twice".into(),
            },
        ),
        (
            "actions = up right down\n---\nS\n",
            1,
            11,
            P::BadActions {
                text: "up right down".into(),
                problem: "found 3 directions".into(),
            },
        ),
        (
            "terminal = G+1\n---\nS\n",
            1,
            12,
            P::BadSymbolDecl {
                key: "terminal".into(),
                text: "G+1".into(),
            },
        ),
        (
            "terminal = G:one\n---\nS\n",
            1,
            14,
            P::BadNumber {
                key: "terminal G".into(),
                text: "one".into(),
            },
        ),
        (
            "reset = C:=x\n---\nS\n",
            1,
            12,
            P::BadNumber {
                key: "reset C".into(),
                text: "x".into(),
            },
        ),
        (
            "free = S\n---\nS\n",
            1,
            8,
            P::ReservedSymbol {
                symbol: 'S',
                meaning: "start cell",
            },
        ),
        (
            "free = .:+1\n---\nS\n",
            1,
            8,
            P::ReservedSymbol {
                symbol: '.',
                meaning: "free cell",
            },
        ),
        (
            "terminal = G\nfree = X G\n---\nS\n",
            2,
            10,
            P::DuplicateSymbol {
                symbol: 'G',
                first_line: 1,
            },
        ),
        (
            "---\nS . .\n. Q .\n",
            3,
            3,
            P::UnknownSymbol { symbol: 'Q' },
        ),
        (
            "---\nS . .\n. . . .\n",
            3,
            7,
            P::RaggedRow {
                row: 2,
                expected: 3,
                found: 4,
            },
        ),
        (
            "---\nS . .\n. .\n",
            3,
            4,
            P::RaggedRow {
                row: 2,
                expected: 3,
                found: 2,
            },
        ),
        ("gamma = 1\n---\n\n   \n", 2, 1, P::EmptyGrid),
        ("---\n\n. . .\n. # .\n", 3, 1, P::NoStart),
    ];
    for (text, line, column, problem) in cases {
        let got = parse_err(text);
        assert_eq!(got, (line, column, problem), "for {text:?}");
    }
}

#[test]
fn error_messages_name_the_file_and_position() {
    let e = GridWorld::parse_source("---\nS Z\n", "maps/x.txt").unwrap_err();
    assert_eq!(
        e.to_string(),
        "maps/x.txt:2:3: unknown cell symbol 'Z' (expected `.`, `#`, `S` or a symbol declared \
         in `terminal`, `free` or `reset`)"
    );
}

#[test]
fn columns_count_characters_not_bytes() {
    // 'é' is two bytes in UTF-8; the unknown 'Q' after it is still column 2.
    let (line, column, problem) = parse_err("free = é\n---\nSé\néQ\n");
    assert_eq!(
        (line, column, problem),
        (4, 2, GridMapProblem::UnknownSymbol { symbol: 'Q' })
    );
    let g = GridWorld::parse("free = é\n---\nSé\n").unwrap();
    assert_eq!(g.symbol(0, 1), Some('é'));
}

#[test]
fn states_are_row_major_over_non_wall_cells_with_labels() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    assert_eq!(g.n_states(), 11);
    let expect = [
        (0, 0),
        (0, 1),
        (0, 2),
        (0, 3),
        (1, 0),
        /* wall (1,1) */ (1, 2),
        (1, 3),
        (2, 0),
        (2, 1),
        (2, 2),
        (2, 3),
    ];
    for (s, &(r, c)) in expect.iter().enumerate() {
        assert_eq!(g.coords(s), Some((r, c)));
        assert_eq!(g.state_at(r, c), Some(s));
    }
    assert_eq!(g.state_at(1, 1), None);
    assert_eq!(g.state_at(3, 0), None);
    assert_eq!(g.coords(11), None);
    let mdp = g.to_mdp().unwrap();
    let labels = mdp.state_labels().unwrap();
    assert_eq!(labels[0], "(0,0)");
    assert_eq!(labels[5], "(1,2)");
    assert_eq!(labels[10], "(2,3)");
    assert_eq!(mdp.action_labels(), ["up", "right", "down", "left"]);
    // Start (1,1) in the book's coordinates is the bottom-left cell.
    assert_eq!(mdp.start()[7], 1.0);
    assert_eq!(mdp.start().iter().sum::<f64>(), 1.0);
    // Terminal states: +1 at (0,3), -1 at (1,3); they have no rows.
    for s in 0..11 {
        assert_eq!(mdp.is_terminal(s), s == 3 || s == 6, "state {s}");
        assert_eq!(mdp.rows(s).len(), if mdp.is_terminal(s) { 0 } else { 4 });
    }
}

#[test]
fn gymnasium_grids_number_states_as_row_times_ncol_plus_col() {
    for name in ["frozenlake-8x8", "cliffwalking"] {
        let g = grid::preset(name).unwrap();
        assert_eq!(g.n_states(), g.n_rows() * g.n_cols());
        for s in 0..g.n_states() {
            let (r, c) = g.coords(s).unwrap();
            assert_eq!(s, r * g.n_cols() + c);
        }
    }
    let fl = grid::preset("frozenlake-4x4").unwrap();
    assert_eq!(fl.action_labels(), vec!["left", "down", "right", "up"]);
}

#[test]
fn walls_and_the_border_leave_the_agent_in_place() {
    let g = grid::preset("russell-norvig-4x3")
        .unwrap()
        .with_slip(Slip::None)
        .unwrap();
    let step = -0.04;
    // From the start (2,0): left and down hit the border.
    assert_outcomes(
        &outcomes(&g, (2, 0), Direction::Left),
        &[((2, 0), 1.0, step)],
    );
    assert_outcomes(
        &outcomes(&g, (2, 0), Direction::Down),
        &[((2, 0), 1.0, step)],
    );
    assert_outcomes(&outcomes(&g, (2, 0), Direction::Up), &[((1, 0), 1.0, step)]);
    // Into the wall at (1,1) from every side.
    assert_outcomes(
        &outcomes(&g, (0, 1), Direction::Down),
        &[((0, 1), 1.0, step)],
    );
    assert_outcomes(&outcomes(&g, (2, 1), Direction::Up), &[((2, 1), 1.0, step)]);
    assert_outcomes(
        &outcomes(&g, (1, 0), Direction::Right),
        &[((1, 0), 1.0, step)],
    );
    assert_outcomes(
        &outcomes(&g, (1, 2), Direction::Left),
        &[((1, 2), 1.0, step)],
    );
    // Top border.
    assert_outcomes(&outcomes(&g, (0, 0), Direction::Up), &[((0, 0), 1.0, step)]);
    // Entering a terminal: step reward plus the terminal's reward.
    assert_outcomes(
        &outcomes(&g, (0, 2), Direction::Right),
        &[((0, 3), 1.0, step + 1.0)],
    );
    assert_outcomes(
        &outcomes(&g, (1, 2), Direction::Right),
        &[((1, 3), 1.0, step - 1.0)],
    );
}

#[test]
fn perpendicular_slip_is_point_eight_and_point_one_each_side() {
    // R&N: from (1,0) (book (1,2)) moving up: 0.8 up, 0.1 left (border: stay), 0.1 right
    // (wall: stay), so 0.2 of staying.
    let g = grid::preset("russell-norvig-4x3").unwrap();
    let s = -0.04;
    assert_outcomes(
        &outcomes(&g, (1, 0), Direction::Up),
        &[((0, 0), 0.8, s), ((1, 0), 0.2, s)],
    );
    // From the start moving right: 0.8 right, 0.1 up, 0.1 down (border).
    assert_outcomes(
        &outcomes(&g, (2, 0), Direction::Right),
        &[((1, 0), 0.1, s), ((2, 0), 0.1, s), ((2, 1), 0.8, s)],
    );
    // Next to both terminals: (1,2) up -> 0.8 (0,2), 0.1 left (wall: stay), 0.1 right -> -1.
    assert_outcomes(
        &outcomes(&g, (1, 2), Direction::Up),
        &[((0, 2), 0.8, s), ((1, 2), 0.1, s), ((1, 3), 0.1, s - 1.0)],
    );
}

#[test]
fn random_slip_gives_intended_p_plus_a_quarter_of_the_rest() {
    // The lecture's reading: 0.8 intended + 0.2 uniformly over all four directions.
    let g = grid::preset("lecture-3x4").unwrap();
    assert_eq!(g.slip(), Slip::Random { intended: 0.8 });
    let p = g.slip().probabilities(Direction::Up);
    assert!((p[Direction::Up.index()] - 0.85).abs() < TOL);
    for d in [Direction::Right, Direction::Down, Direction::Left] {
        assert!((p[d.index()] - 0.05).abs() < TOL);
    }
    let s = -0.01;
    // From the start (2,0) moving up: up 0.85, right 0.05, down and left bump (0.1 stay).
    assert_outcomes(
        &outcomes(&g, (2, 0), Direction::Up),
        &[((1, 0), 0.85, s), ((2, 0), 0.1, s), ((2, 1), 0.05, s)],
    );
    // From (0,2) moving right into the diamond: 0.85 diamond, 0.05 up (border), 0.05 down
    // (1,2), 0.05 left (0,1).
    assert_outcomes(
        &outcomes(&g, (0, 2), Direction::Right),
        &[
            ((0, 1), 0.05, s),
            ((0, 2), 0.05, s),
            ((0, 3), 0.85, s + 1.0),
            ((1, 2), 0.05, s),
        ],
    );
}

#[test]
fn other_slip_and_no_slip() {
    let open = "slip = other 0.7\n---\n. . .\n. S .\n. . .\n";
    let g = GridWorld::parse(open).unwrap();
    let o = outcomes(&g, (1, 1), Direction::Left);
    let third = (1.0 - 0.7) / 3.0;
    assert_outcomes(
        &o,
        &[
            ((0, 1), third, 0.0),
            ((1, 0), 0.7, 0.0),
            ((1, 2), third, 0.0),
            ((2, 1), third, 0.0),
        ],
    );
    let g = g.with_slip(Slip::None).unwrap();
    assert_outcomes(
        &outcomes(&g, (1, 1), Direction::Left),
        &[((1, 0), 1.0, 0.0)],
    );
    let g = g.with_slip(Slip::Perpendicular { intended: 1.0 }).unwrap();
    // Zero-probability outcomes are left out.
    assert_outcomes(
        &outcomes(&g, (1, 1), Direction::Down),
        &[((2, 1), 1.0, 0.0)],
    );
}

#[test]
fn frozenlake_slippery_is_one_third_each_way() {
    let g = grid::preset("frozenlake-4x4-slippery").unwrap();
    // From (1,2) moving down: down (2,2), left (1,1) a hole, right (1,3) a hole.
    let o = outcomes(&g, (1, 2), Direction::Down);
    let side = (1.0 - 1.0 / 3.0) / 2.0;
    assert_outcomes(
        &o,
        &[
            ((1, 1), side, 0.0),
            ((1, 3), side, 0.0),
            ((2, 2), 1.0 / 3.0, 0.0),
        ],
    );
    // Into the goal.
    let o = outcomes(&g, (3, 2), Direction::Right);
    assert_outcomes(
        &o,
        &[
            ((2, 2), side, 0.0),
            ((3, 2), side, 0.0),
            ((3, 3), 1.0 / 3.0, 1.0),
        ],
    );
}

#[test]
fn reset_cells_return_to_the_start_with_their_reward() {
    let g = grid::preset("cliffwalking").unwrap();
    // From the start (3,0) moving right: into the cliff, -100 and back to the start.
    assert_outcomes(
        &outcomes(&g, (3, 0), Direction::Right),
        &[((3, 0), 1.0, -100.0)],
    );
    // Along the cliff edge moving down.
    assert_outcomes(
        &outcomes(&g, (2, 5), Direction::Down),
        &[((3, 0), 1.0, -100.0)],
    );
    assert_outcomes(&outcomes(&g, (2, 5), Direction::Up), &[((1, 5), 1.0, -1.0)]);
    // Into the goal: the step's -1, terminal.
    assert_outcomes(
        &outcomes(&g, (2, 11), Direction::Down),
        &[((3, 11), 1.0, -1.0)],
    );
    let mdp = g.to_mdp().unwrap();
    assert!(mdp.is_terminal(g.state_at(3, 11).unwrap()));
    assert!(!mdp.is_terminal(g.state_at(3, 5).unwrap()));
    // With two start cells a reset splits evenly between them.
    let two = "reset = C:=-5\n---\nS C S\n";
    let g = GridWorld::parse(two).unwrap();
    assert_outcomes(
        &outcomes(&g, (0, 0), Direction::Right),
        &[((0, 0), 0.5, -5.0), ((0, 2), 0.5, -5.0)],
    );
    let mdp = g.to_mdp().unwrap();
    assert_eq!(mdp.start(), &[0.5, 0.0, 0.5]);
}

#[test]
fn entry_rewards_add_to_or_replace_the_step_reward() {
    let g = GridWorld::parse(FULL).unwrap();
    // step -0.5. X:+0.25 is free: -0.25 on entering and the agent stays on X.
    assert_outcomes(
        &outcomes(
            &g.clone().with_slip(Slip::None).unwrap(),
            (0, 1),
            Direction::Down,
        ),
        &[((1, 1), 1.0, -0.25)],
    );
    let g = g.with_slip(Slip::None).unwrap();
    // H:=-3 replaces the step reward; G:+10 adds to it.
    assert_outcomes(
        &outcomes(&g, (1, 3), Direction::Right),
        &[((1, 4), 1.0, -3.0)],
    );
    assert_outcomes(&outcomes(&g, (1, 3), Direction::Up), &[((0, 3), 1.0, -0.5)]);
    let g2 = GridWorld::parse("step_reward = -0.5\nterminal = G:+10\n---\nS G\n").unwrap();
    assert_outcomes(
        &outcomes(&g2, (0, 0), Direction::Right),
        &[((0, 1), 1.0, 9.5)],
    );
}

#[test]
fn dense_and_sparse_models_agree_and_rows_sum_to_one() {
    for name in grid::presets() {
        let g = grid::preset(name).unwrap();
        let d = g.to_mdp_with(Storage::Dense).unwrap();
        let s = g.to_mdp_with(Storage::Sparse).unwrap();
        assert!(d.is_dense() && !s.is_dense());
        assert_eq!(d.n_rows(), s.n_rows());
        for row in 0..d.n_rows() {
            // Dense storage holds one entry per s' (CliffWalking's "stay at the start, -1" and
            // "cliff, back to the start, -100" merge into a probability-weighted reward), so
            // compare P(s') and E[r; s'] per successor.
            let per_next = |succ: &[(usize, f64, f64)]| {
                let mut m = std::collections::BTreeMap::<usize, (f64, f64)>::new();
                for &(s2, p, r) in succ {
                    let e = m.entry(s2).or_default();
                    e.0 += p;
                    e.1 += p * r;
                }
                m
            };
            let ss = s.successors(row);
            let (dm, sm) = (per_next(&d.successors(row)), per_next(&ss));
            assert_eq!(dm.len(), sm.len(), "{name} row {row}");
            for ((k1, a), (k2, b)) in dm.iter().zip(&sm) {
                assert_eq!(k1, k2, "{name} row {row}");
                assert!(
                    (a.0 - b.0).abs() < 1e-15 && (a.1 - b.1).abs() < 1e-12,
                    "{name} row {row}"
                );
            }
            let sum: f64 = ss.iter().map(|t| t.1).sum();
            assert!((sum - 1.0).abs() < 1e-12);
            assert!((d.expected_reward(row) - s.expected_reward(row)).abs() < 1e-12);
        }
        assert_eq!(d.gamma(), g.gamma());
    }
}

#[test]
fn modifiers_validate_their_values() {
    let g = grid::preset("lecture-3x4").unwrap();
    assert_eq!(g.clone().with_gamma(0.5).unwrap().gamma(), 0.5);
    assert!(matches!(
        g.clone().with_gamma(1.5),
        Err(MdpError::Gamma { .. })
    ));
    assert!(matches!(
        g.clone().with_step_reward(f64::NAN),
        Err(MdpError::NonFinite { .. })
    ));
    assert!(matches!(
        g.clone().with_slip(Slip::Random { intended: -0.1 }),
        Err(MdpError::BadParameter { .. })
    ));
    assert!(matches!(
        g.clone().with_name("a # b"),
        Err(MdpError::BadParameter { .. })
    ));
    assert_eq!(g.clone().with_name("  mine ").unwrap().name(), "mine");
    assert!(matches!(
        g.transitions(99, 0),
        Err(MdpError::StateOutOfRange { .. })
    ));
    assert!(matches!(
        g.transitions(0, 4),
        Err(MdpError::ActionOutOfRange { .. })
    ));
}

#[test]
fn example_map_files_match_the_presets() {
    for name in [
        "russell-norvig-4x3",
        "lecture-3x4",
        "cliffwalking",
        "frozenlake-8x8-slippery",
    ] {
        let path = maps_dir().join(format!("{name}.txt"));
        let g = GridWorld::from_file(&path).unwrap();
        assert_eq!(g, grid::preset(name).unwrap(), "{}", path.display());
    }
    let g = GridWorld::from_file(maps_dir().join("two-rooms.txt")).unwrap();
    assert_eq!(g.name(), "two-rooms");
    g.to_mdp().unwrap();
}

#[test]
fn file_errors_name_the_file() {
    let missing = maps_dir().join("no-such-map.txt");
    match GridWorld::from_file(&missing) {
        Err(MdpError::Io { path, .. }) => assert!(path.ends_with("no-such-map.txt")),
        other => panic!("expected Io, got {other:?}"),
    }
    let dir = std::env::temp_dir().join(format!("rlforge-grid-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "gamma = 0.9\n---\nS . x\n").unwrap();
    match GridWorld::from_file(&bad) {
        Err(MdpError::GridMap {
            path, line, column, ..
        }) => {
            assert!(path.ends_with("bad.txt"));
            assert_eq!((line, column), (3, 5));
        }
        other => panic!("expected GridMap, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn text_rendering_of_values_and_policy() {
    let g = grid::preset("russell-norvig-4x3").unwrap();
    // R&N Fig. 17.3's utilities, state by state (row-major, wall skipped; terminals 0).
    let v = [
        0.812, 0.868, 0.918, 0.0, 0.762, 0.660, 0.0, 0.705, 0.655, 0.611, 0.388,
    ];
    let text = grid::render_values(&g, &v, 3).unwrap();
    assert_eq!(
        text,
        "0.812  0.868  0.918   [+1]\n\
         0.762  #####  0.660   [-1]\n\
         0.705  0.655  0.611  0.388\n"
    );
    let (u, r, l) = (Some(0), Some(1), Some(3));
    let pi = [r, r, r, None, u, u, None, u, l, l, l];
    assert_eq!(
        grid::render_policy(&g, &pi).unwrap(),
        "→  →  →  +\n↑  #  ↑  -\n↑  ←  ←  ←\n"
    );
    assert_eq!(
        grid::render_policy_with(&g, &pi, grid::Glyphs::Ascii).unwrap(),
        ">  >  >  +\n^  #  ^  -\n^  <  <  <\n"
    );
    // A state without an action, and negative zero.
    let mut pi2 = pi;
    pi2[0] = None;
    assert!(grid::render_policy(&g, &pi2).unwrap().starts_with("·  →"));
    let mut v2 = v;
    v2[0] = -0.0001;
    assert!(
        grid::render_values(&g, &v2, 2)
            .unwrap()
            .starts_with("0.00  0.87")
    );
}

#[test]
fn rendering_rejects_bad_lengths_and_actions() {
    let g = grid::preset("lecture-3x4").unwrap();
    assert!(matches!(
        grid::render_values(&g, &[0.0; 3], 2),
        Err(MdpError::ShapeMismatch { .. })
    ));
    assert!(matches!(
        grid::render_policy(&g, &[None; 12]),
        Err(MdpError::ShapeMismatch { .. })
    ));
    let mut pi = vec![Some(0); g.n_states()];
    pi[0] = Some(7);
    assert!(matches!(
        grid::render_policy(&g, &pi),
        Err(MdpError::ActionOutOfRange { action: 7, .. })
    ));
}

#[test]
fn preset_sources_are_the_preset_maps() {
    for name in grid::presets() {
        let src = grid::preset_source(name).unwrap();
        let g = GridWorld::parse(src).unwrap();
        assert_eq!(g, grid::preset(name).unwrap());
    }
    assert_eq!(
        grid::preset("FrozenLake-v1").unwrap().name(),
        "frozenlake-4x4-slippery"
    );
    assert!(grid::preset_source("nope").is_err());
}

/// A random map: cells from a small alphabet, at least one start.
fn arb_map() -> impl Strategy<Value = String> {
    (
        1usize..6,
        1usize..6,
        prop::collection::vec(0usize..6, 36),
        0usize..36,
        0.0f64..=1.0,
    )
        .prop_flat_map(|(rows, cols, cells, start, gamma)| {
            let syms = ['.', '#', 'S', 'G', 'F', 'C'];
            let mut grid: Vec<char> = cells[..rows * cols].iter().map(|&i| syms[i]).collect();
            grid[start % (rows * cols)] = 'S';
            let slip = prop_oneof![
                Just("none".to_string()),
                (0.0f64..=1.0).prop_map(|p| format!("perpendicular {p}")),
                (0.0f64..=1.0).prop_map(|p| format!("random {p}")),
                (0.0f64..=1.0).prop_map(|p| format!("other {p}")),
            ];
            (
                Just((rows, cols, grid, gamma)),
                slip,
                -10.0f64..10.0,
                -10.0f64..10.0,
            )
        })
        .prop_map(|((rows, cols, grid, gamma), slip, step, reward)| {
            let mut s = format!(
                "gamma = {gamma}\nstep_reward = {step}\nslip = {slip}\nterminal = G:{reward}\n\
                 free = F\nreset = C:={reward}\n---\n"
            );
            for r in 0..rows {
                s.extend(&grid[r * cols..(r + 1) * cols]);
                s.push('\n');
            }
            s
        })
}

proptest! {
    #[test]
    fn random_maps_round_trip_and_build(text in arb_map()) {
        let g = GridWorld::parse(&text).unwrap();
        let back = GridWorld::parse(&g.to_text()).unwrap();
        prop_assert_eq!(&back, &g);
        let mdp = g.to_mdp().unwrap();
        prop_assert_eq!(mdp.n_states(), g.n_states());
        for s in 0..g.n_states() {
            prop_assert_eq!(mdp.is_terminal(s), g.is_terminal(s));
        }
    }
}
