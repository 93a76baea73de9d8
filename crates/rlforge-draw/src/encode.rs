//! PNG and GIF encoding, to bytes or atomically to a file (a temporary file in the same
//! directory, fsync, rename, fsync of the directory), so a reader never sees half an image.
//!
//! # Encoder settings, measured
//! PNG: the `png` crate's `Compression::Balanced` (its default), set explicitly, so the bytes
//! are those the three former encoders (one each in rlforge-mdp, -envs and -agents) wrote.
//! `benches/encode.rs` encodes pictures shaped like the three rlforge writes (`cargo bench
//! -p rlforge-draw --bench encode`; a shared 2-core machine, so times are rough):
//!
//! | picture (pixels)         | `Fast`          | `Balanced`       | `High`           | drawing |
//! |--------------------------|-----------------|------------------|------------------|---------|
//! | curve chart 900x540 RGBA | 6.1 ms, 52.2 kB | 47.6 ms, 29.3 kB | 53.4 ms, 29.5 kB | 4.4 ms  |
//! | CartPole 600x400 RGB     | 1.7 ms, 6.2 kB  | 9.7 ms, 2.6 kB   | 14.0 ms, 2.6 kB  | 0.27 ms |
//! | heatmap 416x470 RGBA     | 2.0 ms, 13.7 kB | 11.3 ms, 6.3 kB  | 16.1 ms, 6.4 kB  | 2.5 ms  |
//!
//! `Fast` is 5-8 times quicker but writes files 1.8-2.4 times larger; `High` is slower and
//! no smaller. The encoder runs once per picture written: `curve.png` after each evaluation
//! (whose episodes take far longer than 50 ms), a heatmap per `rlforge solve --plot`, and
//! env frames only as GIFs (which do not use this). So the smaller files win and the bytes
//! stay unchanged.
//!
//! GIF: `gif` 0.14, exact colours for frames of at most 256 colours, NeuQuant at speed 10
//! otherwise (`Frame::from_rgb_speed`), as before.

use std::path::Path;

use crate::error::DrawError;

/// The PNG compression level (see the module docs for the measurements behind it).
pub const PNG_COMPRESSION: png::Compression = png::Compression::Balanced;

/// The channels of raw 8-bit pixel data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channels {
    /// 3 bytes per pixel.
    Rgb,
    /// 4 bytes per pixel, straight (not premultiplied) alpha.
    Rgba,
}

impl Channels {
    fn bytes(self) -> usize {
        match self {
            Channels::Rgb => 3,
            Channels::Rgba => 4,
        }
    }
}

/// Row-major RGB pixels, 3 bytes each, borrowed (one frame of a GIF).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RgbImage<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: &'a [u8],
}

/// `Ok` when `data` holds a non-empty `width` x `height` image of `bpp` bytes per pixel.
fn check_size(
    index: usize,
    width: u32,
    height: u32,
    bpp: usize,
    data: &[u8],
) -> Result<(), DrawError> {
    let expected = width as usize * height as usize * bpp;
    if data.len() != expected || width == 0 || height == 0 {
        return Err(DrawError::FrameSize {
            index,
            expected,
            found: data.len(),
        });
    }
    Ok(())
}

/// Encodes `data` (`width` x `height` pixels of `channels`) as an 8-bit PNG.
pub fn encode_png(
    width: u32,
    height: u32,
    channels: Channels,
    data: &[u8],
) -> Result<Vec<u8>, DrawError> {
    check_size(0, width, height, channels.bytes(), data)?;
    let err = |e: png::EncodingError| DrawError::Encode {
        format: "PNG",
        message: e.to_string(),
    };
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(match channels {
        Channels::Rgb => png::ColorType::Rgb,
        Channels::Rgba => png::ColorType::Rgba,
    });
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(PNG_COMPRESSION);
    let mut writer = enc.write_header().map_err(err)?;
    writer.write_image_data(data).map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(out)
}

/// Writes the PNG of [`encode_png`] to `path`, atomically.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    channels: Channels,
    data: &[u8],
) -> Result<(), DrawError> {
    write_atomic(path, &encode_png(width, height, channels, data)?)
}

/// Encodes `frames` as an endlessly looping animated GIF at `fps` frames per second.
///
/// Frames with at most 256 colours (most classic-control frames) keep their exact colours;
/// others are quantised by NeuQuant. Every frame must have the first frame's size, at most
/// 65535 pixels a side.
pub fn encode_gif(frames: &[RgbImage<'_>], fps: f64) -> Result<Vec<u8>, DrawError> {
    let first = frames.first().ok_or(DrawError::NoFrames)?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(DrawError::InvalidFps { fps });
    }
    let too_big = |d: u32| d == 0 || d > u16::MAX as u32;
    if too_big(first.width) || too_big(first.height) {
        return Err(DrawError::Canvas {
            width: first.width,
            height: first.height,
        });
    }
    let (w, h) = (first.width as u16, first.height as u16);
    // GIF delays are in centiseconds; keep at least 2 (browsers slow down 0 and 1).
    let delay = ((100.0 / fps).round() as u16).max(2);
    let err = |e: gif::EncodingError| DrawError::Encode {
        format: "GIF",
        message: e.to_string(),
    };
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, w, h, &[]).map_err(err)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(err)?;
        for (index, f) in frames.iter().enumerate() {
            check_size(index, f.width, f.height, 3, f.data)?;
            if f.width != first.width || f.height != first.height {
                return Err(DrawError::FrameSize {
                    index,
                    expected: first.data.len(),
                    found: f.data.len(),
                });
            }
            let mut frame = gif::Frame::from_rgb_speed(w, h, f.data, 10);
            frame.delay = delay;
            enc.write_frame(&frame).map_err(err)?;
        }
    }
    Ok(out)
}

/// Writes the animated GIF of [`encode_gif`] to `path`, atomically.
pub fn write_gif(path: &Path, frames: &[RgbImage<'_>], fps: f64) -> Result<(), DrawError> {
    write_atomic(path, &encode_gif(frames, fps)?)
}

/// Writes `bytes` to `path` atomically (`rlforge_core::fs::write_atomic`: a temporary file
/// in the same directory, `fsync`, rename over `path`, `fsync` of the directory), an I/O
/// error naming the path.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DrawError> {
    rlforge_core::fs::write_atomic(path, bytes).map_err(|source| DrawError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_and_gif_round_trip_and_write_atomically() {
        let rgb: Vec<u8> = (0..6 * 4 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let png = encode_png(6, 4, Channels::Rgb, &rgb).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(&png))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(
            (info.width, info.height, info.color_type),
            (6, 4, png::ColorType::Rgb)
        );
        assert_eq!(&buf[..info.buffer_size()], &rgb[..]);

        let frame = RgbImage {
            width: 6,
            height: 4,
            data: &rgb,
        };
        let gif = encode_gif(&[frame, frame], 25.0).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");

        let dir = std::env::temp_dir().join(format!("rlforge-draw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_png(&dir.join("a.png"), 6, 4, Channels::Rgb, &rgb).unwrap();
        write_gif(&dir.join("a.gif"), &[frame], 25.0).unwrap();
        assert_eq!(std::fs::read(dir.join("a.png")).unwrap(), png);
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            2,
            "no temporary files left"
        );
        assert!(matches!(
            write_png(&dir.join("missing/a.png"), 6, 4, Channels::Rgb, &rgb),
            Err(DrawError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_sizes_and_rates_are_errors() {
        let short = [0u8; 5];
        assert!(matches!(
            encode_png(2, 2, Channels::Rgba, &short),
            Err(DrawError::FrameSize {
                index: 0,
                expected: 16,
                found: 5
            })
        ));
        assert!(matches!(encode_gif(&[], 10.0), Err(DrawError::NoFrames)));
        let one = RgbImage {
            width: 1,
            height: 1,
            data: &[1, 2, 3],
        };
        assert!(matches!(
            encode_gif(&[one], 0.0),
            Err(DrawError::InvalidFps { .. })
        ));
        let two = RgbImage {
            width: 2,
            height: 1,
            data: &[0; 6],
        };
        assert!(matches!(
            encode_gif(&[one, two], 10.0),
            Err(DrawError::FrameSize { index: 1, .. })
        ));
    }
}
