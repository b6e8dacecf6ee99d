//! Property tests of every raw-input reader: random bytes, and random mutations of valid
//! files (bytes flipped, ranges deleted, duplicated or inserted, line breaks and headers
//! thrown in, truncation), fed in chunks of random sizes, never panic; and nothing is
//! dropped silently — every line of a FASTRAK ASCII log or a table is a record or a
//! diagnostic, and every byte of a binary log outside a record starts after a diagnostic.
//! Seeded (ChaCha8): a failure names its case and reproduces.

use std::collections::BTreeSet;

use crate::common::random::Rng;
use crate::config::raw::{RawFormat, RawLengthUnit};
use crate::formats::diagnostics::Diagnostic;
use crate::formats::fastrak::FastrakSettings;
use crate::formats::fastrak_ascii::AsciiReader;
use crate::formats::fastrak_binary::BinaryReader;
use crate::formats::output_list::{Encoding, Layout};
use crate::formats::records::RecordBuf;
use crate::formats::table::{GroupSettings, TableOrientation, TableReader, TableSettings, TimeUnit};
use crate::simulate::{session::Defects, session::Output, session::Protocol, session::Scene, session::SessionSpec};

/// Cases per property.
const CASES: u64 = 150;

/// A simulated log (2 s, no defects) in `format` and `list`.
fn valid_log(format: RawFormat, list: &[u16], seed: u64) -> Vec<u8> {
    let spec = SessionSpec {
        id: "p".into(),
        seed,
        protocol: Protocol::Validation { seconds: 2.0 },
        output: Output {
            format,
            output_list: list.to_vec(),
            units: RawLengthUnit::Inch,
            compression: None,
        },
        defects: Defects::none(),
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let records = crate::simulate::session::simulate_records(&Scene::default_scene(), &spec);
    crate::simulate::session::write_log(&records, &spec)
        .expect("a valid log")
        .0
}

/// Random bytes, biased towards what the readers look at (digits, headers, spaces, line
/// breaks) half of the time.
fn random_bytes(rng: &mut Rng, n: usize) -> Vec<u8> {
    let alphabet = b"0123456789 .-+eE\r\n,\t";
    (0..n)
        .map(|_| {
            if rng.uniform() < 0.5 {
                alphabet[rng.below(alphabet.len() as u64) as usize]
            } else {
                rng.below(256) as u8
            }
        })
        .collect()
}

/// One to four random mutations of `data`.
fn mutate(rng: &mut Rng, data: &[u8]) -> Vec<u8> {
    let mut v = data.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = |rng: &mut Rng, v: &Vec<u8>| rng.below(v.len() as u64 + 1) as usize;
        match rng.below(7) {
            0 if !v.is_empty() => {
                let i = at(rng, &v).min(v.len() - 1);
                v[i] = rng.below(256) as u8;
            }
            1 => {
                let i = at(rng, &v);
                let n = (rng.below(64) as usize).min(v.len() - i);
                v.drain(i..i + n);
            }
            2 => {
                let i = at(rng, &v);
                let n = 1 + rng.below(32) as usize;
                let extra = random_bytes(rng, n);
                v.splice(i..i, extra);
            }
            3 => {
                let i = at(rng, &v);
                let n = (rng.below(200) as usize).min(v.len() - i);
                let copy = v[i..i + n].to_vec();
                let j = at(rng, &v);
                v.splice(j..j, copy);
            }
            4 => {
                let i = at(rng, &v);
                v.truncate(i);
            }
            5 => {
                let i = at(rng, &v);
                let piece: &[u8] = [&b"\r\n"[..], b"\n", b"\r", b"01", b"02 ", b"2", b"05"][rng.below(7) as usize];
                v.splice(i..i, piece.iter().copied());
            }
            _ => {
                // swap two bytes
                if v.len() > 1 {
                    let i = rng.below(v.len() as u64) as usize;
                    let j = rng.below(v.len() as u64) as usize;
                    v.swap(i, j);
                }
            }
        }
    }
    v
}

/// The inputs of case `k`: random bytes or a mutation of `valid`.
fn case(rng: &mut Rng, k: u64, valid: &[u8]) -> Vec<u8> {
    if k.is_multiple_of(5) {
        let n = rng.below(4096) as usize;
        random_bytes(rng, n)
    } else {
        mutate(rng, valid)
    }
}

/// Feeds `data` in chunks of random sizes.
fn chunks<'a>(rng: &mut Rng, data: &'a [u8]) -> Vec<&'a [u8]> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        let max = if rng.uniform() < 0.3 { 8 } else { 4096 };
        let n = (1 + rng.below(max) as usize).min(data.len() - i);
        out.push(&data[i..i + n]);
        i += n;
    }
    out
}

fn settings(list: &[u16], encoding: Encoding) -> FastrakSettings {
    let layout = Layout::new(list, encoding).expect("a valid list");
    FastrakSettings {
        stations: vec![1, 2, 3, 4],
        layouts: [1, 2, 3, 4].into_iter().map(|s| (s, layout.clone())).collect(),
        scale: RawLengthUnit::Inch.scale(),
        rate_hz: 120.0,
        resplit_fused: true,
    }
}

/// Line numbers with a record or a diagnostic.
fn accounted_lines(recs: &RecordBuf, diags: &[Diagnostic]) -> BTreeSet<u64> {
    recs.line.iter().copied().chain(diags.iter().map(|d| d.line)).collect()
}

#[test]
fn ascii_logs_never_panic_and_every_line_is_a_record_or_a_diagnostic() {
    for list in [&[2u16, 4, 1][..], &[0, 2, 0, 0, 11, 1]] {
        let valid = valid_log(RawFormat::FastrakAscii, list, 1);
        let mut rng = Rng::derived(7, "ascii");
        for k in 0..CASES {
            let data = case(&mut rng, k, &valid);
            let mut r = AsciiReader::new(settings(list, Encoding::Ascii));
            let (mut recs, mut diags) = (RecordBuf::default(), Vec::new());
            for c in chunks(&mut rng, &data) {
                r.feed(c, &mut recs, &mut diags);
            }
            r.finish(&mut recs, &mut diags);
            let seen = accounted_lines(&recs, &diags);
            let missing: Vec<u64> = (1..=r.stats.lines).filter(|l| !seen.contains(l)).collect();
            assert!(
                missing.is_empty(),
                "list {list:?}, case {k}: lines {missing:?} unaccounted"
            );
            assert_eq!(r.stats.records, recs.len() as u64, "case {k}");
            assert!(recs.byte_offset.iter().all(|&o| o < data.len() as u64), "case {k}");
        }
    }
}

#[test]
fn binary_logs_never_panic_and_every_gap_between_records_starts_with_a_diagnostic() {
    let list = [2u16, 11, 0];
    let valid = valid_log(RawFormat::FastrakBinary, &list, 2);
    let len = Layout::new(&list, Encoding::Binary).unwrap().len as u64;
    let mut rng = Rng::derived(7, "binary");
    for k in 0..CASES {
        let data = case(&mut rng, k, &valid);
        let mut r = BinaryReader::new(settings(&list, Encoding::Binary));
        let (mut recs, mut diags) = (RecordBuf::default(), Vec::new());
        for c in chunks(&mut rng, &data) {
            r.feed(c, &mut recs, &mut diags);
        }
        r.finish(&mut recs, &mut diags);
        let starts: BTreeSet<u64> = diags.iter().map(|d| d.byte_offset).collect();
        // records in order, inside the input, not overlapping
        let mut end = 0;
        for &o in &recs.byte_offset {
            assert!(o >= end && o + len <= data.len() as u64, "case {k}: record at {o}");
            if o > end {
                assert!(starts.contains(&end), "case {k}: bytes {end}..{o} dropped silently");
            }
            end = o + len;
        }
        if end < data.len() as u64 {
            assert!(
                starts.contains(&end),
                "case {k}: the {} bytes after {end} dropped silently",
                data.len() as u64 - end
            );
        }
    }
}

#[test]
fn tables_never_panic_and_every_data_row_is_a_record_or_a_diagnostic() {
    let valid = valid_log(RawFormat::Table, &[2, 4, 1], 3);
    let table = TableSettings {
        delimiter: None,
        header_line: 1,
        comment_prefix: Some("#".into()),
        time: Some(("time_ms".into(), TimeUnit::Ms)),
        sample_column: Some("sample".into()),
        station_column: Some("sensor".into()),
        groups: vec![GroupSettings {
            station: None,
            position: ["x".into(), "y".into(), "z".into()],
            mm_per_unit: 25.4,
            orientation: TableOrientation::QuaternionWxyz(["qw".into(), "qx".into(), "qy".into(), "qz".into()]),
        }],
        stations: vec![1, 2, 3, 4],
        rate_hz: 120.0,
    };
    let mut rng = Rng::derived(7, "table");
    let mut read = 0;
    for k in 0..CASES {
        let data = case(&mut rng, k, &valid);
        let mut r = TableReader::new(table.clone());
        let (mut recs, mut diags) = (RecordBuf::default(), Vec::new());
        let mut result = Ok(());
        for c in chunks(&mut rng, &data) {
            result = result.and_then(|()| r.feed(c, &mut recs, &mut diags));
        }
        let result = result.and_then(|()| r.finish(&mut recs, &mut diags));
        // a header that no longer names the mapping's columns rejects the whole file, with
        // a message; otherwise every non-blank line after it is a record or a diagnostic
        if result.is_err() {
            continue;
        }
        read += 1;
        let seen = accounted_lines(&recs, &diags);
        let text = String::from_utf8_lossy(&data);
        for (i, line) in text.split('\n').enumerate().skip(1) {
            let no = i as u64 + 1;
            let l = line.trim_end_matches('\r');
            if l.trim().is_empty() || l.starts_with('#') {
                continue;
            }
            assert!(seen.contains(&no), "case {k}: line {no} {l:?} unaccounted");
        }
    }
    assert!(read > CASES / 2, "only {read} cases kept a readable header");
}

#[test]
fn optical_recordings_never_panic() {
    let scene = Scene::default_scene();
    let spec = SessionSpec {
        id: "o".into(),
        seed: 4,
        protocol: Protocol::Validation { seconds: 2.0 },
        output: Output {
            format: RawFormat::FastrakAscii,
            output_list: vec![2, 4, 1],
            units: RawLengthUnit::Inch,
            compression: None,
        },
        defects: Defects::none(),
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let traj = crate::simulate::session::trajectory(&scene, &spec);
    let o = crate::simulate::optical::simulate(&traj, &crate::simulate::optical::OpticalSpec::default_for(4));
    let csv = crate::formats::optical::vicon_csv::write(&o).into_bytes();
    let c3d = crate::formats::optical::c3d::write(&o);
    assert!(crate::formats::optical::read(&csv).is_ok() && crate::formats::optical::read(&c3d).is_ok());
    let mut rng = Rng::derived(7, "optical");
    for (name, valid) in [("csv", &csv), ("c3d", &c3d)] {
        let (mut ok, mut refused) = (0, 0);
        for k in 0..CASES {
            let data = case(&mut rng, k, valid);
            match crate::formats::optical::read(&data) {
                // what was read is consistent: one position per frame and marker
                Ok(r) => {
                    assert_eq!(r.positions.len(), r.frames.len() * r.markers.len(), "{name} case {k}");
                    assert!(r.rate_hz.is_finite() && r.rate_hz > 0.0, "{name} case {k}");
                    ok += 1;
                }
                Err(e) => {
                    assert!(!e.to_string().is_empty(), "{name} case {k}");
                    refused += 1;
                }
            }
        }
        assert!(ok > 0 && refused > 0, "{name}: {ok} read, {refused} refused");
    }
}
