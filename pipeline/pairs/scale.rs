//! A wrong declared unit, caught where it shows: a log in inches read as centimetres (or
//! the reverse, or millimetres and metres in a table) has every position scaled by the
//! ratio of the two units, and so has every distance between the object's sensors. The
//! median of the measured distances over the known ones (METHOD.md section 2) is then
//! 2.54, 1/2.54, 10, 25.4… instead of about 1 (distortion changes it by a few per cent);
//! without this check the volume filters drop every frame and the fit says only that no
//! frame is left.

use crate::common::frameset::FrameSet;
use crate::common::object::Object;
use crate::config::raw::RawLengthUnit;

/// How far from 1 the median ratio may be before the scale is wrong.
const TOLERANCE: f64 = 0.2;
/// How close to a ratio of two units it must be to name them.
const UNIT_MATCH: f64 = 0.03;
/// Fewer frames than this say nothing.
const MIN_FRAMES: usize = 10;

/// The object's measured distances do not match its known ones.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScaleError {
    #[error(
        "session {session}: the object's measured inter-sensor distances are {ratio:.3} times the known ones: the positions look like {actual} read as {declared}; set the session's tracker.units to `{actual_key}`"
    )]
    Unit {
        session: String,
        ratio: f64,
        actual: &'static str,
        declared: &'static str,
        actual_key: &'static str,
    },
    #[error(
        "session {session}: the object's measured inter-sensor distances are {ratio:.3} times the known ones: check the object's geometry (object.stations) and tracker.units"
    )]
    Geometry { session: String, ratio: f64 },
}

fn unit_words(u: RawLengthUnit) -> &'static str {
    match u {
        RawLengthUnit::Inch => "inches",
        RawLengthUnit::Centimetre => "centimetres",
        RawLengthUnit::Millimetre => "millimetres",
        RawLengthUnit::Metre => "metres",
    }
}

/// The median of `|p_j − p_i| / L_ij` over the pairs of every frame, if there are enough.
pub fn distance_ratio(object: &Object, frames: &FrameSet, map: &[usize]) -> Option<f64> {
    if frames.len() < MIN_FRAMES {
        return None;
    }
    let pairs = object.pairs();
    let mut r: Vec<f64> = (0..frames.len())
        .flat_map(|f| {
            pairs
                .iter()
                .map(move |pr| (frames.p[map[pr.j]][f] - frames.p[map[pr.i]][f]).norm() / pr.l_ij)
        })
        .filter(|x| x.is_finite())
        .collect();
    if r.is_empty() {
        return None;
    }
    let mid = r.len() / 2;
    Some(*r.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// Checks a session's scale; `declared` is the unit its positions were read in (`None`:
/// unknown, a table's own scale).
pub fn check(session: &str, ratio: f64, declared: Option<RawLengthUnit>) -> Result<(), ScaleError> {
    if (ratio - 1.0).abs() <= TOLERANCE {
        return Ok(());
    }
    let units = [
        RawLengthUnit::Inch,
        RawLengthUnit::Centimetre,
        RawLengthUnit::Millimetre,
        RawLengthUnit::Metre,
    ];
    if let Some(declared) = declared {
        // the unit the numbers really were in: declared mm per unit / ratio
        let actual_mm = declared.mm() / ratio;
        if let Some(actual) = units
            .into_iter()
            .find(|u| *u != declared && (u.mm() / actual_mm - 1.0).abs() < UNIT_MATCH)
        {
            return Err(ScaleError::Unit {
                session: session.to_string(),
                ratio,
                actual: unit_words(actual),
                declared: unit_words(declared),
                actual_key: actual.name(),
            });
        }
    }
    Err(ScaleError::Geometry {
        session: session.to_string(),
        ratio,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ratio_of_two_units_is_named_and_the_right_one_passes() {
        assert_eq!(check("s", 1.02, Some(RawLengthUnit::Inch)), Ok(()));
        assert_eq!(check("s", 0.85, Some(RawLengthUnit::Inch)), Ok(()));
        let e = check("cal", 10.0 / 25.4, Some(RawLengthUnit::Centimetre)).unwrap_err();
        assert!(
            e.to_string()
                .contains("session cal: the object's measured inter-sensor distances are 0.394 times the known ones: the positions look like inches read as centimetres; set the session's tracker.units to `in`"),
            "{e}"
        );
        let e = check("v", 2.54 * 1.01, Some(RawLengthUnit::Inch)).unwrap_err();
        assert!(e.to_string().contains("look like centimetres read as inches"), "{e}");
        // measured / known = declared mm per unit / actual mm per unit
        let e = check("t", 0.1, Some(RawLengthUnit::Millimetre)).unwrap_err();
        assert!(
            e.to_string().contains("look like centimetres read as millimetres"),
            "{e}"
        );
        let e = check("t", 25.4, Some(RawLengthUnit::Inch)).unwrap_err();
        assert!(e.to_string().contains("look like millimetres read as inches"), "{e}");
        let e = check("t", 1000.0, Some(RawLengthUnit::Metre)).unwrap_err();
        assert!(e.to_string().contains("look like millimetres read as metres"), "{e}");
        // not a ratio of units: the geometry is suspect
        let e = check("g", 1.5, Some(RawLengthUnit::Inch)).unwrap_err();
        assert!(matches!(e, ScaleError::Geometry { .. }), "{e}");
        assert!(matches!(
            check("g", 2.54, None).unwrap_err(),
            ScaleError::Geometry { .. }
        ));
    }
}
