//! The drawing errors.

use std::path::PathBuf;

/// A drawing or encoding failure.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    /// A canvas that cannot be made (a zero side, or too large).
    #[error("cannot create a {width}x{height} canvas: expected sides >= 1 that fit in memory")]
    Canvas {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// Image bytes whose count does not match the image's size.
    #[error("frame {index} has {found} bytes, expected {expected}")]
    FrameSize {
        /// Frame index (0 for a single image).
        index: usize,
        /// Expected byte count.
        expected: usize,
        /// Actual byte count.
        found: usize,
    },
    /// An animation without frames.
    #[error("cannot write an animation with no frames: expected at least one")]
    NoFrames,
    /// A frame rate that is not a positive number.
    #[error("invalid fps = {fps}: expected a finite number > 0")]
    InvalidFps {
        /// The value given.
        fps: f64,
    },
    /// The PNG or GIF encoder failed.
    #[error("{format} encoding failed: {message}")]
    Encode {
        /// `"PNG"` or `"GIF"`.
        format: &'static str,
        /// The encoder's message.
        message: String,
    },
    /// A file could not be written.
    #[error("cannot write `{}`: {source}", path.display())]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}
