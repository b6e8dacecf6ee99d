//! Householder QR of tall, narrow least-squares problems (the fit's designs: a few hundred
//! thousand rows, at most a few hundred columns), factored a small chunk of rows at a time.
//!
//! The triangular factor `R` is updated with each chunk `C` by the Householder QR of the
//! stacked `[R; C]` (LAPACK's `dtpqrt`): reflection `j` combines row `j` of `R` with the
//! chunk's column `j`, zeroes that column, and is applied to the columns after it. Over all
//! chunks this is one Householder QR of the whole matrix — the same arithmetic stability,
//! the same `2mn²` operations, never the normal equations — but every step works on a chunk
//! of [`CHUNK`] rows that stays in the level-1 cache. faer's general blocked QR, written
//! for square-ish matrices, factors a 300 000 × 34 matrix (the design of a 100 000-frame fit)
//! in about 230 ms on the development machine, this in about 95 ms (`cargo bench --bench fit
//! -- qr`). The chunks' Householder vectors are kept, so `Qᵀb` for any right-hand side is
//! applied chunk by chunk in the order they were made.
//!
//! Those vectors are as large as the design itself (8 bytes a row and column: 178 MB for
//! the 654,000 × 34 design of a four-hour calibration), the one structure of a fit that
//! grows with its frames faster than the frames themselves. Up to [`SPILL_VALUES`] of them
//! stay in memory; beyond that they go to an unnamed temporary file (in `TMPDIR`, removed
//! by the system when the file is closed, even after a crash) and each `Qᵀb` reads them
//! back a window of [`WINDOW_VALUES`] at a time, in the same order: the same values, the
//! same bits, a bounded memory.
//!
//! The loops use the widest vector instructions the processor has (chosen at run time by
//! `pulp`, with fused multiply–adds where there are some), as faer's own kernels do: the
//! result is the same bit for bit on a given processor, whatever the number of threads, and
//! may differ in the last bits between processors of different vector widths.

/// Rows per chunk: 128 rows of 34 columns (35 KB) fit the level-1 data cache with room for
/// `R`.
pub const CHUNK: usize = 128;

/// Householder vector values (f64) kept in memory before a factorisation spills them to a
/// temporary file: 32 MiB.
pub const SPILL_VALUES: usize = 4 << 20;

/// Values written to, and read back from, the temporary file at a time: 4 MiB.
pub const WINDOW_VALUES: usize = 1 << 19;

/// Bytes handed to the kernel by one `write` of a window: 1 MiB. A larger write lets the
/// file system cache it in folios of 2 MiB, whose allocation on this project's virtual
/// machine (a kernel that reports its free memory to the host) faults every page in from
/// the host again: 178 MB written 4 MiB at a time took 0.65–0.81 s a few seconds after
/// the memory was last used, against 0.07 s written 1 MiB at a time (ARCHITECTURE.md,
/// issue 12, "This machine"; `python3 pipeline/benches/cold_pages.py`).
pub const WRITE_BYTES: usize = 1 << 20;

/// The chunks' Householder vectors, in the order they were made: in memory, or (beyond
/// `limit` values) in a temporary file followed by the values not yet written.
struct Vectors {
    mem: Vec<f64>,
    /// The temporary file, once the values spilled (behind a lock: `Qᵀb` reads it through
    /// `&self`, and a read moves its cursor).
    file: Option<std::sync::Mutex<std::fs::File>>,
    /// Where the file goes (none: the system's temporary directory).
    dir: Option<std::path::PathBuf>,
    /// Values in the file.
    written: usize,
    limit: usize,
}

impl Vectors {
    fn push(&mut self, v: &[f64]) -> std::io::Result<()> {
        use std::io::{Seek, SeekFrom};
        self.mem.extend_from_slice(v);
        if self.file.is_none() && self.mem.len() > self.limit {
            let file = match &self.dir {
                Some(d) => tempfile::tempfile_in(d)?,
                None => tempfile::tempfile()?,
            };
            self.file = Some(std::sync::Mutex::new(file));
        }
        let window = self.window();
        if let Some(file) = self.file.as_mut().filter(|_| self.mem.len() >= window) {
            let file = file.get_mut().map_err(|_| poisoned())?;
            file.seek(SeekFrom::Start((self.written * 8) as u64))?;
            write_in_pieces(file, bytemuck::cast_slice(&self.mem))?;
            self.written += self.mem.len();
            self.mem.clear();
            self.mem.shrink_to(WINDOW_VALUES);
        }
        Ok(())
    }

    /// Values `range` copied into `buf` (from the file, then from memory), its length
    /// made the range's without clearing it first: every value is overwritten.
    fn fill(&self, range: std::ops::Range<usize>, buf: &mut Vec<f64>) -> std::io::Result<()> {
        use std::io::{Read, Seek, SeekFrom};
        let (start, end) = (range.start, range.end);
        buf.resize(end - start, 0.0);
        let from_file = end.min(self.written).saturating_sub(start);
        if from_file > 0 {
            let file = self.file.as_ref().expect("values in the file");
            let mut file = file.lock().map_err(|_| poisoned())?;
            file.seek(SeekFrom::Start((start * 8) as u64))?;
            file.read_exact(bytemuck::cast_slice_mut(&mut buf[..from_file]))?;
        }
        if end > start + from_file {
            let from = start + from_file - self.written;
            buf[from_file..].copy_from_slice(&self.mem[from..end - self.written]);
        }
        Ok(())
    }

    /// Values written or read back at a time (fewer when the limit is lower, as in tests).
    fn window(&self) -> usize {
        WINDOW_VALUES.min(self.limit.max(1))
    }

    /// Whether some of the values are in the temporary file.
    fn spilled(&self) -> bool {
        self.file.is_some()
    }
}

/// `bytes`, written [`WRITE_BYTES`] at most at a time.
fn write_in_pieces(to: &mut impl std::io::Write, bytes: &[u8]) -> std::io::Result<()> {
    bytes.chunks(WRITE_BYTES).try_for_each(|piece| to.write_all(piece))
}

/// The error of a temporary file whose lock a panicking reader left behind.
fn poisoned() -> std::io::Error {
    std::io::Error::other("the temporary file's lock was poisoned by a panic")
}

/// A QR factorisation built row chunk by row chunk. `push` rows, then read [`TallQr::r`] or
/// [`TallQr::solve`].
pub struct TallQr {
    n: usize,
    /// `R`, row-major `n × n` (the upper triangle is meaningful).
    r: Vec<f64>,
    /// Every chunk's Householder vectors, column-major within the chunk (`rows × n`).
    v: Vectors,
    /// Every chunk's `n` reflection coefficients.
    tau: Vec<f64>,
    /// Rows of each chunk.
    chunk_rows: Vec<usize>,
    rows: usize,
    /// A chunk, column-major, being filled.
    buf: Vec<f64>,
}

impl TallQr {
    /// A factorisation of `ncols` columns, with room for about `rows` rows.
    pub fn new(ncols: usize, rows: usize) -> TallQr {
        TallQr::with_spill(ncols, rows, SPILL_VALUES)
    }

    /// The same, spilling the Householder vectors to a temporary file beyond `limit`
    /// values.
    pub fn with_spill(ncols: usize, rows: usize, limit: usize) -> TallQr {
        TallQr::with_spill_in(ncols, rows, limit, None)
    }

    /// The same, the temporary file in `dir` (none: `TMPDIR`, else `/tmp`).
    pub fn with_spill_in(ncols: usize, rows: usize, limit: usize, dir: Option<&std::path::Path>) -> TallQr {
        TallQr {
            n: ncols,
            r: vec![0.0; ncols * ncols],
            v: Vectors {
                mem: Vec::with_capacity((rows * ncols).min(limit.saturating_add(CHUNK * ncols))),
                file: None,
                dir: dir.map(std::path::Path::to_path_buf),
                written: 0,
                limit,
            },
            tau: Vec::with_capacity(rows.div_ceil(CHUNK) * ncols),
            chunk_rows: Vec::with_capacity(rows.div_ceil(CHUNK)),
            rows: 0,
            buf: Vec::with_capacity(CHUNK * ncols),
        }
    }

    /// Rows factored so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Whether the Householder vectors went (in part) to a temporary file.
    pub fn spilled(&self) -> bool {
        self.v.spilled()
    }

    /// Factors these rows (row-major, `ncols` values per row) after the earlier ones. The
    /// error is the temporary file's, when the vectors spill.
    pub fn push(&mut self, rows: &[f64]) -> std::io::Result<()> {
        let n = self.n;
        assert_eq!(rows.len() % n.max(1), 0, "rows of {n} values");
        if n == 0 {
            return Ok(());
        }
        for chunk in rows.chunks(CHUNK * n) {
            let m = chunk.len() / n;
            self.buf.clear();
            self.buf.resize(m * n, 0.0);
            for (i, row) in chunk.chunks_exact(n).enumerate() {
                for (j, &x) in row.iter().enumerate() {
                    self.buf[j * m + i] = x;
                }
            }
            let t0 = self.tau.len();
            self.tau.resize(t0 + n, 0.0);
            pulp::Arch::new().dispatch(FactorChunk {
                r: &mut self.r,
                c: &mut self.buf,
                tau: &mut self.tau[t0..],
                m,
                n,
            });
            self.v.push(&self.buf)?;
            self.chunk_rows.push(m);
            self.rows += m;
        }
        Ok(())
    }

    /// `R` (`n × n`, upper triangular).
    pub fn r(&self) -> faer::Mat<f64> {
        let n = self.n;
        faer::Mat::from_fn(n, n, |i, j| if j >= i { self.r[i * n + j] } else { 0.0 })
    }

    /// The least-squares solution of `A x = b` for each column of `b` (`rows × k`). A zero
    /// pivot (a column with no weight) gives a zero coefficient; rank is the caller's check.
    /// The error is the temporary file's, when the vectors spilled.
    pub fn solve(&self, b: &faer::Mat<f64>) -> std::io::Result<faer::Mat<f64>> {
        assert_eq!(b.nrows(), self.rows, "one right-hand side value per factored row");
        let (n, k) = (self.n, b.ncols());
        let col = |c: usize| b.col(c).try_as_col_major().expect("contiguous column").as_slice();
        // Qᵀb: each column's arithmetic is its own, so the bits do not depend on how many
        // share a pass or on the thread that makes it. With another thread, the columns in
        // two groups, each window of vectors applied by both at once (the second group's
        // thread then reads the next window from the temporary file)
        let cols: Vec<&[f64]> = (0..k).map(col).collect();
        let mut z = vec![vec![0.0; n]; k];
        let split = if rayon::current_num_threads() > 1 {
            k.div_ceil(2)
        } else {
            k
        };
        let (za, zb) = z.split_at_mut(split);
        self.apply_qt([&cols[..split], &cols[split..]], [za, zb])?;
        let mut x = faer::Mat::<f64>::zeros(n, k);
        for (c, zc) in z.iter().enumerate() {
            for j in (0..n).rev() {
                let mut s = zc[j];
                for l in j + 1..n {
                    s -= self.r[j * n + l] * x[(l, c)];
                }
                let d = self.r[j * n + j];
                x[(j, c)] = if d == 0.0 { 0.0 } else { s / d };
            }
        }
        Ok(x)
    }
}

struct FactorChunk<'a> {
    r: &'a mut [f64],
    c: &'a mut [f64],
    tau: &'a mut [f64],
    m: usize,
    n: usize,
}

impl pulp::WithSimd for FactorChunk<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let FactorChunk { r, c, tau, m, n } = self;
        for j in 0..n {
            let (head, tail) = c.split_at_mut((j + 1) * m);
            let v = &mut head[j * m..];
            let alpha = r[j * n + j];
            let [sigma] = dots(simd, [&*v], v);
            if sigma == 0.0 {
                // nothing to zero: the identity (LAPACK's dlarfg)
                tau[j] = 0.0;
                continue;
            }
            let norm = alpha.hypot(sigma.sqrt());
            let beta = if alpha >= 0.0 { -norm } else { norm };
            let t = (beta - alpha) / beta;
            let scale = 1.0 / (alpha - beta);
            for x in v.iter_mut() {
                *x *= scale;
            }
            r[j * n + j] = beta;
            tau[j] = t;
            let v = &*v;
            let r_row = &mut r[j * n + j + 1..(j + 1) * n];
            // the later columns four at a time (one pass over `v` for four of them)
            let mut groups = tail.chunks_exact_mut(4 * m);
            let mut r_groups = r_row.chunks_exact_mut(4);
            for (g, rg) in (&mut groups).zip(&mut r_groups) {
                let (c0, rest) = g.split_at_mut(m);
                let (c1, rest) = rest.split_at_mut(m);
                let (c2, c3) = rest.split_at_mut(m);
                let d = dots(simd, [&*c0, &*c1, &*c2, &*c3], v);
                let w = [0, 1, 2, 3].map(|i| t * (rg[i] + d[i]));
                for i in 0..4 {
                    rg[i] -= w[i];
                }
                axpys(simd, w.map(|x| -x), v, [c0, c1, c2, c3]);
            }
            for (col, rl) in groups
                .into_remainder()
                .chunks_exact_mut(m)
                .zip(r_groups.into_remainder())
            {
                let [d] = dots(simd, [&*col], v);
                let w = t * (*rl + d);
                *rl -= w;
                axpys(simd, [-w], v, [col]);
            }
        }
    }
}

/// A run of whole chunks of Householder vectors applied at once: chunks `chunks`, their
/// values `values` of the vectors, their first row `row`.
struct Window {
    chunks: std::ops::Range<usize>,
    values: std::ops::Range<usize>,
    row: usize,
}

impl TallQr {
    /// The windows of chunks `Qᵀb` applies in turn: all of them at once when the vectors
    /// are in memory, about [`WINDOW_VALUES`] at a time when they are read back.
    fn windows(&self) -> Vec<Window> {
        let n = self.n;
        let limit = if self.v.spilled() { self.v.window() } else { usize::MAX };
        let mut out = Vec::new();
        let (mut ci, mut at, mut row) = (0, 0, 0);
        while ci < self.chunk_rows.len() {
            let (mut cj, mut end, mut rows) = (ci, at, 0);
            while cj < self.chunk_rows.len() && (cj == ci || end - at + self.chunk_rows[cj] * n <= limit) {
                end += self.chunk_rows[cj] * n;
                rows += self.chunk_rows[cj];
                cj += 1;
            }
            out.push(Window {
                chunks: ci..cj,
                values: at..end,
                row,
            });
            (ci, at, row) = (cj, end, row + rows);
        }
        out
    }

    /// `z_c ← (Qᵀ b_c)[..n]` for two groups of columns, window by window: the groups in
    /// parallel (`rayon::join`), the second then reading the next window of spilled vectors
    /// while the first may still be applying this one.
    fn apply_qt(&self, b: [&[&[f64]]; 2], z: [&mut [Vec<f64>]; 2]) -> std::io::Result<()> {
        let windows = self.windows();
        let spilled = self.v.spilled();
        let (mut cur, mut next) = (Vec::new(), Vec::new());
        if let (true, Some(w)) = (spilled, windows.first()) {
            self.v.fill(w.values.clone(), &mut cur)?;
        }
        let [za, zb] = z;
        for (wi, w) in windows.iter().enumerate() {
            let vs: &[f64] = if spilled { &cur } else { &self.v.mem[w.values.clone()] };
            let following = windows.get(wi + 1).filter(|_| spilled);
            let ((), read) = rayon::join(
                || self.apply_window(w, vs, b[0], za),
                || {
                    self.apply_window(w, vs, b[1], zb);
                    following.map_or(Ok(()), |f| self.v.fill(f.values.clone(), &mut next))
                },
            );
            read?;
            std::mem::swap(&mut cur, &mut next);
        }
        Ok(())
    }

    /// One window's reflections applied to these columns, three (then two, then one) per
    /// pass over its vectors.
    fn apply_window(&self, w: &Window, vs: &[f64], mut b: &[&[f64]], mut z: &mut [Vec<f64>]) {
        while !b.is_empty() {
            let take = b.len().min(3);
            let (now, later) = std::mem::take(&mut z).split_at_mut(take);
            let arch = pulp::Arch::new();
            match now {
                [z0, z1, z2] => arch.dispatch(ApplyQt {
                    qr: self,
                    w,
                    vs,
                    b: [b[0], b[1], b[2]],
                    z: [z0, z1, z2],
                }),
                [z0, z1] => arch.dispatch(ApplyQt {
                    qr: self,
                    w,
                    vs,
                    b: [b[0], b[1]],
                    z: [z0, z1],
                }),
                [z0] => arch.dispatch(ApplyQt {
                    qr: self,
                    w,
                    vs,
                    b: [b[0]],
                    z: [z0],
                }),
                _ => unreachable!("one to three columns"),
            }
            b = &b[take..];
            z = later;
        }
    }
}

struct ApplyQt<'a, const N: usize> {
    qr: &'a TallQr,
    w: &'a Window,
    vs: &'a [f64],
    b: [&'a [f64]; N],
    z: [&'a mut Vec<f64>; N],
}

impl<const N: usize> pulp::WithSimd for ApplyQt<'_, N> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let ApplyQt { qr, w, vs, b, z } = self;
        let n = qr.n;
        let mut part = [[0.0; CHUNK]; N];
        let (mut row, mut local) = (w.row, 0);
        for ci in w.chunks.clone() {
            let m = qr.chunk_rows[ci];
            for (p, col) in part.iter_mut().zip(&b) {
                p[..m].copy_from_slice(&col[row..row + m]);
            }
            let tau = &qr.tau[ci * n..(ci + 1) * n];
            for j in 0..n {
                if tau[j] == 0.0 {
                    continue;
                }
                let v = &vs[local + j * m..local + (j + 1) * m];
                let d = dots(simd, part.each_ref().map(|p| &p[..m]), v);
                let wj: [f64; N] = std::array::from_fn(|c| tau[j] * (z[c][j] + d[c]));
                for c in 0..N {
                    z[c][j] -= wj[c];
                }
                axpys(simd, wj.map(|x| -x), v, part.each_mut().map(|p| &mut p[..m]));
            }
            row += m;
            local += m * n;
        }
    }
}

/// `Σ_i a_c[i] v[i]` for each `a_c`, in vectors of the processor's width, two partial
/// sums per column.
#[inline(always)]
fn dots<S: pulp::Simd, const N: usize>(simd: S, a: [&[f64]; N], v: &[f64]) -> [f64; N] {
    let m = v.len();
    let (vh, vt) = S::as_simd_f64s(v);
    let a = a.map(|x| S::as_simd_f64s(&x[..m]));
    let zero = simd.splat_f64s(0.0);
    let (mut even, mut odd) = ([zero; N], [zero; N]);
    let pairs = vh.len() / 2;
    for i in 0..pairs {
        let (v0, v1) = (vh[2 * i], vh[2 * i + 1]);
        for c in 0..N {
            even[c] = simd.mul_add_e_f64s(a[c].0[2 * i], v0, even[c]);
            odd[c] = simd.mul_add_e_f64s(a[c].0[2 * i + 1], v1, odd[c]);
        }
    }
    if vh.len() % 2 == 1 {
        for c in 0..N {
            even[c] = simd.mul_add_e_f64s(a[c].0[2 * pairs], vh[2 * pairs], even[c]);
        }
    }
    std::array::from_fn(|c| {
        let tail: f64 = a[c].1.iter().zip(vt).map(|(x, y)| x * y).sum();
        simd.reduce_sum_f64s(simd.add_f64s(even[c], odd[c])) + tail
    })
}

/// `y_c += w_c v` for each `y_c`.
#[inline(always)]
pub(crate) fn axpys<S: pulp::Simd, const N: usize>(simd: S, w: [f64; N], v: &[f64], y: [&mut [f64]; N]) {
    let (vh, vt) = S::as_simd_f64s(v);
    for (wc, yc) in w.into_iter().zip(y) {
        let (yh, yt) = S::as_mut_simd_f64s(&mut yc[..v.len()]);
        let ws = simd.splat_f64s(wc);
        for (yi, vi) in yh.iter_mut().zip(vh) {
            *yi = simd.mul_add_e_f64s(ws, *vi, *yi);
        }
        for (yi, vi) in yt.iter_mut().zip(vt) {
            *yi += wc * vi;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::random::Rng;
    use faer::linalg::solvers::SolveLstsq;

    fn random(rows: usize, cols: usize, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        (0..rows * cols).map(|_| rng.range(-1.0, 1.0)).collect()
    }

    fn factor(a: &[f64], n: usize, pushes: usize) -> TallQr {
        let mut qr = TallQr::new(n, a.len() / n);
        let m = a.len() / n;
        let step = m.div_ceil(pushes);
        for part in a.chunks(step * n) {
            qr.push(part).unwrap();
        }
        qr
    }

    #[test]
    fn hand_solvable_least_squares() {
        // the mean of 1, 2, 6 and a line through (0,1), (1,3), (2,5), (3,7) exactly
        let qr = factor(&[1.0, 1.0, 1.0], 1, 1);
        let x = qr.solve(&faer::Mat::from_fn(3, 1, |i, _| [1.0, 2.0, 6.0][i])).unwrap();
        assert!((x[(0, 0)] - 3.0).abs() < 1e-15);
        let qr = factor(&[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0], 2, 1);
        let x = qr
            .solve(&faer::Mat::from_fn(4, 1, |i, _| 1.0 + 2.0 * i as f64))
            .unwrap();
        assert!((x[(0, 0)] - 1.0).abs() < 1e-14 && (x[(1, 0)] - 2.0).abs() < 1e-14);
        // |R| of a column is its norm
        assert!((qr.r()[(0, 0)].abs() - 2.0).abs() < 1e-15);
    }

    #[test]
    fn agrees_with_faer_whatever_the_chunks() {
        let (m, n) = (1000, 34);
        let a = random(m, n, 7);
        let b = faer::Mat::from_fn(m, 3, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let am = faer::Mat::from_fn(m, n, |i, j| a[i * n + j]);
        let reference = am.qr().solve_lstsq(&b);
        let rf = am.qr().thin_R().to_owned();
        for pushes in [1, 3, 1000] {
            let qr = factor(&a, n, pushes);
            assert_eq!(qr.rows(), m);
            let x = qr.solve(&b).unwrap();
            for i in 0..n {
                for c in 0..3 {
                    assert!(
                        (x[(i, c)] - reference[(i, c)]).abs() < 1e-12,
                        "{pushes} pushes, x[{i},{c}]"
                    );
                }
                // R is unique up to the sign of each row
                let r = qr.r();
                let sign = (r[(i, i)] * rf[(i, i)]).signum();
                for j in 0..n {
                    assert!((r[(i, j)] - sign * rf[(i, j)]).abs() < 1e-11, "R[{i},{j}]");
                }
            }
        }
    }

    #[test]
    fn a_column_of_zeros_gives_a_zero_pivot_and_no_nan() {
        let (m, n) = (300, 4);
        let mut a = random(m, n, 3);
        for i in 0..m {
            a[i * n + 2] = 0.0;
        }
        let qr = factor(&a, n, 2);
        assert_eq!(qr.r()[(2, 2)], 0.0);
        let b = faer::Mat::from_fn(m, 1, |i, _| a[i * n] + 2.0 * a[i * n + 3]);
        let x = qr.solve(&b).unwrap();
        let want = [1.0, 0.0, 0.0, 2.0];
        for i in 0..n {
            assert!((x[(i, 0)] - want[i]).abs() < 1e-12, "x[{i}] = {}", x[(i, 0)]);
        }
    }

    #[test]
    fn a_window_reaches_the_kernel_a_mebibyte_at_most_at_a_time() {
        struct Sizes(Vec<usize>);
        impl std::io::Write for Sizes {
            fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
                self.0.push(buf.len());
                Ok(buf.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let mut sizes = Sizes(Vec::new());
        let window = vec![7u8; WINDOW_VALUES * 8 + 100];
        write_in_pieces(&mut sizes, &window).unwrap();
        assert_eq!(sizes.0.iter().sum::<usize>(), window.len());
        assert!(sizes.0.iter().all(|&n| n <= WRITE_BYTES), "{:?}", sizes.0);
        assert_eq!(sizes.0.len(), 5, "four whole mebibytes and the rest");
    }

    #[test]
    fn spilled_vectors_give_the_same_bits() {
        // the vectors of a 1000 × 34 design (34,000 values) in memory, or beyond 1,000
        // values in a temporary file read back about 1,000 at a time (one chunk a window;
        // the last values still in memory), for 1, 2, 3 and 7 right-hand sides, solved on
        // one thread (one group of columns) and on two (two groups, in lockstep)
        let (m, n) = (1000, 34);
        let a = random(m, n, 11);
        let pool = |t: usize| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        let (one, two) = (pool(1), pool(2));
        for k in [1, 2, 3, 7] {
            let b = faer::Mat::from_fn(m, k, |i, j| ((i * 5 + j * 7) % 13) as f64 - 6.0);
            let mut solutions = Vec::new();
            for limit in [SPILL_VALUES, 1000, 20_000] {
                let mut qr = TallQr::with_spill(n, m, limit);
                for part in a.chunks(300 * n) {
                    qr.push(part).unwrap();
                }
                assert_eq!(qr.spilled(), limit < m * n, "limit {limit}");
                for threads in [&one, &two] {
                    solutions.push(threads.install(|| qr.solve(&b)).unwrap());
                }
            }
            for x in &solutions[1..] {
                for i in 0..n {
                    for c in 0..k {
                        assert_eq!(
                            x[(i, c)].to_bits(),
                            solutions[0][(i, c)].to_bits(),
                            "x[{i},{c}], {k} sides"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_temporary_directory_that_cannot_be_written_is_an_error_that_says_so() {
        let (m, n) = (200, 10);
        let a = random(m, n, 5);
        let dir = std::path::Path::new("/nonexistent-pipeline-spill-dir");
        let mut qr = TallQr::with_spill_in(n, m, 500, Some(dir));
        let e = qr.push(&a).expect_err("no such directory");
        let message = crate::fit::data::FitError::spill(e).to_string();
        assert!(
            message.contains("temporary file") && message.contains("TMPDIR"),
            "{message}"
        );
        // below the limit nothing is written, so the same directory is no error
        let mut qr = TallQr::with_spill_in(n, m, m * n, Some(dir));
        qr.push(&a).unwrap();
        assert!(!qr.spilled());
    }
}
