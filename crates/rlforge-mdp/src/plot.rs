//! PNG heatmaps of a grid world's state values with policy arrows, drawn and encoded with
//! `rlforge-draw` (its canvas and 5x7 bitmap font, so no font files or system libraries are
//! needed).
//!
//! Colours follow ColorBrewer's diverging RdBu scale, symmetric about 0: red for negative
//! values, blue for positive, white for 0, scaled by the largest |V| over the free
//! (non-terminal, non-reset) states. Terminal cells are coloured by their reward and framed;
//! reset cells (the cliff) likewise, hatched; walls are dark grey.

use crate::error::{MdpError, Result};
use crate::grid::{CellKind, GridWorld};
use rlforge_draw::font::text_width;
use rlforge_draw::{Canvas, DrawError, INK, Pen, Rgb, WHITE};
use std::path::Path;

/// ColorBrewer RdBu (9 classes), from −1 (red) to +1 (blue).
const RDBU: [Rgb; 9] = [
    [178, 24, 43],
    [214, 96, 77],
    [244, 165, 130],
    [253, 219, 199],
    [247, 247, 247],
    [209, 229, 240],
    [146, 197, 222],
    [67, 147, 195],
    [33, 102, 172],
];
const GRID_LINE: Rgb = [190, 190, 190];
const WALL: Rgb = [64, 64, 64];
const INK_LIGHT: Rgb = [250, 250, 250];

/// The colour of `t` in [−1, 1] on the RdBu scale (clamped; NaN is grey).
fn colormap(t: f64) -> Rgb {
    if t.is_nan() {
        return [160, 160, 160];
    }
    let x = (t.clamp(-1.0, 1.0) + 1.0) / 2.0 * (RDBU.len() - 1) as f64;
    let i = (x.floor() as usize).min(RDBU.len() - 2);
    let f = x - i as f64;
    let (a, b) = (RDBU[i], RDBU[i + 1]);
    let mix = |k: usize| (a[k] as f64 + (b[k] as f64 - a[k] as f64) * f).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// Relative luminance in [0, 1] (Rec. 709 weights on sRGB values; enough to pick ink).
fn luminance(c: Rgb) -> f64 {
    (0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64) / 255.0
}

fn ink_on(c: Rgb) -> Rgb {
    if luminance(c) > 0.55 { INK } else { INK_LIGHT }
}

/// An arrow of length `len` centred on (cx, cy), pointing along (dx, dy) (a unit step).
fn draw_arrow(cv: &mut Canvas, cx: f32, cy: f32, (dx, dy): (f32, f32), len: f32, c: Rgb) {
    let half = len / 2.0;
    let head = len * 0.38;
    let (tx, ty) = (cx + dx * half, cy + dy * half);
    let (bx, by) = (cx - dx * half, cy - dy * half);
    // Perpendicular of the direction, for the head's width.
    let (px, py) = (-dy, dx);
    let shaft = [(bx, by), (tx - dx * head * 0.6, ty - dy * head * 0.6)];
    cv.polyline(&shaft, Pen::new(c, (len * 0.11).max(1.5)).round());
    cv.fill_polygon(
        &[
            (tx, ty),
            (
                tx - dx * head + px * head * 0.55,
                ty - dy * head + py * head * 0.55,
            ),
            (
                tx - dx * head - px * head * 0.55,
                ty - dy * head - py * head * 0.55,
            ),
        ],
        c,
    );
}

/// Diagonal hatching (slope −1, lines `gap` apart) over the square (x, y, w, w).
fn draw_hatch(cv: &mut Canvas, x: f32, y: f32, w: f32, gap: f32, c: Rgb) {
    let mut lines = Vec::new();
    let mut o = gap;
    while o < 2.0 * w {
        // The line x' + y' = o inside the square, clipped to its sides.
        lines.push((
            (x + o.min(w), y + (o - w).max(0.0)),
            (x + (o - w).max(0.0), y + o.min(w)),
        ));
        o += gap;
    }
    cv.segments(&lines, Pen::new(c, (w / 40.0).max(1.0)).alpha(60));
}

/// A square frame of thickness `t` inside the rectangle (x, y, w, w).
fn draw_frame(cv: &mut Canvas, x: f32, y: f32, w: f32, t: f32, c: Rgb) {
    cv.fill_rect(x, y, w, t, c);
    cv.fill_rect(x, y + w - t, w, t, c);
    cv.fill_rect(x, y, t, w, c);
    cv.fill_rect(x + w - t, y, t, w, c);
}

/// `v` with as many decimals (3 down to 0) as fit in `room` pixels at `scale`.
fn value_label(v: f64, room: u32, scale: u32) -> Option<String> {
    (0..=3usize)
        .rev()
        .map(|d| tidy(format!("{v:.d$}")))
        .find(|t| text_width(t, scale) <= room)
}

/// Drops the sign of a negative zero ("-0.00").
fn tidy(x: String) -> String {
    if x.starts_with('-') && x[1..].chars().all(|c| c == '0' || c == '.') {
        x[1..].to_string()
    } else {
        x
    }
}

fn signed(r: f64) -> String {
    if r > 0.0 {
        format!("+{r}")
    } else {
        format!("{r}")
    }
}

fn shape(what: &str, grid: &GridWorld, found: usize) -> MdpError {
    MdpError::ShapeMismatch {
        what: what.to_string(),
        expected: format!("{} entries (one per grid state)", grid.n_states()),
        found: found.to_string(),
    }
}

const MARGIN: u32 = 16;

fn title(grid: &GridWorld) -> String {
    if grid.name().is_empty() {
        String::new()
    } else {
        format!("{}   GAMMA={}", grid.name(), grid.gamma())
    }
}

/// Where [`heatmap_png`] puts things: image size and the grid's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HeatmapLayout {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Side of a cell in pixels (96, smaller for grids wider than 12 cells).
    pub cell: u32,
    /// Left edge of column 0.
    pub grid_x: u32,
    /// Top edge of row 0.
    pub grid_y: u32,
}

impl HeatmapLayout {
    /// The top-left pixel of cell (row, col).
    pub fn cell_origin(&self, row: usize, col: usize) -> (u32, u32) {
        (
            self.grid_x + col as u32 * self.cell,
            self.grid_y + row as u32 * self.cell,
        )
    }
}

/// The layout of the heatmap of `grid`: a title line (when the map has a name), the grid,
/// then a colour bar.
pub fn heatmap_layout(grid: &GridWorld) -> HeatmapLayout {
    let (nr, nc) = (grid.n_rows() as u32, grid.n_cols() as u32);
    // Cells of 96 px, smaller for big grids so the image stays under ~1200 px a side.
    let cell = (1200 / nr.max(nc).max(1)).clamp(12, 96);
    let title = title(grid);
    let title_h = if title.is_empty() { 0 } else { 7 * 2 + 14 };
    let legend_h = 14 + 10 + 7 * 2 + 8;
    let width = (2 * MARGIN + nc * cell)
        .max(2 * MARGIN + text_width(&title, 2))
        .max(360);
    let height = MARGIN + title_h + nr * cell + 18 + legend_h + MARGIN;
    HeatmapLayout {
        width,
        height,
        cell,
        grid_x: (width - nc * cell) / 2,
        grid_y: MARGIN + title_h,
    }
}

/// Draws the heatmap.
fn heatmap_canvas(grid: &GridWorld, v: &[f64], policy: Option<&[Option<usize>]>) -> Result<Canvas> {
    if v.len() != grid.n_states() {
        return Err(shape("value table", grid, v.len()));
    }
    if let Some(p) = policy {
        if p.len() != grid.n_states() {
            return Err(shape("policy", grid, p.len()));
        }
        if let Some(&a) = p.iter().flatten().find(|&&a| a >= 4) {
            return Err(MdpError::ActionOutOfRange {
                what: "policy action",
                action: a,
                n_actions: 4,
            });
        }
    }
    let HeatmapLayout {
        width,
        height,
        cell,
        grid_x,
        grid_y,
    } = heatmap_layout(grid);
    let (nr, nc) = (grid.n_rows() as u32, grid.n_cols() as u32);
    let scale = (cell / 40).max(1);
    let margin = MARGIN;
    let title = title(grid);
    let bar_h = 14u32;
    let mut cv = Canvas::new(width, height, WHITE).map_err(|_| MdpError::BadParameter {
        name: "heatmap size",
        value: format!("{width}x{height}"),
        expected: "a non-empty image that fits in memory".into(),
    })?;
    if !title.is_empty() {
        cv.text(&title, margin as f32, margin as f32, 2, INK);
    }

    // The colour scale: symmetric about 0, set by the largest |V| of the cells an agent can
    // stand on (not terminal, not reset).
    let vmax = (0..grid.n_states())
        .filter(|&s| grid.state_type(s).is_some_and(|t| t.kind == CellKind::Free))
        .map(|s| v[s].abs())
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max);
    let vmax = if vmax > 0.0 { vmax } else { 1.0 };

    let (x0, y0) = (grid_x as f32, grid_y as f32);
    let cf = cell as f32;
    cv.fill_rect(
        x0 - 1.0,
        y0 - 1.0,
        nc as f32 * cf + 2.0,
        nr as f32 * cf + 2.0,
        GRID_LINE,
    );
    for row in 0..grid.n_rows() {
        for col in 0..grid.n_cols() {
            let (x, y) = (x0 + col as f32 * cf, y0 + row as f32 * cf);
            // One pixel of grid line on every side.
            let (ix, iy, iw) = (x + 1.0, y + 1.0, cf - 2.0);
            let (Some(s), Some(ty)) = (grid.state_at(row, col), grid.cell_type(row, col)) else {
                cv.fill_rect(ix, iy, iw, iw, WALL);
                continue;
            };
            let (cx, cy) = (x + cf / 2.0, y + cf / 2.0);
            if matches!(ty.kind, CellKind::Terminal | CellKind::Reset) {
                let reward = ty.reward.value();
                let c = colormap(reward / vmax);
                cv.fill_rect(ix, iy, iw, iw, c);
                if ty.kind == CellKind::Reset {
                    // Hatched: a cell that sends the agent back, never one it stays on.
                    draw_hatch(&mut cv, ix, iy, iw, cf / 4.0, ink_on(c));
                }
                draw_frame(&mut cv, ix, iy, iw, (cf * 0.06).max(2.0), ink_on(c));
                let label = signed(reward);
                let big = if text_width(&label, scale * 2) + 8 <= cell {
                    scale * 2
                } else {
                    scale
                };
                if text_width(&label, big) + 4 <= cell {
                    cv.text_centred(&label, cx, cy, big, ink_on(c));
                }
            } else {
                let c = colormap(v[s] / vmax);
                cv.fill_rect(ix, iy, iw, iw, c);
                let ink = ink_on(c);
                let action = policy
                    .and_then(|p| p[s])
                    .and_then(|a| grid.action_direction(a));
                let label_y = if action.is_some() { y + cf * 0.78 } else { cy };
                if let Some(text) = value_label(v[s], cell - 8, scale).filter(|_| cell >= 40) {
                    cv.text_centred(&text, cx, label_y, scale, ink);
                }
                if let Some(d) = action {
                    let (dr, dc) = d.delta();
                    let ay = if cell >= 40 { y + cf * 0.4 } else { cy };
                    draw_arrow(&mut cv, cx, ay, (dc as f32, dr as f32), cf * 0.42, ink);
                }
            }
            // The map symbol in the corner, for cells that are more than plain floor.
            let plain = ty.kind == CellKind::Free && !ty.start && ty.reward.value() == 0.0;
            if !plain && cell >= 40 {
                let ink = if ty.kind != CellKind::Free {
                    ink_on(colormap(ty.reward.value() / vmax))
                } else {
                    ink_on(colormap(v[s] / vmax))
                };
                let inset = (cf * 0.06).max(2.0) + 3.0;
                cv.text(&ty.symbol.to_string(), ix + inset, iy + inset, scale, ink);
            }
        }
    }

    // Legend: the colour bar from -vmax to +vmax.
    let bar_w = (nc * cell).clamp(240, 480);
    let bx = ((width - bar_w) / 2) as f32;
    let by = y0 + nr as f32 * cf + 18.0;
    cv.fill_rect(
        bx - 1.0,
        by - 1.0,
        bar_w as f32 + 2.0,
        bar_h as f32 + 2.0,
        GRID_LINE,
    );
    for i in 0..bar_w {
        let t = (i as f64 + 0.5) / bar_w as f64 * 2.0 - 1.0;
        cv.fill_rect(bx + i as f32, by, 1.0, bar_h as f32, colormap(t));
    }
    let ly = by + bar_h as f32 + 10.0;
    let lo = tidy(format!("{:.3}", -vmax));
    let hi = format!("+{}", tidy(format!("{vmax:.3}")));
    cv.text(&lo, bx, ly, 2, INK);
    cv.text_centred("0", bx + bar_w as f32 / 2.0, ly + 7.0, 2, INK);
    cv.text(
        &hi,
        bx + bar_w as f32 - text_width(&hi, 2) as f32,
        ly,
        2,
        INK,
    );
    Ok(cv)
}

/// The heatmap as PNG bytes: V per cell on a diverging colour scale, value labels, policy
/// arrows when `policy` is given (one action or `None` per state), walls dark, terminal
/// and reset cells framed with their reward, map symbols (S, H, G, ...) in the corners.
pub fn heatmap_png_bytes(
    grid: &GridWorld,
    v: &[f64],
    policy: Option<&[Option<usize>]>,
) -> Result<Vec<u8>> {
    heatmap_canvas(grid, v, policy)?
        .into_png()
        .map_err(|e: DrawError| MdpError::Io {
            path: "<png encoder>".into(),
            message: e.to_string(),
        })
}

/// Writes the heatmap of [`heatmap_png_bytes`] to `path`, atomically: a temporary file in
/// the same directory, flushed to disk, then renamed over `path`.
pub fn heatmap_png(
    grid: &GridWorld,
    v: &[f64],
    policy: Option<&[Option<usize>]>,
    path: impl AsRef<Path>,
) -> Result<()> {
    let bytes = heatmap_png_bytes(grid, v, policy)?;
    crate::io::write_atomic(path.as_ref(), &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_ends_and_middle() {
        assert_eq!(colormap(-1.0), RDBU[0]);
        assert_eq!(colormap(0.0), RDBU[4]);
        assert_eq!(colormap(1.0), RDBU[8]);
        assert_eq!(colormap(7.0), RDBU[8]);
    }

    #[test]
    fn value_labels_shrink_to_fit() {
        assert_eq!(value_label(0.70532, 100, 1).as_deref(), Some("0.705"));
        // 17 px hold two digits and a point at scale 1: "0.7" is 5+1+2+1+5 = 14 px.
        assert_eq!(value_label(0.70532, 17, 1).as_deref(), Some("0.7"));
        assert_eq!(value_label(-0.0001, 100, 1).as_deref(), Some("0.000"));
    }
    /// FNV-1a (64-bit) of `bytes`: a stable fingerprint for pinned pixels.
    fn fnv1a64(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// The pixels (and PNG bytes) of two heatmaps, pinned before the drawing code moved
    /// to `rlforge-draw`: the move must not change a pixel.
    #[test]
    fn heatmap_pixels_are_pinned() {
        let g = crate::grid::preset("russell-norvig-4x3").unwrap();
        let v = [
            0.812, 0.868, 0.918, 0.0, 0.762, -0.660, 0.0, 0.705, 0.655, 0.611, 0.388,
        ];
        let (u, r, l) = (Some(0), Some(1), Some(3));
        let pi = [r, r, r, None, u, u, None, u, l, l, l];
        let cliff = crate::grid::preset("cliffwalking").unwrap();
        let cv: Vec<f64> = (0..cliff.n_states())
            .map(|s| 5.0 - s as f64 / 3.0)
            .collect();
        let cp: Vec<Option<usize>> = (0..cliff.n_states())
            .map(|s| (s % 5 != 4).then_some(s % 4))
            .collect();
        let rgba = |g: &GridWorld, v: &[f64], p: &[Option<usize>]| {
            heatmap_canvas(g, v, Some(p)).unwrap().into_rgba()
        };
        let got = [
            fnv1a64(&rgba(&g, &v, &pi)),
            fnv1a64(&heatmap_png_bytes(&g, &v, Some(&pi)).unwrap()),
            fnv1a64(&rgba(&cliff, &cv, &cp)),
            fnv1a64(&heatmap_png_bytes(&cliff, &cv, None).unwrap()),
        ];
        assert_eq!(
            got,
            [
                0x6eb4_a28d_df09_1fa1,
                0x0754_5677_8c69_22e6,
                0x47ab_f93f_3869_d3bb,
                0xb6bc_716b_4e11_1ae7,
            ],
            "{got:#x?}"
        );
    }
}
