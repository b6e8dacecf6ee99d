//! Optical ground truth: rigid registration of markers, the clock offset, sensor truth,
//! registrations and absolute errors.

pub mod absolute;
pub mod clock;
pub mod rigid;
