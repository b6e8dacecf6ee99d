//! Streaming reader of FASTRAK ASCII logs (FORMATS.md section 1).
//!
//! Feed it the decompressed bytes in chunks of any size; it splits lines (CR LF or LF),
//! validates each against FORMATS.md's policy and appends accepted records to a
//! [`RecordBuf`], every other line to the diagnostics:
//!
//! * a record is accepted only if its header is `0[1-4][ A-Za-z]`, its station is active,
//!   its length is exactly its station's output list's, and every field parses;
//! * `2…` replies are skipped and counted;
//! * a line longer than a record is re-split at an inner `0[1-4]` header when *both*
//!   halves then validate (recursively, for three fused records); otherwise the whole
//!   line is rejected — half a record is never guessed;
//! * a last line without line ending is accepted if it is a complete record, otherwise
//!   reported as truncated.

use super::fastrak::{AsciiNumbers, BodyError, FastrakSettings, ReaderState, decode_body, valid_header};
use super::lines::LineSplitter;
use super::output_list::{Layout, lists_with_line_len};
use crate::formats::diagnostics::{Diagnostic, Reason, excerpt};
use crate::formats::records::RecordBuf;

/// Bytes of a rejected line kept in its diagnostic.
const EXCERPT: usize = 120;

/// Counts a reader keeps while it runs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LineStats {
    /// Lines seen (a fused line counts once).
    pub lines: u64,
    /// Records accepted.
    pub records: u64,
    /// Length histogram of rejected lines with a valid header (for the error message
    /// when nothing matches the output list).
    pub rejected_lengths: std::collections::BTreeMap<usize, u64>,
}

/// The streaming ASCII reader.
pub struct AsciiReader {
    state: ReaderState,
    lines: LineSplitter,
    pub stats: LineStats,
}

/// Where a line is: its number and byte offset, and whether it ended with a line break.
#[derive(Clone, Copy)]
struct LineAt {
    no: u64,
    offset: u64,
    terminated: bool,
}

impl AsciiReader {
    pub fn new(settings: FastrakSettings) -> AsciiReader {
        AsciiReader {
            state: ReaderState::new(settings),
            lines: LineSplitter::default(),
            stats: LineStats::default(),
        }
    }

    /// The settings the reader was made with.
    pub fn settings(&self) -> &FastrakSettings {
        &self.state.settings
    }

    /// Consumes the next chunk of the stream.
    pub fn feed(&mut self, chunk: &[u8], out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        let mut lines = std::mem::take(&mut self.lines);
        lines.feed(chunk, |l| self.line(l.bytes, l.offset, l.terminated, out, diags));
        self.lines = lines;
    }

    /// Ends the stream: handles a last line without line ending.
    pub fn finish(&mut self, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        let mut lines = std::mem::take(&mut self.lines);
        lines.finish(|l| self.line(l.bytes, l.offset, l.terminated, out, diags));
    }

    fn line(&mut self, raw: &[u8], offset: u64, terminated: bool, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        self.stats.lines += 1;
        let at = LineAt {
            no: self.stats.lines,
            offset,
            terminated,
        };
        let diag = |reason: Reason, station: Option<u8>, detail: String| Diagnostic {
            line: at.no,
            byte_offset: offset,
            station,
            reason,
            detail,
            excerpt: excerpt(line, EXCERPT),
        };
        let station = match header(line) {
            Err((reason, detail)) => return diags.push(diag(reason, None, detail)),
            Ok(station) => station,
        };
        let Some(layout) = self.state.layouts.get(station) else {
            let detail = format!(
                "station {station} is not in tracker.stations {:?}",
                self.state.settings.stations
            );
            return diags.push(diag(Reason::UnexpectedStation, Some(station), detail));
        };
        let expected = layout.line_len();
        if line.len() == expected {
            match decode_body(line, layout, self.state.settings.scale, &AsciiNumbers) {
                Ok(pose) => {
                    self.state.clock.accept(out, (at.no, offset), station, line[2], pose);
                    self.stats.records += 1;
                }
                Err(e) => {
                    self.state.clock.skip(station);
                    let (reason, detail) = body_error(line, e);
                    diags.push(diag(reason, Some(station), detail));
                }
            }
            return;
        }
        if line.len() > expected && self.state.settings.resplit_fused {
            let mut parts = Vec::new();
            if self.split(line, 0, &mut parts) {
                for (i, p, q) in parts {
                    let (st, status) = (line[i + 1] - b'0', line[i + 2]);
                    self.state
                        .clock
                        .accept(out, (at.no, at.offset + i as u64), st, status, (p, q));
                    self.stats.records += 1;
                }
                let detail = "fused records re-split; all parts kept".into();
                return diags.push(diag(Reason::FusedResplit, Some(station), detail));
            }
        }
        self.state.clock.skip(station);
        *self.stats.rejected_lengths.entry(line.len()).or_insert(0) += 1;
        let (reason, detail) = rejected(line, at, station, layout);
        diags.push(diag(reason, Some(station), detail));
    }

    /// Tries to split `line[from..]` into complete valid records; pushes
    /// `(offset, position, quaternion)` of each. Does not touch the clock.
    fn split(&self, line: &[u8], from: usize, parts: &mut Vec<(usize, [f64; 3], [f64; 4])>) -> bool {
        let rest = &line[from..];
        if rest.len() < 3 || !valid_header(rest) {
            return false;
        }
        let Some(layout) = self.state.layouts.get(rest[1] - b'0') else {
            return false;
        };
        let len = layout.line_len();
        if rest.len() < len {
            return false;
        }
        let Ok((p, q)) = decode_body(&rest[..len], layout, self.state.settings.scale, &AsciiNumbers) else {
            return false;
        };
        let mark = parts.len();
        parts.push((from, p, q));
        if rest.len() == len || self.split(line, from + len, parts) {
            return true;
        }
        parts.truncate(mark);
        false
    }
}

/// A line's station, or why it is not a record: empty, a reply, a bad header.
fn header(line: &[u8]) -> Result<u8, (Reason, String)> {
    if line.is_empty() {
        return Err((Reason::EmptyLine, "empty line".into()));
    }
    if line[0] == b'2' {
        return Err((Reason::ReplyRecord, "reply record (type 2), skipped".into()));
    }
    if !valid_header(line) {
        return Err(if has_binary(line) {
            (
                Reason::BinaryData,
                "bytes outside printable ASCII: is this a binary log (format: fastrak_binary)?".to_string(),
            )
        } else {
            (Reason::BadHeader, "expected a header 0[1-4][ A-Za-z]".to_string())
        });
    }
    Ok(line[1] - b'0')
}

/// Why a line of a valid header but the wrong length was rejected.
fn rejected(line: &[u8], at: LineAt, station: u8, layout: &Layout) -> (Reason, String) {
    let expected = layout.line_len();
    let fused = line.len() > expected && inner_header(line).is_some();
    if has_binary(line) {
        (
            Reason::BinaryData,
            "bytes outside printable ASCII in the record".to_string(),
        )
    } else if !at.terminated {
        (
            Reason::TruncatedLastLine,
            format!(
                "last line has {} bytes and no line ending; a record of station {station} has {expected} bytes before its CR LF",
                line.len()
            ),
        )
    } else if fused {
        (
            Reason::FusedRecords,
            format!(
                "{} bytes: records fused after a lost line ending, but the halves do not both validate (a record of station {station} has {expected} bytes before its CR LF)",
                line.len()
            ),
        )
    } else {
        (
            Reason::WrongLength,
            format!(
                "{} bytes, expected {expected} (before the CR LF) for station {station}, output list [{layout}]",
                line.len()
            ),
        )
    }
}

fn body_error(line: &[u8], e: BodyError) -> (Reason, String) {
    match e {
        BodyError::Field(at) => {
            if has_binary(line) {
                (Reason::BinaryData, "bytes outside printable ASCII in the record".into())
            } else {
                let end = (at + 13).min(line.len());
                (
                    Reason::BadField,
                    format!(
                        "field at byte {at} ({:?}) is not a number of the expected format",
                        excerpt(&line[at..end], 13)
                    ),
                )
            }
        }
        BodyError::Value(msg) => (Reason::BadValue, msg),
    }
}

fn has_binary(line: &[u8]) -> bool {
    line.iter().any(|&b| !(0x20..=0x7e).contains(&b) && b != b'\t')
}

fn inner_header(line: &[u8]) -> Option<usize> {
    (3..line.len().saturating_sub(2)).find(|&k| valid_header(&line[k..]))
}

/// A hint for the error raised when no line of a log matches its output lists: the
/// lengths seen and the common lists that would produce them.
pub fn length_hint(stats: &LineStats, settings: &FastrakSettings) -> String {
    let expected: Vec<String> = settings
        .layouts
        .iter()
        .map(|(s, l)| format!("station {s}: {} bytes for list [{}]", l.line_len(), l))
        .collect();
    let mut seen: Vec<(usize, u64)> = stats.rejected_lengths.iter().map(|(&l, &n)| (l, n)).collect();
    seen.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let seen_txt: Vec<String> = seen.iter().take(3).map(|(l, n)| format!("{l} bytes ×{n}")).collect();
    let mut hint = format!(
        "no line has the length the output list implies ({}); lengths seen: {}. Check tracker.output_list (and tracker.units)",
        expected.join("; "),
        seen_txt.join(", ")
    );
    if let Some((len, _)) = seen.first() {
        let lists = lists_with_line_len(*len);
        if !lists.is_empty() {
            hint.push_str(&format!(
                "; a {len}-byte record matches output list {}",
                lists.join(" or ")
            ));
        }
    }
    hint
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::fields::Scale;
    use crate::formats::output_list::Encoding;
    use std::collections::BTreeMap;

    pub(crate) fn settings(stations: &[u8], list: &[u16], mm: f64) -> FastrakSettings {
        let layouts: BTreeMap<u8, Layout> = stations
            .iter()
            .map(|&s| (s, Layout::new(list, Encoding::Ascii).unwrap()))
            .collect();
        let scale = if mm == 25.4 {
            Scale { num: 254, den: 10 }
        } else {
            Scale { num: mm as u64, den: 1 }
        };
        FastrakSettings {
            stations: stations.to_vec(),
            layouts,
            scale,
            rate_hz: 120.0,
            resplit_fused: true,
        }
    }

    fn read_all(settings: FastrakSettings, bytes: &[u8], chunk: usize) -> (RecordBuf, Vec<Diagnostic>, LineStats) {
        let mut r = AsciiReader::new(settings);
        let mut out = RecordBuf::default();
        let mut d = Vec::new();
        for c in bytes.chunks(chunk.max(1)) {
            r.feed(c, &mut out, &mut d);
        }
        r.finish(&mut out, &mut d);
        (out, d, r.stats)
    }

    const REAL: &[u8] = b"01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805\r\n";

    #[test]
    fn real_boardlab_line() {
        let (mut out, d, _) = read_all(settings(&[1], &[0, 2, 0, 0, 11, 1], 10.0), REAL, 4096);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(out.len(), 1);
        let r = out.get(0);
        assert_eq!(r.p, [-247.4, 142.3, 167.8]);
        // the quaternion as reported (its four decimals are what the records store) ...
        assert_eq!(r.q, [0.5225, -0.7601, -0.2656, 0.2805]);
        // ... and as the stages use it, a unit quaternion
        out.normalise(&[1]);
        let q = out.get(0).q;
        let n = (0.5225f64 * 0.5225 + 0.7601 * 0.7601 + 0.2656 * 0.2656 + 0.2805 * 0.2805).sqrt();
        assert!((q[0] - 0.5225 / n).abs() < 1e-12 && (q[1] + 0.7601 / n).abs() < 1e-12);
        assert_eq!(r.status, b' ');
        assert_eq!(r.line, 1);
    }

    #[test]
    fn factory_list_in_inches_with_euler() {
        // 2,4,1: position then azimuth, elevation, roll
        let line = b"02A   1.00  -2.50  10.00  90.00   0.00   0.00\n";
        let (out, d, _) = read_all(settings(&[1, 2], &[2, 4, 1], 25.4), line, 7);
        assert!(d.is_empty(), "{d:?}");
        let r = out.get(0);
        assert_eq!(r.station, 2);
        assert_eq!(r.status, b'A');
        assert_eq!(r.p, [25.4, -63.5, 254.0]);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((r.q[0] - s).abs() < 1e-12 && (r.q[3] - s).abs() < 1e-12);
        // station 2 is slot 1 of cycle 0
        assert!((r.time_s - 1.0 / 120.0).abs() < 1e-15);
    }

    #[test]
    fn stylus_switch_is_one_digit() {
        // list 2,16,1: position, the stylus switch, CR LF
        let (out, d, _) = read_all(
            settings(&[1], &[2, 16, 1], 25.4),
            b"01    1.00   2.00   3.001\r\n01    1.00   2.00   3.00x\r\n",
            4096,
        );
        assert_eq!(out.len(), 1, "{d:?}");
        assert_eq!(out.get(0).p, [25.4, 50.8, 76.2]);
        assert_eq!(d[0].reason, Reason::BadField);
    }

    #[test]
    fn chunking_does_not_matter() {
        let mut log = Vec::new();
        for _ in 0..5 {
            log.extend_from_slice(REAL);
        }
        log.extend_from_slice(b"01   -24.29   57\r\n");
        log.extend_from_slice(&REAL[..40]);
        let reference = read_all(settings(&[1], &[0, 2, 0, 0, 11, 1], 10.0), &log, 1 << 20);
        for chunk in [1, 2, 3, 17, 56, 57, 58, 100] {
            assert_eq!(
                read_all(settings(&[1], &[0, 2, 0, 0, 11, 1], 10.0), &log, chunk),
                reference,
                "chunk {chunk}"
            );
        }
        let (out, d, _) = reference;
        assert_eq!(out.len(), 5);
        let reasons: Vec<_> = d.iter().map(|d| (d.line, d.reason)).collect();
        assert_eq!(reasons, vec![(6, Reason::WrongLength), (7, Reason::TruncatedLastLine)]);
        assert_eq!(d[1].byte_offset, 5 * 57 + 18);
    }

    #[test]
    fn fused_lines() {
        let s = || settings(&[1, 2], &[0, 2, 0, 0, 11, 1], 10.0);
        let rec2 = b"02   -12.64  -6.02  23.13   0.0653 0.7168-0.0596 0.6916";
        // both halves valid: re-split, both kept, one informational diagnostic
        let mut both = REAL[..55].to_vec();
        both.extend_from_slice(rec2);
        both.extend_from_slice(b"\r\n");
        let (out, d, _) = read_all(s(), &both, 4096);
        assert_eq!(out.len(), 2);
        assert_eq!(out.station, vec![1, 2]);
        assert_eq!(out.cycle, vec![0, 0]);
        assert_eq!(out.byte_offset, vec![0, 55]);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].reason, Reason::FusedResplit);
        // first half truncated (the FORMATS.md example): whole line rejected
        let real =
            b"01   -12.64  -6.01  23.13   0.0629 0.7167-0.01   -12.64  -6.02  23.13   0.0653 0.7168-0.0596 0.6916\r\n";
        let (out, d, _) = read_all(settings(&[1], &[0, 2, 0, 0, 11, 1], 10.0), real, 4096);
        assert_eq!(out.len(), 0);
        assert_eq!(d[0].reason, Reason::FusedRecords);
        // three fused records
        let mut three = REAL[..55].to_vec();
        three.extend_from_slice(rec2);
        three.extend_from_slice(&REAL[..55]);
        three.push(b'\n');
        let (out, _, _) = read_all(s(), &three, 4096);
        assert_eq!(out.station, vec![1, 2, 1]);
        assert_eq!(out.cycle, vec![0, 0, 1]);
    }

    #[test]
    fn replies_headers_binary_and_stations() {
        let mut log = Vec::new();
        log.extend_from_slice(b"21S status reply\r\n");
        log.extend_from_slice(b"xx garbage\r\n");
        log.extend_from_slice(b"\r\n");
        log.extend_from_slice(b"03   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805\r\n");
        log.extend_from_slice(b"\x00\x01\x02\xff\r\n");
        log.extend_from_slice(b"01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.28x5\r\n");
        log.extend_from_slice(b"01   -24.74  14.23  16.78   0.0000 0.0000 0.0000 0.0000\r\n");
        let (out, d, _) = read_all(settings(&[1], &[0, 2, 0, 0, 11, 1], 10.0), &log, 4096);
        assert_eq!(out.len(), 0);
        let reasons: Vec<_> = d.iter().map(|d| d.reason).collect();
        assert_eq!(
            reasons,
            vec![
                Reason::ReplyRecord,
                Reason::BadHeader,
                Reason::EmptyLine,
                Reason::UnexpectedStation,
                Reason::BinaryData,
                Reason::BadField,
                Reason::BadValue
            ]
        );
        assert_eq!(d.iter().map(|d| d.line).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6, 7]);
    }

    #[test]
    fn rejected_lines_keep_their_slot() {
        // station 2's record is corrupted: station 1 of the next cycle still starts cycle 1
        let s = settings(&[1, 2], &[0, 2, 0, 0, 11, 1], 10.0);
        let mut log = REAL.to_vec();
        log.extend_from_slice(b"02   -24.74  14.23\r\n");
        log.extend_from_slice(REAL);
        let (out, d, _) = read_all(s, &log, 4096);
        assert_eq!(out.cycle, vec![0, 1]);
        assert_eq!(out.time_s, vec![0.0, 2.0 / 120.0]);
        assert_eq!(d.len(), 1);
    }

    #[test]
    fn length_hint_suggests_the_matching_list() {
        let s = settings(&[1], &[2, 4, 1], 25.4);
        let mut log = Vec::new();
        for _ in 0..3 {
            log.extend_from_slice(REAL);
        }
        let (out, _, stats) = read_all(s.clone(), &log, 4096);
        assert_eq!(out.len(), 0);
        let hint = length_hint(&stats, &s);
        assert!(hint.contains("55 bytes ×3"), "{hint}");
        assert!(hint.contains("[0, 2, 0, 0, 11, 1]"), "{hint}");
        assert!(hint.contains("tracker.output_list"), "{hint}");
    }
}
