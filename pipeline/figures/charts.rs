//! The chart types: line charts with SD bands (one panel per metric) and scatter
//! projections with a colour bar, laid out on a [`Canvas`], and writing a figure as SVG
//! and PNG.

use crate::figures::canvas::{Anchor, BLACK, Canvas, Color, GREY, Item, LIGHT, text_width};

/// Okabe–Ito colours.
/// The dashed "before correction" lines.
pub const GREYISH: Color = Color::rgb(110, 110, 110);

pub const PALETTE: [Color; 7] = [
    Color::rgb(0, 114, 178),
    Color::rgb(213, 94, 0),
    Color::rgb(0, 158, 115),
    Color::rgb(204, 121, 167),
    Color::rgb(230, 159, 0),
    Color::rgb(86, 180, 233),
    Color::rgb(0, 0, 0),
];

/// One line: points `(x, y, sd)`; a band of ±sd is drawn where `sd` is finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    pub color: Color,
    pub points: Vec<(f64, f64, f64)>,
    pub dashed: bool,
}

/// One panel of a line chart.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePanel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

/// A value axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn new(values: impl Iterator<Item = f64>, log: bool, zero: bool) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if log {
            let (a, b) = (lo.log10().floor(), hi.log10().ceil());
            return Axis {
                lo: 10f64.powf(a),
                hi: 10f64.powf(b.max(a + 1.0)),
                log,
            };
        }
        if zero {
            lo = lo.min(0.0);
        }
        if hi - lo < 1e-12 {
            hi = lo + 1.0;
        }
        let step = nice_step((hi - lo) / 5.0);
        Axis {
            lo: (lo / step).floor() * step,
            hi: (hi / step).ceil() * step,
            log,
        }
    }

    /// Position in [0, 1].
    fn frac(&self, v: f64) -> f64 {
        if self.log {
            (v.max(self.lo * 1e-3).log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    fn ticks(&self) -> Vec<f64> {
        if self.log {
            let (a, b) = (self.lo.log10().round() as i32, self.hi.log10().round() as i32);
            return (a..=b).map(|e| 10f64.powi(e)).collect();
        }
        let step = nice_step((self.hi - self.lo) / 5.0);
        let first = (self.lo / step - 1e-9).ceil() as i64;
        let last = (self.hi / step + 1e-9).floor() as i64;
        (first..=last).map(|i| i as f64 * step).collect()
    }
}

fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    }
}

/// A tick label: integers plainly, otherwise with up to 3 significant decimals.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{}", v.round() as i64);
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A plotting rectangle on the canvas.
#[derive(Clone, Copy, Debug)]
struct Frame {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
    ax: Axis,
    ay: Axis,
}

impl Frame {
    fn px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.x + self.ax.frac(x) * self.w,
            self.y + (1.0 - self.ay.frac(y)) * self.h,
        )
    }

    /// Grid, ticks, tick labels and axis labels.
    fn draw_axes(&self, c: &mut Canvas, x_label: &str, y_label: &str) {
        for t in self.ax.ticks() {
            let (px, _) = self.px(t, self.ay.lo);
            c.line(vec![(px, self.y), (px, self.y + self.h)], LIGHT, 1.0);
            c.line(vec![(px, self.y + self.h), (px, self.y + self.h + 5.0)], BLACK, 1.0);
            c.text(px, self.y + self.h + 19.0, tick_label(t), 13.0, Anchor::Middle);
        }
        for t in self.ay.ticks() {
            let (_, py) = self.px(self.ax.lo, t);
            c.line(vec![(self.x, py), (self.x + self.w, py)], LIGHT, 1.0);
            c.line(vec![(self.x - 5.0, py), (self.x, py)], BLACK, 1.0);
            c.text(self.x - 8.0, py + 4.5, tick_label(t), 13.0, Anchor::End);
        }
        c.push(Item::Rect {
            x: self.x,
            y: self.y,
            w: self.w,
            h: self.h,
            fill: None,
            stroke: Some(BLACK),
        });
        c.text(
            self.x + self.w / 2.0,
            self.y + self.h + 40.0,
            x_label,
            14.0,
            Anchor::Middle,
        );
        let label_width = self
            .ay
            .ticks()
            .iter()
            .map(|t| text_width(&tick_label(*t), 13.0))
            .fold(0.0, f64::max);
        c.push(Item::Text {
            x: self.x - 16.0 - label_width,
            y: self.y + self.h / 2.0,
            text: y_label.to_string(),
            size: 14.0,
            anchor: Anchor::Middle,
            vertical: true,
            color: BLACK,
        });
    }
}

const PANEL_W: f64 = 450.0;
const HEIGHT: f64 = 420.0;
const TOP: f64 = 56.0;
const LEFT: f64 = 78.0;

/// Line charts side by side sharing an x axis label; `log_x` for wide ranges (frame
/// counts from 5 to 10,000); the y axes start at 0.
pub fn line_chart(title: &str, x_label: &str, panels: &[LinePanel], log_x: bool) -> Canvas {
    let legend_rows = panels.first().map_or(0, |p| p.series.len()).div_ceil(3);
    let height = HEIGHT + 22.0 * legend_rows as f64;
    let mut c = Canvas::new((PANEL_W * panels.len() as f64) as u32, height as u32);
    c.text(c.width as f64 / 2.0, 24.0, title, 15.0, Anchor::Middle);
    let xs = || {
        panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)))
    };
    let ax = Axis::new(xs(), log_x, false);
    for (k, p) in panels.iter().enumerate() {
        let ys = p
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|q| q.1 + if q.2.is_finite() { q.2 } else { 0.0 }));
        let ay = Axis::new(ys, false, true);
        let f = Frame {
            x: PANEL_W * k as f64 + LEFT,
            y: TOP,
            w: PANEL_W - LEFT - 22.0,
            h: HEIGHT - TOP - 70.0,
            ax,
            ay,
        };
        f.draw_axes(&mut c, x_label, &p.y_label);
        c.text(f.x + f.w / 2.0, f.y - 8.0, &p.title, 14.0, Anchor::Middle);
        for s in &p.series {
            let band: Vec<&(f64, f64, f64)> = s.points.iter().filter(|q| q.2.is_finite()).collect();
            if band.len() > 1 {
                let mut poly: Vec<(f64, f64)> = band.iter().map(|q| f.px(q.0, q.1 + q.2)).collect();
                poly.extend(band.iter().rev().map(|q| f.px(q.0, (q.1 - q.2).max(f.ay.lo))));
                c.push(Item::Polygon {
                    points: poly,
                    fill: s.color.alpha(0.18),
                });
            }
            let pts: Vec<(f64, f64)> = s.points.iter().map(|q| f.px(q.0, q.1)).collect();
            c.push(Item::Polyline {
                points: pts.clone(),
                color: s.color,
                width: 2.0,
                dashed: s.dashed,
            });
            for p in pts {
                c.push(Item::Circle {
                    centre: p,
                    radius: 3.0,
                    fill: s.color,
                    stroke: None,
                });
            }
        }
    }
    // legend, under the panels
    if let Some(p) = panels.first() {
        for (i, s) in p.series.iter().enumerate() {
            let (row, col) = (i / 3, i % 3);
            let x = 30.0 + col as f64 * (c.width as f64 - 60.0) / 3.0;
            let y = HEIGHT + 6.0 + 22.0 * row as f64;
            c.push(Item::Polyline {
                points: vec![(x, y - 4.0), (x + 26.0, y - 4.0)],
                color: s.color,
                width: 2.0,
                dashed: s.dashed,
            });
            c.text(x + 32.0, y, &s.name, 13.0, Anchor::Start);
        }
    }
    c
}

/// A viridis-like ramp: `t` in [0, 1].
pub fn ramp(t: f64) -> Color {
    const STOPS: [(u8, u8, u8); 5] = [
        (68, 1, 84),
        (59, 82, 139),
        (33, 145, 140),
        (94, 201, 98),
        (253, 231, 37),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + f * (y as f64 - x as f64)).round() as u8;
    Color::rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// One scatter panel: `(x, y, value, highlighted)` points.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatterPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub points: Vec<(f64, f64, f64, bool)>,
}

/// Panel `k`'s frame for a projection of points spanning `xs` and `ys`: equal scales on
/// both axes, centred.
fn projection(k: usize, xs: impl Iterator<Item = f64>, ys: impl Iterator<Item = f64>) -> Frame {
    let ax0 = Axis::new(xs, false, false);
    let ay0 = Axis::new(ys, false, false);
    let (w, h) = (PANEL_W - LEFT - 22.0, HEIGHT - TOP - 70.0);
    let scale = ((ax0.hi - ax0.lo) / w).max((ay0.hi - ay0.lo) / h);
    let (cx, cy) = ((ax0.hi + ax0.lo) / 2.0, (ay0.hi + ay0.lo) / 2.0);
    Frame {
        x: PANEL_W * k as f64 + LEFT,
        y: TOP,
        w,
        h,
        ax: Axis {
            lo: cx - scale * w / 2.0,
            hi: cx + scale * w / 2.0,
            log: false,
        },
        ay: Axis {
            lo: cy - scale * h / 2.0,
            hi: cy + scale * h / 2.0,
            log: false,
        },
    }
}

/// The colour bar (0 to `vmax`, labelled) right of `panels` panels, and the note below.
fn colour_bar(c: &mut Canvas, panels: usize, vmax: f64, value_label: &str, note: &str) {
    let (bx, by, bh) = (PANEL_W * panels as f64 + 14.0, TOP, HEIGHT - TOP - 70.0);
    let steps = 40;
    for i in 0..steps {
        let t0 = i as f64 / steps as f64;
        c.push(Item::Rect {
            x: bx,
            y: by + bh * (1.0 - t0 - 1.0 / steps as f64),
            w: 16.0,
            h: bh / steps as f64 + 0.5,
            fill: Some(ramp(t0 + 0.5 / steps as f64)),
            stroke: None,
        });
    }
    c.push(Item::Rect {
        x: bx,
        y: by,
        w: 16.0,
        h: bh,
        fill: None,
        stroke: Some(GREY),
    });
    let a = Axis {
        lo: 0.0,
        hi: vmax,
        log: false,
    };
    for t in a.ticks().into_iter().filter(|t| *t <= vmax * (1.0 + 1e-9)) {
        let y = by + bh * (1.0 - t / vmax);
        c.text(bx + 20.0, y + 4.5, tick_label(t), 12.0, Anchor::Start);
    }
    c.push(Item::Text {
        x: bx + 70.0,
        y: by + bh / 2.0,
        text: value_label.to_string(),
        size: 13.0,
        anchor: Anchor::Middle,
        vertical: true,
        color: BLACK,
    });
    c.text(14.0, HEIGHT, note, 12.0, Anchor::Start);
}

/// Scatter panels side by side, coloured by value on a shared scale (0 to `vmax`), with a
/// colour bar; highlighted points are drawn larger with a black ring (outliers).
pub fn scatter_chart(title: &str, value_label: &str, panels: &[ScatterPanel], vmax: f64, note: &str) -> Canvas {
    let bar = 90.0;
    let mut c = Canvas::new((PANEL_W * panels.len() as f64 + bar) as u32, (HEIGHT + 10.0) as u32);
    c.text((c.width as f64 - bar) / 2.0, 24.0, title, 15.0, Anchor::Middle);
    for (k, p) in panels.iter().enumerate() {
        let f = projection(k, p.points.iter().map(|q| q.0), p.points.iter().map(|q| q.1));
        f.draw_axes(&mut c, &p.x_label, &p.y_label);
        c.text(f.x + f.w / 2.0, f.y - 8.0, &p.title, 14.0, Anchor::Middle);
        // ordinary points first, by increasing value, so that large errors stay visible
        let mut order: Vec<usize> = (0..p.points.len()).collect();
        order.sort_by(|&a, &b| {
            let (qa, qb) = (&p.points[a], &p.points[b]);
            (qa.3, qa.2)
                .partial_cmp(&(qb.3, qb.2))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        for i in order {
            let (x, y, v, hi) = p.points[i];
            c.push(Item::Circle {
                centre: f.px(x, y),
                radius: if hi { 3.2 } else { 1.8 },
                fill: ramp(v / vmax),
                stroke: hi.then_some(BLACK),
            });
        }
    }
    colour_bar(&mut c, panels.len(), vmax, value_label, note);
    c
}

/// One map panel: values on a regular grid of cells (`nx × ny`, x fastest, cell `(i, j)`
/// spanning `x0 + i dx … x0 + (i + 1) dx`), points drawn over it, and the cells at or
/// below `level` outlined.
#[derive(Clone, Debug, PartialEq)]
pub struct MapPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub origin: (f64, f64),
    pub cell: (f64, f64),
    pub size: (usize, usize),
    pub values: Vec<f64>,
    pub points: Vec<(f64, f64)>,
    pub level: f64,
}

/// Map panels side by side on a shared colour scale (0 to `vmax`; NaN cells left white),
/// the points as small dark dots, the region within `level` outlined in black.
pub fn map_chart(title: &str, value_label: &str, panels: &[MapPanel], vmax: f64, note: &str) -> Canvas {
    let bar = 90.0;
    let mut c = Canvas::new((PANEL_W * panels.len() as f64 + bar) as u32, (HEIGHT + 10.0) as u32);
    c.text((c.width as f64 - bar) / 2.0, 24.0, title, 15.0, Anchor::Middle);
    for (k, p) in panels.iter().enumerate() {
        let (nx, ny) = p.size;
        let xs = [p.origin.0, p.origin.0 + nx as f64 * p.cell.0];
        let ys = [p.origin.1, p.origin.1 + ny as f64 * p.cell.1];
        let f = projection(k, xs.into_iter(), ys.into_iter());
        let at = |i: usize, j: usize| p.values[j * nx + i];
        for j in 0..ny {
            for i in 0..nx {
                let v = at(i, j);
                if !v.is_finite() {
                    continue;
                }
                let (x, y) = (p.origin.0 + i as f64 * p.cell.0, p.origin.1 + (j + 1) as f64 * p.cell.1);
                let (px, py) = f.px(x, y);
                let (qx, qy) = f.px(x + p.cell.0, y - p.cell.1);
                c.push(Item::Rect {
                    x: px,
                    y: py,
                    w: qx - px + 0.4,
                    h: qy - py + 0.4,
                    fill: Some(ramp(v / vmax)),
                    stroke: None,
                });
            }
        }
        for &(x, y) in &p.points {
            c.push(Item::Circle {
                centre: f.px(x, y),
                radius: 0.9,
                fill: BLACK.alpha(0.35),
                stroke: None,
            });
        }
        // the outline: cell edges between a cell within the level and one beyond it (or
        // the grid's edge)
        let within = |i: isize, j: isize| {
            i >= 0 && j >= 0 && (i as usize) < nx && (j as usize) < ny && at(i as usize, j as usize) <= p.level
        };
        for j in 0..ny as isize {
            for i in 0..nx as isize {
                if !within(i, j) {
                    continue;
                }
                let (x0, y0) = (p.origin.0 + i as f64 * p.cell.0, p.origin.1 + j as f64 * p.cell.1);
                let (x1, y1) = (x0 + p.cell.0, y0 + p.cell.1);
                for (di, dj, a, b) in [
                    (-1, 0, (x0, y0), (x0, y1)),
                    (1, 0, (x1, y0), (x1, y1)),
                    (0, -1, (x0, y0), (x1, y0)),
                    (0, 1, (x0, y1), (x1, y1)),
                ] {
                    if !within(i + di, j + dj) {
                        c.line(vec![f.px(a.0, a.1), f.px(b.0, b.1)], BLACK, 1.6);
                    }
                }
            }
        }
        f.draw_axes(&mut c, &p.x_label, &p.y_label);
        c.text(f.x + f.w / 2.0, f.y - 8.0, &p.title, 14.0, Anchor::Middle);
    }
    colour_bar(&mut c, panels.len(), vmax, value_label, note);
    c
}

/// Writes `stem.svg` and `stem.png` atomically.
pub fn write(c: &Canvas, stem: &std::path::Path) -> std::io::Result<()> {
    render(c).write(stem)
}

/// A figure drawn, not yet written: its SVG and PNG bytes.
pub struct Rendered {
    svg: String,
    png: Vec<u8>,
}

/// Draws `c` as SVG and PNG, in memory: figures are drawn on any thread, and written by
/// [`Rendered::write`] on the task's own (where its outputs are recorded for its stamp,
/// `io::atomic::record`).
pub fn render(c: &Canvas) -> Rendered {
    Rendered {
        svg: c.to_svg(),
        png: c.to_png(),
    }
}

impl Rendered {
    /// Writes `STEM.svg` and `STEM.png`, atomically.
    pub fn write(&self, stem: &std::path::Path) -> std::io::Result<()> {
        crate::io::atomic::write_atomic(&stem.with_extension("svg"), self.svg.as_bytes())?;
        crate::io::atomic::write_atomic(&stem.with_extension("png"), &self.png)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_have_nice_ticks() {
        let a = Axis::new([0.13, 4.7].into_iter(), false, true);
        assert_eq!((a.lo, a.hi), (0.0, 5.0));
        assert_eq!(a.ticks(), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let l = Axis::new([5.0, 10562.0].into_iter(), true, false);
        assert_eq!(l.ticks(), [1.0, 10.0, 100.0, 1000.0, 10000.0, 100000.0]);
        assert!((l.frac(100.0) - 0.4).abs() < 1e-12);
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(1000.0), "1000");
        assert_eq!(tick_label(0.1 + 0.2), "0.3");
    }

    #[test]
    fn ramp_runs_from_dark_to_light() {
        assert_eq!(ramp(0.0), Color::rgb(68, 1, 84));
        assert_eq!(ramp(1.0), Color::rgb(253, 231, 37));
        assert_eq!(ramp(f64::NAN), ramp(0.0));
    }

    #[test]
    fn a_line_chart_has_its_labels_and_bands() {
        let s = Series {
            name: "after".into(),
            color: PALETTE[0],
            points: vec![(5.0, 3.0, 1.0), (50.0, 1.0, 0.2), (500.0, 0.6, 0.1)],
            dashed: false,
        };
        let p = LinePanel {
            title: "distance".into(),
            y_label: "distance error (mm)".into(),
            series: vec![s],
        };
        let c = line_chart("t", "calibration frames", &[p.clone(), p], true);
        let svg = c.to_svg();
        assert!(svg.contains("calibration frames") && svg.contains("distance error (mm)"));
        assert_eq!(svg.matches("<polygon").count(), 2, "one band per panel");
        assert_eq!(c.width, 900);
    }
}
