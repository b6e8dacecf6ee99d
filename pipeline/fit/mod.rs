//! The `fit` stage (`stages.fit`): the model from the calibration sessions.

pub mod qr;
pub mod select;
pub mod solve;
