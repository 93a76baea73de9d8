//! The `rlforge` command-line tool.
fn main() {}
