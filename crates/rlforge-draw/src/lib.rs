//! rlforge's one drawing module: the [`Canvas`] (a tiny-skia pixmap with the few shapes the
//! heatmaps, env frames and curve charts use), the built-in 5x7 bitmap [`font`], and
//! [PNG and GIF encoding](encode), to bytes or atomically to a file (`rlforge-core`'s
//! write, the only thing it uses of another rlforge crate). It knows nothing of grids, envs
//! or runs: `rlforge_mdp::plot`, `rlforge_envs::render` and `rlforge_run::plot` each keep
//! only what they draw.
//!
//! Everything is pure Rust (tiny-skia, png, gif): no font files, system libraries or
//! unsafe code.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod canvas;
pub mod encode;
mod error;
pub mod font;

pub use canvas::{Canvas, Pen, Point, Rgb};
pub use encode::{Channels, RgbImage, encode_gif, encode_png, write_atomic, write_gif, write_png};
pub use error::DrawError;
/// The rasteriser underneath, for callers that take or return its [`tiny_skia::Pixmap`].
pub use tiny_skia;

/// White, the background of every picture.
pub const WHITE: Rgb = [255, 255, 255];
/// Near-black text and axis ink of the heatmaps and charts.
pub const INK: Rgb = [25, 25, 25];
