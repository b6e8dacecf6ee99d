//! A list of drawing primitives in pixel coordinates, written as SVG text or rasterised to
//! PNG (tiny-skia for shapes, ab_glyph for text with the embedded font).
//!
//! One scene, two outputs: the SVG and the PNG show the same thing. Both are deterministic
//! (no timestamps, fixed number formatting, one embedded font for the PNG; the SVG names
//! the same family and generic fallbacks).

use std::fmt::Write as _;

/// An sRGB colour with alpha (0–1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Color {
    pub r: u8,
    pub g: u8,
    pub b: u8,
    pub a: f32,
}

impl Color {
    pub const fn rgb(r: u8, g: u8, b: u8) -> Color {
        Color { r, g, b, a: 1.0 }
    }
    pub fn alpha(self, a: f32) -> Color {
        Color { a, ..self }
    }
    fn hex(&self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.r, self.g, self.b)
    }
}

pub const BLACK: Color = Color::rgb(0, 0, 0);
pub const GREY: Color = Color::rgb(150, 150, 150);
pub const LIGHT: Color = Color::rgb(225, 225, 225);
pub const WHITE: Color = Color::rgb(255, 255, 255);

/// Where text sits relative to its point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// One primitive.
#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    Polyline {
        points: Vec<(f64, f64)>,
        color: Color,
        width: f64,
        dashed: bool,
    },
    Polygon {
        points: Vec<(f64, f64)>,
        fill: Color,
    },
    Circle {
        centre: (f64, f64),
        radius: f64,
        fill: Color,
        stroke: Option<Color>,
    },
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<Color>,
        stroke: Option<Color>,
    },
    /// `y` is the baseline; `vertical` turns it 90° anticlockwise about its point.
    Text {
        x: f64,
        y: f64,
        text: String,
        size: f64,
        anchor: Anchor,
        vertical: bool,
        color: Color,
    },
}

/// A figure being drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub items: Vec<Item>,
}

const FONT: &[u8] = include_bytes!("PipelineSans.ttf");
const FAMILY: &str = "Pipeline Sans, DejaVu Sans, Verdana, Arial, sans-serif";

fn num(x: f64) -> String {
    let s = format!("{x:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

impl Item {
    /// The item as one SVG element, appended to `s`.
    fn write_svg(&self, s: &mut String) {
        let pts = |p: &[(f64, f64)]| {
            p.iter()
                .map(|(x, y)| format!("{},{}", num(*x), num(*y)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let opacity = |c: &Color, attr: &str| {
            if c.a < 1.0 {
                format!(" {attr}-opacity=\"{:.3}\"", c.a)
            } else {
                String::new()
            }
        };
        match self {
            Item::Polyline {
                points,
                color,
                width,
                dashed,
            } => {
                let _ = writeln!(
                    s,
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\"{} stroke-width=\"{}\" stroke-linejoin=\"round\"{}/>",
                    pts(points),
                    color.hex(),
                    opacity(color, "stroke"),
                    num(*width),
                    if *dashed { " stroke-dasharray=\"6,4\"" } else { "" }
                );
            }
            Item::Polygon { points, fill } => {
                let _ = writeln!(
                    s,
                    "<polygon points=\"{}\" fill=\"{}\"{}/>",
                    pts(points),
                    fill.hex(),
                    opacity(fill, "fill")
                );
            }
            Item::Circle {
                centre,
                radius,
                fill,
                stroke,
            } => {
                let st = stroke.map_or(String::new(), |c| {
                    format!(" stroke=\"{}\" stroke-width=\"0.8\"", c.hex())
                });
                let _ = writeln!(
                    s,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\"{}{st}/>",
                    num(centre.0),
                    num(centre.1),
                    num(*radius),
                    fill.hex(),
                    opacity(fill, "fill")
                );
            }
            Item::Rect {
                x,
                y,
                w,
                h,
                fill,
                stroke,
            } => {
                let f = fill.map_or("none".to_string(), |c| c.hex());
                let fo = fill.map_or(String::new(), |c| opacity(&c, "fill"));
                let st = stroke.map_or(String::new(), |c| format!(" stroke=\"{}\" stroke-width=\"1\"", c.hex()));
                let _ = writeln!(
                    s,
                    "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{f}\"{fo}{st}/>",
                    num(*x),
                    num(*y),
                    num(*w),
                    num(*h)
                );
            }
            Item::Text {
                x,
                y,
                text,
                size,
                anchor,
                vertical,
                color,
            } => {
                let a = match anchor {
                    Anchor::Start => "start",
                    Anchor::Middle => "middle",
                    Anchor::End => "end",
                };
                let rot = if *vertical {
                    format!(" transform=\"rotate(-90 {} {})\"", num(*x), num(*y))
                } else {
                    String::new()
                };
                let _ = writeln!(
                    s,
                    "<text x=\"{}\" y=\"{}\" font-size=\"{}\" text-anchor=\"{a}\" fill=\"{}\"{rot}>{}</text>",
                    num(*x),
                    num(*y),
                    num(*size),
                    color.hex(),
                    escape(text)
                );
            }
        }
    }
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Canvas {
        Canvas {
            width,
            height,
            items: Vec::new(),
        }
    }

    pub fn push(&mut self, item: Item) {
        self.items.push(item);
    }

    pub fn line(&mut self, points: Vec<(f64, f64)>, color: Color, width: f64) {
        self.push(Item::Polyline {
            points,
            color,
            width,
            dashed: false,
        });
    }

    pub fn text(&mut self, x: f64, y: f64, text: impl Into<String>, size: f64, anchor: Anchor) {
        self.push(Item::Text {
            x,
            y,
            text: text.into(),
            size,
            anchor,
            vertical: false,
            color: BLACK,
        });
    }

    /// The scene as an SVG document.
    pub fn to_svg(&self) -> String {
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"{FAMILY}\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"#ffffff\"/>\n",
            w = self.width,
            h = self.height
        );
        for it in &self.items {
            it.write_svg(&mut s);
        }
        s.push_str("</svg>\n");
        s
    }

    /// The scene rasterised, as PNG bytes.
    pub fn to_png(&self) -> Vec<u8> {
        use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform};
        let mut pm = Pixmap::new(self.width, self.height).expect("a non-empty canvas");
        pm.fill(tiny_skia::Color::WHITE);
        let paint = |c: &Color| {
            let mut p = Paint::default();
            p.set_color_rgba8(c.r, c.g, c.b, (c.a * 255.0).round() as u8);
            p.anti_alias = true;
            p
        };
        let path = |points: &[(f64, f64)], close: bool| {
            let mut pb = PathBuilder::new();
            for (i, (x, y)) in points.iter().enumerate() {
                if i == 0 {
                    pb.move_to(*x as f32, *y as f32);
                } else {
                    pb.line_to(*x as f32, *y as f32);
                }
            }
            if close {
                pb.close();
            }
            pb.finish()
        };
        let font = ab_glyph::FontRef::try_from_slice(FONT).expect("the embedded font parses");
        for it in &self.items {
            match it {
                Item::Polyline {
                    points,
                    color,
                    width,
                    dashed,
                } => {
                    if let Some(p) = path(points, false) {
                        let stroke = Stroke {
                            width: *width as f32,
                            line_join: tiny_skia::LineJoin::Round,
                            dash: if *dashed {
                                StrokeDash::new(vec![6.0, 4.0], 0.0)
                            } else {
                                None
                            },
                            ..Stroke::default()
                        };
                        pm.stroke_path(&p, &paint(color), &stroke, Transform::identity(), None);
                    }
                }
                Item::Polygon { points, fill } => {
                    if let Some(p) = path(points, true) {
                        pm.fill_path(&p, &paint(fill), FillRule::Winding, Transform::identity(), None);
                    }
                }
                Item::Circle {
                    centre,
                    radius,
                    fill,
                    stroke,
                } => {
                    if let Some(p) = PathBuilder::from_circle(centre.0 as f32, centre.1 as f32, *radius as f32) {
                        pm.fill_path(&p, &paint(fill), FillRule::Winding, Transform::identity(), None);
                        if let Some(s) = stroke {
                            let st = Stroke {
                                width: 0.8,
                                ..Stroke::default()
                            };
                            pm.stroke_path(&p, &paint(s), &st, Transform::identity(), None);
                        }
                    }
                }
                Item::Rect {
                    x,
                    y,
                    w,
                    h,
                    fill,
                    stroke,
                } => {
                    if let Some(r) = Rect::from_xywh(*x as f32, *y as f32, *w as f32, *h as f32) {
                        if let Some(f) = fill {
                            pm.fill_rect(r, &paint(f), Transform::identity(), None);
                        }
                        if let Some(s) = stroke {
                            let p = PathBuilder::from_rect(r);
                            pm.stroke_path(&p, &paint(s), &Stroke::default(), Transform::identity(), None);
                        }
                    }
                }
                Item::Text {
                    x,
                    y,
                    text,
                    size,
                    anchor,
                    vertical,
                    color,
                } => draw_text(&mut pm, &font, *x, *y, text, *size, *anchor, *vertical, color),
            }
        }
        pm.encode_png().expect("PNG encoding of a pixmap")
    }
}

/// Width of `text` at `size` px with the embedded font.
pub fn text_width(text: &str, size: f64) -> f64 {
    use ab_glyph::{Font, ScaleFont};
    let font = ab_glyph::FontRef::try_from_slice(FONT).expect("the embedded font parses");
    let sf = font.as_scaled(size as f32);
    text.chars().map(|c| sf.h_advance(sf.glyph_id(c)) as f64).sum()
}

#[allow(clippy::too_many_arguments)]
fn draw_text(
    pm: &mut tiny_skia::Pixmap,
    font: &ab_glyph::FontRef<'_>,
    x: f64,
    y: f64,
    text: &str,
    size: f64,
    anchor: Anchor,
    vertical: bool,
    color: &Color,
) {
    use ab_glyph::{Font, ScaleFont, point};
    let sf = font.as_scaled(size as f32);
    let width = text_width(text, size);
    let start = match anchor {
        Anchor::Start => 0.0,
        Anchor::Middle => -width / 2.0,
        Anchor::End => -width,
    };
    let (w, h) = (pm.width() as i64, pm.height() as i64);
    let data = pm.data_mut();
    let mut pen = start as f32;
    for c in text.chars() {
        let id = sf.glyph_id(c);
        let glyph = id.with_scale_and_position(size as f32, point(pen, 0.0));
        pen += sf.h_advance(id);
        let Some(outline) = font.outline_glyph(glyph) else {
            continue;
        };
        let b = outline.px_bounds();
        outline.draw(|gx, gy, cov| {
            // glyph pixel relative to the text's origin (baseline at 0)
            let (dx, dy) = (b.min.x as f64 + gx as f64, b.min.y as f64 + gy as f64);
            let (px, py) = if vertical { (x + dy, y - dx) } else { (x + dx, y + dy) };
            let (px, py) = (px.round() as i64, py.round() as i64);
            if px < 0 || py < 0 || px >= w || py >= h {
                return;
            }
            let a = (cov * color.a).clamp(0.0, 1.0);
            let i = ((py * w + px) * 4) as usize;
            // premultiplied RGBA over an opaque background
            for (k, ch) in [color.r, color.g, color.b].iter().enumerate() {
                let dst = data[i + k] as f32;
                data[i + k] = (dst * (1.0 - a) + *ch as f32 * a).round() as u8;
            }
            data[i + 3] = 255;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Canvas {
        let mut c = Canvas::new(120, 80);
        c.line(vec![(10.0, 70.0), (110.0, 10.0)], BLACK, 2.0);
        c.push(Item::Circle {
            centre: (60.0, 40.0),
            radius: 5.0,
            fill: Color::rgb(200, 30, 30),
            stroke: None,
        });
        c.text(60.0, 75.0, "x (mm) ± 1°", 10.0, Anchor::Middle);
        c
    }

    #[test]
    fn svg_and_png_are_deterministic_and_draw_something() {
        let (a, b) = (scene(), scene());
        assert_eq!(a.to_svg(), b.to_svg());
        let png = a.to_png();
        assert_eq!(png, b.to_png());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = a.to_svg();
        assert!(
            svg.contains("<polyline points=\"10,70 110,10\"") && svg.contains("x (mm) ± 1°"),
            "{svg}"
        );
        // the circle's centre is red, a corner white
        let pm = tiny_skia::Pixmap::decode_png(&png).unwrap();
        let px = |x: u32, y: u32| pm.pixel(x, y).unwrap();
        assert_eq!((px(60, 40).red(), px(60, 40).green()), (200, 30));
        assert_eq!(px(2, 2).red(), 255);
        // the text left dark pixels along its baseline
        let dark = (30..90).filter(|&x| (66..76).any(|y| px(x, y).red() < 128)).count();
        assert!(dark > 10, "{dark}");
    }

    #[test]
    fn text_widths_grow_with_size_and_length() {
        assert!(text_width("frames", 12.0) > text_width("frame", 12.0));
        assert!((text_width("abc", 24.0) - 2.0 * text_width("abc", 12.0)).abs() < 0.5);
    }
}
