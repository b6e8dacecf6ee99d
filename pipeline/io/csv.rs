//! CSV from column contracts: a header of the spec's column names, one line per row,
//! floats at a fixed precision chosen by the column's unit (mm: 4 decimals, s: 6,
//! quaternion components: 8, degrees: 5, others: 6), nulls as empty cells. Written
//! atomically like everything else.

use std::fmt::Write as _;
use std::path::Path;

use crate::common::columns::{ColumnData, Table, TableSpec};

fn decimals(unit: Option<&str>) -> usize {
    match unit {
        Some("mm") => 4,
        Some("s") => 6,
        Some("1") => 8,
        Some("deg") => 5,
        Some("%") => 2,
        _ => 6,
    }
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The table as CSV text.
pub fn to_csv(spec: &TableSpec, t: &Table) -> String {
    let mut out = header(spec);
    rows(&mut out, spec, t);
    out
}

/// The header line.
fn header(spec: &TableSpec) -> String {
    let names: Vec<String> = spec.columns.iter().map(|c| quote(&c.name)).collect();
    format!("{}\r\n", names.join(","))
}

/// The rows of `t`, appended to `out`.
fn rows(out: &mut String, spec: &TableSpec, t: &Table) {
    for r in 0..t.rows() {
        for (i, (c, d)) in spec.columns.iter().zip(&t.columns).enumerate() {
            if i > 0 {
                out.push(',');
            }
            let _ = match d {
                ColumnData::U64(v) => write!(out, "{}", v[r]),
                ColumnData::U32(v) => write!(out, "{}", v[r]),
                ColumnData::U8(v) => write!(out, "{}", v[r]),
                ColumnData::OptU8(v) => match v[r] {
                    Some(x) => write!(out, "{x}"),
                    None => Ok(()),
                },
                ColumnData::OptU64(v) => match v[r] {
                    Some(x) => write!(out, "{x}"),
                    None => Ok(()),
                },
                ColumnData::I64(v) => write!(out, "{}", v[r]),
                ColumnData::F64(v) if v[r].is_nan() => Ok(()),
                ColumnData::F64(v) => write!(out, "{:.*}", decimals(c.unit), v[r]),
                ColumnData::Bool(v) => write!(out, "{}", v[r]),
                ColumnData::Str(v) => write!(out, "{}", quote(&v[r])),
                ColumnData::Char(v) => write!(out, "{}", quote(&(v[r] as char).to_string())),
                ColumnData::ConstStr(s, _) => write!(out, "{}", quote(s)),
                ColumnData::Labels(k, v) => write!(out, "{}", quote(&v[k[r] as usize])),
            };
        }
        out.push_str("\r\n");
    }
}

/// A CSV file written a table at a time, atomically (committed by [`CsvWriter::finish`]).
pub struct CsvWriter {
    file: super::atomic::AtomicFile,
    spec: TableSpec,
}

impl CsvWriter {
    /// Starts `path` with the header of `spec`.
    pub fn create(path: &Path, spec: &TableSpec) -> std::io::Result<CsvWriter> {
        use std::io::Write as _;
        let mut file = super::atomic::AtomicFile::create(path)?;
        file.write_all(header(spec).as_bytes())?;
        Ok(CsvWriter {
            file,
            spec: spec.clone(),
        })
    }

    /// Appends the rows of `t`.
    pub fn write(&mut self, t: &Table) -> std::io::Result<()> {
        use std::io::Write as _;
        let mut out = String::new();
        rows(&mut out, &self.spec, t);
        self.file.write_all(out.as_bytes())
    }

    /// Renames the file into place.
    pub fn finish(self) -> std::io::Result<()> {
        self.file.commit()
    }
}

/// Writes the table as CSV, atomically.
pub fn write_csv(path: &Path, spec: &TableSpec, t: &Table) -> std::io::Result<()> {
    super::atomic::write_atomic(path, to_csv(spec, t).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::columns::{ColumnType as T, col};

    #[test]
    fn fixed_precision_and_nulls() {
        let spec = TableSpec {
            name: "t",
            version: 1,
            description: "",
            columns: vec![
                col("id", T::Utf8, None, ""),
                col("x_mm", T::F64, Some("mm"), "").nullable(),
                col("q", T::F64, Some("1"), ""),
                col("ok", T::Bool, None, ""),
            ],
            per_station_pattern: None,
        };
        let t = Table {
            columns: vec![
                ColumnData::Str(vec!["a,b".into(), "c".into()]),
                ColumnData::F64(vec![1.0 / 3.0, f64::NAN]),
                ColumnData::F64(vec![0.5, -0.25]),
                ColumnData::Bool(vec![true, false]),
            ],
        };
        assert_eq!(
            to_csv(&spec, &t),
            "id,x_mm,q,ok\r\n\"a,b\",0.3333,0.50000000,true\r\nc,,-0.25000000,false\r\n"
        );
    }
}
