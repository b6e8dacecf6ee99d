//! The study tables: every variant side by side, repeats, the headline and the sweep
//! figures (`OUT/study/`).

pub mod combine;
