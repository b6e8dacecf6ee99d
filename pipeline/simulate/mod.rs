//! `pipeline simulate`: sessions from a **simulated** lab — a synthetic but physically
//! motivated distortion field ([`field`]), the four-sensor calibration object, an
//! operator's sweeps ([`motion`]), FASTRAK's sequential station sampling at 120 Hz, its
//! noise, rare spikes and the defects real captures show (dropped records, lost bytes,
//! fused lines, a truncated last line). Nothing here is a measurement: every number the
//! sample sessions give is a property of this simulation.
//!
//! The output of one session is its raw log (in any supported format and output list, in
//! inches or centimetres, optionally compressed) and its ground truth
//! (`ID.truth.parquet`: every simulated record's true pose, the distorted pose before
//! noise, and what became of it in the log). The same seed gives the same bytes.
//!
//! The default scene is calibrated so that, with the object of the default study (a
//! regular tetrahedron of 200 mm edges), inside 75 cm of the transmitter and 30 cm above
//! the slab, the pair distance errors average about 5–8 mm and the rotation errors about
//! 1.5°, as in the thesis (METHOD.md section 9); `pipeline simulate --report` prints them.
//!
//! Files: [`session`] (a session: scene, records, defects, writing), [`field`],
//! [`motion`], [`write`] (raw formats), [`optical`] (the optical recording), [`report`]
//! (`--report`'s statistics).

pub mod field;
pub mod motion;
pub mod optical;
pub mod report;
pub mod session;
pub mod write;
