//! The pairs stage's core: the errors of every pair of the object in every frame
//! (METHOD.md section 3), from poses in memory.

use crate::common::frameset::FrameSet;
use crate::common::geometry::Vec3;
use crate::common::metrics::{PairErrors, pair_errors};
use crate::common::object::{MissingStation, Object, Pair};

/// The pair errors of a frame set: `errors[f * n_pairs + k]` for frame `f`, pair `k`.
#[derive(Clone, Debug, PartialEq)]
pub struct PairErrorTable {
    pub pairs: Vec<Pair>,
    /// Frame-set index of each object station (`pairs[k].i` indexes the object).
    pub station_index: Vec<usize>,
    pub n_frames: usize,
    pub errors: Vec<PairErrors>,
    /// Pair midpoints, mm.
    pub midpoint: Vec<Vec3>,
}

impl PairErrorTable {
    pub fn frame(&self, f: usize) -> &[PairErrors] {
        let n = self.pairs.len();
        &self.errors[f * n..(f + 1) * n]
    }
}

/// The errors of every pair of every frame.
pub fn pair_table(object: &Object, frames: &FrameSet) -> Result<PairErrorTable, MissingStation> {
    let map = object.station_map(&frames.stations)?;
    let pairs = object.pairs();
    let mut errors = Vec::with_capacity(frames.len() * pairs.len());
    let mut midpoint = Vec::with_capacity(errors.capacity());
    for f in 0..frames.len() {
        for pr in &pairs {
            let (i, j) = (map[pr.i], map[pr.j]);
            let (pi, pj) = (frames.p[i][f], frames.p[j][f]);
            errors.push(pair_errors(pr, &pi, &frames.q[i][f], &pj, &frames.q[j][f]));
            midpoint.push((pi + pj) / 2.0);
        }
    }
    Ok(PairErrorTable {
        pairs,
        station_index: map,
        n_frames: frames.len(),
        errors,
        midpoint,
    })
}
