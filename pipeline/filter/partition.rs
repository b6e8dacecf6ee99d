//! The `partition` stage (METHOD.md section 7): concentric zones by distance from the
//! transmitter, each with its own polynomials.
//!
//! Zone `k` holds the distances `[b_{k−1}, b_k)` for the ascending boundaries `b` (zone 0
//! starts at 0, the last has no upper bound). A sensor belongs to the zone its measured
//! position falls in; a frame whose sensors fall in different zones *straddles*. With
//! `straddling: joint` (the default) such frames are kept and tie the zones together in
//! one fit; with `drop` they are removed, as the thesis did, and each zone is fitted alone.

use crate::common::frameset::FrameSet;
use crate::common::zones::Zones;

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
