//! Model selection: the degree and the ridge chosen by cross-validation on the calibration
//! frames (`fit.select`).
//!
//! Neighbouring frames of a sweep are nearly identical, so random folds would score a
//! model on frames it has practically seen. The folds are therefore **contiguous blocks**
//! of the calibration frames in recording order (sessions one after the other). For each
//! candidate (degree × ridge × sensor terms, the last when `select.sensor_terms` asks) and fold, the model is fitted on the other folds with the
//! variant's other parameters, and the held-out frames are corrected with it; the fold's
//! score is the mean of the two error ratios after/before correction of its pairs (mean
//! distance error, mean rotation error), so that millimetres and degrees weigh alike and a
//! score of 1 means "no better than no correction". The candidate's score is the mean over
//! folds; the lowest wins (ties, within [`TIE`]: the first listed). A candidate that some fold cannot fit
//! (too few frames, rank-deficient) is refused with the reason, never chosen. Held-out
//! sensors whose orientation correction is undefined (`|f_q| ≥ 1`) leave their frame out of
//! the score, and are counted.

use crate::common::geometry::{Quat, Vec3};
use crate::common::object::Object;
use crate::fit::config::FitParams;
use crate::fit::config::Ridge;
use crate::fit::config::SelectParams;
use crate::fit::data::FitData;
use crate::fit::data::FitError;
use crate::fit::solve::fit;
use crate::model::file::{CandidateScore, Model, RidgeReport, SelectionReport};

/// Scores (ratios) within this of each other are tied, and the first listed wins: two
/// fits that are both exact score about 1e-8 and differ by rounding alone (4e-15 measured:
/// the sensor terms, estimated with their own field, are 1e-12 and not 0), and the
/// simpler candidate is listed first.
pub const TIE: f64 = 1e-9;

fn report(r: &Option<Ridge>) -> Option<RidgeReport> {
    r.map(|r| RidgeReport {
        position: r.position,
        orientation: r.orientation,
        degree_weighted: r.degree_weighted,
    })
}

/// The frames `range` of `data`.
fn frames_of(data: &FitData, frames: impl Iterator<Item = usize>) -> FitData {
    let k = data.k;
    let mut out = FitData {
        k,
        p: Vec::new(),
        q: Vec::new(),
    };
    for f in frames {
        out.p.extend_from_slice(&data.p[f * k..(f + 1) * k]);
        out.q.extend_from_slice(&data.q[f * k..(f + 1) * k]);
    }
    out
}

/// (Σ distance after / Σ before, Σ rotation after / Σ before, frames refused) of `held`:
/// the errors before against `object`, after against `after` (the fold's refined object,
/// with `fit.refine_object`; else the same).
fn held_out_ratios(
    (object, after): (&Object, &Object),
    model: &crate::model::file::CompiledModel,
    held: &FitData,
) -> (f64, f64, usize) {
    let pairs = object.pairs();
    let pairs_after = after.pairs();
    let k = held.k;
    let mut phi = vec![0.0; model.model.exponents.len()];
    let (mut db, mut da, mut rb, mut ra, mut refused) = (0.0, 0.0, 0.0, 0.0, 0);
    let mut cp = vec![Vec3::zeros(); k];
    let mut cq = vec![Quat::identity(); k];
    for f in 0..held.frames() {
        let mut ok = true;
        for s in 0..k {
            let station = Some(object.stations[s].station);
            let c = model.correct_station(station, &held.p[f * k + s], &held.q[f * k + s], &mut phi);
            ok &= c.ok;
            cp[s] = c.p;
            cq[s] = c.q;
        }
        if !ok {
            refused += 1;
            continue;
        }
        for (pr, pa) in pairs.iter().zip(&pairs_after) {
            let (i, j) = (f * k + pr.i, f * k + pr.j);
            let before = crate::common::metrics::pair_errors(pr, &held.p[i], &held.q[i], &held.p[j], &held.q[j]);
            let after = crate::common::metrics::pair_errors(pa, &cp[pr.i], &cq[pr.i], &cp[pr.j], &cq[pr.j]);
            db += before.distance_mm;
            da += after.distance_mm;
            rb += before.rotation_deg;
            ra += after.rotation_deg;
        }
    }
    (da / db.max(1e-300), ra / rb.max(1e-300), refused)
}

/// Scores every candidate and returns the parameters of the best one and the report.
pub fn select(
    object: &Object,
    data: &FitData,
    base: &FitParams,
    sp: &SelectParams,
) -> Result<(FitParams, SelectionReport), FitError> {
    let n = data.frames();
    let folds = sp.folds.clamp(2, n.max(2));
    let bounds: Vec<usize> = (0..=folds).map(|i| i * n / folds).collect();
    let mut candidates = Vec::new();
    let grid = sp.degrees.iter().flat_map(|&d| {
        sp.ridges
            .iter()
            .flat_map(move |r| sp.sensor_terms.iter().map(move |&t| (d, r, t)))
    });
    for (degree, ridge, sensor_terms) in grid {
        let params = FitParams {
            degree,
            ridge: *ridge,
            sensor_terms,
            ..base.clone()
        };
        let mut c = CandidateScore {
            degree,
            ridge: report(ridge),
            sensor_terms,
            score: None,
            distance_ratio: None,
            rotation_ratio: None,
            fold_scores: Vec::new(),
            refused: None,
            frames_refused: 0,
        };
        let (mut dsum, mut rsum) = (0.0, 0.0);
        for i in 0..folds {
            let (lo, hi) = (bounds[i], bounds[i + 1]);
            let train = frames_of(data, (0..lo).chain(hi..n));
            let held = frames_of(data, lo..hi);
            match fit(object, &train, &params) {
                Ok(fitted) => {
                    let refined = fitted.refined.map(|r| r.object);
                    let mut model = Model::bare(&params.shape(), fitted.zones);
                    model.sensor_terms = fitted.sensor_terms.as_ref().map(|t| t.to_file(object));
                    let model = model.compile();
                    let after = refined.as_ref().unwrap_or(object);
                    let (d, r, refused) = held_out_ratios((object, after), &model, &held);
                    c.fold_scores.push((d + r) / 2.0);
                    c.frames_refused += refused;
                    dsum += d;
                    rsum += r;
                }
                Err(e) => {
                    c.refused = Some(format!("fold {} of {folds}: {e}", i + 1));
                    break;
                }
            }
        }
        if c.refused.is_none() {
            let f = folds as f64;
            c.distance_ratio = Some(dsum / f);
            c.rotation_ratio = Some(rsum / f);
            c.score = Some(c.fold_scores.iter().sum::<f64>() / f);
        }
        candidates.push((params, c));
    }
    let best = candidates
        .iter()
        .enumerate()
        .filter_map(|(i, (_, c))| c.score.map(|s| (i, s)))
        .fold(None, |acc: Option<(usize, f64)>, (i, s)| match acc {
            Some((_, b)) if b <= s + TIE => acc,
            _ => Some((i, s)),
        });
    let Some((best, _)) = best else {
        let why = candidates
            .first()
            .and_then(|(_, c)| c.refused.clone())
            .unwrap_or_else(|| "no candidate".into());
        return Err(FitError::NoCandidate { first: why });
    };
    let chosen = candidates[best].0.clone();
    let report = SelectionReport {
        method: format!(
            "{folds} contiguous blocks of the calibration frames in recording order; each candidate fitted on the other blocks, scored on the held-out block's pairs by (distance after/before + rotation after/before) / 2, averaged over blocks; lowest wins"
        ),
        folds,
        chosen_degree: chosen.degree,
        chosen_ridge: report(&chosen.ridge),
        chosen_sensor_terms: chosen.sensor_terms,
        candidates: candidates.into_iter().map(|(_, c)| c).collect(),
    };
    Ok((chosen, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::solve::tests::{poses, synthetic, tetra};
    use crate::model::basis::BasisKind;

    #[test]
    fn cross_validation_finds_the_degree_of_a_polynomial_field() {
        // a degree-2 field with noise-free data: degree 1 cannot follow it, degree 2 and
        // above can; the first candidate at the minimum score is degree 2
        let (_, data) = synthetic(BasisKind::Legendre, 2, vec![], &poses(400, 7, 250.0, 700.0), 11);
        let object = tetra();
        let sp = SelectParams {
            degrees: vec![1, 2, 3],
            ridges: vec![None],
            sensor_terms: vec![false],
            folds: 4,
        };
        let (chosen, rep) = select(&object, &data, &FitParams::default_for(4), &sp).unwrap();
        let scores: Vec<f64> = rep.candidates.iter().map(|c| c.score.unwrap()).collect();
        // degree 1 cannot follow the field; degrees 2 and 3 reproduce it (to rounding)
        assert!(scores[0] > 0.1, "{scores:?}");
        assert!(scores[1] < 1e-4 && scores[2] < 1e-4, "{scores:?}");
        // the choice is the first candidate of the lowest score, and it is what is returned
        let best = (0..scores.len()).fold(0, |b, i| if scores[i] + TIE < scores[b] { i } else { b });
        assert_eq!(chosen.degree, sp.degrees[best], "{scores:?}");
        assert_eq!(rep.chosen_degree, chosen.degree);
        // a candidate's score is the mean over folds of (distance ratio + rotation ratio) / 2
        for c in &rep.candidates {
            let mean = c.fold_scores.iter().sum::<f64>() / c.fold_scores.len() as f64;
            assert!((c.score.unwrap() - mean).abs() < 1e-12, "{c:?}");
            let halves = (c.distance_ratio.unwrap() + c.rotation_ratio.unwrap()) / 2.0;
            assert!((c.score.unwrap() - halves).abs() < 1e-9, "{c:?}");
        }
    }

    #[test]
    fn candidates_that_cannot_be_fitted_are_refused_not_chosen() {
        // 40 undistorted frames: too few for degree 6 in a fold of 20, enough for degree 1
        let object = tetra();
        let data = {
            let mut d = FitData {
                k: 4,
                p: Vec::new(),
                q: Vec::new(),
            };
            for (c, r) in poses(40, 3, 250.0, 700.0) {
                for st in &object.stations {
                    d.p.push(c + r * st.t);
                    d.q.push(r * st.r);
                }
            }
            d
        };
        let sp = SelectParams {
            degrees: vec![6, 1],
            ridges: vec![None],
            sensor_terms: vec![false],
            folds: 2,
        };
        let (chosen, rep) = select(&object, &data, &FitParams::default_for(4), &sp).unwrap();
        assert!(
            rep.candidates[0].refused.as_deref().unwrap().contains("fold 1 of 2"),
            "{rep:?}"
        );
        assert_eq!(chosen.degree, 1);
    }

    #[test]
    fn cross_validation_says_whether_the_sensor_terms_pay() {
        // receivers with coil errors: the terms pay on held-out frames; without, the two
        // candidates tie (both exact) and the first, no terms, is kept
        let object = tetra();
        let e = [2e-3, -3e-3, 1e-3, 1.5e-3, -1e-3, 2.5e-3];
        let terms = crate::model::sensors::SensorTerms {
            form: String::new(),
            stations: object
                .stations
                .iter()
                .map(|st| crate::model::sensors::SensorStation {
                    station: st.station,
                    orientation: e,
                    orientation_se: [0.0; 6],
                    position: e,
                    position_se: [0.0; 6],
                })
                .collect(),
            separability: [0.0; 2],
        };
        let sp = SelectParams {
            degrees: vec![2],
            ridges: vec![None],
            sensor_terms: vec![false, true],
            folds: 4,
        };
        let ps = poses(400, 7, 250.0, 700.0);
        for (with, expected) in [(Some(terms), true), (None, false)] {
            let (_, data) =
                crate::fit::solve::tests::synthetic_with_terms(&object, BasisKind::Legendre, 2, vec![], &ps, 11, with);
            let (chosen, rep) = select(&object, &data, &FitParams::default_for(2), &sp).unwrap();
            let scores: Vec<f64> = rep.candidates.iter().map(|c| c.score.unwrap()).collect();
            assert_eq!(chosen.sensor_terms, expected, "{scores:?}");
            assert_eq!(rep.chosen_sensor_terms, expected);
            assert!(rep.candidates[1].sensor_terms && !rep.candidates[0].sensor_terms);
            if expected {
                assert!(scores[1] < 1e-4 && scores[0] > 10.0 * scores[1], "{scores:?}");
            }
        }
    }
}
