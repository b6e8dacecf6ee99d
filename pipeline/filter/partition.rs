//! The `partition` stage (METHOD.md section 7): concentric zones by distance from the
//! transmitter, each with its own polynomials.
//!
//! Zone `k` holds the distances `[b_{k−1}, b_k)` for the ascending boundaries `b` (zone 0
//! starts at 0, the last has no upper bound). A sensor belongs to the zone its measured
//! position falls in; a frame whose sensors fall in different zones *straddles*. With
//! `straddling: joint` (the default) such frames are kept and tie the zones together in
//! one fit; with `drop` they are removed, as the thesis did, and each zone is fitted alone.

use crate::common::frameset::FrameSet;

/// What to do with frames whose sensors fall in different zones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Straddling {
    /// Keep them: all zones are fitted together, the straddling pairs fixing the offsets
    /// between zones (no jump at the boundary).
    Joint,
    /// Drop them and fit each zone alone (the thesis; the correction can jump at the boundary).
    Drop,
}

impl Straddling {
    pub fn name(self) -> &'static str {
        match self {
            Straddling::Joint => "joint",
            Straddling::Drop => "drop",
        }
    }
}

/// The zones of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Zones {
    /// Ascending boundaries, mm (empty: one zone).
    pub boundaries_mm: Vec<f64>,
}

impl Zones {
    pub fn one() -> Zones {
        Zones {
            boundaries_mm: Vec::new(),
        }
    }

    pub fn count(&self) -> usize {
        self.boundaries_mm.len() + 1
    }

    /// The zone of a distance from the transmitter.
    #[inline]
    pub fn of(&self, r_mm: f64) -> usize {
        self.boundaries_mm.partition_point(|&b| b <= r_mm)
    }

    /// `[lower, upper)` of zone `k`, mm (`None` for no upper bound).
    pub fn range(&self, k: usize) -> (f64, Option<f64>) {
        let lo = if k == 0 { 0.0 } else { self.boundaries_mm[k - 1] };
        (lo, self.boundaries_mm.get(k).copied())
    }

    /// A label such as `0–400 mm` or `400 mm+`.
    pub fn label(&self, k: usize) -> String {
        match self.range(k) {
            (lo, Some(hi)) => format!("{lo:.0}–{hi:.0} mm"),
            (lo, None) => format!("{lo:.0} mm+"),
        }
    }
}

/// `labels[k][f]`: the zone of station `k` in frame `f`.
pub fn labels(frames: &FrameSet, zones: &Zones) -> Vec<Vec<usize>> {
    frames
        .p
        .iter()
        .map(|ps| ps.iter().map(|p| zones.of(p.norm())).collect())
        .collect()
}

/// Whether frame `f` has sensors in different zones.
pub fn straddles(labels: &[Vec<usize>], f: usize) -> bool {
    labels.iter().any(|l| l[f] != labels[0][f])
}

/// The zone of frame `f` as a whole: that of its centroid.
pub fn frame_zone(frames: &FrameSet, zones: &Zones, f: usize) -> usize {
    let c = frames.p.iter().map(|ps| ps[f]).sum::<crate::common::geometry::Vec3>() / frames.p.len() as f64;
    zones.of(c.norm())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zones_by_distance() {
        let z = Zones {
            boundaries_mm: vec![400.0, 600.0],
        };
        assert_eq!(z.count(), 3);
        assert_eq!((z.of(0.0), z.of(399.9), z.of(400.0), z.of(650.0)), (0, 0, 1, 2));
        assert_eq!(z.label(0), "0–400 mm");
        assert_eq!(z.label(2), "600 mm+");
        assert_eq!(Zones::one().of(1e9), 0);
    }
}
