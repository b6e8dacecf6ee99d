//! Polynomial bases of total degree `r` in three variables (METHOD.md section 4).
//!
//! The terms are the exponent triples `(a, b, c)` with `a + b + c ≤ r`, in graded order:
//! by total degree, then by decreasing `a`, then decreasing `b` —
//! `1, x, y, z, x², xy, xz, y², yz, z², …` — which gives `R = (r+1)(r+2)(r+3)/6` terms
//! (35 for `r = 4`, thesis equation 3.1). A term is either the monomial `u_x^a u_y^b u_z^c`
//! or the product of Legendre polynomials `P_a(u_x) P_b(u_y) P_c(u_z)`: the same function
//! space, but the Legendre products are far better conditioned on `[−1, 1]³`, where the
//! normalised coordinates `u = (p − c) / s` of the calibration data live.
//!
//! Evaluation computes each axis' `r + 1` one-variable values once (Legendre by the
//! three-term recurrence `(n+1) P_{n+1} = (2n+1) u P_n − n P_{n−1}`, with the
//! coefficients divided out beforehand), then each term as a
//! product of three of them: about `3R` multiplications per point, no allocation.

use serde::{Deserialize, Serialize};

/// The kind of basis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum BasisKind {
    /// Products of monomials `u_x^a u_y^b u_z^c`.
    Monomial,
    /// Products of Legendre polynomials `P_a(u_x) P_b(u_y) P_c(u_z)`.
    Legendre,
}

/// Highest supported degree.
pub const MAX_DEGREE: usize = 8;

/// The recurrence `P_{n+1} = a_n u P_n − b_n P_{n−1}`: `(a_n, b_n) = ((2n+1)/(n+1), n/(n+1))`
/// (multiplications instead of a division per step).
const LEGENDRE: [(f64, f64); MAX_DEGREE] = {
    let mut t = [(0.0, 0.0); MAX_DEGREE];
    let mut n = 0;
    while n < MAX_DEGREE {
        let nf = n as f64;
        t[n] = ((2.0 * nf + 1.0) / (nf + 1.0), nf / (nf + 1.0));
        n += 1;
    }
    t
};

/// Points evaluated together by [`Basis::field_lanes`].
pub const LANES: usize = 8;

/// A polynomial basis.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Basis {
    pub kind: BasisKind,
    pub degree: usize,
    /// Exponents of each term, in graded order (the constant first).
    pub terms: Vec<[u8; 3]>,
}

/// Number of terms of total degree at most `r` in three variables.
pub fn term_count(r: usize) -> usize {
    (r + 1) * (r + 2) * (r + 3) / 6
}

impl Basis {
    pub fn new(kind: BasisKind, degree: usize) -> Basis {
        assert!(degree <= MAX_DEGREE, "degree {degree} above {MAX_DEGREE}");
        let mut terms = Vec::with_capacity(term_count(degree));
        for d in 0..=degree {
            for a in (0..=d).rev() {
                for b in (0..=d - a).rev() {
                    terms.push([a as u8, b as u8, (d - a - b) as u8]);
                }
            }
        }
        Basis { kind, degree, terms }
    }

    pub fn len(&self) -> usize {
        self.terms.len()
    }

    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Total degree of term `t`.
    pub fn term_degree(&self, t: usize) -> usize {
        self.terms[t].iter().map(|&e| e as usize).sum()
    }

    /// One-variable values `g_0(x) … g_r(x)` and, if asked, their derivatives.
    #[inline]
    fn axis(&self, x: f64, v: &mut [f64; MAX_DEGREE + 1], dv: Option<&mut [f64; MAX_DEGREE + 1]>) {
        let r = self.degree;
        v[0] = 1.0;
        if r >= 1 {
            v[1] = x;
        }
        match self.kind {
            BasisKind::Monomial => {
                for n in 2..=r {
                    v[n] = v[n - 1] * x;
                }
                if let Some(dv) = dv {
                    dv[0] = 0.0;
                    for n in 1..=r {
                        dv[n] = n as f64 * v[n - 1];
                    }
                }
            }
            BasisKind::Legendre => {
                for n in 1..r {
                    let (a, b) = LEGENDRE[n];
                    v[n + 1] = a * x * v[n] - b * v[n - 1];
                }
                if let Some(dv) = dv {
                    // P'_{n+1} = P'_{n-1} + (2n+1) P_n
                    dv[0] = 0.0;
                    if r >= 1 {
                        dv[1] = 1.0;
                    }
                    for n in 1..r {
                        dv[n + 1] = dv[n - 1] + (2.0 * n as f64 + 1.0) * v[n];
                    }
                }
            }
        }
    }

    /// All terms at `u`, written to `out` (length [`Basis::len`]).
    #[inline]
    pub fn eval(&self, u: [f64; 3], out: &mut [f64]) {
        let mut ax = [[0.0; MAX_DEGREE + 1]; 3];
        for k in 0..3 {
            self.axis(u[k], &mut ax[k], None);
        }
        for (o, e) in out.iter_mut().zip(&self.terms) {
            *o = ax[0][e[0] as usize] * ax[1][e[1] as usize] * ax[2][e[2] as usize];
        }
    }

    /// Every term at [`LANES`] points at once (`u[axis][lane]`), written as `out[t][lane]`:
    /// the same arithmetic as [`Basis::eval`], lane by lane.
    #[inline(always)]
    pub fn eval_lanes(&self, u: &[[f64; LANES]; 3], out: &mut [[f64; LANES]]) {
        let ax = self.axes_lanes(u);
        for (o, e) in out.iter_mut().zip(&self.terms) {
            let (a, b, d) = (&ax[0][e[0] as usize], &ax[1][e[1] as usize], &ax[2][e[2] as usize]);
            for l in 0..LANES {
                o[l] = a[l] * b[l] * d[l];
            }
        }
    }

    /// The one-dimensional polynomials of each axis at [`LANES`] points: `[axis][n][lane]`.
    #[inline(always)]
    fn axes_lanes(&self, u: &[[f64; LANES]; 3]) -> [[[f64; LANES]; MAX_DEGREE + 1]; 3] {
        let r = self.degree;
        let mut ax = [[[0.0; LANES]; MAX_DEGREE + 1]; 3];
        for k in 0..3 {
            let (v, x) = (&mut ax[k], &u[k]);
            v[0] = [1.0; LANES];
            if r >= 1 {
                v[1] = *x;
            }
            match self.kind {
                BasisKind::Monomial => {
                    for n in 2..=r {
                        for l in 0..LANES {
                            v[n][l] = v[n - 1][l] * x[l];
                        }
                    }
                }
                BasisKind::Legendre => {
                    for n in 1..r {
                        let (a, b) = LEGENDRE[n];
                        for l in 0..LANES {
                            v[n + 1][l] = a * x[l] * v[n][l] - b * v[n - 1][l];
                        }
                    }
                }
            }
        }
        ax
    }

    /// A three-component field `Σ_t c_t φ_t(u)` at [`LANES`] points at once (`u[axis][lane]`,
    /// `coefs[t][component]`), returned as `[component][lane]`.
    ///
    /// The same arithmetic as [`Basis::eval`] followed by a running sum over the terms, lane
    /// by lane: laid out so the compiler keeps the lanes in vector registers, with no
    /// per-point table of basis values to stream from memory.
    ///
    /// `FUSED`: the running sums by fused multiply–adds (one rounding each; pass `true` only
    /// where the processor has them and the caller is compiled for them, as under a `pulp`
    /// dispatch that chose them: elsewhere `mul_add` is a slow library call).
    #[inline(always)]
    pub fn field_lanes<const FUSED: bool>(&self, u: &[[f64; LANES]; 3], coefs: &[[f64; 3]]) -> [[f64; LANES]; 3] {
        let ax = self.axes_lanes(u);
        let mut out = [[0.0; LANES]; 3];
        for (e, c) in self.terms.iter().zip(coefs) {
            let (a, b, d) = (&ax[0][e[0] as usize], &ax[1][e[1] as usize], &ax[2][e[2] as usize]);
            let mut phi = [0.0; LANES];
            for l in 0..LANES {
                phi[l] = a[l] * b[l] * d[l];
            }
            for comp in 0..3 {
                for l in 0..LANES {
                    out[comp][l] = if FUSED {
                        c[comp].mul_add(phi[l], out[comp][l])
                    } else {
                        out[comp][l] + c[comp] * phi[l]
                    };
                }
            }
        }
        out
    }

    /// `K` sums `Σ_t cols[k][t] φ_t(u)` at [`LANES`] points at once (`u[axis][lane]`),
    /// returned as `[k][lane]`; `phi` is scratch, left holding the terms' values
    /// ([`Basis::eval_lanes`]). Lane by lane the arithmetic of [`Basis::eval`] followed by
    /// sums in term order from `−0.0`, each term's product rounded then added (no fused
    /// multiply–add), as `model::file::CompiledModel::fields` sums them — the same bits.
    /// Three sums at a time over the terms: their 24 running values stay in registers.
    #[inline(always)]
    pub fn sums_lanes<const K: usize>(
        &self,
        u: &[[f64; LANES]; 3],
        cols: [&[f64]; K],
        phi: &mut Vec<[f64; LANES]>,
    ) -> [[f64; LANES]; K] {
        phi.resize(self.len(), [0.0; LANES]);
        self.eval_lanes(u, phi);
        let mut out = [[-0.0; LANES]; K];
        for first in (0..K).step_by(3) {
            let col = |g: usize| cols.get(first + g).copied().unwrap_or(&[]);
            let acc = sums3(phi, [col(0), col(1), col(2)]);
            let group = (K - first).min(3);
            out[first..first + group].copy_from_slice(&acc[..group]);
        }
        out
    }

    /// The directional derivative of every term at `u` along `d` (`∇φ_t(u) · d`).
    pub fn eval_directional(&self, u: [f64; 3], d: [f64; 3], out: &mut [f64]) {
        let mut ax = [[0.0; MAX_DEGREE + 1]; 3];
        let mut dx = [[0.0; MAX_DEGREE + 1]; 3];
        for k in 0..3 {
            let (a, b) = (&mut ax[k], &mut dx[k]);
            self.axis(u[k], a, Some(b));
        }
        for (o, e) in out.iter_mut().zip(&self.terms) {
            let (a, b, c) = (e[0] as usize, e[1] as usize, e[2] as usize);
            *o = dx[0][a] * ax[1][b] * ax[2][c] * d[0]
                + ax[0][a] * dx[1][b] * ax[2][c] * d[1]
                + ax[0][a] * ax[1][b] * dx[2][c] * d[2];
        }
    }

    /// Each term's value at `u = 0` (the normalisation centre).
    pub fn at_zero(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.len()];
        self.eval([0.0; 3], &mut out);
        out
    }

    /// A readable name for term `t`, e.g. `x^2 y` or `P2(x) P1(y)`.
    pub fn term_name(&self, t: usize) -> String {
        let e = self.terms[t];
        if e == [0, 0, 0] {
            return "1".into();
        }
        let axes = ["x", "y", "z"];
        let parts: Vec<String> = (0..3)
            .filter(|&k| e[k] > 0)
            .map(|k| match (self.kind, e[k]) {
                (BasisKind::Monomial, 1) => axes[k].to_string(),
                (BasisKind::Monomial, n) => format!("{}^{n}", axes[k]),
                (BasisKind::Legendre, n) => format!("P{n}({})", axes[k]),
            })
            .collect();
        parts.join(" ")
    }
}

/// Three sums `Σ_t cols[g][t] phi[t]` lane by lane, in term order from `−0.0` (an empty
/// column: its sum is not wanted, and is left at `−0.0`).
#[inline(always)]
fn sums3(phi: &[[f64; LANES]], cols: [&[f64]; 3]) -> [[f64; LANES]; 3] {
    let mut acc = [[-0.0; LANES]; 3];
    let wanted = cols.map(|c| !c.is_empty());
    for (t, f) in phi.iter().enumerate() {
        let c = cols.map(|c| c.get(t).copied().unwrap_or(0.0));
        for g in 0..3 {
            for l in 0..LANES {
                acc[g][l] += c[g] * f[l];
            }
        }
    }
    for g in 0..3 {
        if !wanted[g] {
            acc[g] = [-0.0; LANES];
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_counts_and_order() {
        for r in 0..=6 {
            assert_eq!(Basis::new(BasisKind::Monomial, r).len(), term_count(r));
        }
        assert_eq!(term_count(4), 35);
        let b = Basis::new(BasisKind::Monomial, 2);
        let names: Vec<String> = (0..b.len()).map(|t| b.term_name(t)).collect();
        assert_eq!(names, ["1", "x", "y", "z", "x^2", "x y", "x z", "y^2", "y z", "z^2"]);
    }

    #[test]
    fn legendre_values_and_derivatives() {
        let b = Basis::new(BasisKind::Legendre, 4);
        let mut v = [0.0; MAX_DEGREE + 1];
        let mut d = [0.0; MAX_DEGREE + 1];
        let x = 0.3f64;
        b.axis(x, &mut v, Some(&mut d));
        let p4 = (35.0 * x.powi(4) - 30.0 * x * x + 3.0) / 8.0;
        let dp4 = (140.0 * x.powi(3) - 60.0 * x) / 8.0;
        assert!((v[2] - (3.0 * x * x - 1.0) / 2.0).abs() < 1e-15);
        assert!((v[4] - p4).abs() < 1e-15 && (d[4] - dp4).abs() < 1e-14);
        // P2(0) = -1/2: even Legendre products are not zero at the centre
        let z = b.at_zero();
        assert_eq!(z[0], 1.0);
        assert_eq!(z[4], -0.5); // P2(x)
    }

    #[test]
    fn directional_derivative_matches_finite_differences() {
        for kind in [BasisKind::Monomial, BasisKind::Legendre] {
            let b = Basis::new(kind, 5);
            let (u, d) = ([0.2, -0.6, 0.45], [0.3, 0.1, -0.7]);
            let mut g = vec![0.0; b.len()];
            b.eval_directional(u, d, &mut g);
            let h = 1e-6;
            let (mut fp, mut fm) = (vec![0.0; b.len()], vec![0.0; b.len()]);
            b.eval([u[0] + h * d[0], u[1] + h * d[1], u[2] + h * d[2]], &mut fp);
            b.eval([u[0] - h * d[0], u[1] - h * d[1], u[2] - h * d[2]], &mut fm);
            for t in 0..b.len() {
                assert!((g[t] - (fp[t] - fm[t]) / (2.0 * h)).abs() < 1e-7, "{kind:?} term {t}");
            }
        }
    }

    #[test]
    fn field_lanes_match_pointwise_evaluation() {
        for kind in [BasisKind::Monomial, BasisKind::Legendre] {
            let b = Basis::new(kind, 4);
            let coefs: Vec<[f64; 3]> = (0..b.len())
                .map(|t| [t as f64 * 0.1 - 1.0, (t as f64).sin(), 0.5 / (1.0 + t as f64)])
                .collect();
            let pts = [
                [0.2, -0.6, 0.45],
                [0.9, 0.1, -0.7],
                [-1.0, 1.0, 0.0],
                [0.33, -0.25, 0.8],
            ];
            let u: [[f64; LANES]; 3] = std::array::from_fn(|a| std::array::from_fn(|l| pts[l % pts.len()][a]));
            let got = b.field_lanes::<false>(&u, &coefs);
            let mut each = vec![[0.0; LANES]; b.len()];
            b.eval_lanes(&u, &mut each);
            let mut phi = vec![0.0; b.len()];
            for l in 0..LANES {
                b.eval(pts[l % pts.len()], &mut phi);
                for t in 0..b.len() {
                    assert_eq!(each[t][l], phi[t], "{kind:?} term {t} point {l}");
                }
                for c in 0..3 {
                    let want: f64 = (0..b.len()).map(|t| coefs[t][c] * phi[t]).sum();
                    assert!((got[c][l] - want).abs() < 1e-13, "{kind:?} point {l} component {c}");
                }
            }
        }
    }

    #[test]
    fn monomials_and_legendre_span_the_same_space() {
        // x^2 = (2 P2(x) + 1) / 3
        let m = Basis::new(BasisKind::Monomial, 2);
        let l = Basis::new(BasisKind::Legendre, 2);
        let (mut vm, mut vl) = (vec![0.0; 10], vec![0.0; 10]);
        for u in [[0.3, -0.2, 0.9], [-0.7, 0.5, 0.1]] {
            m.eval(u, &mut vm);
            l.eval(u, &mut vl);
            assert!((vm[4] - (2.0 * vl[4] + 1.0) / 3.0).abs() < 1e-15);
        }
    }
}
