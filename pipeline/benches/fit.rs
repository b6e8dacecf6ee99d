//! The fit and apply, one thread (faer sequential), on frames of the 200 mm object measured
//! through the default simulated field: issue 3's targets are a degree-4 fit of 10,000
//! frames in under 50 ms, of 100,000 in under 0.5 s, and apply at 5 million records per
//! second or more. The `qr` group times the factorisation alone, ours against faer's
//! (throughput in flops: `2mn²` to factor, `4mn` per right-hand side to solve).
//!
//! `cargo bench --bench fit`

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::UnitQuaternion;
use pipeline::common::geometry::Vec3;
use pipeline::common::random::Rng;
use pipeline::fit::config::FitParams;
use pipeline::fit::config::Method;
use pipeline::fit::data::FitData;
use pipeline::fit::qr::TallQr;
use pipeline::fit::solve::fit;
use pipeline::formats::records::{Record, RecordBuf};
use pipeline::simulate::session::{Scene, tetrahedron};

/// `n` frames: random poses in the calibration volume, measured through the default field.
fn frames(n: usize) -> FitData {
    let scene = Scene::default_scene();
    let object = tetrahedron(200.0);
    let mut rng = Rng::new(1);
    let mut data = FitData {
        k: 4,
        p: Vec::with_capacity(4 * n),
        q: Vec::with_capacity(4 * n),
    };
    while data.frames() < n {
        let u = rng.unit_vector();
        let c = Vec3::new(u[0], u[1].abs(), u[2]) * rng.range(250.0, 600.0);
        if c.y < 200.0 || c.z > 300.0 {
            continue;
        }
        let r = UnitQuaternion::from_scaled_axis(Vec3::from(rng.unit_vector()) * rng.range(0.0, 3.0));
        for st in &object.stations {
            let (p, q) = scene.field.measure(&(c + r * st.t), &(r * st.r), None);
            data.p.push(p);
            data.q.push(q);
        }
    }
    data
}

fn bench(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let object = tetrahedron(200.0);
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    for n in [1_000usize, 10_000, 100_000] {
        let data = frames(n);
        for (name, method) in [("difference", Method::Difference), ("gradient", Method::Gradient)] {
            if method == Method::Gradient && n == 100_000 {
                continue;
            }
            let params = FitParams {
                method,
                ..FitParams::default_for(4)
            };
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new(format!("degree4/{name}"), n), &data, |b, d| {
                b.iter(|| fit(&object, d, &params).unwrap())
            });
        }
    }
    let data = frames(10_000);
    let huber = FitParams {
        huber_k: Some(2.0),
        ..FitParams::default_for(4)
    };
    g.bench_with_input(BenchmarkId::new("degree4/difference+huber", 10_000), &data, |b, d| {
        b.iter(|| fit(&object, d, &huber).unwrap())
    });
    g.finish();

    // the factorisation alone, ours against faer's, on the shape of the 100,000-frame design
    let (m, n) = (300_000usize, 34usize);
    let mut rng = Rng::new(2);
    let a: Vec<f64> = (0..m * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let b = faer::Mat::from_fn(m, 3, |i, j| a[i * n + j]);
    let mut g = c.benchmark_group("qr");
    g.sample_size(10);
    g.throughput(Throughput::Elements((2 * m * n * n) as u64));
    // ours with the Householder vectors in memory (the kernel), and as a fit of this size
    // keeps them: beyond 32 MiB in a temporary file
    let factor = |limit: usize| {
        let mut qr = TallQr::with_spill(n, m, limit);
        for part in a.chunks(8192 * n) {
            qr.push(part).unwrap();
        }
        qr
    };
    g.bench_function("300000x34/factor/ours", |bch| bch.iter(|| factor(usize::MAX)));
    g.bench_function("300000x34/factor/ours-spilled", |bch| {
        bch.iter(|| factor(pipeline::fit::qr::SPILL_VALUES))
    });
    g.bench_function("300000x34/factor/faer", |bch| {
        bch.iter(|| faer::MatRef::from_row_major_slice(&a, m, n).qr())
    });
    let (qr, spilled) = (factor(usize::MAX), factor(pipeline::fit::qr::SPILL_VALUES));
    assert!(spilled.spilled() && !qr.spilled());
    g.throughput(Throughput::Elements((4 * m * n * 3) as u64));
    g.bench_function("300000x34/solve3/ours", |bch| bch.iter(|| qr.solve(&b).unwrap()));
    g.bench_function("300000x34/solve3/ours-spilled", |bch| {
        bch.iter(|| spilled.solve(&b).unwrap())
    });
    g.finish();

    // apply: one model, a million records
    let params = FitParams::default_for(4);
    let fitted = fit(&object, &data, &params).unwrap();
    let model = {
        let mut m: pipeline::model::file::Model = serde_json::from_value(serde_json::json!({
            "format": "pipeline-distortion-model", "version": 1, "about": "", "basis": "legendre", "degree": 4,
            "exponents": pipeline::model::basis::Basis::new(pipeline::model::basis::BasisKind::Legendre, 4).terms,
            "terms": [], "boundaries_mm": [], "straddling": "joint", "blend_mm": 0.0, "zones": [],
            "constants": {"method": "", "detail": ""},
            "fit": {"method": "", "solver": "", "frames": 0, "pairs": 0, "orientation": fitted.orientation, "position": fitted.position},
            "tracker": {"format": "", "output_lists": {}, "rate_hz": 120.0},
            "provenance": {"study": "", "config_hash": "", "variant": "", "tool_version": "", "calibration_sessions": []}
        }))
        .unwrap();
        m.zones = fitted.zones.clone();
        m.compile()
    };
    let mut recs = RecordBuf::default();
    for i in 0..1_000_000 {
        let f = i % data.frames();
        let (p, q) = (data.p[4 * f + i % 4], data.q[4 * f + i % 4]);
        recs.push(&Record {
            line: 0,
            byte_offset: 0,
            station: 1,
            status: b' ',
            cycle: 0,
            time_s: 0.0,
            p: p.into(),
            q: pipeline::common::geometry::wxyz(&q),
        });
    }
    let mut g = c.benchmark_group("apply");
    g.sample_size(10);
    g.throughput(Throughput::Elements(recs.len() as u64));
    g.bench_function("degree4/records", |b| {
        b.iter(|| {
            pipeline::apply::correct::correct_records(&model, "s", 0, &recs, false)
                .stats
                .corrected
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
