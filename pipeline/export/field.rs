//! The correction at every node of a grid, as `pipeline apply` corrects a record measured
//! there (the zone by distance, the blending band, the constants' rigid motion): the
//! displacement `corrected(p) − p` (mm), or the rotation the correction applies to an
//! orientation measured there, as a rotation vector (degrees), or the 95 % bound of the
//! correction's own position error there (mm, `crate::model::uncertainty`). A node where
//! the model refuses to correct (`|f_q| ≥ 1`) is NaN.

use rayon::prelude::*;

use crate::common::geometry::{Quat, Vec3};
use crate::export::grid::Grid;
use crate::model::file::CompiledModel;

/// Which volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum What {
    Displacement,
    Orientation,
    Uncertainty,
}

impl What {
    /// Values a node: a 3-vector, or a scalar for the uncertainty.
    pub fn width(self) -> usize {
        match self {
            What::Uncertainty => 1,
            _ => 3,
        }
    }
}

/// The sampled volume: [`What::width`] values a node (the x component fastest), then the
/// nodes with x fastest, then y, then z (NRRD's order); and per node whether it is
/// extrapolated (no calibration sensor position within the model's reach, see
/// `CompiledModel::with_reach`).
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    pub values: Vec<f64>,
    pub extrapolated: Vec<u8>,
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
            let mut sensor = crate::model::uncertainty::Sensor::default();
            let (mut values, mut extrapolated, mut refused) = (Vec::with_capacity(3 * nx * ny), Vec::new(), 0);
            for j in 0..ny {
                for i in 0..nx {
                    let p = Vec3::from(grid.node(i, j, k));
                    let c = model.correct(&p, &Quat::identity(), &mut phi);
                    extrapolated.push(u8::from(c.extrapolated));
                    if !c.ok {
                        refused += 1;
                        values.extend(std::iter::repeat_n(f64::NAN, what.width()));
                        continue;
                    }
                    let v = match what {
                        What::Displacement => c.p - p,
                        What::Orientation => c.q.scaled_axis().map(f64::to_degrees),
                        What::Uncertainty => {
                            values.push(model.record_bounds(c.zone, &p, &mut phi, &mut sensor).0);
                            continue;
                        }
                    };
                    values.extend([v.x, v.y, v.z]);
                }
            }
            (values, extrapolated, refused)
        })
        .collect();
    let mut s = Sampled {
        values: Vec::with_capacity(what.width() * grid.nodes()),
        extrapolated: Vec::with_capacity(grid.nodes()),
        refused: 0,
    };
    for (v, o, r) in slices {
        s.values.extend(v);
        s.extrapolated.extend(o);
        s.refused += r;
    }
    s
}
