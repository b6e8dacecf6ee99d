//! Known answers of the uncertainty's evaluation.

use super::*;

#[test]
fn norm_bounds_match_chi_square_quantiles() {
    // exact: sqrt(χ²_3(0.95)) = 2.7955, sqrt(χ²_1(0.95)) = 1.9600
    let b3 = norm_bound(&[1.0, 1.0, 1.0]);
    assert!((b3 - 2.7955).abs() < 0.01, "{b3}");
    let b1 = norm_bound(&[4.0, 0.0, 0.0]);
    assert!((b1 / 2.0 - 1.96).abs() < 0.03, "{b1}");
    assert_eq!(norm_bound(&[0.0; 3]), 0.0);
    assert!((scalar_bound(4.0) - 3.92).abs() < 1e-3);
    // t_9 = 2.262, t_30 = 2.042 (two-sided 95 %)
    assert!((student_inflation(9).sqrt() * 1.96 - 2.262).abs() < 0.005);
    assert!((student_inflation(30).sqrt() * 1.96 - 2.042).abs() < 0.002);
}

#[test]
fn a_monte_carlo_norm_is_within_its_bound_95_percent_of_the_time() {
    let mut rng = crate::common::random::Rng::derived(7, "norm-bound");
    let v = [4.0, 1.0, 0.25];
    let b = norm_bound(&v);
    let n = 100_000;
    let inside = (0..n)
        .filter(|_| v.iter().map(|s| (rng.normal() * s.sqrt()).powi(2)).sum::<f64>().sqrt() <= b)
        .count();
    let frac = inside as f64 / n as f64;
    assert!((frac - 0.95).abs() < 0.006, "{frac}");
}

#[test]
fn noise_is_piecewise_by_bin_and_grows_beyond() {
    let n = NoiseModel {
        edges_mm: vec![100.0, 200.0, 300.0],
        pairs: vec![10, 10],
        distance_mm: vec![1.0, 2.0],
        rotation_deg: vec![0.1, 0.2],
        distance_exponents: [1.0, 2.0],
        rotation_exponents: [0.0, 0.0],
    };
    assert_eq!(n.bounds(50.0), (2.0, 0.1));
    assert_eq!(n.bounds(100.0), (1.0, 0.1));
    assert_eq!(n.bounds(150.0), (1.0, 0.1));
    assert_eq!(n.bounds(250.0), (2.0, 0.2));
    assert_eq!(n.bounds(600.0), (8.0, 0.2));
}

#[test]
fn widening_is_by_bin_and_holds_beyond_the_last() {
    let within = Steps {
        edges_mm: vec![0.0, 20.0, 60.0],
        pairs: vec![300, 200],
        position: vec![1.0, 1.5],
        orientation: vec![1.2, 2.0],
    };
    let mut w = Widening {
        within: within.clone(),
        ..Widening::none()
    };
    assert_eq!(w.factors(0.0, true), [1.0, 1.2]);
    assert_eq!(w.factors(19.9, true), [1.0, 1.2]);
    assert_eq!(w.factors(20.0, true), [1.5, 2.0]);
    assert_eq!(w.factors(500.0, true), [1.5, 2.0]);
    // without a volume, beyond it is within
    assert_eq!(w.factors(20.0, false), [1.5, 2.0]);
    assert_eq!(Widening::none().factors(500.0, false), [1.0, 1.0]);
    w.beyond = Some(Beyond {
        volume: Volume {
            max_radius_mm: Some(750.0),
            half_space: Some(Plane {
                normal: [0.0, 0.0, 1.0],
                offset_mm: 350.0,
            }),
        },
        steps: Steps {
            position: vec![1.0, 3.0],
            orientation: vec![1.2, 4.0],
            ..within
        },
    });
    assert_eq!(w.factors(20.0, true), [1.5, 2.0]);
    assert_eq!(w.factors(20.0, false), [3.0, 4.0]);
    let v = &w.beyond.as_ref().unwrap().volume;
    assert!(v.contains(&Vec3::new(0.0, 0.0, 300.0)));
    assert!(!v.contains(&Vec3::new(0.0, 0.0, 400.0)), "beyond the plane");
    assert!(!v.contains(&Vec3::new(0.0, 760.0, 0.0)), "beyond the radius");
}

/// A one-zone block of two columns (terms 1 and 2) and two folds: the variance at a
/// sensor is `Σ_f (d_f · J)²` with `J = φ_t − φ_t(0)`.
#[test]
fn the_jackknife_variance_keeps_the_gauge() {
    let cov = BlockCovariance {
        zones: vec![BlockZone {
            zone: 0,
            offset: 0,
            skip: 1,
        }],
        columns: 2,
        frames: 10,
        folds_skipped: 0,
        left_out: vec![0, 1],
        x: vec![vec![1.0, 0.0], vec![0.0, 2.0]],
        y: vec![vec![0.0, 0.0], vec![0.0, 0.0]],
        z: vec![vec![1.0, 1.0], vec![1.0, -1.0]],
    };
    let c = Compiled::new(std::slice::from_ref(&cov), 1, &[1.0, 1.0, 1.0]).unwrap();
    let mut j = Vec::new();
    // φ = (1, 3, 5), φ(0) = (1, 1, 1): J = (2, 4)
    assert_eq!(c.jacobian(0, &[1.0, 3.0, 5.0], &[1.0, 1.0, 1.0], &mut j), 0);
    assert_eq!(j, vec![2.0, 4.0]);
    // x: 2² + 8²; y: 0; z: 6² + 2²
    let mut p = Vec::new();
    c.project(0, &j, &mut p);
    assert_eq!(p, vec![2.0, 8.0, 0.0, 0.0, 6.0, -2.0]);
    let v = Compiled::variance(&p);
    assert_eq!(v.map(|x| x / student_inflation(1)), [68.0, 0.0, 40.0]);
    // at the gauge's point J = 0
    c.jacobian(0, &[1.0, 1.0, 1.0], &[1.0, 1.0, 1.0], &mut j);
    c.project(0, &j, &mut p);
    assert_eq!(Compiled::variance(&p), [0.0; 3]);
    // without forming J: the same projections (to single precision)
    for phi in [[1.0, 3.0, 5.0], [0.5, -2.0, 7.1]] {
        c.jacobian(0, &phi, &[1.0, 1.0, 1.0], &mut j);
        c.project(0, &j, &mut p);
        let mut q = Vec::new();
        assert_eq!(c.project_phi(0, &phi, &mut q), 0);
        assert_eq!(q.len(), LANES, "padded");
        assert!(q[6..].iter().all(|&x| x == 0.0), "{q:?}");
        for (a, b) in p.iter().zip(&q) {
            assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "{p:?} {q:?}");
        }
    }
    let mut bad = cov;
    bad.x[1].push(0.0);
    assert_eq!(
        Compiled::new(&[bad], 1, &[1.0, 1.0, 1.0]).unwrap_err(),
        UncertaintyError::Fold { columns: 2, found: 3 }
    );
}

/// Both fields projected in one pass are each field projected alone, to the bit: the
/// default shape (ten folds: four vectors of eight lanes a field) and a shape that falls
/// back to one pass a field (two folds: two vectors), two zones, a zero term skipped; and
/// fields of different terms are projected apart.
#[test]
fn both_fields_at_once_are_each_field_alone() {
    let mut rng = crate::common::random::Rng::new(5);
    for folds in [10, 2] {
        let cols = 2 * 34 - 1;
        let mut cov = |skip0: usize| BlockCovariance {
            zones: vec![
                BlockZone {
                    zone: 0,
                    offset: 0,
                    skip: skip0,
                },
                BlockZone {
                    zone: 1,
                    offset: 34 - skip0,
                    skip: 0,
                },
            ],
            columns: cols + 1 - skip0,
            frames: 100,
            folds_skipped: 0,
            left_out: vec![10; folds],
            x: (0..folds)
                .map(|_| (0..cols + 1 - skip0).map(|_| rng.range(-1.0, 1.0)).collect())
                .collect(),
            y: (0..folds)
                .map(|_| (0..cols + 1 - skip0).map(|_| rng.range(-1.0, 1.0)).collect())
                .collect(),
            z: (0..folds)
                .map(|_| (0..cols + 1 - skip0).map(|_| rng.range(-1.0, 1.0)).collect())
                .collect(),
        };
        let phi0: Vec<f64> = (0..34).map(|t| if t == 0 { 1.0 } else { 0.1 * t as f64 }).collect();
        let fields = [cov(1), cov(1)].map(|c| Compiled::new(&[c], 2, &phi0).unwrap());
        // the reference zone's constant a column in one field, not the other: apart
        let other = Compiled::new(&[cov(0)], 2, &phi0).unwrap();
        let mut out = [Vec::new(), Vec::new()];
        assert_eq!(
            Compiled::project_phi_both([&fields[0], &other], 0, &phi0, &mut out),
            None
        );
        for z in 0..2 {
            let mut phi: Vec<f64> = (0..34).map(|_| rng.range(-3.0, 3.0)).collect();
            phi[7] = 0.0;
            let mut both = [Vec::new(), Vec::new()];
            let got = Compiled::project_phi_both([&fields[0], &fields[1]], z, &phi, &mut both);
            assert_eq!(got, Some([0, 0]));
            for k in 0..2 {
                let mut alone = Vec::new();
                fields[k].project_phi(z, &phi, &mut alone);
                assert_eq!(
                    both[k].iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    alone.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    "field {k}, zone {z}"
                );
            }
        }
    }
}
