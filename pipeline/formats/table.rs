//! Streaming reader of tabular exports of tracker poses (FORMATS.md section 2), driven by
//! a column mapping from the study.
//!
//! The mapping names the columns by their header text: time and its unit (optional:
//! without it records get the nominal FASTRAK slot time), an optional sample column that
//! groups rows into frames, an optional station column (one row per station per sample),
//! and one or more column groups — one per station when the stations sit side by side in
//! a row. Each group has a position (three columns and their unit) and an orientation (a
//! quaternion given as the columns holding w, x, y, z — in that order, whatever their order
//! in the file — or FASTRAK Euler angles in degrees). The delimiter is detected from the
//! header line (`,`, tab, `;`, else runs of blanks) unless given.
//!
//! Frames: rows sharing a sample value form one cycle; without a sample column, a row is a
//! cycle when the stations sit side by side, and the FASTRAK order rule applies to a
//! station column. Host times are kept exactly: integer nanoseconds are subtracted from
//! the first row's before conversion to seconds, so epoch times lose no precision.

use std::collections::HashMap;

use super::fastrak::CycleClock;
use super::lines::LineSplitter;
use crate::common::geometry::{quat_from_fastrak_euler_deg, quat_wxyz, wxyz};
use crate::formats::diagnostics::{Diagnostic, Reason, excerpt};
use crate::formats::records::{Record, RecordBuf};

/// Unit of a time column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    S,
    Ms,
    Us,
    Ns,
}

impl TimeUnit {
    fn per_second(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e3,
            TimeUnit::Us => 1e6,
            TimeUnit::Ns => 1e9,
        }
    }
}

/// Orientation columns of a group.
#[derive(Clone, Debug, PartialEq)]
pub enum TableOrientation {
    None,
    /// Columns holding w, x, y, z (in that order).
    QuaternionWxyz([String; 4]),
    /// Columns holding azimuth, elevation, roll in degrees.
    EulerDeg([String; 3]),
}

/// One station's columns.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupSettings {
    /// The station, unless a station column says it.
    pub station: Option<u8>,
    pub position: [String; 3],
    pub mm_per_unit: f64,
    pub orientation: TableOrientation,
}

/// The resolved mapping.
#[derive(Clone, Debug, PartialEq)]
pub struct TableSettings {
    /// Field delimiter; `None` detects it. `b' '` means runs of blanks.
    pub delimiter: Option<u8>,
    /// 1-based line holding the column names.
    pub header_line: u64,
    /// Lines starting with this are skipped (after the header).
    pub comment_prefix: Option<String>,
    pub time: Option<(String, TimeUnit)>,
    pub sample_column: Option<String>,
    pub station_column: Option<String>,
    pub groups: Vec<GroupSettings>,
    /// Active stations (for the nominal clock and the checks).
    pub stations: Vec<u8>,
    pub rate_hz: f64,
}

/// Why a table cannot be read at all.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("line {line}: column {column:?} named in the mapping is not in the header{hint}")]
    MissingColumn { line: u64, column: String, hint: String },
    #[error("the file ends before the header line {0}")]
    NoHeader(u64),
}

struct Resolved {
    delim: u8,
    time: Option<(usize, TimeUnit)>,
    sample: Option<usize>,
    station: Option<usize>,
    groups: Vec<(Option<u8>, [usize; 3], f64, ResolvedOrientation)>,
    width: usize,
}

enum ResolvedOrientation {
    None,
    Quat([usize; 4]),
    Euler([usize; 3]),
}

/// Time origin: the first row's time, kept exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeOrigin {
    Integer(i128),
    Float(f64),
}

/// The streaming table reader.
pub struct TableReader {
    settings: TableSettings,
    lines: LineSplitter,
    line_no: u64,
    resolved: Option<Resolved>,
    error: Option<TableError>,
    clock: CycleClock,
    cycle: u64,
    last_sample: Option<String>,
    pub origin: Option<TimeOrigin>,
    last_time: Option<f64>,
    pub records: u64,
    pub rows: u64,
}

impl TableReader {
    pub fn new(settings: TableSettings) -> TableReader {
        let clock = CycleClock::new(&settings.stations, settings.rate_hz);
        TableReader {
            settings,
            lines: LineSplitter::default(),
            line_no: 0,
            resolved: None,
            error: None,
            clock,
            cycle: 0,
            last_sample: None,
            origin: None,
            last_time: None,
            records: 0,
            rows: 0,
        }
    }

    pub fn feed(&mut self, chunk: &[u8], out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) -> Result<(), TableError> {
        let mut lines = std::mem::take(&mut self.lines);
        lines.feed(chunk, |l| self.line(l.bytes, l.offset, out, diags));
        self.lines = lines;
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    pub fn finish(&mut self, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) -> Result<(), TableError> {
        let mut lines = std::mem::take(&mut self.lines);
        lines.finish(|l| self.line(l.bytes, l.offset, out, diags));
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if self.resolved.is_none() {
            return Err(TableError::NoHeader(self.settings.header_line));
        }
        Ok(())
    }

    fn line(&mut self, raw: &[u8], offset: u64, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        if self.error.is_some() {
            return;
        }
        self.line_no += 1;
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        let text = String::from_utf8_lossy(line);
        if self.line_no < self.settings.header_line {
            return;
        }
        if self.line_no == self.settings.header_line {
            match self.resolve(&text) {
                Ok(r) => self.resolved = Some(r),
                Err(e) => self.error = Some(e),
            }
            return;
        }
        if text.trim().is_empty() {
            return;
        }
        if let Some(p) = &self.settings.comment_prefix
            && text.starts_with(p.as_str())
        {
            return;
        }
        self.rows += 1;
        let r = self.resolved.take().expect("header before rows");
        self.row(&r, line, offset, out, diags);
        self.resolved = Some(r);
    }

    fn row(&mut self, r: &Resolved, line: &[u8], offset: u64, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        let text = String::from_utf8_lossy(line);
        let cells = split_cells(&text, r.delim);
        let no = self.line_no;
        let bad = |reason: Reason, detail: String, station: Option<u8>| Diagnostic {
            line: no,
            byte_offset: offset,
            station,
            reason,
            detail,
            excerpt: excerpt(line, 120),
        };
        if cells.len() < r.width {
            let detail = format!("{} cells, the mapping needs at least {}", cells.len(), r.width);
            return diags.push(bad(Reason::BadValue, detail, None));
        }
        let time_s = match r.time {
            None => None,
            Some((c, unit)) => match self.time_of(cells[c], unit) {
                Some(t) => Some(t),
                None => {
                    let detail = format!("time {:?} is not a number", cells[c]);
                    return diags.push(bad(Reason::BadValue, detail, None));
                }
            },
        };
        let new_sample = self.advance_cycle(r, &cells);
        // time must increase from one sample to the next (rows of one sample share it)
        if let (Some(t), Some(last)) = (time_s, self.last_time)
            && (t < last || (t == last && new_sample && (r.sample.is_some() || r.station.is_none())))
        {
            let detail = format!("time {t:.6} s is not after the previous sample's {last:.6} s");
            diags.push(bad(Reason::TimeOrder, detail, None));
        }
        if time_s.is_some() {
            self.last_time = time_s;
        }
        let side_by_side = r.groups.len() > 1;
        for (group_station, pos, mm, orient) in &r.groups {
            let station = match (group_station, r.station) {
                (Some(s), _) => *s,
                (None, Some(c)) => match cells[c].trim().parse::<u8>() {
                    Ok(s) => s,
                    Err(_) => {
                        let detail = format!("station {:?} is not a station number", cells[c]);
                        diags.push(bad(Reason::BadValue, detail, None));
                        continue;
                    }
                },
                (None, None) => {
                    unreachable!("validated: a group without station needs a station column")
                }
            };
            if !self.clock.is_active(station) {
                let detail = format!(
                    "station {station} is not in tracker.stations {:?}",
                    self.settings.stations
                );
                diags.push(bad(Reason::UnexpectedStation, detail, Some(station)));
                continue;
            }
            let (p, q) = match pose(&cells, station, (pos, *mm), orient) {
                Ok(pose) => pose,
                Err(e) => {
                    diags.push(bad(Reason::BadValue, e.to_string(), Some(station)));
                    continue;
                }
            };
            let (clock_cycle, nominal) = self.clock.tick(station).expect("active");
            let cycle = if r.sample.is_some() || side_by_side || r.station.is_none() {
                self.cycle
            } else {
                clock_cycle
            };
            out.push(&Record {
                line: no,
                byte_offset: offset,
                station,
                status: b' ',
                cycle,
                time_s: time_s.unwrap_or(nominal),
                p,
                q,
            });
            self.records += 1;
        }
    }

    /// Moves the cycle on for this row (a new sample number; every row when stations sit
    /// side by side or there is no station column); whether the row starts a new sample.
    fn advance_cycle(&mut self, r: &Resolved, cells: &[&str]) -> bool {
        let cycle_before = self.cycle;
        if let Some(c) = r.sample {
            let s = cells[c].trim();
            if self.last_sample.as_deref().is_some_and(|l| l != s) {
                self.cycle += 1;
            }
            self.last_sample = Some(s.to_string());
        } else if r.groups.len() > 1 || r.station.is_none() {
            self.cycle = self.rows - 1;
        }
        self.cycle != cycle_before || self.rows == 1
    }

    fn time_of(&mut self, cell: &str, unit: TimeUnit) -> Option<f64> {
        let cell = cell.trim();
        if let Ok(i) = cell.parse::<i128>() {
            let origin = match self.origin.get_or_insert(TimeOrigin::Integer(i)) {
                TimeOrigin::Integer(o) => *o,
                TimeOrigin::Float(o) => return Some((i as f64 - *o) / unit.per_second()),
            };
            return Some((i - origin) as f64 / unit.per_second());
        }
        let v: f64 = cell.parse().ok().filter(|v: &f64| v.is_finite())?;
        let origin = match self.origin.get_or_insert(TimeOrigin::Float(v)) {
            TimeOrigin::Integer(o) => *o as f64,
            TimeOrigin::Float(o) => *o,
        };
        Some((v - origin) / unit.per_second())
    }

    fn resolve(&self, header: &str) -> Result<Resolved, TableError> {
        let delim = self.settings.delimiter.unwrap_or_else(|| detect_delimiter(header));
        let names: Vec<&str> = split_cells(header, delim).into_iter().map(str::trim).collect();
        let index: HashMap<&str, usize> = names.iter().enumerate().map(|(i, n)| (*n, i)).collect();
        let line = self.line_no;
        let find = |c: &str| -> Result<usize, TableError> {
            index.get(c).copied().ok_or_else(|| TableError::MissingColumn {
                line,
                column: c.to_string(),
                hint: match crate::config::problem::closest(c, names.iter().copied()) {
                    Some(s) => format!(" (did you mean {s:?}?)"),
                    None => format!(" (columns: {})", names.join(", ")),
                },
            })
        };
        let time = match &self.settings.time {
            Some((c, u)) => Some((find(c)?, *u)),
            None => None,
        };
        let sample = self.settings.sample_column.as_deref().map(find).transpose()?;
        let station = self.settings.station_column.as_deref().map(find).transpose()?;
        let mut groups = Vec::new();
        let mut width = 0;
        for g in &self.settings.groups {
            let pos = [find(&g.position[0])?, find(&g.position[1])?, find(&g.position[2])?];
            let orient = match &g.orientation {
                TableOrientation::None => ResolvedOrientation::None,
                TableOrientation::QuaternionWxyz(c) => {
                    ResolvedOrientation::Quat([find(&c[0])?, find(&c[1])?, find(&c[2])?, find(&c[3])?])
                }
                TableOrientation::EulerDeg(c) => ResolvedOrientation::Euler([find(&c[0])?, find(&c[1])?, find(&c[2])?]),
            };
            let mut cols: Vec<usize> = pos.to_vec();
            match &orient {
                ResolvedOrientation::None => {}
                ResolvedOrientation::Quat(c) => cols.extend(c),
                ResolvedOrientation::Euler(c) => cols.extend(c),
            }
            width = width.max(cols.iter().max().map_or(0, |m| m + 1));
            groups.push((g.station, pos, g.mm_per_unit, orient));
        }
        for c in [time.map(|t| t.0), sample, station].into_iter().flatten() {
            width = width.max(c + 1);
        }
        Ok(Resolved {
            delim,
            time,
            sample,
            station,
            groups,
            width,
        })
    }
}

/// The delimiter of a header line: `,`, tab or `;` (the most frequent), else blanks.
pub fn detect_delimiter(header: &str) -> u8 {
    let count = |c: char| header.matches(c).count();
    let best = [(',', count(',')), ('\t', count('\t')), (';', count(';'))]
        .into_iter()
        .max_by_key(|&(_, n)| n)
        .expect("three candidates");
    if best.1 > 0 { best.0 as u8 } else { b' ' }
}

/// A station's pose from its cells: the position in mm (`mm` per unit) and the orientation
/// (`w, x, y, z`; NaN without orientation columns), or why the row has none.
fn pose(
    cells: &[&str],
    station: u8,
    (pos, mm): (&[usize; 3], f64),
    orient: &ResolvedOrientation,
) -> Result<([f64; 3], [f64; 4]), BadPose> {
    let num = |i: usize| cells[i].trim().parse::<f64>().ok().filter(|v| v.is_finite());
    let bad = |what| BadPose { station, what };
    let p = match (num(pos[0]), num(pos[1]), num(pos[2])) {
        (Some(x), Some(y), Some(z)) => [x * mm, y * mm, z * mm],
        _ => return Err(bad("position missing or not a finite number")),
    };
    let q = match orient {
        ResolvedOrientation::None => [f64::NAN; 4],
        ResolvedOrientation::Quat(c) => match (num(c[0]), num(c[1]), num(c[2]), num(c[3])) {
            (Some(w), Some(x), Some(y), Some(z)) => match quat_wxyz(w, x, y, z) {
                Some(q) => wxyz(&q),
                None => return Err(bad("zero quaternion")),
            },
            _ => return Err(bad("quaternion missing or not finite")),
        },
        ResolvedOrientation::Euler(c) => match (num(c[0]), num(c[1]), num(c[2])) {
            (Some(a), Some(e), Some(r)) => wxyz(&quat_from_fastrak_euler_deg(a, e, r)),
            _ => return Err(bad("Euler angles missing or not finite")),
        },
    };
    Ok((p, q))
}

/// Why a row has no pose for a station (its diagnostic's detail).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("station {station}: {what}")]
struct BadPose {
    station: u8,
    what: &'static str,
}

fn split_cells(line: &str, delim: u8) -> Vec<&str> {
    if delim == b' ' {
        line.split_whitespace().collect()
    } else {
        line.split(delim as char).map(|c| c.trim_matches('"')).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ros_settings() -> TableSettings {
        let p = |s: &str| format!("field.transforms0.transform.{s}");
        TableSettings {
            delimiter: None,
            header_line: 1,
            comment_prefix: None,
            time: Some(("%time".into(), TimeUnit::Ns)),
            sample_column: None,
            station_column: None,
            groups: vec![GroupSettings {
                station: Some(1),
                position: [p("translation.x"), p("translation.y"), p("translation.z")],
                mm_per_unit: 25.4,
                orientation: TableOrientation::QuaternionWxyz([
                    p("rotation.w"),
                    p("rotation.x"),
                    p("rotation.y"),
                    p("rotation.z"),
                ]),
            }],
            stations: vec![1],
            rate_hz: 120.0,
        }
    }

    const ROS: &str = "%time,field.transforms0.header.seq,field.transforms0.header.stamp,field.transforms0.transform.translation.x,field.transforms0.transform.translation.y,field.transforms0.transform.translation.z,field.transforms0.transform.rotation.x,field.transforms0.transform.rotation.y,field.transforms0.transform.rotation.z,field.transforms0.transform.rotation.w
1423458518023700351,0,1423458518023582776,6.69707345963,9.07396030426,11.6130943298,0.0257039672842,0.999644203868,-1.51932699921e-11,0.00712542897246
1423458518043723081,0,1423458518043582338,6.69579219818,9.07412719727,11.6139173508,0.0257499348552,0.999643097404,-1.51933700783e-11,0.00711467965136
";

    #[test]
    fn ros_export_with_nanosecond_epoch() {
        let mut r = TableReader::new(ros_settings());
        let mut out = RecordBuf::default();
        let mut d = Vec::new();
        r.feed(ROS.as_bytes(), &mut out, &mut d).unwrap();
        r.finish(&mut out, &mut d).unwrap();
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(out.len(), 2);
        assert_eq!(out.time_s, vec![0.0, 0.02002273]);
        assert_eq!(out.cycle, vec![0, 1]);
        assert!((out.pose.x[0] - 6.69707345963 * 25.4).abs() < 1e-9);
        // quaternion read as x, y, z, w from the file, stored w first
        assert!((out.pose.qx[0] - 0.0257039672842).abs() < 1e-6 && (out.pose.qw[0] - 0.00712542897246).abs() < 1e-6);
        assert_eq!(r.origin, Some(TimeOrigin::Integer(1423458518023700351)));
    }

    #[test]
    fn missing_column_is_named_with_a_suggestion() {
        let mut s = ros_settings();
        s.groups[0].position[0] = "field.transforms0.transform.translation.X".into();
        let mut r = TableReader::new(s);
        let e = r
            .feed(ROS.as_bytes(), &mut RecordBuf::default(), &mut Vec::new())
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("line 1") && msg.contains("did you mean \"field.transforms0.transform.translation.x\""),
            "{msg}"
        );
    }

    #[test]
    fn one_row_per_station_grouped_by_sample_and_side_by_side() {
        let csv = "sensor;sample;t_ms;x;y;z;az;el;ro\n1;0;0;1;2;3;0;0;0\n2;0;0;4;5;6;90;0;0\n1;1;33.3;1;2;3;0;0;0\n2;1;33.3;;5;6;0;0;0\n";
        let s = TableSettings {
            delimiter: None,
            header_line: 1,
            comment_prefix: None,
            time: Some(("t_ms".into(), TimeUnit::Ms)),
            sample_column: Some("sample".into()),
            station_column: Some("sensor".into()),
            groups: vec![GroupSettings {
                station: None,
                position: ["x".into(), "y".into(), "z".into()],
                mm_per_unit: 10.0,
                orientation: TableOrientation::EulerDeg(["az".into(), "el".into(), "ro".into()]),
            }],
            stations: vec![1, 2],
            rate_hz: 120.0,
        };
        let mut r = TableReader::new(s);
        let mut out = RecordBuf::default();
        let mut d = Vec::new();
        r.feed(csv.as_bytes(), &mut out, &mut d).unwrap();
        r.finish(&mut out, &mut d).unwrap();
        assert_eq!(out.station, vec![1, 2, 1]);
        assert_eq!(out.cycle, vec![0, 0, 1]);
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].line, d[0].reason), (5, Reason::BadValue));
        assert!((out.time_s[2] - 0.0333).abs() < 1e-12);
    }

    #[test]
    fn delimiters() {
        assert_eq!(detect_delimiter("a,b,c"), b',');
        assert_eq!(detect_delimiter("a\tb\tc"), b'\t');
        assert_eq!(detect_delimiter("a;b"), b';');
        assert_eq!(detect_delimiter("a  b c"), b' ');
    }
}
