//! What a variant's figures show, from which rows (drawing is in [`crate::figures`]):
//!
//! - per variant, `error-vs-distance`: mean pair errors before and after correction per
//!   distance-from-transmitter bin of the pair midpoint (thesis annex V), pooled validation
//!   pairs and calibration pairs, all frames, ± 1 SD over the pairs as a band;
//! - per variant and calibration session, `frames-ID`: every calibration frame's centroid
//!   projected on the frontal (x–z) and lateral (y–z) planes of the transmitter frame,
//!   coloured by the frame's mean distance error before correction; frames above
//!   mean + 1 SD of those errors are ringed (annex VI's outlier map);
//!
//! - per variant, `uncertainty-map`: the correction's own 95 % position bound
//!   (`crate::model::uncertainty`) on the frontal (x–z, through the box's centre in y) and
//!   lateral (y–z, through its centre in x) planes over the calibration box, the
//!   calibration frames' centroids drawn over it, the region within
//!   `stages.summarize.map_bound_mm` outlined.
//!
//! The study's sweep figures are `crate::study_tables::figures`'.

use crate::common::geometry::Vec3;
use crate::figures::canvas::Canvas;
use crate::figures::{
    charts::LinePanel, charts::MapPanel, charts::PALETTE, charts::ScatterPanel, charts::Series, charts::line_chart,
    charts::map_chart, charts::scatter_chart,
};
use crate::model::file::CompiledModel;
use crate::model::uncertainty::Sensor;
use crate::summarize::tables::{POOLED, SummaryRow, mean_sd};

/// `(lower, upper)` of a bin label `"100-200 mm"`.
fn bin_range(label: &str) -> Option<(f64, f64)> {
    let (a, b) = label.trim_end_matches(" mm").split_once('-')?;
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// Error against distance from the transmitter, or `None` without binned rows.
pub fn distance_figure(title: &str, rows: &[SummaryRow]) -> Option<Canvas> {
    // (session, its name in the legend)
    let sessions: Vec<(String, String)> = {
        let mut v: Vec<(String, String)> = Vec::new();
        if rows.iter().any(|r| r.session == POOLED) {
            v.push((POOLED.to_string(), "validation".to_string()));
        }
        for r in rows.iter().filter(|r| r.role == "calibration") {
            if !v.iter().any(|(s, _)| *s == r.session) {
                v.push((r.session.clone(), format!("calibration {}", r.session)));
            }
        }
        v
    };
    let mut panels = Vec::new();
    for (metric, label, unit) in [
        ("distance", "distance error", "mm"),
        ("rotation", "rotation error", "°"),
    ] {
        let mut series = Vec::new();
        for (k, (session, what)) in sessions.iter().enumerate() {
            let pts = |after: bool| -> Vec<(f64, f64, f64)> {
                let mut v: Vec<(f64, f64, f64)> = rows
                    .iter()
                    .filter(|r| {
                        r.session == *session && r.scope == "all" && r.group == "distance_bin" && r.metric == metric
                    })
                    .filter_map(|r| {
                        let (a, b) = bin_range(&r.group_value)?;
                        let s = if after { r.after } else { r.before };
                        Some(((a + b) / 2.0, s.mean, if after { s.sd } else { f64::NAN }))
                    })
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            };
            let color = PALETTE[k % PALETTE.len()];
            let (before, after) = (pts(false), pts(true));
            if after.is_empty() {
                continue;
            }
            series.push(Series {
                name: format!("{what}, before"),
                color,
                points: before,
                dashed: true,
            });
            series.push(Series {
                name: format!("{what}, after ± SD"),
                color,
                points: after,
                dashed: false,
            });
        }
        if series.is_empty() {
            return None;
        }
        panels.push(LinePanel {
            title: label.to_string(),
            y_label: format!("mean {label} ({unit})"),
            series,
        });
    }
    Some(line_chart(
        title,
        "pair midpoint distance from the transmitter (mm)",
        &panels,
        false,
    ))
}

/// One calibration frame: its centroid (mm) and mean distance error before correction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePoint {
    pub centroid: [f64; 3],
    pub error_mm: f64,
}

/// Frames from a pairs table's columns (rows grouped by frame, in order).
pub fn frame_points(frame: &[u64], mid: [&[f64]; 3], distance: &[f64]) -> Vec<FramePoint> {
    let mut out: Vec<FramePoint> = Vec::new();
    let mut i = 0;
    while i < frame.len() {
        let mut j = i;
        while j < frame.len() && frame[j] == frame[i] {
            j += 1;
        }
        let n = (j - i) as f64;
        let c = [0, 1, 2].map(|a| mid[a][i..j].iter().sum::<f64>() / n);
        // the errors that are numbers, summed in order without a vector of them per frame
        let mut count = 0usize;
        let sum: f64 = distance[i..j]
            .iter()
            .copied()
            .filter(|x| !x.is_nan())
            .inspect(|_| count += 1)
            .sum();
        if count > 0 && c.iter().all(|x| x.is_finite()) {
            out.push(FramePoint {
                centroid: c,
                error_mm: sum / count as f64,
            });
        }
        i = j;
    }
    out
}

/// Frames a frames figure draws at most: a scatter of hundreds of thousands of frames is
/// tens of MB and seconds to draw, and shows no more than a few thousand do.
pub const FIGURE_FRAMES: usize = 5000;

/// Seed of the frames figures' subsample (a constant: the figure of a session is the same
/// run after run, and says which subsample it shows).
pub const FIGURE_SEED: u64 = 0x05ee_df16;

/// The frames of a frames figure: every frame's error (the colour scale and the outlier
/// threshold are those of all the frames) and the points drawn, every frame or, beyond
/// [`FIGURE_FRAMES`], a seeded random subsample of about that many.
pub struct FrameSample {
    pub errors: Vec<f64>,
    pub shown: Vec<FramePoint>,
    /// The chance of a frame to be drawn.
    keep: f64,
    rng: crate::common::random::Rng,
}

impl FrameSample {
    /// A sample of a session of at most `frames` frames (pushed in order).
    pub fn new(frames: usize) -> FrameSample {
        FrameSample {
            errors: Vec::new(),
            shown: Vec::new(),
            keep: if frames <= FIGURE_FRAMES {
                1.0
            } else {
                FIGURE_FRAMES as f64 / frames as f64
            },
            rng: crate::common::random::Rng::new(FIGURE_SEED),
        }
    }

    /// Every point of a whole session.
    pub fn of(points: &[FramePoint]) -> FrameSample {
        let mut s = FrameSample::new(points.len());
        s.extend(points);
        s
    }

    /// The session's next frames.
    pub fn extend(&mut self, points: &[FramePoint]) {
        for p in points {
            self.errors.push(p.error_mm);
            if self.keep >= 1.0 || self.rng.uniform() < self.keep {
                self.shown.push(*p);
            }
        }
    }

    /// Whether only some frames are drawn.
    pub fn subsampled(&self) -> bool {
        self.shown.len() < self.errors.len()
    }
}

/// The calibration frames on the frontal and lateral planes, coloured by `what` (a mean
/// error before correction, mm), outliers (above mean + 1 SD of every frame's, annex VI)
/// ringed; a subsample says so in the caption.
pub fn frames_figure(title: &str, what: &str, frames: &FrameSample) -> Option<Canvas> {
    if frames.errors.is_empty() {
        return None;
    }
    let errors = &frames.errors;
    let (m, sd) = mean_sd(errors);
    let threshold = m + if sd.is_finite() { sd } else { 0.0 };
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let vmax = sorted[((sorted.len() - 1) as f64 * 0.99) as usize].max(1e-9);
    let outliers = errors.iter().filter(|e| **e > threshold).count();
    let panel = |t: &str, a: usize, xl: &str| ScatterPanel {
        title: t.to_string(),
        x_label: xl.to_string(),
        y_label: "z (mm)".to_string(),
        points: frames
            .shown
            .iter()
            .map(|f| (f.centroid[a], f.centroid[2], f.error_mm, f.error_mm > threshold))
            .collect(),
    };
    let shown = if frames.subsampled() {
        format!(
            "{} of {} frames drawn (a random subsample, seed {FIGURE_SEED:#x})",
            frames.shown.len(),
            errors.len()
        )
    } else {
        format!("{} frames", errors.len())
    };
    Some(scatter_chart(
        title,
        what,
        &[panel("frontal plane", 0, "x (mm)"), panel("lateral plane", 1, "y (mm)")],
        vmax,
        &format!(
            "{shown}; ringed: {outliers} above mean + 1 SD = {threshold:.2} mm; colours clipped at the 99th percentile ({vmax:.2} mm); transmitter frame"
        ),
    ))
}

/// Cells along each axis of the uncertainty map.
const MAP_CELLS: usize = 40;

/// The uncertainty map of a model (`None` without a covariance), the calibration frames'
/// centroids `points` drawn over it, the region within `level` mm outlined.
pub fn uncertainty_figure(title: &str, model: &CompiledModel, points: &[FramePoint], level: f64) -> Option<Canvas> {
    if !model.uncertainty.as_ref().is_some_and(|u| u.has_covariance()) {
        return None;
    }
    let zones = &model.model.zones;
    let lo = [0, 1, 2].map(|a| zones.iter().map(|z| z.box_min_mm[a]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1, 2].map(|a| zones.iter().map(|z| z.box_max_mm[a]).fold(f64::NEG_INFINITY, f64::max));
    let centre = [0, 1, 2].map(|a| (lo[a] + hi[a]) / 2.0);
    let (mut phi, mut sensor) = (vec![0.0; model.basis.len()], Sensor::default());
    let mut panel = |t: &str, a: usize, xl: &str| {
        let cell = ((hi[a] - lo[a]) / MAP_CELLS as f64, (hi[2] - lo[2]) / MAP_CELLS as f64);
        let mut values = Vec::with_capacity(MAP_CELLS * MAP_CELLS);
        for j in 0..MAP_CELLS {
            for i in 0..MAP_CELLS {
                let mut p = centre;
                p[a] = lo[a] + (i as f64 + 0.5) * cell.0;
                p[2] = lo[2] + (j as f64 + 0.5) * cell.1;
                let p = Vec3::new(p[0], p[1], p[2]);
                values.push(model.record_bounds(model.zone(&p), &p, &mut phi, &mut sensor).0);
            }
        }
        MapPanel {
            title: t.to_string(),
            x_label: xl.to_string(),
            y_label: "z (mm)".to_string(),
            origin: (lo[a], lo[2]),
            cell,
            size: (MAP_CELLS, MAP_CELLS),
            values,
            points: points.iter().map(|f| (f.centroid[a], f.centroid[2])).collect(),
            level,
        }
    };
    let panels = [
        panel(&format!("frontal plane (y = {:.0} mm)", centre[1]), 0, "x (mm)"),
        panel(&format!("lateral plane (x = {:.0} mm)", centre[0]), 1, "y (mm)"),
    ];
    let mut all: Vec<f64> = panels
        .iter()
        .flat_map(|p| p.values.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    if all.is_empty() {
        return None;
    }
    all.sort_by(f64::total_cmp);
    let vmax = all[((all.len() - 1) as f64 * 0.95) as usize].max(2.0 * level);
    let within = all.iter().filter(|v| **v <= level).count() as f64 / all.len() as f64;
    Some(map_chart(
        title,
        "95 % bound of the correction's own position error (mm)",
        &panels,
        vmax,
        &format!(
            "over the calibration box; outlined: within {level} mm ({:.0} % of the planes' cells); dots: {} calibration frames' centroids; colours clipped at {vmax:.2} mm",
            100.0 * within,
            points.len()
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_grouped_and_averaged() {
        let frame = [1, 1, 2, 2];
        let (x, y, z) = ([0.0, 2.0, 4.0, 6.0], [1.0, 1.0, 1.0, 1.0], [0.0; 4]);
        let d = [1.0, 3.0, f64::NAN, 5.0];
        let f = frame_points(&frame, [&x, &y, &z], &d);
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].centroid, [1.0, 1.0, 0.0]);
        assert_eq!(f[0].error_mm, 2.0);
        assert_eq!(f[1].error_mm, 5.0);
        assert_eq!(bin_range("100-200 mm"), Some((100.0, 200.0)));
    }

    #[test]
    fn long_sessions_are_drawn_as_a_seeded_subsample_of_stated_size() {
        let points: Vec<FramePoint> = (0..200_000)
            .map(|i| FramePoint {
                centroid: [i as f64, 0.0, 1.0],
                error_mm: (i % 97) as f64,
            })
            .collect();
        let mut s = FrameSample::new(points.len());
        for chunk in points.chunks(7777) {
            s.extend(chunk);
        }
        assert_eq!(s.errors.len(), 200_000);
        assert!(s.subsampled());
        assert!((4500..5500).contains(&s.shown.len()), "{}", s.shown.len());
        let again = FrameSample::of(&points);
        assert_eq!(again.shown, s.shown);
        let c = frames_figure("t", "e", &s).unwrap();
        let svg = c.to_svg();
        assert!(svg.len() < 2_000_000, "{} bytes", svg.len());
        assert!(svg.contains(&format!("{} of 200000 frames drawn", s.shown.len())));
        let short = FrameSample::of(&points[..100]);
        assert_eq!(short.shown.len(), 100);
        assert!(!short.subsampled());
    }
}
