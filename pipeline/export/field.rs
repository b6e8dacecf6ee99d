//! The correction at every node of a grid, as `pipeline apply` corrects a record measured
//! there (the zone by distance, the blending band, the constants' rigid motion): the
//! displacement `corrected(p) − p` (mm), or the rotation the correction applies to an
//! orientation measured there, as a rotation vector (degrees). A node where the model
//! refuses to correct (`|f_q| ≥ 1`) is NaN.

use rayon::prelude::*;

use crate::common::geometry::{Quat, Vec3};
use crate::export::grid::Grid;
use crate::model::file::CompiledModel;

/// Which volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum What {
    Displacement,
    Orientation,
}

/// The sampled volume: three values a node, the x component fastest, then the nodes with
/// x fastest, then y, then z (NRRD's order); and per node whether it lies outside the
/// calibration box of its zone.
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    pub values: Vec<f64>,
    pub outside: Vec<u8>,
    /// Nodes the model refuses to correct.
    pub refused: usize,
}

/// Samples `what` at every node of `grid` (in parallel over z slices; the same bits
/// whatever the threads: each node is computed alone).
pub fn sample(model: &CompiledModel, grid: &Grid, what: What) -> Sampled {
    let [nx, ny, nz] = grid.sizes;
    let slices: Vec<(Vec<f64>, Vec<u8>, usize)> = (0..nz)
        .into_par_iter()
        .map(|k| {
            let mut phi = vec![0.0; model.basis.len()];
            let (mut values, mut outside, mut refused) = (Vec::with_capacity(3 * nx * ny), Vec::new(), 0);
            for j in 0..ny {
                for i in 0..nx {
                    let p = Vec3::from(grid.node(i, j, k));
                    let c = model.correct(&p, &Quat::identity(), &mut phi);
                    outside.push(u8::from(c.outside_box));
                    if !c.ok {
                        refused += 1;
                        values.extend([f64::NAN; 3]);
                        continue;
                    }
                    let v = match what {
                        What::Displacement => c.p - p,
                        What::Orientation => c.q.scaled_axis().map(f64::to_degrees),
                    };
                    values.extend([v.x, v.y, v.z]);
                }
            }
            (values, outside, refused)
        })
        .collect();
    let mut s = Sampled {
        values: Vec::with_capacity(3 * grid.nodes()),
        outside: Vec::with_capacity(grid.nodes()),
        refused: 0,
    };
    for (v, o, r) in slices {
        s.values.extend(v);
        s.outside.extend(o);
        s.refused += r;
    }
    s
}
