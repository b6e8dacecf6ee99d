//! Known answers and properties of the fit's uncertainty: the growth of the noise with
//! distance, the bounds beyond the volume, the Cholesky solve, the folds' Gram matrices
//! summed with the design, the record bound's coverage, and records' bounds many at once
//! or from their frames' pair bounds (apply's) as one by one, to the bit.

use super::*;
use crate::fit::prepare::FOLDS;

#[test]
fn growth_recovers_a_power_law_and_is_clamped() {
    let r = [100.0, 200.0, 400.0];
    assert!((growth(&r, &r.map(|x: f64| 3.0 * x.powi(2))) - 2.0).abs() < 1e-12);
    assert_eq!(growth(&r, &r.map(|x: f64| x.powi(9))), 4.0);
    assert_eq!(growth(&r, &r.map(|x: f64| 1.0 / x)), 0.0);
    assert_eq!(growth(&r[..1], &[1.0]), 0.0);
    // falling as 1/r to the smallest value, then rising as r²
    let v = [4.0, 2.0, 1.0, 4.0];
    let g = growths(&[100.0, 200.0, 400.0, 800.0], &v);
    assert!((g[0] - 1.0).abs() < 1e-12 && (g[1] - 2.0).abs() < 1e-12, "{g:?}");
}

#[test]
fn beyond_the_volume_the_larger_factor_holds_and_within_it_the_held_out_one() {
    // the least factor of the correction term: e = √(n² + g²c²)
    assert!((needed_factor(5.0, 3.0, 2.0) - 2.0).abs() < 1e-12);
    assert_eq!(needed_factor(1.0, 3.0, 2.0), 0.0, "within the noise alone");
    let many = |d: f64, r: [f64; 2], n: usize| vec![(d, r); n];
    // held out: within the data 0.8 (the base), 20–40 mm 1.2 (× 1.5) and 0.6 (× 0.75)
    let held = [many(5.0, [0.8, 0.8], 1000), many(25.0, [1.2, 0.6], 400)].concat();
    // beyond the volume: needed factors 3 at 25 mm, 2 at 45 mm
    let outside = [many(25.0, [3.0, 1.1], 400), many(45.0, [2.0, 4.0], 300)].concat();
    let volume = Volume {
        max_radius_mm: Some(750.0),
        half_space: None,
    };
    let w = tables(held.clone(), outside.clone(), Some(volume.clone()));
    assert_eq!(w.within.edges_mm, [0.0, 20.0, 40.0]);
    assert_eq!(w.within.pairs, [1000, 400]);
    assert!((w.within.position[1] - 1.5).abs() < 1e-12, "{w:?}");
    assert_eq!(w.within.orientation, [1.0, 1.0], "never below 1");
    let b = w.beyond.as_ref().expect("frames beyond the volume");
    assert_eq!(b.volume, volume);
    assert_eq!(b.steps.edges_mm, [0.0, 20.0, 40.0, 60.0]);
    assert_eq!(b.steps.pairs, [0, 400, 300], "the pairs beyond the volume");
    // the larger of the two sources, then non-decreasing
    assert_eq!(b.steps.position, [1.0, 3.0, 3.0]);
    assert!((b.steps.orientation[1] - 1.1).abs() < 1e-12 && b.steps.orientation[2] == 4.0);
    // no volume filters, or too few frames beyond: the held-out table everywhere
    assert!(tables(held.clone(), outside, None).beyond.is_none());
    assert!(tables(held, many(25.0, [3.0, 3.0], 199), Some(volume)).beyond.is_none());
}

#[test]
fn cholesky_solves_and_refuses_what_is_not_positive_definite() {
    // [[4, 2], [2, 3]] x = [2, 5] → x = [-0.5, 2]
    let mut m = vec![4.0, 2.0, 2.0, 3.0];
    cholesky(&mut m, 2, &[4.0, 3.0]).unwrap();
    let mut b = vec![2.0, 5.0];
    cholesky_solve(&m, 2, &mut b);
    assert!((b[0] + 0.5).abs() < 1e-12 && (b[1] - 2.0).abs() < 1e-12, "{b:?}");
    let mut singular = vec![1.0, 1.0, 1.0, 1.0];
    assert!(cholesky(&mut singular, 2, &[1.0, 1.0]).is_none());
}

/// The design with uniform weights sums its folds' Gram matrices as it builds its rows
/// (folds cut across its chunks of rows here: 9,001 frames, folds of 901, chunks of
/// 2,731): the very bits of the matrices built from the rows again, which the
/// covariance used before; a weighted design leaves them to be built so.
#[test]
fn the_designs_fold_grams_are_those_of_its_rows_built_again() {
    use crate::fit::config::{FitParams, Method, Solver};
    use crate::fit::prepare::{blocks, fold_len, prepare};
    use crate::fit::solve::tests::{poses, synthetic, tetra};
    use crate::model::basis::BasisKind;
    for (method, frames) in [(Method::Difference, 9001), (Method::Gradient, 3001)] {
        let (_, data) = synthetic(BasisKind::Legendre, 3, vec![], &poses(frames, 17, 250.0, 700.0), 3);
        let params = FitParams {
            method,
            ..FitParams::default_for(3)
        };
        let prep = prepare(&tetra(), &data, &params).unwrap();
        let block = &blocks(&prep, &params).unwrap()[0];
        let folds: Vec<&[usize]> = block.frames.chunks(fold_len(block.frames.len())).collect();
        let design = prep.design(block, method, None, None, Solver::Qr).unwrap();
        let built = design.fold_grams.get().expect("summed with the rows");
        let again = prep.fold_grams(block, method, None, &folds);
        assert_eq!(built.len(), FOLDS);
        let bits = |g: &Vec<Vec<f64>>| g.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(built), bits(&again), "{method:?}");
        let w = vec![1.0; frames * prep.npairs()];
        let weighted = prep.design(block, method, Some(&w), None, Solver::Qr).unwrap();
        assert!(weighted.fold_grams.get().is_none());
    }
}

/// A degree-2 Legendre fit of an exact polynomial field measured with independent noise
/// (calibration `rep`), with its uncertainty (covariance, noise, coverage, widening), and
/// the true model.
fn fitted_with_uncertainty(rep: u64) -> (crate::model::file::Model, crate::model::file::CompiledModel) {
    use crate::common::random::Rng;
    use crate::fit::config::FitParams;
    use crate::fit::solve::tests::{poses, synthetic, tetra};
    use crate::model::basis::BasisKind;
    use crate::model::file::Model;
    use crate::model::uncertainty::Uncertainty;
    let degree = 2;
    let (truth, mut data) = synthetic(
        BasisKind::Legendre,
        degree,
        vec![],
        &poses(150, 1000 + rep, 250.0, 700.0),
        5,
    );
    let mut rng = Rng::new(rep);
    for p in data.p.iter_mut() {
        *p += Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
    }
    let params = FitParams {
        basis: BasisKind::Legendre,
        ..FitParams::default_for(degree)
    };
    let fitted = crate::fit::solve::fit(&tetra(), &data, &params).unwrap();
    let cov = fitted.covariance.clone().unwrap();
    let mut model = Model::bare(&params.shape(), fitted.zones.clone());
    let mut u = Uncertainty {
        method: String::new(),
        confidence: 0.95,
        folds: FOLDS,
        orientation: cov.orientation.clone(),
        position: cov.position.clone(),
        noise: noise_model(&tetra(), &data, &model.compile()),
        coverage: coverage(&data),
        widening: Widening::none(),
    };
    model.uncertainty = Some(u.clone());
    u.widening = widening(&tetra(), &data, &FitData::default(), None, &model.compile(), &cov);
    model.uncertainty = Some(u);
    (model, truth)
}

/// The record bound covers the correction's own error 95 % of the time, on an exact
/// polynomial field measured with independent noise: many calibrations, each fitted,
/// its bound compared with its true error at points of the volume.
#[test]
fn the_record_bound_covers_the_fits_own_error_95_percent_of_the_time() {
    use crate::fit::solve::tests::poses;
    let at = poses(60, 99, 300.0, 650.0);
    let (mut inside, mut total, mut ratio) = (0usize, 0usize, 0.0);
    for rep in 0..40u64 {
        let (model, truth) = fitted_with_uncertainty(rep);
        let u = model.uncertainty.as_ref().unwrap();
        let w = &u.widening.within;
        assert!(!w.position.is_empty() && u.widening.beyond.is_none(), "held-out pairs");
        assert!(
            w.position.windows(2).all(|p| p[0] <= p[1]) && w.position[0] >= 1.0,
            "{w:?}"
        );
        assert!(
            w.orientation.windows(2).all(|p| p[0] <= p[1]) && w.orientation[0] >= 1.0,
            "{w:?}"
        );
        let (i, t, r) = bound_coverage(&model.compile(), &truth, &at);
        (inside, total, ratio) = (inside + i, total + t, ratio + r);
    }
    let frac = inside as f64 / total as f64;
    // measured: 0.958 (mean error / bound 0.52)
    assert!(
        (0.90..=0.99).contains(&frac),
        "{frac} (mean error/bound {})",
        ratio / total as f64
    );
}

/// Many records' bounds at once (`model::batch`, the basis of eight positions evaluated
/// together) are those of one by one, to the bit, in the calibration's volume and beyond.
#[test]
fn many_record_bounds_at_once_are_one_by_one_to_the_bit() {
    use crate::fit::solve::tests::poses;
    let m = fitted_with_uncertainty(3).0.compile();
    let at: Vec<Vec3> = poses(203, 5, 150.0, 1200.0).into_iter().map(|(p, _)| p).collect();
    let zone: Vec<u8> = at.iter().map(|p| m.zone(p) as u8).collect();
    let mut many = vec![(0.0, 0.0); at.len()];
    m.record_bounds_many(&zone, &at, &mut many);
    let (mut phi, mut s) = (vec![0.0; m.basis.len()], crate::model::uncertainty::Sensor::default());
    for (i, p) in at.iter().enumerate() {
        let one = m.record_bounds(usize::from(zone[i]), p, &mut phi, &mut s);
        assert_eq!(
            (many[i].0.to_bits(), many[i].1.to_bits()),
            (one.0.to_bits(), one.1.to_bits()),
            "record {i}"
        );
        assert!(one.0 > 0.0 && one.1 > 0.0, "record {i}: {one:?}");
    }
}

/// Of a model's record bounds at `at` (station 0), how many cover its position field's
/// error against `truth`: (inside, total, the sum of error / bound).
pub(crate) fn bound_coverage(
    m: &crate::model::file::CompiledModel,
    truth: &crate::model::file::CompiledModel,
    at: &[(Vec3, crate::common::geometry::Quat)],
) -> (usize, usize, f64) {
    let (mut phi, mut s) = (vec![0.0; m.basis.len()], crate::model::uncertainty::Sensor::default());
    let (mut inside, mut ratio) = (0, 0.0);
    for (p, _) in at {
        let (fp, _, _) = m.fields_at(p, &mut phi);
        let (tp, _, _) = truth.fields_at(p, &mut phi);
        let (bound, _) = m.record_bounds(0, p, &mut phi, &mut s);
        let error = (fp - tp).norm();
        inside += usize::from(error <= bound);
        ratio += error / bound;
    }
    (inside, at.len(), ratio)
}

/// A frame's pair bounds give the bounds of the records its sensors are
/// (`apply::correct::pair_bounds` with the chunk's records known), the records' own to the
/// bit: every sensor with its record's station, zone and position is given, one whose
/// position differs by a bit is left to the records' own computation, and the tables (the
/// CSV one too) are those of the records alone.
#[test]
fn a_frames_pair_bounds_give_its_records_bounds_to_the_bit() {
    use crate::apply::correct::{KnownRecords, correct_records, correct_records_unbounded, pair_bounds};
    use crate::common::frameset::FrameSet;
    use crate::common::geometry::wxyz;
    use crate::fit::solve::tests::{poses, tetra};
    use crate::formats::records::RecordBuf;
    let m = fitted_with_uncertainty(3).0.compile();
    let object = tetra();
    let stations: Vec<u8> = object.stations.iter().map(|s| s.station).collect();
    let k = stations.len();
    let (n, first) = (30, 10u64);
    let at = poses(n * k, 7, 300.0, 650.0);
    let mut recs = RecordBuf::default();
    let mut frames = FrameSet::empty(&stations);
    frames.frame = (0..n as u64).collect();
    for f in 0..n {
        for (s, &station) in stations.iter().enumerate() {
            let (p, q) = at[f * k + s];
            recs.station.push(station);
            recs.time_s.push(f as f64);
            recs.pose.push(&[p.x, p.y, p.z], &wxyz(&q));
            frames.p[s].push(p);
            frames.q[s].push(q);
            frames.record[s].push(first + (f * k + s) as u64);
        }
    }
    // one sensor a bit away from its record
    frames.p[1][3].x = frames.p[1][3].x.next_up();
    let e = crate::pairs::errors::pair_table(&object, &frames).unwrap();
    let alone = correct_records(&m, "s", first, &recs, true);
    let unbounded = correct_records_unbounded(&m, "s", first, &recs);
    let known = KnownRecords::new(first, &recs, &unbounded.table);
    let (pairs, given) = pair_bounds(&m, &frames, &e, Some(&known));
    assert_eq!(
        pairs,
        pair_bounds(&m, &frames, &e, None).0,
        "the pair bounds themselves"
    );
    assert_eq!(given.len(), n * k - 1, "every sensor that is its record");
    assert!(given.iter().all(|&(i, _)| i != 3 * k + 1), "not the one a bit away");
    let shared = unbounded.bound(&m, &recs, &given, true);
    assert_eq!(shared.table, alone.table);
    assert_eq!(shared.csv, alone.csv);
    assert!(!alone.table.columns.is_empty() && shared.stats.corrected == (n * k) as u64);
}
