//! Where the calibration data was (issue 13): the calibration sensors' positions as
//! occupied cubic cells ([`Coverage`], stored in `model.json`), the cells within a
//! distance of them ([`Reach`]: what `extrapolated` means), and the distance of any
//! position to the nearest occupied cell ([`DistanceField`], on a coarser [`Grid`]: what
//! the bounds' widening beyond the data is looked up by, `model::uncertainty::Widening`).
//! Distances are between cell centres, exact (the separable Euclidean distance transform
//! of Felzenszwalb and Huttenlocher, [`squared_distances`]).

use std::sync::{Arc, Mutex};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::Vec3;

/// The calibration sensors' positions as occupied cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Coverage {
    /// Cell edge, mm.
    pub cell_mm: f64,
    /// The low corner of cell (0, 0, 0), mm (a multiple of `cell_mm`).
    pub origin_mm: [f64; 3],
    /// Cells along x, y, z.
    pub dims: [usize; 3],
    /// Occupied cells.
    pub occupied: usize,
    /// Bitset of the cells (x fastest, then y, then z; bit `i % 8` of byte `i / 8`),
    /// zstd-compressed, base64.
    pub cells: String,
}

impl Coverage {
    /// The occupied cells of these positions (cells of `cell_mm` on a grid through 0).
    pub fn of(positions: &[Vec3], cell_mm: f64) -> Coverage {
        let finite: Vec<&Vec3> = positions.iter().filter(|p| p.iter().all(|x| x.is_finite())).collect();
        if finite.is_empty() {
            return Coverage {
                cell_mm,
                origin_mm: [0.0; 3],
                dims: [0; 3],
                occupied: 0,
                cells: crate::common::base64::encode(&zstd::encode_all(&[][..], 19).unwrap_or_default()),
            };
        }
        let lo = [0, 1, 2].map(|a| {
            finite
                .iter()
                .map(|p| (p[a] / cell_mm).floor())
                .fold(f64::INFINITY, f64::min)
        });
        let hi = [0, 1, 2].map(|a| {
            finite
                .iter()
                .map(|p| (p[a] / cell_mm).floor())
                .fold(f64::NEG_INFINITY, f64::max)
        });
        let dims = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
        let mut bits = vec![0u8; (dims[0] * dims[1] * dims[2]).div_ceil(8)];
        for p in finite {
            let c = [0, 1, 2].map(|a| ((p[a] / cell_mm).floor() - lo[a]) as usize);
            let i = c[0] + dims[0] * (c[1] + dims[1] * c[2]);
            bits[i / 8] |= 1 << (i % 8);
        }
        let occupied = bits.iter().map(|b| b.count_ones() as usize).sum();
        Coverage {
            cell_mm,
            origin_mm: lo.map(|l| l * cell_mm),
            dims,
            occupied,
            cells: crate::common::base64::encode(&zstd::encode_all(&bits[..], 9).unwrap_or_default()),
        }
    }

    /// The decoded bitset (checked against the dimensions).
    pub fn bits(&self) -> Result<Vec<u8>, CellsError> {
        let n = self.dims.iter().product::<usize>();
        let bad = || CellsError(n);
        let packed = crate::common::base64::decode(&self.cells).ok_or_else(bad)?;
        let bits = zstd::decode_all(&packed[..]).map_err(|_| bad())?;
        if bits.len() != n.div_ceil(8) {
            return Err(bad());
        }
        Ok(bits)
    }

    /// Which cells have an occupied cell's centre within `reach_mm` of their own centre:
    /// the occupied cells dilated by a ball of that radius, once (distances are measured
    /// between cell centres, to the cell's resolution).
    pub fn reach(&self, reach_mm: f64) -> Result<Reach, CellsError> {
        let bits = self.bits()?;
        let cell = self.cell_mm;
        let pad = (reach_mm / cell).ceil().max(0.0) as usize;
        let dims = self.dims.map(|d| d + 2 * pad);
        let mut out = vec![false; dims[0] * dims[1] * dims[2]];
        // the ball's rows: for each (dy, dz) whose disc holds a centre within reach, the
        // largest |dx| that does (the condition falls with |dx|, so the row is an interval)
        let r2 = (reach_mm / cell).powi(2);
        let p = pad as i64;
        let within = |dx: i64, dy: i64, dz: i64| ((dx * dx + dy * dy + dz * dz) as f64) <= r2 + 1e-9;
        let mut rows = Vec::new();
        for dz in -p..=p {
            for dy in -p..=p {
                if let Some(w) = (0..=p).rev().find(|&dx| within(dx, dy, dz)) {
                    rows.push((dy, dz, w));
                }
            }
        }
        // each run `a..=b` of occupied cells along x, widened by each of the ball's rows:
        // the union of the balls of its cells, `a - w ..= b + w` in that row (a ball per
        // cell wrote 27 M cells for the 222,818 of the end-to-end bench's calibration)
        let [nx, ny, nz] = self.dims;
        let occupied = |i: usize| bits[i / 8] >> (i % 8) & 1 == 1;
        for z in 0..nz {
            for y in 0..ny {
                let row = nx * (y + ny * z);
                let mut x = 0;
                while x < nx {
                    if !occupied(row + x) {
                        x += 1;
                        continue;
                    }
                    let a = x;
                    while x < nx && occupied(row + x) {
                        x += 1;
                    }
                    let b = x - 1;
                    for &(dy, dz, w) in &rows {
                        let (ty, tz) = ((y as i64 + p + dy) as usize, (z as i64 + p + dz) as usize);
                        let base = dims[0] * (ty + dims[1] * tz);
                        let (lo, hi) = ((a as i64 + p - w) as usize, (b as i64 + p + w) as usize);
                        out[base + lo..=base + hi].fill(true);
                    }
                }
            }
        }
        Ok(Reach {
            origin: [0, 1, 2].map(|a| self.origin_mm[a] - pad as f64 * cell),
            cell,
            dims,
            within: out,
        })
    }

    /// [`Self::reach`], made once per process for a coverage and distance (a variant's
    /// apply tasks share it: it is a pure function of them, so sharing changes no output).
    pub fn shared_reach(&self, reach_mm: f64) -> Result<Arc<Reach>, CellsError> {
        static MADE: Shared<Reach> = Mutex::new(Vec::new());
        shared(&MADE, self.key("reach", reach_mm, 0.0), || self.reach(reach_mm))
    }

    /// [`Self::distances`], made once per process for a coverage and grid.
    pub fn shared_distances(&self, cell_mm: f64, cap_mm: f64) -> Result<Arc<DistanceField>, CellsError> {
        static MADE: Shared<DistanceField> = Mutex::new(Vec::new());
        shared(&MADE, self.key("distances", cell_mm, cap_mm), || {
            self.distances(cell_mm, cap_mm)
        })
    }

    fn key(&self, what: &str, a: f64, b: f64) -> [u8; 32] {
        let text = format!(
            "{what} {a} {b} {} {:?} {:?} {}",
            self.cell_mm, self.origin_mm, self.dims, self.cells
        );
        *blake3::hash(text.as_bytes()).as_bytes()
    }

    /// The distance field of the occupied cells on a grid of `cell_mm` (a multiple of
    /// the coverage's cell: a coarse cell is occupied when one of its cells is), exact to
    /// `cap_mm`.
    pub fn distances(&self, cell_mm: f64, cap_mm: f64) -> Result<DistanceField, CellsError> {
        let bits = self.bits()?;
        let m = (cell_mm / self.cell_mm).round().max(1.0) as i64;
        let fine_lo = self.origin_mm.map(|o| (o / self.cell_mm).round() as i64);
        let pad = (cap_mm / cell_mm).ceil().max(0.0) as i64;
        let lo = [0, 1, 2].map(|a| fine_lo[a].div_euclid(m) - pad);
        let hi = [0, 1, 2].map(|a| (fine_lo[a] + self.dims[a] as i64 - 1).div_euclid(m) + pad);
        let grid = Grid {
            cell_mm: self.cell_mm * m as f64,
            lo,
            dims: [0, 1, 2].map(|a| (hi[a] - lo[a] + 1).max(0) as usize),
        };
        let mut occupied = vec![false; grid.len()];
        let [nx, ny, _] = self.dims;
        for i in (0..bits.len() * 8).filter(|&i| bits[i / 8] >> (i % 8) & 1 == 1) {
            let c = [i % nx.max(1), (i / nx.max(1)) % ny.max(1), i / (nx * ny).max(1)];
            let g = [0, 1, 2].map(|a| (fine_lo[a] + c[a] as i64).div_euclid(m) - lo[a]);
            occupied[g[0] as usize + grid.dims[0] * (g[1] as usize + grid.dims[1] * g[2] as usize)] = true;
        }
        Ok(DistanceField::new(grid, &occupied, cap_mm))
    }
}

/// What [`Coverage::shared_reach`] and [`Coverage::shared_distances`] keep: the last few
/// made, by key.
type Shared<T> = Mutex<Vec<([u8; 32], Arc<T>)>>;

/// The value of `key` in `made`, made by `make` if it is not there (under the lock: a
/// second task wanting it waits for the first's). Keeps the last [`SHARED`].
fn shared<T>(
    made: &Shared<T>,
    key: [u8; 32],
    make: impl FnOnce() -> Result<T, CellsError>,
) -> Result<Arc<T>, CellsError> {
    let mut made = made.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, v)) = made.iter().find(|(k, _)| *k == key) {
        return Ok(v.clone());
    }
    let v = Arc::new(make()?);
    if made.len() >= SHARED {
        made.remove(0);
    }
    made.push((key, v.clone()));
    Ok(v)
}

/// How many reaches and distance fields a process keeps.
const SHARED: usize = 8;

/// The calibration coverage dilated by the extrapolation distance.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    within: Vec<bool>,
}

impl Reach {
    /// True when no calibration cell's centre is within the reach of the cell of `p`.
    pub fn extrapolated(&self, p: &Vec3) -> bool {
        let mut idx = 0;
        let mut stride = 1;
        for a in 0..3 {
            let c = ((p[a] - self.origin[a]) / self.cell).floor();
            if !(c >= 0.0 && (c as usize) < self.dims[a]) {
                return true;
            }
            idx += c as usize * stride;
            stride *= self.dims[a];
        }
        !self.within[idx]
    }
}

/// A coverage whose cells do not decode to its dimensions.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("uncertainty: coverage cells are not a zstd bitset of {0} cells")]
pub struct CellsError(pub usize);

/// A regular grid of cubic cells through the transmitter's origin: cell `(i, j, k)` of the
/// grid spans `[(lo + i) c, (lo + i + 1) c)` along each axis, `c` its edge.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub cell_mm: f64,
    /// The global index of the grid's first cell along each axis.
    pub lo: [i64; 3],
    pub dims: [usize; 3],
}

impl Grid {
    /// The grid of `cell_mm` cells covering `positions` (the finite ones), with `pad` more
    /// cells on every side; none without a finite position.
    pub fn around(positions: &[Vec3], cell_mm: f64, pad: usize) -> Option<Grid> {
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for p in positions.iter().filter(|p| p.iter().all(|x| x.is_finite())) {
            for a in 0..3 {
                let c = (p[a] / cell_mm).floor() as i64;
                lo[a] = lo[a].min(c);
                hi[a] = hi[a].max(c);
            }
        }
        (lo[0] <= hi[0]).then(|| Grid {
            cell_mm,
            lo: lo.map(|l| l - pad as i64),
            dims: [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1 + 2 * pad),
        })
    }

    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The index of the cell holding `p` (x fastest), if it is in the grid.
    #[inline]
    pub fn index(&self, p: &Vec3) -> Option<usize> {
        let mut idx = 0;
        let mut stride = 1;
        for a in 0..3 {
            let c = (p[a] / self.cell_mm).floor() - self.lo[a] as f64;
            if !(c >= 0.0 && (c as usize) < self.dims[a]) {
                return None;
            }
            idx += c as usize * stride;
            stride *= self.dims[a];
        }
        Some(idx)
    }
}

/// The squared distance, in cells, from every cell of a `dims` grid to the nearest cell
/// where `occupied` (x fastest); `f64::INFINITY`-like (`> 1e17`) without any. Exact: one
/// lower envelope of parabolas per line, along x, then y, then z.
pub fn squared_distances(occupied: &[bool], dims: [usize; 3]) -> Vec<f64> {
    const FAR: f64 = 1e18;
    let mut d: Vec<f64> = occupied.iter().map(|&o| if o { 0.0 } else { FAR }).collect();
    let longest = dims.iter().copied().max().unwrap_or(0);
    let (mut f, mut out) = (vec![0.0; longest], vec![0.0; longest]);
    let (mut v, mut z) = (vec![0usize; longest], vec![0.0; longest + 1]);
    let strides = [1, dims[0], dims[0] * dims[1]];
    for axis in 0..3 {
        let n = dims[axis];
        let stride = strides[axis];
        let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
        for i in 0..dims[others[0]] {
            for j in 0..dims[others[1]] {
                let start = i * strides[others[0]] + j * strides[others[1]];
                let mut any = false;
                for q in 0..n {
                    f[q] = d[start + q * stride];
                    any |= f[q] < FAR;
                }
                if !any {
                    continue; // a line of no occupied cell yet stays as far
                }
                envelope(&f[..n], &mut out[..n], &mut v, &mut z);
                for q in 0..n {
                    d[start + q * stride] = out[q];
                }
            }
        }
    }
    d
}

/// The 1-D squared distance transform of `f` into `d` (`v`, `z` scratch).
fn envelope(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let sq = |q: usize| (q * q) as f64;
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s;
        loop {
            let p = v[k];
            s = ((f[q] + sq(q)) - (f[p] + sq(p))) / (2.0 * (q - p) as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *out = (q as f64 - p as f64).powi(2) + f[p];
    }
}

/// The distance of any position to the nearest occupied cell (between cell centres, mm),
/// up to `cap_mm` (positions beyond it or off the grid: `cap_mm`).
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceField {
    grid: Grid,
    cap_mm: f64,
    mm: Vec<f32>,
}

impl DistanceField {
    /// The field of the occupied cells of `grid` (which must reach `cap_mm` beyond them
    /// for the distances out there to be exact).
    pub fn new(grid: Grid, occupied: &[bool], cap_mm: f64) -> DistanceField {
        let mm = squared_distances(occupied, grid.dims)
            .into_iter()
            .map(|d2| (d2.sqrt() * grid.cell_mm).min(cap_mm) as f32)
            .collect();
        DistanceField { grid, cap_mm, mm }
    }

    #[inline]
    pub fn at(&self, p: &Vec3) -> f64 {
        self.grid.index(p).map_or(self.cap_mm, |i| f64::from(self.mm[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_round_trips_and_reach_is_a_ball() {
        let pts = vec![Vec3::new(5.0, 5.0, 5.0), Vec3::new(-95.0, 205.0, 5.0)];
        let c = Coverage::of(&pts, 10.0);
        assert_eq!(c.occupied, 2);
        assert_eq!(c.origin_mm, [-100.0, 0.0, 0.0]);
        let json = serde_json::to_string(&c).unwrap();
        let back: Coverage = serde_json::from_str(&json).unwrap();
        let reach = back.reach(30.0).unwrap();
        // the first cell's centre is (5, 5, 5); distances are between cell centres
        assert!(!reach.extrapolated(&Vec3::new(5.0, 5.0, 5.0)));
        assert!(!reach.extrapolated(&Vec3::new(39.0, 5.0, 5.0))); // centre 35: 30 mm
        assert!(reach.extrapolated(&Vec3::new(41.0, 5.0, 5.0))); // centre 45: 40 mm
        assert!(!reach.extrapolated(&Vec3::new(29.0, 29.0, 5.0))); // centre 25, 25: 28 mm
        assert!(reach.extrapolated(&Vec3::new(31.0, 31.0, 5.0))); // centre 35, 35: 42 mm
        assert!(reach.extrapolated(&Vec3::new(1000.0, 0.0, 0.0)));
        assert!(!reach.extrapolated(&Vec3::new(-95.0, 205.0, 30.0)));
        let mut broken = back.clone();
        broken.dims[0] += 1;
        assert_eq!(broken.reach(30.0).unwrap_err(), CellsError(12 * 21));
    }

    /// The reach is the occupied cells dilated by the ball of cell offsets within it, cell
    /// by cell (as it was first computed), on random grids of runs and single cells.
    #[test]
    fn reach_is_every_occupied_cells_ball() {
        let mut rng = crate::common::random::Rng::new(31);
        for (k, reach_mm) in [0.0, 9.0, 10.0, 30.0, 34.0, 45.0].into_iter().enumerate() {
            let pts: Vec<Vec3> = (0..300)
                .map(|_| Vec3::new(rng.range(-80.0, 90.0), rng.range(0.0, 60.0), rng.range(-40.0, 40.0)))
                .chain((0..12).map(|i| Vec3::new(-80.0 + 10.0 * i as f64, 30.0, 5.0 * k as f64)))
                .collect();
            let c = Coverage::of(&pts, 10.0);
            let reach = c.reach(reach_mm).unwrap();
            let bits = c.bits().unwrap();
            let pad = (reach_mm / 10.0_f64).ceil() as i64;
            let [nx, ny, nz] = c.dims.map(|d| d as i64);
            let mut want = vec![false; reach.within.len()];
            let (wx, wy) = (nx + 2 * pad, ny + 2 * pad);
            for i in (0..nx * ny * nz).filter(|&i| bits[i as usize / 8] >> (i % 8) & 1 == 1) {
                let (x, y, z) = (i % nx + pad, (i / nx) % ny + pad, i / (nx * ny) + pad);
                for dz in -pad..=pad {
                    for dy in -pad..=pad {
                        for dx in -pad..=pad {
                            if ((dx * dx + dy * dy + dz * dz) as f64) <= (reach_mm / 10.0).powi(2) + 1e-9 {
                                want[((x + dx) + wx * ((y + dy) + wy * (z + dz))) as usize] = true;
                            }
                        }
                    }
                }
            }
            assert_eq!(reach.within, want, "reach {reach_mm} mm");
            assert!(want.iter().filter(|&&w| w).count() > c.occupied || reach_mm < 10.0);
        }
    }

    /// The distance transform against brute force, on a random sparse grid.
    #[test]
    fn squared_distances_are_exact() {
        let dims = [7, 5, 6];
        let n = dims.iter().product::<usize>();
        let mut rng = crate::common::random::Rng::new(3);
        let occ: Vec<bool> = (0..n).map(|_| rng.uniform() < 0.05).collect();
        let d = squared_distances(&occ, dims);
        let at = |i: usize| [i % 7, (i / 7) % 5, i / 35].map(|x| x as f64);
        for i in 0..n {
            let a = at(i);
            let best = (0..n)
                .filter(|&j| occ[j])
                .map(|j| {
                    let b = at(j);
                    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()
                })
                .fold(1e18, f64::min);
            assert_eq!(d[i], best, "cell {i}");
        }
        assert!(squared_distances(&[false; 8], [2, 2, 2]).iter().all(|&x| x > 1e17));
    }

    #[test]
    fn the_coarse_distance_field_measures_between_cell_centres_and_is_capped() {
        let c = Coverage::of(&[Vec3::new(5.0, 5.0, 5.0), Vec3::new(15.0, 5.0, 5.0)], 10.0);
        let f = c.distances(20.0, 100.0).unwrap();
        // both 10 mm cells lie in the 20 mm cell [0, 20)³ (centre 10, 10, 10)
        assert_eq!(f.at(&Vec3::new(1.0, 19.0, 0.5)), 0.0);
        assert_eq!(f.at(&Vec3::new(45.0, 10.0, 10.0)), 40.0);
        assert!((f.at(&Vec3::new(-5.0, -5.0, 10.0)) - 800f64.sqrt()).abs() < 1e-4);
        assert_eq!(f.at(&Vec3::new(500.0, 0.0, 0.0)), 100.0);
        assert_eq!(f.at(&Vec3::new(0.0, 95.0, 10.0)), 80.0);
    }
}
