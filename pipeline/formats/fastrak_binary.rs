//! Streaming reader of FASTRAK binary logs (mode `f`, FORMATS.md section 1).
//!
//! Header bytes and items 0 and 1 stay ASCII; every numeric value is a little-endian
//! float32. Float bytes can equal `'0'` or CR, so the stream is never split on a byte
//! value: a record is accepted at an offset only if the whole record validates — header,
//! active station, the spaces and CR LF of its list at their offsets, finite values in
//! physical ranges (unit quaternion, Euler angles, |position| below 1000 raw units) — and
//! the bytes after it start another header (or the stream ends). Otherwise the reader
//! moves one byte on; each run of skipped bytes is one `resync` diagnostic. A `2…` reply
//! (ASCII, ended by CR LF) is skipped and counted.

use super::fastrak::{BinaryNumbers, FastrakSettings, ReaderState, decode_body, valid_header};
use super::output_list::Layout;
use crate::formats::diagnostics::{Diagnostic, Reason, excerpt};
use crate::formats::records::RecordBuf;

/// Largest |position| accepted, in raw units (inches or centimetres).
const MAX_RAW_POSITION: f64 = 1000.0;
/// Longest reply record looked for.
const MAX_REPLY: usize = 256;

/// The streaming binary reader.
pub struct BinaryReader {
    state: ReaderState,
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    buf_offset: u64,
    /// Start of the current run of skipped bytes.
    skip_from: Option<u64>,
    skipped: Vec<u8>,
    pub records: u64,
}

impl BinaryReader {
    pub fn new(settings: FastrakSettings) -> BinaryReader {
        BinaryReader {
            state: ReaderState::new(settings),
            buf: Vec::new(),
            buf_offset: 0,
            skip_from: None,
            skipped: Vec::new(),
            records: 0,
        }
    }

    pub fn feed(&mut self, chunk: &[u8], out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        self.buf.extend_from_slice(chunk);
        self.process(false, out, diags);
    }

    pub fn finish(&mut self, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        self.process(true, out, diags);
        if !self.buf.is_empty() {
            let at = self.buf_offset;
            let rest = std::mem::take(&mut self.buf);
            self.flush_skip(at, diags);
            diags.push(Diagnostic {
                line: 0,
                byte_offset: at,
                station: valid_header(&rest).then(|| rest[1] - b'0'),
                reason: Reason::TruncatedLastLine,
                detail: format!("{} bytes at the end of the log do not make a whole record", rest.len()),
                excerpt: excerpt(&rest, 64),
            });
        }
        let end = self.buf_offset + self.buf.len() as u64;
        self.flush_skip(end, diags);
    }

    fn process(&mut self, eof: bool, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) {
        let mut pos = 0usize;
        loop {
            let rest = &self.buf[pos..];
            if rest.len() < 3 {
                break;
            }
            match self.candidate(rest, eof) {
                Candidate::NeedMore | Candidate::Truncated => break,
                Candidate::Record(len, p, q) => {
                    let at = self.buf_offset + pos as u64;
                    let station = rest[1] - b'0';
                    let status = rest[2];
                    self.flush_skip(at, diags);
                    self.state.clock.accept(out, (0, at), station, status, (p, q));
                    self.records += 1;
                    pos += len;
                }
                Candidate::Reply(len) => {
                    let at = self.buf_offset + pos as u64;
                    let ex = excerpt(&rest[..len], 64);
                    self.flush_skip(at, diags);
                    diags.push(Diagnostic {
                        line: 0,
                        byte_offset: at,
                        station: None,
                        reason: Reason::ReplyRecord,
                        detail: "reply record (type 2), skipped".into(),
                        excerpt: ex,
                    });
                    pos += len;
                }
                Candidate::NoRecord => {
                    if self.skip_from.is_none() {
                        self.skip_from = Some(self.buf_offset + pos as u64);
                    }
                    if self.skipped.len() < 64 {
                        self.skipped.push(rest[0]);
                    }
                    pos += 1;
                }
            }
        }
        self.buf.drain(..pos);
        self.buf_offset += pos as u64;
    }

    fn candidate(&self, rest: &[u8], eof: bool) -> Candidate {
        if rest[0] == b'2' {
            let window = &rest[..rest.len().min(MAX_REPLY)];
            return match memchr::memmem::find(window, b"\r\n") {
                Some(i) => Candidate::Reply(i + 2),
                None if !eof && rest.len() < MAX_REPLY => Candidate::NeedMore,
                None => Candidate::NoRecord,
            };
        }
        if !valid_header(rest) {
            return Candidate::NoRecord;
        }
        let Some(layout) = self.state.layouts.get(rest[1] - b'0') else {
            return Candidate::NoRecord;
        };
        let len = layout.len;
        // the record plus the next header, for the look-ahead check
        if rest.len() < len + 3 && !eof {
            return Candidate::NeedMore;
        }
        if rest.len() < len {
            return Candidate::Truncated;
        }
        let rec = &rest[..len];
        if layout.ends_with_crlf && &rec[len - 2..] != b"\r\n" {
            return Candidate::NoRecord;
        }
        let Ok((p, q)) = decode_body(rec, layout, self.state.settings.scale, &BinaryNumbers) else {
            return Candidate::NoRecord;
        };
        if p.iter()
            .any(|v| v.abs() > MAX_RAW_POSITION * self.state.settings.scale.factor())
        {
            return Candidate::NoRecord;
        }
        // A layout with a CR LF or an orientation validates strongly on its own; for the
        // others (position only, no CR LF) the next bytes must start a record too.
        let strong = layout.ends_with_crlf || layout.has_orientation();
        let next = &rest[len..];
        if !strong && next.len() >= 3 && !(valid_header(next) || next[0] == b'2') {
            return Candidate::NoRecord;
        }
        Candidate::Record(len, p, q)
    }

    /// Reports the run of skipped bytes that ends at stream offset `to`, if any.
    fn flush_skip(&mut self, to: u64, diags: &mut Vec<Diagnostic>) {
        if let Some(from) = self.skip_from.take() {
            let skipped = std::mem::take(&mut self.skipped);
            diags.push(Diagnostic {
                line: 0,
                byte_offset: from,
                station: None,
                reason: Reason::Resync,
                detail: format!("skipped {} bytes that do not start a valid record", to - from),
                excerpt: excerpt(&skipped, 64),
            });
        }
    }
}

enum Candidate {
    NeedMore,
    /// A valid header at the end of the stream with fewer bytes than its record.
    Truncated,
    NoRecord,
    Reply(usize),
    Record(usize, [f64; 3], [f64; 4]),
}

/// Encodes one record in binary mode (the simulator and the tests write logs with it).
pub fn encode_record(
    layout: &Layout,
    station: u8,
    status: u8,
    raw_pos: [f64; 3],
    values: &dyn Fn(u16) -> Vec<f64>,
) -> Vec<u8> {
    let mut out = vec![b'0', b'0' + station, status];
    for &code in &layout.codes {
        match code {
            0 => out.push(b' '),
            1 => out.extend_from_slice(b"\r\n"),
            2 | 52 => {
                for v in raw_pos {
                    out.extend_from_slice(&(v as f32).to_le_bytes());
                }
            }
            c => {
                for v in values(c) {
                    out.extend_from_slice(&(v as f32).to_le_bytes());
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::output_list::Encoding;
    use std::collections::BTreeMap;

    fn settings(stations: &[u8], list: &[u16]) -> FastrakSettings {
        let layouts: BTreeMap<u8, Layout> = stations
            .iter()
            .map(|&s| (s, Layout::new(list, Encoding::Binary).unwrap()))
            .collect();
        let scale = crate::formats::fields::Scale { num: 254, den: 10 };
        FastrakSettings {
            stations: stations.to_vec(),
            layouts,
            scale,
            rate_hz: 120.0,
            resplit_fused: true,
        }
    }

    fn rec(station: u8, x: f64) -> Vec<u8> {
        let layout = Layout::new(&[2, 11, 0], Encoding::Binary).unwrap();
        // a quaternion whose float bytes contain '0' (0x30) and CR (0x0d) is fine too
        encode_record(&layout, station, b' ', [x, 2.0, -3.0], &|_| vec![1.0, 0.0, 0.0, 0.0])
    }

    fn read_all(s: FastrakSettings, bytes: &[u8], chunk: usize) -> (RecordBuf, Vec<Diagnostic>) {
        let mut r = BinaryReader::new(s);
        let mut out = RecordBuf::default();
        let mut d = Vec::new();
        for c in bytes.chunks(chunk) {
            r.feed(c, &mut out, &mut d);
        }
        r.finish(&mut out, &mut d);
        (out, d)
    }

    #[test]
    fn vrpn_records_and_resync() {
        let mut log = Vec::new();
        log.extend(rec(1, 1.0));
        log.extend(rec(2, 2.0));
        log.extend_from_slice(b"0\r01"); // garbage that looks like the start of a header
        log.extend(rec(1, 3.0));
        log.extend_from_slice(b"21 reply\r\n");
        log.extend(rec(2, 4.0));
        log.extend_from_slice(&rec(1, 5.0)[..20]); // truncated at the end
        let reference = read_all(settings(&[1, 2], &[2, 11, 0]), &log, 1 << 16);
        for chunk in [1, 3, 31, 32, 33, 64] {
            assert_eq!(
                read_all(settings(&[1, 2], &[2, 11, 0]), &log, chunk),
                reference,
                "chunk {chunk}"
            );
        }
        let (out, d) = reference;
        assert_eq!(out.pose.x, vec![25.4, 50.8, 76.2, 101.6]);
        assert_eq!(out.cycle, vec![0, 0, 1, 1]);
        let reasons: Vec<_> = d.iter().map(|d| d.reason).collect();
        assert_eq!(
            reasons,
            vec![Reason::Resync, Reason::ReplyRecord, Reason::TruncatedLastLine]
        );
        assert_eq!(d[0].byte_offset, 64);
    }

    #[test]
    fn float_bytes_equal_to_header_bytes() {
        // x = 2.8124e-9 has bytes 30 31 41 31 ("01A1"): the reader must not resync inside it.
        let x = f32::from_le_bytes(*b"01A1") as f64;
        let mut log = Vec::new();
        for _ in 0..3 {
            log.extend(rec(1, x));
        }
        let (out, d) = read_all(settings(&[1], &[2, 11, 0]), &log, 7);
        assert_eq!(out.len(), 3, "{d:?}");
        assert!(d.is_empty());
    }
}
