//! The model file: what the fit writes and apply reads (schema
//! `schemas/model.schema.json`, format `pipeline-distortion-model`, versioned).
//!
//! - `file`: the model's types, its checks and its evaluation (`CompiledModel`: a pose
//!   corrected by the fields of its zone, blended across boundaries, moved by the
//!   constants' frame); unit tests there.
//! - [`basis`]: monomials and Legendre products of total degree ≤ r, pointwise and 8
//!   sensors at a time.
//! - [`batch`]: many poses corrected at once (8 positions of a zone side by side, the same
//!   bits as one by one).
//! - [`coverage`]: where the calibration data was (occupied cells, the reach of
//!   `extrapolated`, the distance to the data that the bounds widen with).
//! - [`load`]: reading a model file from disk.
//! - [`object`]: `object_refined`, the stations as `fit.refine_object` estimated them.
//! - [`receiver`]: a receiver's own coil errors to first order (the physics of sensor terms).
//! - [`sensors`]: `sensor_terms`, each station's coil error as `fit.sensor_terms` estimated it.
//! - [`uncertainty`]: what a model knows of its own error (covariance, noise by distance,
//!   calibration coverage) and the 95 % bounds at a pose and a pair.

pub mod basis;
pub mod batch;
pub mod coverage;
pub mod file;
pub mod load;
pub mod object;
pub mod receiver;
pub mod sensors;
pub mod uncertainty;
