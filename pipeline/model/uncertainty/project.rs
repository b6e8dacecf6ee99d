//! The projections of a sensor's basis values on a block's fold changes: `out += Σ_t v_t
//! rows[t]`, in vectors of the processor's width (chosen at run time by `pulp`, as the
//! fit's kernels). Each output value is summed over the terms in their order, one fused
//! multiply–add a term where the processor has them, whatever the grouping: the same
//! bits whichever kernel computes it.

/// `out += Σ_t v_t rows[t]` (rows of `stride` values, a multiple of the vector width).
pub(super) struct Project<'a> {
    pub rows: &'a [f32],
    pub stride: usize,
    pub v: &'a [f64],
    pub out: &'a mut [f32],
}

impl pulp::WithSimd for Project<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Project { rows, stride, v, out } = self;
        let (oh, ot) = S::as_mut_simd_f32s(out);
        // four vectors of `out` at a time, held in registers over every term (each value
        // summed in the terms' order, as one vector at a time would)
        let mut start = 0;
        while start < oh.len() {
            let n = (oh.len() - start).min(4);
            let group = &mut oh[start..start + n];
            if n == 4 {
                project_group::<S, 4>(simd, rows, stride, v, start, group.try_into().expect("4 vectors"));
            } else {
                for (i, o) in group.iter_mut().enumerate() {
                    project_group::<S, 1>(simd, rows, stride, v, start + i, std::array::from_mut(o));
                }
            }
            start += n;
        }
        let lanes = oh.len() * (std::mem::size_of::<S::f32s>() / 4);
        for (t, &vt) in v.iter().enumerate() {
            if vt == 0.0 {
                continue;
            }
            let vt = vt as f32;
            for (o, r) in ot.iter_mut().zip(&rows[t * stride + lanes..(t + 1) * stride]) {
                *o += vt * *r;
            }
        }
    }
}

/// `out[i] += Σ_t v_t rows[t][at + i]` for `N` vectors of `out` from vector `at`.
#[inline(always)]
fn project_group<S: pulp::Simd, const N: usize>(
    simd: S,
    rows: &[f32],
    stride: usize,
    v: &[f64],
    at: usize,
    out: &mut [S::f32s; N],
) {
    let mut acc = *out;
    for (t, &vt) in v.iter().enumerate() {
        if vt == 0.0 {
            continue;
        }
        let w = simd.splat_f32s(vt as f32);
        let (rh, _) = S::as_simd_f32s(&rows[t * stride..(t + 1) * stride]);
        for (a, r) in acc.iter_mut().zip(&rh[at..at + N]) {
            *a = simd.mul_add_e_f32s(w, *r, *a);
        }
    }
    *out = acc;
}

/// [`Project`] of two blocks' rows with the same `v` (a sensor's position and orientation
/// fields): when each output is four vectors, the eight held in registers over the terms
/// (twice the sums in flight of [`Project`]'s four); otherwise one [`Project`] each.
pub(super) struct ProjectBoth<'a> {
    pub rows: [&'a [f32]; 2],
    pub stride: usize,
    pub v: &'a [f64],
    pub out: [&'a mut [f32]; 2],
}

impl pulp::WithSimd for ProjectBoth<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let ProjectBoth {
            rows,
            stride,
            v,
            out: [o0, o1],
        } = self;
        let lanes = std::mem::size_of::<S::f32s>() / 4;
        if stride != 4 * lanes || o0.len() != stride || o1.len() != stride {
            for (rows, out) in rows.into_iter().zip([o0, o1]) {
                Project { rows, stride, v, out }.with_simd(simd);
            }
            return;
        }
        let (h0, _) = S::as_mut_simd_f32s(o0);
        let (h1, _) = S::as_mut_simd_f32s(o1);
        let mut a0: [S::f32s; 4] = h0.try_into().expect("4 vectors");
        let mut a1: [S::f32s; 4] = h1.try_into().expect("4 vectors");
        for (t, &vt) in v.iter().enumerate() {
            if vt == 0.0 {
                continue;
            }
            let w = simd.splat_f32s(vt as f32);
            let (r0, _) = S::as_simd_f32s(&rows[0][t * stride..(t + 1) * stride]);
            let (r1, _) = S::as_simd_f32s(&rows[1][t * stride..(t + 1) * stride]);
            for i in 0..4 {
                a0[i] = simd.mul_add_e_f32s(w, r0[i], a0[i]);
                a1[i] = simd.mul_add_e_f32s(w, r1[i], a1[i]);
            }
        }
        h0.copy_from_slice(&a0);
        h1.copy_from_slice(&a1);
    }
}
