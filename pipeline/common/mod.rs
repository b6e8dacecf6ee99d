//! Types every stage shares and that import nothing from the stages: geometry and
//! rotation conventions, the calibration object and its pair relations, the pair metrics,
//! seeded random streams, column contracts, dates, LaTeX tables, quantiles, a stable sort by
//! buckets, values by distance bin, and a session's frames as the numerical stages use them.

pub mod base64;
pub mod bins;
pub mod columns;
pub mod frameset;
pub mod geometry;
pub mod latex;
pub mod metrics;
pub mod object;
pub mod provenance;
pub mod quantile;
pub mod random;
pub mod sort;
pub mod time;
pub mod zones;
