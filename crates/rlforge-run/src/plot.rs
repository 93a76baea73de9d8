//! PNG line charts drawn with `rlforge-draw` (its canvas, 5x7 bitmap font and PNG encoder):
//! several named series, each with an optional min-max band,
//! x and y axes with "nice" (1-2-5) ticks and labels, a title and a legend. Used for a run's
//! `curve.png` and for `rlforge plot`, which overlays runs.
//!
//! Why not `plotters`: measured with a scratch binary drawing this chart (two series, a
//! band, mesh, labels, legend) with `plotters` 0.3 (`bitmap_backend`, `line_series`,
//! `ab_glyph`) against the same chart on `rlforge-draw`. The plotters chart is about 45
//! lines instead of the ~390 above this file's tests, and draws in 3.7-4.1 ms instead of 10-13 ms (both
//! dwarfed by the ~48 ms PNG encode, see `rlforge_draw::encode`), but: it needs a TrueType
//! font (`ab_glyph` with DejaVuSans embedded, 742 kB; or `ttf` with font-kit and the system's
//! fontconfig/freetype), and its release binary was 1.63 MB against 0.82 MB; heatmaps and
//! env frames still need `rlforge-draw`'s canvas and bitmap font, so plotters would add a
//! second text renderer rather than remove one; and every pixel of `curve.png` would change.

use std::path::Path;

use rlforge_draw::font::text_width;
use rlforge_draw::tiny_skia::Pixmap;
use rlforge_draw::{Canvas, Pen, Rgb, WHITE};

use rlforge_agents::error::{AgentsError, Result};

/// Tableau 10, the default series colours (in order).
pub const PALETTE: [Rgb; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];
const BACKGROUND: Rgb = WHITE;
const INK: Rgb = rlforge_draw::INK;
const GRID: Rgb = [228, 228, 228];
/// Magnification of the bitmap font (glyphs `7 * TEXT` pixels high).
const TEXT: u32 = 2;
const GLYPH_H: f32 = 7.0 * TEXT as f32;

/// One line of a chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Line colour.
    pub color: Rgb,
    /// `(x, y)` points, drawn in order; a non-finite `y` breaks the line.
    pub points: Vec<(f64, f64)>,
    /// Optional `(x, low, high)` band drawn translucent under the line (e.g. min-max).
    pub band: Option<Vec<(f64, f64, f64)>>,
    /// Line width in pixels.
    pub width: f32,
}

impl Series {
    /// A series of `points` in `color`, 2 px wide, without band.
    pub fn new(name: impl Into<String>, color: Rgb, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            color,
            points,
            band: None,
            width: 2.0,
        }
    }

    /// The same series with a band.
    pub fn with_band(mut self, band: Vec<(f64, f64, f64)>) -> Self {
        self.band = Some(band);
        self
    }
}

/// A line chart: series, axis labels, title and size.
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label above the y axis.
    pub y_label: String,
    /// The lines, drawn in order (the last on top).
    pub series: Vec<Series>,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// Where [`LineChart::render`] draws: the plot rectangle and the data ranges it spans.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartLayout {
    /// Left edge of the plot area (pixels).
    pub left: f32,
    /// Top edge.
    pub top: f32,
    /// Right edge.
    pub right: f32,
    /// Bottom edge.
    pub bottom: f32,
    /// Data x at the left and right edges.
    pub x_range: (f64, f64),
    /// Data y at the bottom and top edges.
    pub y_range: (f64, f64),
    /// Tick spacing on x.
    pub x_step: f64,
    /// Tick spacing on y.
    pub y_step: f64,
}

impl ChartLayout {
    /// The pixel of the data point `(x, y)`.
    pub fn to_pixel(&self, x: f64, y: f64) -> (f32, f32) {
        let (x0, x1) = self.x_range;
        let (y0, y1) = self.y_range;
        let px = self.left as f64 + (x - x0) / (x1 - x0) * (self.right - self.left) as f64;
        let py = self.bottom as f64 - (y - y0) / (y1 - y0) * (self.bottom - self.top) as f64;
        (px as f32, py as f32)
    }
}

/// The tick spacing of a 1-2-5 scale giving at most about `max_ticks` ticks over `span`.
pub fn nice_step(span: f64, max_ticks: usize) -> f64 {
    let raw = span / max_ticks.max(1) as f64;
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// Data range `(lo, hi)` widened to whole ticks, and the tick step.
fn axis(lo: f64, hi: f64, max_ticks: usize) -> ((f64, f64), f64) {
    let (mut lo, mut hi) = (lo, hi);
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        let pad = (lo.abs() * 0.1).max(1.0);
        (lo, hi) = (lo - pad, hi + pad);
    }
    let step = nice_step(hi - lo, max_ticks);
    (
        ((lo / step).floor() * step, (hi / step).ceil() * step),
        step,
    )
}

/// A tick label: thousands as `K`, millions as `M` when the value is a whole multiple,
/// otherwise as many decimals as the step needs.
pub fn tick_label(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
    let whole = |x: f64| (x - x.round()).abs() < 1e-9;
    if step >= 1e5 && whole(v / 1e6 * 10.0) {
        return format!("{}M", trim(v / 1e6));
    }
    if step >= 1e3 && whole(v / 1e3 * 10.0) {
        return format!("{}K", trim(v / 1e3));
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

/// `x` with at most one decimal, trailing `.0` dropped.
fn trim(x: f64) -> String {
    let s = format!("{x:.1}");
    s.strip_suffix(".0").map_or(s.clone(), str::to_owned)
}

/// Strokes the polyline `pts` with round joins, or a small square for a lone point (so
/// single-point series still show).
fn stroke_line(cv: &mut Canvas, pts: &[(f32, f32)], c: Rgb, width: f32) {
    match pts {
        [] => {}
        [(x, y)] => cv.fill_rect(x - width, y - width, 2.0 * width, 2.0 * width, c),
        _ => cv.polyline(pts, Pen::new(c, width).round()),
    }
}

impl LineChart {
    /// An empty 900x540 chart.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            width: 900,
            height: 540,
        }
    }

    /// The data bounds over every finite point and band value.
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let mut see = |x: f64, y: f64| {
            if x.is_finite() && y.is_finite() {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        };
        for s in &self.series {
            for &(x, y) in &s.points {
                see(x, y);
            }
            for &(x, lo, hi) in s.band.iter().flatten() {
                see(x, lo);
                see(x, hi);
            }
        }
        (x0, x1, y0, y1)
    }

    /// Where the plot goes and which data ranges it shows.
    pub fn layout(&self) -> ChartLayout {
        let (x0, x1, y0, y1) = self.bounds();
        let (x_range, x_step) = axis(x0, x1, 8);
        let (y_range, y_step) = axis(y0, y1, 6);
        let label_w = ticks(y_range, y_step)
            .iter()
            .map(|&v| text_width(&tick_label(v, y_step), TEXT))
            .max()
            .unwrap_or(0) as f32;
        let left = (label_w + 24.0).max(60.0);
        let top = 24.0 + 2.0 * GLYPH_H + 12.0;
        let right = self.width as f32 - 24.0;
        let bottom = self.height as f32 - (2.0 * GLYPH_H + 30.0);
        ChartLayout {
            left,
            top,
            right: right.max(left + 1.0),
            bottom: bottom.max(top + 1.0),
            x_range,
            y_range,
            x_step,
            y_step,
        }
    }

    /// Draws the chart.
    pub fn render(&self) -> Result<Pixmap> {
        let size_err = |_| AgentsError::InvalidConfig {
            field: "chart size".into(),
            value: format!("{}x{}", self.width, self.height),
            expected: "a width and height >= 1".into(),
        };
        let mut cv = Canvas::new(self.width, self.height, BACKGROUND).map_err(size_err)?;
        let l = self.layout();
        let (pw, ph) = (l.right - l.left, l.bottom - l.top);

        // Grid lines and tick labels.
        for v in ticks(l.x_range, l.x_step) {
            let (x, _) = l.to_pixel(v, l.y_range.0);
            cv.fill_rect(x.round(), l.top, 1.0, ph, GRID);
            cv.fill_rect(x.round(), l.bottom, 1.0, 5.0, INK);
            let t = tick_label(v, l.x_step);
            let w = text_width(&t, TEXT) as f32;
            cv.text(&t, (x - w / 2.0).round(), l.bottom + 9.0, TEXT, INK);
        }
        for v in ticks(l.y_range, l.y_step) {
            let (_, y) = l.to_pixel(l.x_range.0, v);
            cv.fill_rect(l.left, y.round(), pw, 1.0, GRID);
            cv.fill_rect(l.left - 5.0, y.round(), 5.0, 1.0, INK);
            let t = tick_label(v, l.y_step);
            let w = text_width(&t, TEXT) as f32;
            let y = (y - GLYPH_H / 2.0).round();
            cv.text(&t, l.left - 9.0 - w, y, TEXT, INK);
        }

        // Bands, then lines, on a layer clipped to the plot area.
        let mut layer = Canvas::transparent(self.width, self.height).map_err(size_err)?;
        for s in &self.series {
            let Some(band) = &s.band else { continue };
            let band: Vec<_> = band
                .iter()
                .filter(|(x, lo, hi)| x.is_finite() && lo.is_finite() && hi.is_finite())
                .collect();
            if band.len() < 2 {
                continue;
            }
            // Along the top edge, then back along the bottom.
            let outline: Vec<(f32, f32)> = (band.iter().map(|&&(x, _, hi)| l.to_pixel(x, hi)))
                .chain(band.iter().rev().map(|&&(x, lo, _)| l.to_pixel(x, lo)))
                .collect();
            layer.fill_polygon_alpha(&outline, s.color, 56);
        }
        for s in &self.series {
            // Split at non-finite values.
            let mut run: Vec<(f32, f32)> = Vec::new();
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    run.push(l.to_pixel(x, y));
                } else {
                    stroke_line(&mut layer, &run, s.color, s.width);
                    run.clear();
                }
            }
            stroke_line(&mut layer, &run, s.color, s.width);
        }
        cv.composite(&layer, (l.left, l.top, l.right + 1.0, l.bottom + 1.0));

        // Axes, labels, title, legend.
        cv.fill_rect(l.left, l.bottom, pw + 1.0, 1.0, INK);
        cv.fill_rect(l.left, l.top, 1.0, ph, INK);
        let xw = text_width(&self.x_label, TEXT) as f32;
        let x = (l.left + pw / 2.0 - xw / 2.0).round();
        cv.text(&self.x_label, x, l.bottom + 9.0 + GLYPH_H + 10.0, TEXT, INK);
        cv.text(&self.y_label, 8.0, l.top - GLYPH_H - 8.0, TEXT, INK);
        let tw = text_width(&self.title, TEXT) as f32;
        let x = ((self.width as f32 - tw) / 2.0).round().max(4.0);
        cv.text(&self.title, x, 10.0, TEXT, INK);
        self.draw_legend(&mut cv, &l);
        Ok(cv.into_pixmap())
    }

    /// A boxed legend in the plot's lower-right corner (swatch + name per series).
    fn draw_legend(&self, cv: &mut Canvas, l: &ChartLayout) {
        let named: Vec<&Series> = self.series.iter().filter(|s| !s.name.is_empty()).collect();
        if named.is_empty() {
            return;
        }
        let row = GLYPH_H + 8.0;
        let text_w = named
            .iter()
            .map(|s| text_width(&s.name, TEXT))
            .max()
            .unwrap_or(0) as f32;
        let w = 8.0 + 24.0 + 8.0 + text_w + 8.0;
        let h = 8.0 + row * named.len() as f32;
        let x = l.right - w - 10.0;
        let y = l.bottom - h - 10.0;
        cv.fill_rect(x, y, w, h, INK);
        cv.fill_rect(x + 1.0, y + 1.0, w - 2.0, h - 2.0, BACKGROUND);
        for (i, s) in named.iter().enumerate() {
            let ry = y + 8.0 + row * i as f32;
            cv.fill_rect(x + 8.0, ry + GLYPH_H / 2.0 - 2.0, 24.0, 4.0, s.color);
            cv.text(&s.name, x + 40.0, ry, TEXT, INK);
        }
    }

    /// The chart as PNG bytes (8-bit RGBA).
    pub fn png_bytes(&self) -> Result<Vec<u8>> {
        let pm = self.render()?;
        let (w, h) = (pm.width(), pm.height());
        let rgba = pm.take_demultiplied();
        rlforge_draw::encode_png(w, h, rlforge_draw::Channels::Rgba, &rgba).map_err(|e| {
            AgentsError::Io {
                path: "<png encoder>".into(),
                source: std::io::Error::other(e.to_string()),
            }
        })
    }

    /// Writes the PNG to `path` atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let bytes = self.png_bytes()?;
        rlforge_draw::write_atomic(path, &bytes).map_err(|e| match e {
            rlforge_draw::DrawError::Io { path, source } => AgentsError::Io { path, source },
            other => AgentsError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::other(other.to_string()),
            },
        })
    }
}

/// The tick values of `range` every `step`.
fn ticks(range: (f64, f64), step: f64) -> Vec<f64> {
    let n = ((range.1 - range.0) / step).round() as i64;
    (0..=n.clamp(0, 100))
        .map(|k| range.0 + k as f64 * step)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_and_labels() {
        assert_eq!(nice_step(100_000.0, 8), 20_000.0);
        assert_eq!(nice_step(500.0, 6), 100.0);
        assert_eq!(nice_step(1.0, 5), 0.2);
        assert_eq!(axis(3.0, 487.0, 6), ((0.0, 500.0), 100.0));
        assert_eq!(tick_label(20_000.0, 20_000.0), "20K");
        assert_eq!(tick_label(2_500_000.0, 500_000.0), "2.5M");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(150.0, 50.0), "150");
        assert_eq!(tick_label(-1e-17, 0.5), "0.0");
        // A constant series still gets a non-empty range.
        let ((lo, hi), _) = axis(5.0, 5.0, 6);
        assert!(lo < 5.0 && hi > 5.0);
    }

    /// The pixel colour at (x, y).
    fn pixel(pm: &Pixmap, x: u32, y: u32) -> Rgb {
        let p = pm.pixel(x, y).unwrap().demultiply();
        [p.red(), p.green(), p.blue()]
    }

    /// Whether `c` occurs within `r` pixels of (x, y).
    fn near(pm: &Pixmap, (x, y): (f32, f32), r: i32, c: Rgb) -> bool {
        (-r..=r).any(|dy| {
            (-r..=r).any(|dx| {
                let (px, py) = (x.round() as i32 + dx, y.round() as i32 + dy);
                px >= 0
                    && py >= 0
                    && (px as u32) < pm.width()
                    && (py as u32) < pm.height()
                    && pixel(pm, px as u32, py as u32) == c
            })
        })
    }

    #[test]
    fn series_colours_appear_where_their_points_map() {
        let (red, blue, green) = (PALETTE[3], PALETTE[0], PALETTE[2]);
        let xs: Vec<f64> = (0..=10).map(|i| i as f64 * 1000.0).collect();
        let mut chart = LineChart::new("TEST", "env steps", "return");
        chart.series.push(
            Series::new("high", red, xs.iter().map(|&x| (x, 400.0)).collect())
                .with_band(xs.iter().map(|&x| (x, 300.0, 450.0)).collect()),
        );
        chart.series.push(Series::new(
            "low",
            blue,
            xs.iter().map(|&x| (x, 100.0)).collect(),
        ));
        // A rising diagonal from (0, 0) to (10000, 500).
        chart.series.push(Series::new(
            "rise",
            green,
            xs.iter().map(|&x| (x, x / 20.0)).collect(),
        ));
        let pm = chart.render().unwrap();
        assert_eq!((pm.width(), pm.height()), (900, 540));
        let l = chart.layout();
        assert_eq!(l.x_range, (0.0, 10_000.0));
        assert_eq!(l.y_range, (0.0, 500.0));
        for x in [1500.0, 5000.0, 8500.0] {
            assert!(near(&pm, l.to_pixel(x, 400.0), 1, red), "red at {x}");
            assert!(near(&pm, l.to_pixel(x, 100.0), 1, blue), "blue at {x}");
            assert!(near(&pm, l.to_pixel(x, x / 20.0), 1, green), "green at {x}");
            // Inside the band (away from the lines): a pale red, not the background.
            let band = pixel(
                &pm,
                l.to_pixel(x, 330.0).0 as u32,
                l.to_pixel(x, 330.0).1 as u32,
            );
            assert!(
                band[0] > band[1] && band[0] > band[2] && band != [255; 3],
                "{band:?}"
            );
            // Below every line and outside the band: background or grid.
            let (bx, by) = l.to_pixel(x + 250.0, 60.0);
            let bg = pixel(&pm, bx as u32, by as u32);
            assert!(bg == BACKGROUND || bg == GRID, "{bg:?}");
        }
        // Nothing drawn with a series colour outside the plot area (left margin strip).
        for y in 0..pm.height() {
            for x in 0..(l.left as u32 - 2) {
                let c = pixel(&pm, x, y);
                assert!(c != red && c != blue && c != green, "({x}, {y}) {c:?}");
            }
        }
        let png = chart.png_bytes().unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // IHDR width and height, big endian.
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 900);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 540);
    }

    #[test]
    fn empty_and_degenerate_charts_render() {
        let mut chart = LineChart::new("", "", "");
        chart.render().unwrap();
        chart.series.push(Series::new(
            "one",
            PALETTE[1],
            vec![(5.0, 5.0), (6.0, f64::NAN)],
        ));
        let pm = chart.render().unwrap();
        let l = chart.layout();
        assert!(near(&pm, l.to_pixel(5.0, 5.0), 1, PALETTE[1]));
        chart.width = 0;
        assert!(chart.render().is_err());
    }
    /// FNV-1a (64-bit) of `bytes`: a stable fingerprint for pinned pixels.
    fn fnv1a64(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// The pixels (and PNG bytes) of one chart with bands, a broken line and a lone point,
    /// pinned before the drawing code moved to `rlforge-draw`: the move must not change a
    /// pixel.
    #[test]
    fn chart_pixels_are_pinned() {
        let xs: Vec<f64> = (0..=40).map(|i| i as f64 * 2500.0).collect();
        let mut chart = LineChart::new("CARTPOLE-V1 PPO", "env steps", "episode return");
        chart.series.push(
            Series::new(
                "seed 0",
                PALETTE[0],
                xs.iter().map(|&x| (x, 20.0 + 4.5e-3 * x)).collect(),
            )
            .with_band(
                xs.iter()
                    .map(|&x| (x, 10.0 + 3e-3 * x, 30.0 + 5e-3 * x))
                    .collect(),
            ),
        );
        let wobble = |x: f64| 250.0 + 150.0 * (x / 9000.0).sin();
        let mut broken: Vec<(f64, f64)> = xs.iter().map(|&x| (x, wobble(x))).collect();
        broken[17].1 = f64::NAN;
        chart
            .series
            .push(Series::new("seed 1: sb3", PALETTE[1], broken));
        chart
            .series
            .push(Series::new("", PALETTE[2], vec![(50_000.0, 480.0)]));
        let got = [
            fnv1a64(&chart.render().unwrap().take_demultiplied()),
            fnv1a64(&chart.png_bytes().unwrap()),
        ];
        assert_eq!(
            got,
            [0x442c_eab4_b772_d8c6, 0x36de_2c31_2c8c_438a],
            "{got:#x?}"
        );
    }
}
