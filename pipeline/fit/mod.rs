//! The `fit` stage: the model from a variant's calibration sessions (METHOD.md section 5).
//!
//! - **Keys**: `stages.fit` ([`config`]: basis, degree, method, solver, ridge, robust,
//!   iterations, `select`, `reference_pose`, `refine_object`).
//! - **Output**: `OUT/variants/V/model.json` (the model file, `crate::model`).
//! - **Core**: [`solve`] (orientation then position: [`prepare`] the sensors and the
//!   blocks, [`design`], [`rhs`] and [`qr`] the least-squares problems, [`field`] the fields and
//!   residual targets, [`stage`] the iterations; and the direct fit), [`select`] (degree
//!   and ridge by cross-validation), [`data`] (the input and output types, the refusals),
//!   [`uncertainty`] (the fields' covariance, the noise by distance, the coverage),
//!   [`refine`] (`refine_object`: the object's stations estimated with the fields).
//!   **Shell**: [`task`] gathers the kept calibration frames ([`calibration`]), fits,
//!   fixes the constants ([`constants`]) and writes the model.
//! - **Tests**: unit tests in `solve` (known fields recovered, hand-solvable cases),
//!   `qr`, `select`; `cargo bench --bench fit`; end to end `tests/correction.rs`,
//!   `tests/optical.rs` (constants from the truth, the direct fit).

pub mod calibration;
pub mod config;
pub mod constants;
pub mod data;
pub mod design;
pub mod direct;
pub mod field;
pub mod prepare;
pub mod qr;
pub mod refine;
pub mod rhs;
pub mod select;
pub mod solve;
pub mod stage;
pub mod task;
pub mod uncertainty;
