//! `pipeline export-field` (issue 13, point 5; the `uncertainty` volume comes with the
//! model's uncertainty): a model's correction sampled on a regular grid and written as
//! NRRD, readable by pynrrd, ITK/SimpleITK and 3D Slicer (a `displacement` volume loads
//! as a grid transform).
//!
//! - **Core**: [`grid`] (the nodes: multiples of the spacing in the transmitter frame,
//!   covering the calibration box or a given one; the limits), [`field`] (the correction at
//!   each node, exactly as `pipeline apply` corrects a record measured there), [`nrrd`]
//!   (the header and the little-endian raw data).
//! - **Shell**: [`command`] (loads the model, writes the files atomically).
//! - **Tests**: unit tests in each file; end to end `tests/export.rs` (node values against
//!   `pipeline apply` on records placed at the nodes, pynrrd reading the files, bad input).

pub mod command;
pub mod field;
pub mod grid;
pub mod nrrd;
