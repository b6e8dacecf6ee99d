//! Figures for papers, as SVG and PNG, without any external program: line charts with SD
//! bands (error against a swept parameter, against distance from the transmitter) and
//! scatter projections coloured by a value (calibration frames on the frontal and lateral
//! planes, thesis annex VI).
//!
//! Drawn by [`canvas`] (our own small renderer: the SVG and the PNG come from one list of
//! primitives). Colours are the Okabe–Ito palette, readable by colour-blind readers;
//! scatter colours follow a viridis-like ramp. Axis labels carry units; fonts are 13–15 px
//! on 900 × 420 px panels pairs.
//!
//! Files: [`canvas`] (the primitives, SVG and PNG), [`charts`] (the chart types).

pub mod canvas;
pub mod charts;
