//! The canvas: a tiny-skia pixmap in image coordinates (y down, pixel edges at whole
//! numbers) with the shapes rlforge draws: rectangles, polygons, circles, polylines and
//! bitmap text.
//!
//! Rectangles are filled without anti-aliasing (they are pixel-aligned boxes, grid lines and
//! font pixels); polygons, circles and strokes are anti-aliased.

use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Mask, Paint, PathBuilder, Pixmap, PixmapPaint, Rect,
    Stroke, Transform,
};

use crate::error::DrawError;
use crate::font::{GLYPH_HEIGHT, glyph, text_width};

/// An RGB colour.
pub type Rgb = [u8; 3];

/// A point `(x, y)` in pixels, y down.
pub type Point = (f32, f32);

/// How a line is stroked: colour, opacity, width in pixels, and round or square ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pen {
    /// Line colour.
    pub color: Rgb,
    /// Opacity, 255 for opaque.
    pub alpha: u8,
    /// Width in pixels.
    pub width: f32,
    /// Round caps and joins (else butt caps and miter joins).
    pub round: bool,
}

impl Pen {
    /// An opaque pen `width` pixels wide with butt caps and miter joins.
    pub fn new(color: Rgb, width: f32) -> Self {
        Self {
            color,
            alpha: 255,
            width,
            round: false,
        }
    }

    /// The same pen with round caps and joins.
    pub fn round(self) -> Self {
        Self {
            round: true,
            ..self
        }
    }

    /// The same pen at opacity `alpha`.
    pub fn alpha(self, alpha: u8) -> Self {
        Self { alpha, ..self }
    }

    fn stroke(&self) -> Stroke {
        let (line_cap, line_join) = if self.round {
            (LineCap::Round, LineJoin::Round)
        } else {
            (LineCap::Butt, LineJoin::Miter)
        };
        Stroke {
            width: self.width,
            line_cap,
            line_join,
            ..Stroke::default()
        }
    }
}

fn paint(c: Rgb, alpha: u8, anti_alias: bool) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(c[0], c[1], c[2], alpha);
    p.anti_alias = anti_alias;
    p
}

/// A path through `pts`, closed or not; `None` for fewer than two points.
fn path(pts: &[Point], close: bool) -> Option<tiny_skia::Path> {
    let (&(x0, y0), rest) = pts.split_first()?;
    let mut pb = PathBuilder::new();
    pb.move_to(x0, y0);
    for &(x, y) in rest {
        pb.line_to(x, y);
    }
    if close {
        pb.close();
    }
    pb.finish()
}

/// An RGBA raster to draw on.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    pixmap: Pixmap,
}

impl Canvas {
    /// A `width` x `height` canvas filled with `background` (opaque).
    pub fn new(width: u32, height: u32, background: Rgb) -> Result<Self, DrawError> {
        let mut c = Self::transparent(width, height)?;
        let [r, g, b] = background;
        c.pixmap.fill(Color::from_rgba8(r, g, b, 255));
        Ok(c)
    }

    /// A fully transparent canvas, a layer to [`Canvas::composite`] onto another.
    pub fn transparent(width: u32, height: u32) -> Result<Self, DrawError> {
        let pixmap = Pixmap::new(width, height).ok_or(DrawError::Canvas { width, height })?;
        Ok(Self { pixmap })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.pixmap.width()
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.pixmap.height()
    }

    /// Fills the rectangle at `(x, y)` of size `w` x `h`, without anti-aliasing (nothing for
    /// an empty or non-finite rectangle).
    pub fn fill_rect(&mut self, x: f32, y: f32, w: f32, h: f32, c: Rgb) {
        if let Some(r) = Rect::from_xywh(x, y, w, h) {
            self.pixmap
                .fill_rect(r, &paint(c, 255, false), Transform::identity(), None);
        }
    }

    /// Fills the closed polygon through `pts` (non-zero winding), anti-aliased.
    pub fn fill_polygon(&mut self, pts: &[Point], c: Rgb) {
        self.fill_polygon_alpha(pts, c, 255);
    }

    /// Fills the closed polygon through `pts` at opacity `alpha` (e.g. a min-max band).
    pub fn fill_polygon_alpha(&mut self, pts: &[Point], c: Rgb, alpha: u8) {
        if let Some(p) = path(pts, true) {
            let paint = paint(c, alpha, true);
            let t = Transform::identity();
            self.pixmap
                .fill_path(&p, &paint, FillRule::Winding, t, None);
        }
    }

    /// Fills the circle of radius `r` centred on `(x, y)`, anti-aliased.
    pub fn fill_circle(&mut self, x: f32, y: f32, r: f32, c: Rgb) {
        if let Some(p) = PathBuilder::from_circle(x, y, r) {
            let paint = paint(c, 255, true);
            let t = Transform::identity();
            self.pixmap
                .fill_path(&p, &paint, FillRule::Winding, t, None);
        }
    }

    /// Strokes the open polyline through `pts` with `pen`, anti-aliased.
    pub fn polyline(&mut self, pts: &[Point], pen: Pen) {
        if let Some(p) = path(pts, false) {
            self.stroke(&p, pen);
        }
    }

    /// Strokes the separate segments `(from, to)` as one path (so where translucent
    /// segments would overlap, they do not darken each other).
    pub fn segments(&mut self, segs: &[(Point, Point)], pen: Pen) {
        let mut pb = PathBuilder::new();
        for &((x0, y0), (x1, y1)) in segs {
            pb.move_to(x0, y0);
            pb.line_to(x1, y1);
        }
        if let Some(p) = pb.finish() {
            self.stroke(&p, pen);
        }
    }

    fn stroke(&mut self, p: &tiny_skia::Path, pen: Pen) {
        let paint = paint(pen.color, pen.alpha, true);
        self.pixmap
            .stroke_path(p, &paint, &pen.stroke(), Transform::identity(), None);
    }

    /// Draws `text` with its top-left corner at `(x, y)` in the built-in 5x7 font magnified
    /// `scale` times (glyphs are `7 * scale` pixels high; see [`crate::font`]).
    pub fn text(&mut self, text: &str, x: f32, y: f32, scale: u32, c: Rgb) {
        let s = scale as f32;
        let mut pen = x;
        for ch in text.chars() {
            let (bits, w) = glyph(ch);
            for (row, b) in bits.iter().enumerate() {
                for col in 0..w {
                    if b & (0x10 >> col) != 0 {
                        self.fill_rect(pen + col as f32 * s, y + row as f32 * s, s, s, c);
                    }
                }
            }
            pen += (w + 1) as f32 * s;
        }
    }

    /// Draws `text` centred on `(cx, cy)`, its corner rounded to whole pixels.
    pub fn text_centred(&mut self, text: &str, cx: f32, cy: f32, scale: u32, c: Rgb) {
        let w = text_width(text, scale) as f32;
        let h = (GLYPH_HEIGHT * scale) as f32;
        let (x, y) = ((cx - w / 2.0).round(), (cy - h / 2.0).round());
        self.text(text, x, y, scale, c);
    }

    /// Draws `layer` over this canvas (source-over), only inside the rectangle from
    /// `(left, top)` to `(right, bottom)` (so nothing when that rectangle is empty).
    pub fn composite(&mut self, layer: &Canvas, (left, top, right, bottom): (f32, f32, f32, f32)) {
        // A canvas is never empty, so neither is a mask of its size.
        let Some(mut clip) = Mask::new(self.width(), self.height()) else {
            return;
        };
        if let Some(r) = Rect::from_ltrb(left, top, right, bottom) {
            let p = PathBuilder::from_rect(r);
            clip.fill_path(&p, FillRule::Winding, false, Transform::identity());
        }
        self.pixmap.draw_pixmap(
            0,
            0,
            layer.pixmap.as_ref(),
            &PixmapPaint::default(),
            Transform::identity(),
            Some(&clip),
        );
    }

    /// The straight (not premultiplied) colour of pixel `(x, y)`, row 0 at the top.
    pub fn pixel(&self, x: u32, y: u32) -> Option<Rgb> {
        let p = self.pixmap.pixel(x, y)?.demultiply();
        Some([p.red(), p.green(), p.blue()])
    }

    /// The underlying pixmap.
    pub fn pixmap(&self) -> &Pixmap {
        &self.pixmap
    }

    /// The canvas as a tiny-skia pixmap (premultiplied RGBA).
    pub fn into_pixmap(self) -> Pixmap {
        self.pixmap
    }

    /// Row-major straight RGBA bytes, 4 per pixel.
    pub fn into_rgba(self) -> Vec<u8> {
        self.pixmap.take_demultiplied()
    }

    /// Row-major RGB bytes, 3 per pixel (Gymnasium's `rgb_array`), alpha dropped: meant for
    /// opaque canvases, as every [`Canvas::new`] stays whatever is drawn on it.
    pub fn into_rgb(self) -> Vec<u8> {
        // Opaque premultiplied RGBA is straight RGBA, so no demultiplying is needed.
        let data = self.pixmap.data();
        data.chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    /// The canvas as an 8-bit RGBA PNG ([`crate::encode_png`]).
    pub fn into_png(self) -> Result<Vec<u8>, DrawError> {
        let (w, h) = (self.width(), self.height());
        crate::encode::encode_png(w, h, crate::encode::Channels::Rgba, &self.into_rgba())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rects_text_and_layers_land_where_asked() {
        let mut c = Canvas::new(40, 20, [255, 255, 255]).unwrap();
        c.fill_rect(2.0, 3.0, 4.0, 5.0, [10, 20, 30]);
        assert_eq!(c.pixel(2, 3), Some([10, 20, 30]));
        assert_eq!(c.pixel(5, 7), Some([10, 20, 30]));
        assert_eq!(c.pixel(6, 7), Some([255, 255, 255]));
        // "1" at scale 1: the top row of its glyph (0x04) is one pixel at column 2.
        c.text("1", 20.0, 0.0, 1, [0, 0, 0]);
        assert_eq!(c.pixel(22, 0), Some([0, 0, 0]));
        assert_eq!(c.pixel(21, 0), Some([255, 255, 255]));
        // A layer drawn only inside its clip rectangle.
        let mut layer = Canvas::transparent(40, 20).unwrap();
        layer.fill_rect(0.0, 10.0, 40.0, 10.0, [200, 0, 0]);
        c.composite(&layer, (0.0, 0.0, 10.0, 20.0));
        assert_eq!(c.pixel(5, 15), Some([200, 0, 0]));
        assert_eq!(c.pixel(15, 15), Some([255, 255, 255]));
        let rgb = c.clone().into_rgb();
        assert_eq!(rgb.len(), 40 * 20 * 3);
        assert_eq!(c.into_rgba().len(), 40 * 20 * 4);
        assert!(matches!(
            Canvas::new(0, 5, [0; 3]),
            Err(DrawError::Canvas {
                width: 0,
                height: 5
            })
        ));
    }
}
