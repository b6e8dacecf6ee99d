//! The float columns this project writes byte-stream split (`Storage::Computed` and
//! `Storage::Smooth`: errors, corrected poses, bounds, times) decoded here rather than by
//! the `parquet` crate's column reader, which joins the eight byte streams one byte at a
//! time behind a bounds check and zeroes its output first: 2.7 % of an end-to-end run's
//! samples at `--jobs 1`, and its `memset` 0.8 % more (the journal in
//! `pipeline/benches/end_to_end.md`, "Byte-stream split").
//!
//! The crate still reads the pages and decompresses them ([`SerializedPageReader`]); this
//! decodes a page's definition levels (a flat column: bit width 1 or none) and its values
//! ([`join_streams`]: a plain loop vectorised with AVX2, else an 8 × 8 byte transpose
//! eight values at a time). A null is NaN, as everywhere in
//! the project's `F64` columns. Only a column chunk whose every page can be so decoded
//! takes this path ([`decodable`]): a flat `DOUBLE` column with no dictionary, its pages
//! byte-stream split, its levels RLE; any other column, or a file another tool wrote
//! otherwise, is read by the crate as before.

use std::fs::File;
use std::sync::Arc;

use parquet::basic::{Encoding, Type as PhysicalType};
use parquet::column::page::{Page, PageReader};
use parquet::errors::ParquetError;
use parquet::file::metadata::ColumnChunkMetaData;
use parquet::file::serialized_reader::SerializedPageReader;
use parquet::schema::types::ColumnDescriptor;

/// Whether this column chunk can be decoded here.
pub fn decodable(descr: &ColumnDescriptor, chunk: &ColumnChunkMetaData) -> bool {
    descr.physical_type() == PhysicalType::DOUBLE
        && descr.max_rep_level() == 0
        && descr.max_def_level() <= 1
        && chunk.dictionary_page_offset().is_none()
        && chunk
            .encodings()
            .all(|e| matches!(e, Encoding::BYTE_STREAM_SPLIT | Encoding::RLE))
        && chunk.encodings().any(|e| e == Encoding::BYTE_STREAM_SPLIT)
}

/// Appends the values of a column chunk of `rows` rows (see [`decodable`]) to `out`.
pub fn read_chunk(
    file: &Arc<File>,
    chunk: &ColumnChunkMetaData,
    nullable: bool,
    rows: usize,
    out: &mut Vec<f64>,
) -> Result<(), ParquetError> {
    let mut pages = SerializedPageReader::new(Arc::clone(file), chunk, rows, None)?;
    let start = out.len();
    out.reserve(rows);
    while let Some(page) = pages.get_next_page()? {
        match page {
            Page::DataPage {
                buf,
                num_values,
                encoding,
                ..
            } => {
                let n = num_values as usize;
                let (levels, values) = if nullable {
                    let len = buf
                        .get(..4)
                        .map(|b| u32::from_le_bytes(b.try_into().expect("four bytes")) as usize)
                        .ok_or_else(|| bad("a data page too short for its levels' length"))?;
                    let levels = buf
                        .get(4..4 + len)
                        .ok_or_else(|| bad("definition levels past the page"))?;
                    (Some(levels), &buf[4 + len..])
                } else {
                    (None, &buf[..])
                };
                page_values(encoding, levels, values, n, out)?;
            }
            Page::DataPageV2 {
                buf,
                num_values,
                encoding,
                def_levels_byte_len,
                rep_levels_byte_len,
                ..
            } => {
                let (r, d) = (rep_levels_byte_len as usize, def_levels_byte_len as usize);
                let levels = buf
                    .get(r..r + d)
                    .ok_or_else(|| bad("definition levels past the page"))?;
                let values = &buf[r + d..];
                page_values(encoding, nullable.then_some(levels), values, num_values as usize, out)?;
            }
            Page::DictionaryPage { .. } => return Err(bad("a dictionary page in a column without one")),
        }
    }
    if out.len() - start != rows {
        return Err(bad(&format!("{} values for {rows} rows", out.len() - start)));
    }
    Ok(())
}

fn bad(what: &str) -> ParquetError {
    ParquetError::General(format!("byte-stream split column: {what}"))
}

/// Appends a page's `n` rows: its values where its levels say there is one, NaN elsewhere.
fn page_values(
    encoding: Encoding,
    levels: Option<&[u8]>,
    values: &[u8],
    n: usize,
    out: &mut Vec<f64>,
) -> Result<(), ParquetError> {
    if encoding != Encoding::BYTE_STREAM_SPLIT {
        return Err(bad(&format!("a page encoded {encoding}")));
    }
    let present = match levels {
        None => None,
        Some(l) => {
            let mut present = Vec::with_capacity(n);
            levels_of(l, n, &mut present)?;
            Some(present).filter(|p| p.iter().any(|&x| !x))
        }
    };
    let count = present.as_ref().map_or(n, |p| p.iter().filter(|&&x| x).count());
    if values.len() != count * 8 {
        return Err(bad(&format!("{} value bytes for {count} values", values.len())));
    }
    match present {
        None => join_streams(values, count, out),
        Some(p) => {
            let mut dense = Vec::with_capacity(count);
            join_streams(values, count, &mut dense);
            let mut next = dense.into_iter();
            out.extend(
                p.iter()
                    .map(|&x| if x { next.next().unwrap_or(f64::NAN) } else { f64::NAN }),
            );
        }
    }
    Ok(())
}

/// Definition levels of bit width 1 (RLE / bit-packed hybrid): whether each of `n` rows
/// has a value.
fn levels_of(mut bytes: &[u8], n: usize, out: &mut Vec<bool>) -> Result<(), ParquetError> {
    while out.len() < n {
        let (header, used) = uleb128(bytes).ok_or_else(|| bad("a truncated run header"))?;
        bytes = &bytes[used..];
        if header & 1 == 0 {
            // a run of one value (one byte for bit width 1)
            let run = (header >> 1) as usize;
            let &v = bytes.first().ok_or_else(|| bad("a truncated run"))?;
            bytes = &bytes[1..];
            out.extend(std::iter::repeat_n(v != 0, run.min(n - out.len())));
        } else {
            // groups of eight bit-packed values, least significant bit first
            let groups = (header >> 1) as usize;
            let packed = bytes.get(..groups).ok_or_else(|| bad("truncated bit-packed levels"))?;
            bytes = &bytes[groups..];
            for &b in packed {
                for bit in 0..8 {
                    if out.len() < n {
                        out.push(b >> bit & 1 == 1);
                    }
                }
            }
        }
    }
    Ok(())
}

/// An unsigned LEB128 integer and the bytes it took.
fn uleb128(bytes: &[u8]) -> Option<(u64, usize)> {
    let mut v = 0u64;
    for (i, &b) in bytes.iter().enumerate().take(10) {
        v |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Some((v, i + 1));
        }
    }
    None
}

/// Appends the `n` doubles whose bytes are split in eight streams of `n` bytes (stream `k`:
/// byte `k` of each value, little-endian). With AVX2 the compiler vectorises the plain
/// loop (0.5 ns a value on this project's machine, warm, in a one-off timing loop not
/// kept); without, eight values at a time by a transpose of their bytes in eight 64-bit
/// words (1.1–1.5 ns; the plain loop there 3 ns).
fn join_streams(src: &[u8], n: usize, out: &mut Vec<f64>) {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        return pulp::Simd::vectorize(simd, Plain { src, n, out });
    }
    join_transposed(src, n, out)
}

/// The plain loop, compiled with the instructions `pulp` enables.
struct Plain<'a> {
    src: &'a [u8],
    n: usize,
    out: &'a mut Vec<f64>,
}

impl pulp::WithSimd for Plain<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Plain { src, n, out } = self;
        let (s0, r) = src[..8 * n].split_at(n);
        let (s1, r) = r.split_at(n);
        let (s2, r) = r.split_at(n);
        let (s3, r) = r.split_at(n);
        let (s4, r) = r.split_at(n);
        let (s5, r) = r.split_at(n);
        let (s6, s7) = r.split_at(n);
        out.extend((0..n).map(|i| f64::from_le_bytes([s0[i], s1[i], s2[i], s3[i], s4[i], s5[i], s6[i], s7[i]])));
    }
}

fn join_transposed(src: &[u8], n: usize, out: &mut Vec<f64>) {
    let streams: [&[u8]; 8] = std::array::from_fn(|k| &src[k * n..(k + 1) * n]);
    let whole = n / 8 * 8;
    out.reserve(n);
    for i in (0..whole).step_by(8) {
        // row k: byte k of values i..i + 8; transposed, row j is value i + j
        let mut r: [u64; 8] =
            std::array::from_fn(|k| u64::from_le_bytes(streams[k][i..i + 8].try_into().expect("eight bytes")));
        transpose(&mut r);
        out.extend(r.map(f64::from_bits));
    }
    out.extend((whole..n).map(|i| f64::from_le_bytes(std::array::from_fn(|k| streams[k][i]))));
}

/// Transposes the 8 × 8 byte matrix whose row `k` is `r[k]` (byte `j` of `r[k]` its column
/// `j`): 4 × 4 blocks swapped, then 2 × 2 blocks within them, then bytes.
#[inline(always)]
fn transpose(r: &mut [u64; 8]) {
    for (half, mask) in [
        (4, 0x0000_0000_FFFF_FFFFu64),
        (2, 0x0000_FFFF_0000_FFFF),
        (1, 0x00FF_00FF_00FF_00FF),
    ] {
        let shift = 8 * half as u32;
        for k in (0..8).filter(|k| k & half == 0) {
            let (a, b) = (r[k], r[k + half]);
            r[k] = (a & mask) | ((b & mask) << shift);
            r[k + half] = ((a >> shift) & mask) | (b & !mask);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::random::Rng;

    fn split(values: &[f64]) -> Vec<u8> {
        let n = values.len();
        let mut out = vec![0u8; 8 * n];
        for (i, v) in values.iter().enumerate() {
            for (k, b) in v.to_le_bytes().into_iter().enumerate() {
                out[k * n + i] = b;
            }
        }
        out
    }

    #[test]
    fn the_streams_joined_give_the_values_to_the_bit() {
        let mut rng = Rng::new(7);
        for n in [0, 1, 7, 8, 9, 64, 1001] {
            let values: Vec<f64> = (0..n).map(|_| f64::from_bits(rng.next_u64())).collect();
            for join in [join_streams, join_transposed] {
                let mut out = vec![1.5];
                join(&split(&values), n, &mut out);
                assert_eq!(out[0], 1.5, "appended");
                let bits: Vec<u64> = out[1..].iter().map(|x| x.to_bits()).collect();
                assert_eq!(bits, values.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), "n = {n}");
            }
        }
    }

    /// Our writer's files, with nulls scattered, in runs and absent, over row groups of
    /// several pages: read here, the same values and nulls as the crate's own reader gives.
    #[test]
    fn a_file_reads_as_the_crate_reads_it() {
        use crate::common::columns::{ColumnData, ColumnType, Storage, Table, TableSpec, col};
        use crate::common::provenance::Provenance;
        use crate::io::parquet::read::ParquetFile;
        use crate::io::parquet::write::{ROW_GROUP_ROWS, TableWriter};
        use arrow_array::Array;
        use arrow_array::cast::AsArray;
        use arrow_array::types::Float64Type;

        let spec = TableSpec {
            name: "t",
            version: 1,
            description: "test",
            columns: vec![
                col("i", ColumnType::U64, None, "index"),
                col("x", ColumnType::F64, None, "x")
                    .nullable()
                    .stored(Storage::Computed),
                col("t", ColumnType::F64, None, "t"),
            ],
            per_station_pattern: None,
        };
        let n = ROW_GROUP_ROWS + 70_001;
        let mut rng = Rng::new(3);
        let x: Vec<f64> = (0..n)
            .map(|i| match i {
                // a long run of nulls, then a stretch with none
                1000..5000 => f64::NAN,
                5000..40_000 => rng.normal(),
                _ if rng.below(10) == 0 => f64::NAN,
                _ => rng.normal(),
            })
            .collect();
        let t: Vec<f64> = (0..n).map(|i| i as f64 / 120.0).collect();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let mut w = TableWriter::create(&p, &spec, &Provenance::default()).unwrap();
        w.write(Table {
            columns: vec![
                ColumnData::U64((0..n as u64).collect()),
                ColumnData::F64(x.clone()),
                ColumnData::F64(t.clone()),
            ],
        })
        .unwrap();
        w.finish().unwrap();

        let f = ParquetFile::open(&p).unwrap();
        assert_eq!(f.row_groups(), 2);
        assert_eq!(
            f.split_columns(&[0, 1, 2], &[0, 1]),
            vec![false, true, true],
            "which take this path"
        );
        // the crate's reader, nulls as NaN
        let file = std::fs::File::open(&p).unwrap();
        let mut crate_x = Vec::new();
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReader::try_new(file, 1 << 20).unwrap();
        for batch in reader {
            let a = batch.unwrap().column(1).as_primitive::<Float64Type>().clone();
            crate_x.extend((0..a.len()).map(|i| if a.is_null(i) { f64::NAN } else { a.value(i) }));
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&crate_x), bits(&x), "the crate's reader, as written");
        for groups in [None, Some(&[1][..]), Some(&[1, 0][..])] {
            let r = f.read(groups, Some(&["x", "t", "i"]), &[]).unwrap();
            let rows: Vec<usize> = match groups {
                None => (0..n).collect(),
                Some(g) => g
                    .iter()
                    .flat_map(|&g| g * ROW_GROUP_ROWS..(g * ROW_GROUP_ROWS + f.row_group_rows(g)))
                    .collect(),
            };
            let want: Vec<f64> = rows.iter().map(|&i| crate_x[i]).collect();
            assert_eq!(bits(r.f64s("x").unwrap()), bits(&want), "{groups:?}");
            let want_t: Vec<f64> = rows.iter().map(|&i| t[i]).collect();
            assert_eq!(bits(r.f64s("t").unwrap()), bits(&want_t), "{groups:?}");
            let want_i: Vec<u64> = rows.iter().map(|&i| i as u64).collect();
            assert_eq!(r.column("i"), Some(&ColumnData::U64(want_i)), "{groups:?}");
        }
    }

    /// Another writer's file, in data pages of version 2 (levels uncompressed before the
    /// values): read here as the crate reads it.
    #[test]
    fn data_pages_of_version_2_read_as_the_crate_reads_them() {
        use crate::io::parquet::read::ParquetFile;
        use arrow_array::cast::AsArray;
        use arrow_array::types::Float64Type;
        use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch};
        use parquet::arrow::ArrowWriter;
        use parquet::basic::Compression;
        use parquet::file::properties::{WriterProperties, WriterVersion};

        let mut rng = Rng::new(9);
        let n = 300_000;
        let x: Float64Array = (0..n)
            .map(|i| (i % 7 != 3 && rng.below(20) != 0).then(|| rng.normal()))
            .collect();
        let batch = RecordBatch::try_from_iter([("x", std::sync::Arc::new(x) as ArrayRef)]).unwrap();
        let props = WriterProperties::builder()
            .set_writer_version(WriterVersion::PARQUET_2_0)
            .set_dictionary_enabled(false)
            .set_encoding(Encoding::BYTE_STREAM_SPLIT)
            .set_compression(Compression::LZ4_RAW)
            .set_max_row_group_row_count(Some(200_000))
            .build();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v2.parquet");
        let mut w = ArrowWriter::try_new(std::fs::File::create(&p).unwrap(), batch.schema(), Some(props)).unwrap();
        w.write(&batch).unwrap();
        w.close().unwrap();

        use parquet::file::reader::{FileReader, SerializedFileReader};
        let pages = SerializedFileReader::new(std::fs::File::open(&p).unwrap())
            .unwrap()
            .get_row_group(0)
            .unwrap()
            .get_column_page_reader(0)
            .unwrap()
            .map(|page| matches!(page.unwrap(), Page::DataPageV2 { .. }))
            .collect::<Vec<_>>();
        assert!(
            pages.len() > 1 && pages.iter().all(|&v2| v2),
            "pages of version 2: {pages:?}"
        );
        let f = ParquetFile::open(&p).unwrap();
        assert_eq!(f.split_columns(&[0], &[0, 1]), vec![true], "decoded here");
        let mut want = Vec::new();
        let reader =
            parquet::arrow::arrow_reader::ParquetRecordBatchReader::try_new(std::fs::File::open(&p).unwrap(), 1 << 20)
                .unwrap();
        for b in reader {
            let a = b.unwrap().column(0).as_primitive::<Float64Type>().clone();
            want.extend((0..a.len()).map(|i| if a.is_null(i) { f64::NAN } else { a.value(i) }));
        }
        let got = f.read(None, None, &[]).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(got.f64s("x").unwrap()), bits(&want));
        assert!(
            want.iter().filter(|x| x.is_nan()).count() > n / 10,
            "nulls among the values"
        );
    }

    #[test]
    fn levels_in_runs_and_bit_packed_groups() {
        // a run of 3 ones, a run of 2 zeros, then one bit-packed group 0b1010_0110
        let bytes = [3 << 1, 1, 2 << 1, 0, (1 << 1) | 1, 0b1010_0110];
        let mut out = Vec::new();
        levels_of(&bytes, 3 + 2 + 8, &mut out).unwrap();
        let want = [1, 1, 1, 0, 0, 0, 1, 1, 0, 0, 1, 0, 1];
        assert_eq!(out, want.map(|x| x == 1));
        let mut short = Vec::new();
        assert!(
            levels_of(&bytes[..5], 13, &mut short).is_err(),
            "a truncated group is an error"
        );
    }
}
