//! Parsing throughput, one thread, in memory (no disk, no Parquet): the FASTRAK ASCII
//! reader on the factory list (2,4,1, 47-byte records) and the boardLab list
//! (0,2,0,0,11,1, 57 bytes), the binary reader (VRPN's 2,11,0), and frame assembly.
//! Target (issue 2): 150 MB/s per core or more for ASCII.
//!
//! `cargo bench --bench parse`

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use pipeline::common::frameset::FrameIndex;
use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::formats::fastrak::FastrakSettings;
use pipeline::formats::fastrak_ascii::AsciiReader;
use pipeline::formats::fastrak_binary::BinaryReader;
use pipeline::formats::output_list::{Encoding, Layout};
use pipeline::formats::records::RecordBuf;
use pipeline::ingest::frames::FrameAssembler;
use pipeline::simulate::session::{self, Defects, Output, Protocol, Scene, SessionSpec};

/// About `mb` MB of log: a simulated 60 s sweep, repeated.
fn log(list: &[u16], format: RawFormat, mb: usize) -> Vec<u8> {
    let spec = SessionSpec {
        id: "bench".into(),
        seed: 1,
        protocol: Protocol::Validation { seconds: 60.0 },
        output: Output {
            format,
            output_list: list.to_vec(),
            units: RawLengthUnit::Inch,
            compression: None,
        },
        defects: Defects {
            truncate_last: false,
            ..Defects::realistic()
        },
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let records = session::simulate_records(&Scene::default_scene(), &spec);
    let (one, _) = session::write_log(&records, &spec).unwrap();
    let mut out = Vec::with_capacity(mb << 20);
    while out.len() < mb << 20 {
        out.extend_from_slice(&one);
    }
    out
}

fn settings(list: &[u16], encoding: Encoding) -> FastrakSettings {
    let layout = Layout::new(list, encoding).unwrap();
    FastrakSettings {
        stations: vec![1, 2, 3, 4],
        layouts: (1..=4).map(|s| (s, layout.clone())).collect(),
        scale: RawLengthUnit::Inch.scale(),
        rate_hz: 120.0,
        resplit_fused: true,
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("parse");
    g.sample_size(10);
    for list in [&[2u16, 4, 1][..], &[0, 2, 0, 0, 11, 1][..]] {
        let data = log(list, RawFormat::FastrakAscii, 32);
        g.throughput(Throughput::Bytes(data.len() as u64));
        g.bench_with_input(BenchmarkId::new("ascii", format!("{list:?}")), &data, |b, data| {
            b.iter(|| {
                let mut r = AsciiReader::new(settings(list, Encoding::Ascii));
                let mut out = RecordBuf::default();
                let mut d = Vec::new();
                for chunk in data.chunks(1 << 20) {
                    r.feed(chunk, &mut out, &mut d);
                    out.clear();
                }
                r.finish(&mut out, &mut d);
                r.stats.records
            })
        });
    }
    let list = [2u16, 11, 0];
    let data = log(&list, RawFormat::FastrakBinary, 32);
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_with_input(BenchmarkId::new("binary", "[2, 11, 0]"), &data, |b, data| {
        b.iter(|| {
            let mut r = BinaryReader::new(settings(&list, Encoding::Binary));
            let mut out = RecordBuf::default();
            let mut d = Vec::new();
            for chunk in data.chunks(1 << 20) {
                r.feed(chunk, &mut out, &mut d);
                out.clear();
            }
            r.finish(&mut out, &mut d);
            r.records
        })
    });
    // frame assembly of one 64 Ki-record batch
    let data = log(&[2, 4, 1], RawFormat::FastrakAscii, 8);
    let mut r = AsciiReader::new(settings(&[2, 4, 1], Encoding::Ascii));
    let mut recs = RecordBuf::default();
    r.feed(&data, &mut recs, &mut Vec::new());
    g.throughput(Throughput::Elements(recs.len() as u64));
    g.bench_function("frames", |b| {
        b.iter(|| {
            let mut a = FrameAssembler::new(&[1, 2, 3, 4]);
            let mut f = FrameIndex::new(&[1, 2, 3, 4]);
            let mut d = Vec::new();
            a.push(&recs, 0, &mut f, &mut d);
            a.finish(&mut f, &mut d);
            f.len()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
