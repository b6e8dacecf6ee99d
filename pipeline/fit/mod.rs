//! The `fit` stage (`stages.fit`): the model from the calibration sessions.

pub mod calibration;
pub mod constants;
pub mod qr;
pub mod select;
pub mod solve;
pub mod task;
