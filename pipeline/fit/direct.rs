//! The direct fit (`method: direct`) iterated with each calibration session's clock offset
//! and lab registration (issue 14, point 6).
//!
//! The direct fit is trained on the calibration's truth, which the ingest put on the
//! tracker's clock and in its frame with an offset from the speed profiles and a
//! registration from the sensors near the transmitter. Without a registration dwell those
//! are off (0.26° and 5.8 ms from an ingest made so in `tests/optical.rs`), and the fit
//! learns them: its validation errors rose from 0.846 mm / 0.151° to 0.880 / 0.158 there
//! (0.845 / 0.151 from either start since).
//! So, as the absolute errors after apply do (`truth::joint`): fit, correct the
//! calibration's kept frames, estimate each session's offset and registration jointly
//! against its corrected positions (from the ingest's), put its truth at them, and fit
//! again, until no offset moves by more than [`SETTLED_S`] (at most [`ROUNDS`] rounds).
//! A frame that has no truth at the new offset (at the track's ends) keeps its previous
//! one. The fit's stage reports say how many rounds and how far the last one moved.

use crate::common::geometry::Vec3;
use crate::common::object::Object;
use crate::fit::calibration::Calibration;
use crate::fit::config::FitParams;
use crate::fit::data::{FitError, Fitted};
use crate::fit::solve::fit_direct;
use crate::model::file::Model;
use crate::truth::track::sensor_truth;

/// Rounds of refinement at most.
pub const ROUNDS: usize = 5;
/// No session's offset moved by more than this, s: settled.
pub const SETTLED_S: f64 = 1e-5;

/// The direct fit of `cal`, its sessions' clocks and registrations refined (and left in
/// `cal.direct`, its truth at them).
pub fn fit(object: &Object, cal: &mut Calibration, params: &FitParams) -> Result<Fitted, FitError> {
    let mut fitted = fit_direct(object, &cal.data, &cal.truth_p, &cal.truth_q, params)?;
    let k = object.stations.len();
    let mut rounds = 0;
    let mut moved = 0.0f64;
    while rounds < ROUNDS {
        let compiled = Model::bare(&params.shape(), fitted.zones.clone()).compile();
        let mut phi = vec![0.0; compiled.basis.len()];
        moved = 0.0;
        for s in &mut cal.direct {
            let sensors = (s.first * k..(s.first + s.times.len()) * k).map(|i| {
                let c = compiled.correct(&cal.data.p[i], &cal.data.q[i], &mut phi);
                c.ok.then_some(c.p)
            });
            let corrected: Vec<Option<Vec3>> = sensors.collect();
            let Some(joint) = crate::truth::joint::estimate(
                object,
                &s.track,
                &s.times,
                &|f, st| corrected[f * k + st],
                s.offset_s,
                &s.registration,
            ) else {
                continue;
            };
            let poses = sensor_truth(object, &s.track, &s.times, joint.offset_s);
            for (f, pose) in poses.iter().enumerate() {
                for (st, (p, q)) in pose.iter().flatten().enumerate() {
                    let (p, q) = joint.registration.map(p, q);
                    cal.truth_p[(s.first + f) * k + st] = p;
                    cal.truth_q[(s.first + f) * k + st] = q;
                }
            }
            moved = moved.max((joint.offset_s - s.offset_s).abs());
            s.offset_s = joint.offset_s;
            s.registration = joint.registration;
        }
        rounds += 1;
        fitted = fit_direct(object, &cal.data, &cal.truth_p, &cal.truth_q, params)?;
        if moved <= SETTLED_S {
            break;
        }
    }
    let note = format!(
        "; the calibration's clock and registration refined against its corrected poses, {rounds} round(s), the last moving an offset by {:.1} µs",
        moved * 1e6
    );
    fitted.orientation.stop.push_str(&note);
    fitted.position.stop.push_str(&note);
    Ok(fitted)
}
