//! The `fit` stage (`stages.fit`, METHOD.md section 5): the model from the calibration
//! sessions. [`task`] gathers the kept calibration frames ([`calibration`]), chooses the
//! degree and ridge when asked ([`select`]), fits ([`solve`]: [`prepare`] the sensors and
//! blocks, [`design`] and [`qr`] the least-squares problems, [`field`] and [`stage`] the
//! orientation then position iterations) and fixes the constants ([`constants`]).
//! Its keys are [`config`]'s; its input and output types [`data`]'s.

pub mod calibration;
pub mod config;
pub mod constants;
pub mod data;
pub mod design;
pub mod field;
pub mod prepare;
pub mod qr;
pub mod select;
pub mod solve;
pub mod stage;
pub mod task;
