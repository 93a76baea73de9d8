//! `rgb_array` frames for the classic-control envs, drawn with tiny-skia to look like
//! Gymnasium's pygame pictures (same screen sizes, colours and geometry), for the toy-text
//! envs and grid worlds (simple shapes in Gymnasium's layouts: [`render_grid`],
//! [`render_taxi_frame`]), and writing frames as PNG or episodes as animated GIF
//! (atomically).
//!
//! The canvas, PNG and GIF encoders are `rlforge-draw`'s; this module keeps the pictures.
//! Gymnasium draws in a y-up "pygame" frame and flips the surface vertically at the end;
//! the private `Pygame` canvas takes the same y-up coordinates, so the geometry below reads
//! like the Python.
//! A pygame pixel `(x, y)` has its centre at `(x + 0.5, height - y - 0.5)` in the final image.

use std::f64::consts::PI;
use std::path::Path;

use rlforge_core::Render;
use rlforge_draw::{Canvas, Channels, DrawError, Pen, Rgb, RgbImage, WHITE};

use crate::acrobot::AcrobotParams;
use crate::cartpole::CartPoleParams;
use crate::error::EnvsError;
use crate::mountain_car::track_height;
use rlforge_mdp::grid::{CellKind, GridWorld};

/// An RGB frame: `data` is row-major, 3 bytes per pixel (Gymnasium's `rgb_array`, HxWx3).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

impl RgbFrame {
    /// The `(r, g, b)` pixel at column `x`, row `y` (row 0 at the top).
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = ((y * self.width + x) * 3) as usize;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
}

impl From<RgbFrame> for Render {
    fn from(f: RgbFrame) -> Self {
        Render::RgbArray {
            width: f.width,
            height: f.height,
            data: f.data,
        }
    }
}

impl TryFrom<Render> for RgbFrame {
    type Error = EnvsError;

    fn try_from(r: Render) -> Result<Self, EnvsError> {
        match r {
            Render::RgbArray {
                width,
                height,
                data,
            } => {
                let expected = width as usize * height as usize * 3;
                if data.len() != expected {
                    return Err(EnvsError::FrameSize {
                        index: 0,
                        expected,
                        found: data.len(),
                    });
                }
                Ok(RgbFrame {
                    width,
                    height,
                    data,
                })
            }
            Render::Ansi(_) => Err(EnvsError::NotAnImage { mode: "ansi" }),
        }
    }
}

/// The errors of `rlforge-draw` as the ones this module has always returned.
fn from_draw(e: DrawError) -> EnvsError {
    match e {
        DrawError::Canvas { width, height } => EnvsError::Canvas { width, height },
        DrawError::FrameSize {
            index,
            expected,
            found,
        } => EnvsError::FrameSize {
            index,
            expected,
            found,
        },
        DrawError::NoFrames => EnvsError::NoFrames,
        DrawError::InvalidFps { fps } => EnvsError::InvalidFps { fps },
        DrawError::Encode { format, message } => EnvsError::Encode { format, message },
        DrawError::Io { path, source } => EnvsError::Io { path, source },
    }
}

/// A canvas addressed in Gymnasium's y-up pygame coordinates.
struct Pygame {
    cv: Canvas,
    height: f32,
}

impl Pygame {
    fn new(width: u32, height: u32) -> Result<Self, EnvsError> {
        Ok(Self {
            cv: Canvas::new(width, height, WHITE).map_err(from_draw)?,
            height: height as f32,
        })
    }

    /// Pygame point to image point (pixel centres, y flipped).
    fn map(&self, x: f64, y: f64) -> (f32, f32) {
        (x as f32 + 0.5, self.height - y as f32 - 0.5)
    }

    fn map_all(&self, pts: &[(f64, f64)]) -> Vec<(f32, f32)> {
        pts.iter().map(|&(x, y)| self.map(x, y)).collect()
    }

    /// `gfxdraw.aapolygon` + `gfxdraw.filled_polygon`: an anti-aliased filled polygon.
    fn polygon(&mut self, pts: &[(f64, f64)], c: Rgb) {
        let pts = self.map_all(pts);
        self.cv.fill_polygon(&pts, c);
    }

    /// `gfxdraw.aacircle` + `gfxdraw.filled_circle` at integer centre and radius.
    fn circle(&mut self, x: i64, y: i64, r: i64, c: Rgb) {
        let (px, py) = self.map(x as f64, y as f64);
        // filled_circle covers the pixels within r of the centre pixel: r + 0.5 outer edge.
        self.cv.fill_circle(px, py, r as f32 + 0.5, c);
    }

    /// A 1-pixel axis-aligned run of pixels from `(x1, y1)` to `(x2, y2)` inclusive
    /// (`gfxdraw.hline`/`vline`, and pygame's 1-pixel `draw.line` when axis-aligned).
    fn pixel_run(&mut self, x1: i64, y1: i64, x2: i64, y2: i64, c: Rgb) {
        let (lo_x, hi_x) = (x1.min(x2), x1.max(x2));
        let (lo_y, hi_y) = (y1.min(y2), y1.max(y2));
        let top = self.height - (hi_y as f32 + 1.0);
        let (w, h) = ((hi_x - lo_x + 1) as f32, (hi_y - lo_y + 1) as f32);
        self.cv.fill_rect(lo_x as f32, top, w, h, c);
    }

    /// `pygame.draw.aalines`: an anti-aliased 1-pixel polyline.
    fn aalines(&mut self, pts: &[(f64, f64)], c: Rgb) {
        let pts = self.map_all(pts);
        self.cv.polyline(&pts, Pen::new(c, 1.0));
    }

    fn into_frame(self) -> RgbFrame {
        canvas_frame(self.cv)
    }
}

/// The frame of an opaque canvas.
fn canvas_frame(cv: Canvas) -> RgbFrame {
    let (width, height) = (cv.width(), cv.height());
    RgbFrame {
        width,
        height,
        data: cv.into_rgb(),
    }
}

/// `pygame.math.Vector2(c).rotate_rad(a)`.
fn rotate((x, y): (f64, f64), a: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (x * c - y * s, x * s + y * c)
}

/// CartPole's picture: 600x400, black cart, brown pole, blue axle, track line.
pub fn render_cartpole(state: &[f64; 4], params: &CartPoleParams) -> Result<RgbFrame, EnvsError> {
    let (screen_width, screen_height) = (600u32, 400u32);
    let mut cv = Pygame::new(screen_width, screen_height)?;
    let world_width = params.x_threshold * 2.0;
    let scale = screen_width as f64 / world_width;
    let polewidth = 10.0;
    let polelen = scale * (2.0 * params.length);
    let (cartwidth, cartheight) = (50.0, 30.0);

    let (l, r, t, b) = (
        -cartwidth / 2.0,
        cartwidth / 2.0,
        cartheight / 2.0,
        -cartheight / 2.0,
    );
    let axleoffset = cartheight / 4.0;
    let cartx = state[0] * scale + screen_width as f64 / 2.0;
    let carty = 100.0;
    let cart: Vec<_> = [(l, b), (l, t), (r, t), (r, b)]
        .iter()
        .map(|&(x, y)| (x + cartx, y + carty))
        .collect();
    cv.polygon(&cart, [0, 0, 0]);

    let (l, r, t, b) = (
        -polewidth / 2.0,
        polewidth / 2.0,
        polelen - polewidth / 2.0,
        -polewidth / 2.0,
    );
    let pole: Vec<_> = [(l, b), (l, t), (r, t), (r, b)]
        .iter()
        .map(|&c| {
            let (x, y) = rotate(c, -state[2]);
            (x + cartx, y + carty + axleoffset)
        })
        .collect();
    cv.polygon(&pole, [202, 152, 101]);
    cv.circle(
        cartx as i64,
        (carty + axleoffset) as i64,
        (polewidth / 2.0) as i64,
        [129, 132, 203],
    );
    cv.pixel_run(
        0,
        carty as i64,
        screen_width as i64,
        carty as i64,
        [0, 0, 0],
    );
    Ok(cv.into_frame())
}

/// MountainCar's (and MountainCarContinuous's) picture: 600x400, track, car, flag.
pub fn render_mountain_car(
    position: f64,
    min_position: f64,
    max_position: f64,
    goal_position: f64,
) -> Result<RgbFrame, EnvsError> {
    let (screen_width, screen_height) = (600u32, 400u32);
    let mut cv = Pygame::new(screen_width, screen_height)?;
    let world_width = max_position - min_position;
    let scale = screen_width as f64 / world_width;
    let (carwidth, carheight) = (40.0, 20.0);

    // xs = np.linspace(min_position, max_position, 100)
    let track: Vec<_> = (0..100)
        .map(|i| {
            let x = min_position + (max_position - min_position) * i as f64 / 99.0;
            ((x - min_position) * scale, track_height(x) * scale)
        })
        .collect();
    cv.aalines(&track, [0, 0, 0]);

    let clearance = 10.0;
    let (l, r, t, b) = (-carwidth / 2.0, carwidth / 2.0, carheight, 0.0);
    let angle = (3.0 * position).cos();
    let base_x = (position - min_position) * scale;
    let base_y = clearance + track_height(position) * scale;
    let car: Vec<_> = [(l, b), (l, t), (r, t), (r, b)]
        .iter()
        .map(|&c| {
            let (x, y) = rotate(c, angle);
            (x + base_x, y + base_y)
        })
        .collect();
    cv.polygon(&car, [0, 0, 0]);
    for c in [(carwidth / 4.0, 0.0), (-carwidth / 4.0, 0.0)] {
        let (x, y) = rotate(c, angle);
        cv.circle(
            (x + base_x) as i64,
            (y + base_y) as i64,
            (carheight / 2.5) as i64,
            [128, 128, 128],
        );
    }

    let flagx = ((goal_position - min_position) * scale) as i64;
    let flagy1 = (track_height(goal_position) * scale) as i64;
    let flagy2 = flagy1 + 50;
    cv.pixel_run(flagx, flagy1, flagx, flagy2, [0, 0, 0]);
    let flag = [
        (flagx as f64, flagy2 as f64),
        (flagx as f64, (flagy2 - 10) as f64),
        ((flagx + 25) as f64, (flagy2 - 5) as f64),
    ];
    cv.polygon(&flag, [204, 204, 0]);
    Ok(cv.into_frame())
}

/// Acrobot's picture: 500x500, two cyan links, yellow joints, black target line.
pub fn render_acrobot(state: &[f64; 4], params: &AcrobotParams) -> Result<RgbFrame, EnvsError> {
    let dim = 500u32;
    let mut cv = Pygame::new(dim, dim)?;
    let bound = params.link_length_1 + params.link_length_2 + 0.2;
    let scale = dim as f64 / (bound * 2.0);
    let offset = dim as f64 / 2.0;
    let s = state;
    let p1 = (
        -params.link_length_1 * s[0].cos() * scale,
        params.link_length_1 * s[0].sin() * scale,
    );
    // xys = np.array([[0, 0], p1])[:, ::-1]
    let xys = [(0.0, 0.0), (p1.1, p1.0)];
    let thetas = [s[0] - PI / 2.0, s[0] + s[1] - PI / 2.0];
    let link_lengths = [params.link_length_1 * scale, params.link_length_2 * scale];

    let line_y = (1.0 * scale + offset) as i64;
    cv.pixel_run(
        (-2.2 * scale + offset) as i64,
        line_y,
        (2.2 * scale + offset) as i64,
        line_y,
        [0, 0, 0],
    );
    for ((&(x, y), &th), &llen) in xys.iter().zip(&thetas).zip(&link_lengths) {
        let (x, y) = (x + offset, y + offset);
        let (l, r, t, b) = (0.0, llen, 0.1 * scale, -0.1 * scale);
        let link: Vec<_> = [(l, b), (l, t), (r, t), (r, b)]
            .iter()
            .map(|&c| {
                let (cx, cy) = rotate(c, th);
                (cx + x, cy + y)
            })
            .collect();
        cv.polygon(&link, [0, 204, 204]);
        cv.circle(x as i64, y as i64, (0.1 * scale) as i64, [204, 204, 0]);
    }
    Ok(cv.into_frame())
}

/// Pendulum's picture: 500x500, red rod, torque arrow scaled by `|u|`, black axle.
pub fn render_pendulum(theta: f64, last_u: Option<f32>) -> Result<RgbFrame, EnvsError> {
    let dim = 500u32;
    let mut cv = Pygame::new(dim, dim)?;
    let bound = 2.2;
    let scale = dim as f64 / (bound * 2.0);
    let offset = (dim / 2) as f64;
    let rod_length = scale;
    let rod_width = 0.2 * scale;
    let (l, r, t, b) = (0.0, rod_length, rod_width / 2.0, -rod_width / 2.0);
    let red = [204, 77, 77];
    let rod: Vec<_> = [(l, b), (l, t), (r, t), (r, b)]
        .iter()
        .map(|&c| {
            let (x, y) = rotate(c, theta + PI / 2.0);
            (x + offset, y + offset)
        })
        .collect();
    cv.polygon(&rod, red);
    let o = offset as i64;
    cv.circle(o, o, (rod_width / 2.0) as i64, red);
    let (ex, ey) = rotate((rod_length, 0.0), theta + PI / 2.0);
    cv.circle(
        (ex + offset) as i64,
        (ey + offset) as i64,
        (rod_width / 2.0) as i64,
        red,
    );

    if let Some(u) = last_u {
        let size = (scale * (u as f64).abs() / 2.0) as f32;
        draw_torque_arrow(&mut cv.cv, offset as f32, offset as f32, size, u > 0.0);
    }
    cv.circle(o, o, (0.05 * scale) as i64, [0, 0, 0]);
    Ok(cv.into_frame())
}

/// Gymnasium's `assets/clockwise.png` (a 3/4 circle with an arrow head, 329x312), drawn
/// as vector paths in final-image coordinates, `size` pixels square, centred at `(cx, cy)`,
/// mirrored left-right when `mirror` (Gymnasium flips it for positive torque).
fn draw_torque_arrow(cv: &mut Canvas, cx: f32, cy: f32, size: f32, mirror: bool) {
    if size < 1.0 {
        return;
    }
    // Asset geometry, in asset pixels (y down).
    let (w, h) = (329.0f32, 312.0f32);
    let (acx, acy, radius) = (172.0f32, 157.0f32, 150.0f32);
    let sx = size / w;
    let sy = size / h;
    let map = |x: f32, y: f32| -> (f32, f32) {
        let x = if mirror { w - x } else { x };
        (cx + (x - w / 2.0) * sx, cy + (y - h / 2.0) * sy)
    };
    // The arc runs clockwise on screen from 12 o'clock to about 9 o'clock.
    let steps = 48;
    let (start, end) = (-PI as f32 / 2.0, PI as f32 * 0.98);
    let arc: Vec<_> = (0..=steps)
        .map(|i| {
            let a = start + (end - start) * i as f32 / steps as f32;
            map(acx + radius * a.cos(), acy + radius * a.sin())
        })
        .collect();
    let black = [0, 0, 0];
    cv.polyline(&arc, Pen::new(black, 9.0 * sx.max(sy)));
    // Arrow head pointing up at the left end of the arc.
    let head = [(22.0, 110.0), (45.0, 170.0), (22.0, 155.0), (0.0, 170.0)];
    cv.fill_polygon(&head.map(|(x, y)| map(x, y)), black);
}

/// Encodes `frame` as an 8-bit RGB PNG.
pub fn encode_png(frame: &RgbFrame) -> Result<Vec<u8>, EnvsError> {
    rlforge_draw::encode_png(frame.width, frame.height, Channels::Rgb, &frame.data)
        .map_err(from_draw)
}

/// Writes `frame` to `path` as PNG, atomically.
pub fn write_png(path: &Path, frame: &RgbFrame) -> Result<(), EnvsError> {
    let bytes = encode_png(frame)?;
    write_atomic(path, &bytes)
}

/// Encodes `frames` as an endlessly looping animated GIF at `fps` frames per second.
///
/// Frames with at most 256 colours (most classic-control frames) keep their exact colours;
/// others are quantised by NeuQuant. Every frame must have the first frame's size.
pub fn encode_gif(frames: &[RgbFrame], fps: f64) -> Result<Vec<u8>, EnvsError> {
    let views: Vec<RgbImage<'_>> = frames
        .iter()
        .map(|f| RgbImage {
            width: f.width,
            height: f.height,
            data: &f.data,
        })
        .collect();
    rlforge_draw::encode_gif(&views, fps).map_err(from_draw)
}

/// Writes an animated GIF of `frames` to `path`, atomically.
pub fn write_gif(path: &Path, frames: &[RgbFrame], fps: f64) -> Result<(), EnvsError> {
    let bytes = encode_gif(frames, fps)?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` through a temporary file in the same directory, fsync and
/// rename, so readers never see a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), EnvsError> {
    rlforge_draw::write_atomic(path, bytes).map_err(from_draw)
}

// --- Toy text and grid worlds -----------------------------------------------------------

/// The look of a [`render_grid`] picture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GridPalette {
    /// A plain grid world: grey cells, dark walls, gold/diamond goals, red fire.
    #[default]
    Generic,
    /// Gymnasium FrozenLake: 64-pixel ice tiles, dark holes, a gift at the goal.
    FrozenLake,
    /// Gymnasium CliffWalking: 60-pixel grass tiles, brown cliff, a flag at the goal.
    CliffWalking,
}

/// What a terminal cell shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TerminalLook {
    Hole,
    Fire,
    Diamond,
    Goal,
}

fn terminal_look(symbol: char, value: f64, palette: GridPalette) -> TerminalLook {
    match (symbol, palette) {
        ('G', _) => TerminalLook::Goal,
        ('H', _) => TerminalLook::Hole,
        ('D', _) => TerminalLook::Diamond,
        _ if value < 0.0 => TerminalLook::Fire,
        _ if value > 0.0 => TerminalLook::Diamond,
        _ => TerminalLook::Hole,
    }
}

/// A grid world's picture: one square tile per cell (64 pixels, CliffWalking's 60), coloured
/// by kind (start, free, wall, cliff/reset, terminal cells drawn as hole, fire, diamond or
/// goal) and the agent as a round token on `agent`'s cell.
pub fn render_grid(
    grid: &GridWorld,
    agent: Option<(usize, usize)>,
    palette: GridPalette,
) -> Result<RgbFrame, EnvsError> {
    let cs: u32 = if palette == GridPalette::CliffWalking {
        60
    } else {
        64
    };
    let (rows, cols) = (grid.n_rows() as u32, grid.n_cols() as u32);
    let (w, h) = (cols.saturating_mul(cs), rows.saturating_mul(cs));
    let (free, line) = match palette {
        GridPalette::Generic => ([238, 238, 238], [170, 170, 170]),
        GridPalette::FrozenLake => ([204, 230, 248], [180, 200, 230]),
        GridPalette::CliffWalking => ([214, 232, 196], [150, 170, 140]),
    };
    let mut pm = Canvas::new(w, h, free).map_err(from_draw)?;
    let csf = cs as f32;
    for r in 0..grid.n_rows() {
        for c in 0..grid.n_cols() {
            let (x, y) = (c as f32 * csf, r as f32 * csf);
            let (cx, cy) = (x + csf / 2.0, y + csf / 2.0);
            let Some(t) = grid.cell_type(r, c) else {
                continue;
            };
            match t.kind {
                CellKind::Wall => pm.fill_rect(x, y, csf, csf, [70, 70, 70]),
                CellKind::Reset => {
                    // A cliff: brown rock with a dark crack.
                    pm.fill_rect(x, y, csf, csf, [122, 84, 52]);
                    let crack = [
                        (x + 0.2 * csf, y + 0.1 * csf),
                        (x + 0.5 * csf, y + 0.45 * csf),
                        (x + 0.35 * csf, y + 0.55 * csf),
                        (x + 0.7 * csf, y + 0.9 * csf),
                        (x + 0.45 * csf, y + 0.6 * csf),
                        (x + 0.6 * csf, y + 0.5 * csf),
                    ];
                    pm.fill_polygon(&crack, [70, 45, 25]);
                }
                CellKind::Terminal => {
                    match terminal_look(t.symbol, t.reward.value(), palette) {
                        TerminalLook::Hole => {
                            pm.fill_rect(x, y, csf, csf, [150, 190, 225]);
                            pm.fill_circle(cx, cy, 0.38 * csf, [24, 44, 92]);
                        }
                        TerminalLook::Fire => {
                            pm.fill_rect(x, y, csf, csf, [255, 222, 200]);
                            let flame = [
                                (cx, y + 0.1 * csf),
                                (x + 0.8 * csf, y + 0.75 * csf),
                                (cx, y + 0.9 * csf),
                                (x + 0.2 * csf, y + 0.75 * csf),
                            ];
                            pm.fill_polygon(&flame, [230, 70, 20]);
                            pm.fill_circle(cx, y + 0.7 * csf, 0.12 * csf, [255, 200, 40]);
                        }
                        TerminalLook::Diamond => {
                            pm.fill_rect(x, y, csf, csf, [220, 240, 255]);
                            let gem = [
                                (cx, y + 0.12 * csf),
                                (x + 0.85 * csf, cy),
                                (cx, y + 0.88 * csf),
                                (x + 0.15 * csf, cy),
                            ];
                            pm.fill_polygon(&gem, [40, 150, 230]);
                        }
                        TerminalLook::Goal => {
                            // A gift box (FrozenLake) or a flag (elsewhere).
                            if palette == GridPalette::FrozenLake {
                                let (bx, by, bs) = (x + 0.2 * csf, y + 0.3 * csf, 0.6 * csf);
                                pm.fill_rect(bx, by, bs, bs, [240, 190, 30]);
                                pm.fill_rect(cx - 0.05 * csf, by, 0.1 * csf, bs, [200, 30, 30]);
                                pm.fill_rect(bx, by + 0.25 * csf, bs, 0.1 * csf, [200, 30, 30]);
                            } else {
                                pm.fill_rect(x, y, csf, csf, [255, 236, 160]);
                                pm.fill_rect(
                                    x + 0.3 * csf,
                                    y + 0.15 * csf,
                                    0.06 * csf,
                                    0.7 * csf,
                                    [60, 60, 60],
                                );
                                let flag = [
                                    (x + 0.36 * csf, y + 0.15 * csf),
                                    (x + 0.8 * csf, y + 0.3 * csf),
                                    (x + 0.36 * csf, y + 0.45 * csf),
                                ];
                                pm.fill_polygon(&flag, [40, 170, 60]);
                            }
                        }
                    }
                }
                CellKind::Free => {
                    if t.start {
                        // The start: a stool (FrozenLake) or a green tint.
                        if palette == GridPalette::FrozenLake {
                            pm.fill_rect(
                                x + 0.3 * csf,
                                y + 0.55 * csf,
                                0.4 * csf,
                                0.1 * csf,
                                [140, 90, 50],
                            );
                            pm.fill_rect(
                                x + 0.33 * csf,
                                y + 0.65 * csf,
                                0.06 * csf,
                                0.2 * csf,
                                [140, 90, 50],
                            );
                            pm.fill_rect(
                                x + 0.61 * csf,
                                y + 0.65 * csf,
                                0.06 * csf,
                                0.2 * csf,
                                [140, 90, 50],
                            );
                        } else {
                            pm.fill_rect(x, y, csf, csf, [200, 235, 200]);
                        }
                    }
                }
            }
        }
    }
    // Tile borders.
    for c in 0..=cols {
        let x = (c * cs).min(w - 1) as f32;
        pm.fill_rect(x, 0.0, 1.0, h as f32, line);
    }
    for r in 0..=rows {
        let y = (r * cs).min(h - 1) as f32;
        pm.fill_rect(0.0, y, w as f32, 1.0, line);
    }
    if let Some((r, c)) = agent {
        let (cx, cy) = ((c as f32 + 0.5) * csf, (r as f32 + 0.5) * csf);
        // The agent: a red token with a white face.
        pm.fill_circle(cx, cy, 0.3 * csf, [200, 40, 40]);
        pm.fill_circle(cx, cy - 0.05 * csf, 0.12 * csf, [255, 235, 220]);
    }
    Ok(canvas_frame(pm))
}

/// Gymnasium Taxi's picture of state `((row * 5 + col) * 5 + passenger) * 4 + destination`:
/// 550x350, one 50-pixel tile per character of Gymnasium's text map (so walls `|` and open
/// sides `:` get tiles between the 5x5 taxi cells), the R/G/Y/B stops tinted in Gymnasium's
/// red, green, yellow and blue, the destination as a house in its colour, the waiting
/// passenger as a figure, and the taxi as a yellow cab (with the passenger's head aboard).
pub fn render_taxi_frame(state: usize) -> Result<RgbFrame, EnvsError> {
    use crate::toy_text::{TAXI_LOCS, taxi_decode};
    const MAP: [&str; 7] = [
        "+---------+",
        "|R: | : :G|",
        "| : | : : |",
        "| : : : : |",
        "| | : | : |",
        "|Y| : |B: |",
        "+---------+",
    ];
    const COLORS: [Rgb; 4] = [[255, 0, 0], [0, 255, 0], [255, 255, 0], [0, 0, 255]];
    const CS: f32 = 50.0;
    let (row, col, pass, dest) = taxi_decode(state);
    let road: Rgb = [206, 206, 206];
    let mut pm = Canvas::new(550, 350, road).map_err(from_draw)?;
    let wall: Rgb = [80, 80, 90];
    // The tile of taxi cell (r, c) is map character (1 + r, 2 c + 1).
    let tile = |r: usize, c: usize| ((2 * c + 1) as f32 * CS, (1 + r) as f32 * CS);
    for (y, line) in MAP.iter().enumerate() {
        for (x, ch) in line.bytes().enumerate() {
            let (px, py) = (x as f32 * CS, y as f32 * CS);
            let border = y == 0 || y == 6 || x == 0 || x == 10;
            if border {
                pm.fill_rect(px, py, CS, CS, wall);
            } else if ch == b'|' {
                pm.fill_rect(px + 0.38 * CS, py, 0.24 * CS, CS, wall);
            }
        }
    }
    // Stops: Gymnasium blends the stop colour at alpha 128 over the road.
    for (i, &(r, c)) in TAXI_LOCS.iter().enumerate() {
        let (x, y) = tile(r, c);
        let k = COLORS[i];
        let blend = |a: u8, b: u8| ((u16::from(a) + u16::from(b)) / 2) as u8;
        let tint = [
            blend(k[0], road[0]),
            blend(k[1], road[1]),
            blend(k[2], road[2]),
        ];
        pm.fill_rect(x, y, CS, CS, tint);
    }
    // Destination: a house in the destination's colour.
    let (dx, dy) = tile(TAXI_LOCS[dest].0, TAXI_LOCS[dest].1);
    let k = COLORS[dest];
    pm.fill_rect(
        dx + 0.2 * CS,
        dy + 0.45 * CS,
        0.6 * CS,
        0.45 * CS,
        [60, 40, 30],
    );
    pm.fill_rect(dx + 0.26 * CS, dy + 0.5 * CS, 0.48 * CS, 0.35 * CS, k);
    pm.fill_polygon(
        &[
            (dx + 0.1 * CS, dy + 0.47 * CS),
            (dx + 0.5 * CS, dy + 0.1 * CS),
            (dx + 0.9 * CS, dy + 0.47 * CS),
        ],
        [60, 40, 30],
    );
    // The taxi.
    let (tx, ty) = tile(row, col);
    pm.fill_rect(
        tx + 0.08 * CS,
        ty + 0.3 * CS,
        0.84 * CS,
        0.45 * CS,
        [250, 200, 20],
    );
    pm.fill_rect(
        tx + 0.25 * CS,
        ty + 0.15 * CS,
        0.5 * CS,
        0.2 * CS,
        [250, 200, 20],
    );
    pm.fill_rect(
        tx + 0.3 * CS,
        ty + 0.19 * CS,
        0.4 * CS,
        0.14 * CS,
        [120, 170, 210],
    );
    pm.fill_circle(tx + 0.28 * CS, ty + 0.78 * CS, 0.1 * CS, [30, 30, 30]);
    pm.fill_circle(tx + 0.72 * CS, ty + 0.78 * CS, 0.1 * CS, [30, 30, 30]);
    // The passenger: waiting at a stop, or a head in the taxi's window.
    if pass < 4 {
        let (px, py) = tile(TAXI_LOCS[pass].0, TAXI_LOCS[pass].1);
        let (px, py) = if pass == dest || (TAXI_LOCS[pass] == (row, col)) {
            // Share the tile: stand at its left edge.
            (px - 0.25 * CS, py)
        } else {
            (px, py)
        };
        pm.fill_circle(px + 0.5 * CS, py + 0.25 * CS, 0.12 * CS, [240, 190, 150]);
        pm.fill_rect(
            px + 0.38 * CS,
            py + 0.38 * CS,
            0.24 * CS,
            0.42 * CS,
            [40, 60, 160],
        );
    } else {
        pm.fill_circle(tx + 0.5 * CS, ty + 0.26 * CS, 0.08 * CS, [240, 190, 150]);
    }
    Ok(canvas_frame(pm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cartpole_frame_has_cart_pole_and_track_where_gymnasium_puts_them() {
        let f = render_cartpole(&[0.0; 4], &CartPoleParams::default()).unwrap();
        assert_eq!((f.width, f.height), (600, 400));
        // Track: pygame row 100 -> image row 299.
        assert_eq!(f.pixel(10, 299), Some([0, 0, 0]));
        assert_eq!(f.pixel(10, 10), Some([255, 255, 255]));
        // Cart body centred at x = 300, rows 285..315.
        assert_eq!(f.pixel(280, 310), Some([0, 0, 0]));
        // Upright pole above the cart.
        assert_eq!(f.pixel(300, 200), Some([202, 152, 101]));
    }

    #[test]
    fn pendulum_arrow_only_with_torque() {
        let none = render_pendulum(0.0, None).unwrap();
        let some = render_pendulum(0.0, Some(2.0)).unwrap();
        let black = |f: &RgbFrame| f.data.chunks(3).filter(|p| p == &[0, 0, 0]).count();
        assert!(black(&some) > black(&none) + 100);
    }

    #[test]
    fn png_and_gif_encode_and_write_atomically() {
        let f = render_acrobot(&[0.5, 0.5, 0.0, 0.0], &AcrobotParams::default()).unwrap();
        let png = encode_png(&f).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let gif = encode_gif(&[f.clone(), f.clone()], 15.0).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");
        let dir = std::env::temp_dir().join(format!("rlforge-envs-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.gif");
        write_gif(&path, std::slice::from_ref(&f), 15.0).unwrap();
        assert_eq!(std::fs::read(&path).unwrap()[..6], *b"GIF89a");
        let leftovers = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(leftovers, 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn grid_frames_have_gymnasiums_sizes_and_show_the_agent() {
        let lake = rlforge_mdp::grid::preset("frozenlake-4x4").unwrap();
        let a = render_grid(&lake, Some((0, 0)), GridPalette::FrozenLake).unwrap();
        let b = render_grid(&lake, Some((0, 1)), GridPalette::FrozenLake).unwrap();
        assert_eq!((a.width, a.height), (256, 256));
        // The agent's token at the centre of its tile, not elsewhere.
        assert_eq!(a.pixel(32, 40), Some([200, 40, 40]));
        assert_ne!(b.pixel(32, 40), Some([200, 40, 40]));
        assert_eq!(b.pixel(96, 40), Some([200, 40, 40]));
        // The hole at (1, 1) is dark blue at its centre.
        assert_eq!(a.pixel(96, 96), Some([24, 44, 92]));
        let cliff = rlforge_mdp::grid::preset("cliffwalking").unwrap();
        let f = render_grid(&cliff, Some((3, 0)), GridPalette::CliffWalking).unwrap();
        assert_eq!((f.width, f.height), (720, 240));
        let lecture = rlforge_mdp::grid::preset("lecture-3x4").unwrap();
        let f = render_grid(&lecture, None, GridPalette::Generic).unwrap();
        assert_eq!((f.width, f.height), (256, 192));
        // Wall at (1, 1), diamond at (0, 3), fire at (1, 3).
        assert_eq!(f.pixel(96, 96), Some([70, 70, 70]));
        assert_eq!(f.pixel(224, 32), Some([40, 150, 230]));
        assert_eq!(f.pixel(224, 90), Some([230, 70, 20]));
    }

    #[test]
    fn taxi_frame_moves_the_cab() {
        use crate::toy_text::taxi_encode;
        let a = render_taxi_frame(taxi_encode(2, 2, 0, 1)).unwrap();
        let b = render_taxi_frame(taxi_encode(2, 3, 0, 1)).unwrap();
        assert_eq!((a.width, a.height), (550, 350));
        // Cab body at tile (2 c + 1, 1 + r) = (5, 3): pixel (5.5 * 50, 3.6 * 50).
        assert_eq!(a.pixel(275, 180), Some([250, 200, 20]));
        assert_ne!(b.pixel(275, 180), Some([250, 200, 20]));
        assert_eq!(b.pixel(375, 180), Some([250, 200, 20]));
        // The wall between columns 0 and 1 of row 0 ("|R: | : :G|", character 4).
        assert_eq!(a.pixel(225, 75), Some([80, 80, 90]));
    }

    #[test]
    fn gif_rejects_bad_input() {
        assert!(matches!(encode_gif(&[], 10.0), Err(EnvsError::NoFrames)));
        let f = RgbFrame {
            width: 2,
            height: 2,
            data: vec![0; 5],
        };
        assert!(matches!(
            encode_gif(&[f], 10.0),
            Err(EnvsError::FrameSize { .. })
        ));
    }
    /// FNV-1a (64-bit) of `bytes`: a stable fingerprint for pinned pixels.
    fn fnv1a64(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// The pixels of one frame of every renderer (and the PNG and GIF bytes of one), pinned
    /// before the drawing code moved to `rlforge-draw`: the move must not change a pixel.
    #[test]
    fn frame_pixels_are_pinned() {
        use crate::mountain_car::MountainCarParams;
        let cartpole = render_cartpole(&[0.3, 0.1, -0.12, 0.0], &CartPoleParams::default());
        let mc = MountainCarParams::default();
        let frames = [
            cartpole.unwrap(),
            render_mountain_car(-0.5, mc.min_position, mc.max_position, mc.goal_position).unwrap(),
            render_acrobot(&[0.7, -1.1, 0.0, 0.0], &AcrobotParams::default()).unwrap(),
            render_pendulum(0.4, Some(-1.3)).unwrap(),
            render_pendulum(2.0, Some(1.7)).unwrap(),
            render_grid(
                &rlforge_mdp::grid::preset("frozenlake-4x4").unwrap(),
                Some((1, 2)),
                GridPalette::FrozenLake,
            )
            .unwrap(),
            render_grid(
                &rlforge_mdp::grid::preset("cliffwalking").unwrap(),
                Some((3, 0)),
                GridPalette::CliffWalking,
            )
            .unwrap(),
            render_grid(
                &rlforge_mdp::grid::preset("lecture-3x4").unwrap(),
                None,
                GridPalette::Generic,
            )
            .unwrap(),
            render_taxi_frame(crate::toy_text::taxi_encode(2, 3, 1, 2)).unwrap(),
        ];
        let mut got: Vec<u64> = frames.iter().map(|f| fnv1a64(&f.data)).collect();
        got.push(fnv1a64(&encode_png(&frames[0]).unwrap()));
        got.push(fnv1a64(&encode_gif(&frames[..2], 20.0).unwrap()));
        got.push(fnv1a64(&encode_gif(&frames[5..6], 20.0).unwrap()));
        assert_eq!(
            got,
            [
                0x9170_bd6d_b898_e8ab, // cartpole
                0x6449_3626_8545_ea73, // mountain car
                0xb352_ef2e_4b7c_599d, // acrobot
                0x24cf_f885_7a82_6af5, // pendulum, torque < 0
                0x61d6_5a95_8902_e99f, // pendulum, torque > 0
                0x2836_c038_e70a_70b7, // frozenlake
                0x5143_6fbb_0c86_8dab, // cliffwalking
                0x1d80_1740_9def_f9b8, // lecture grid
                0x7e99_d51a_e407_12f7, // taxi
                0xec71_5fb8_7736_1201, // cartpole PNG
                0x321f_7000_ad8a_dd64, // 2-frame GIF
                0x5c9c_5cbf_636e_df9a, // frozenlake GIF
            ],
            "{got:#x?}"
        );
    }
}
