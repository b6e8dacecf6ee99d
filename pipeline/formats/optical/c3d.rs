//! C3D files (FORMATS.md section 3; c3d.org's "C3D file format user guide"): a reader of our
//! own for the 3D points, the part ground truth needs.
//!
//! 512-byte blocks: the header (block 1), the parameter section (its first block is named
//! by header byte 0; its fourth byte is the processor type: 84 Intel, 85 DEC, 86 SGI/MIPS),
//! then the data from the header's data-start block. Numbers are little-endian (Intel,
//! DEC) or big-endian (SGI); DEC floats are VAX F-floats (the 16-bit halves swapped and a
//! factor 4 in the exponent bias). A negative `POINT:SCALE` means float32 data, otherwise
//! int16 scaled by it. Per frame and point: X, Y, Z and a fourth word whose sign says
//! whether the point is valid (negative: invalid, read as missing) — the camera mask and
//! residual are not kept; then the frame's analog samples, skipped. Labels, rate and frame
//! count come from `POINT:LABELS` (and `LABELS2`, `LABELS3`, …), `POINT:RATE` and
//! `POINT:FRAMES` (as unsigned 16 bits, or the header's first and last frame when larger
//! counts are stored elsewhere).

use std::collections::BTreeMap;

use super::{Optical, OpticalError};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Processor {
    Intel,
    Dec,
    Sgi,
}

struct Reader<'a> {
    b: &'a [u8],
    p: Processor,
}

impl Reader<'_> {
    fn bytes<const N: usize>(&self, at: usize) -> Result<[u8; N], OpticalError> {
        self.b
            .get(at..at + N)
            .map(|s| s.try_into().expect("length checked"))
            .ok_or_else(|| OpticalError::new(format!("truncated: {N} bytes wanted at byte {at} of {}", self.b.len())))
    }
    fn i16(&self, at: usize) -> Result<i16, OpticalError> {
        let b = self.bytes::<2>(at)?;
        Ok(match self.p {
            Processor::Sgi => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        })
    }
    fn u16(&self, at: usize) -> Result<u16, OpticalError> {
        Ok(self.i16(at)? as u16)
    }
    fn f32(&self, at: usize) -> Result<f32, OpticalError> {
        let b = self.bytes::<4>(at)?;
        Ok(match self.p {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Sgi => f32::from_be_bytes(b),
            Processor::Dec => {
                if b == [0; 4] {
                    0.0
                } else {
                    f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0
                }
            }
        })
    }
}

/// A parameter's value.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Chars { dims: Vec<usize>, bytes: Vec<u8> },
    Ints(Vec<i16>),
    Floats(Vec<f32>),
    Bytes(Vec<u8>),
}

impl Value {
    fn first_f64(&self) -> Option<f64> {
        match self {
            Value::Ints(v) => v.first().map(|&x| x as f64),
            Value::Floats(v) => v.first().map(|&x| x as f64),
            Value::Bytes(v) => v.first().map(|&x| x as f64),
            Value::Chars { .. } => None,
        }
    }
    /// A character array `[len, n]` as `n` trimmed strings.
    fn strings(&self) -> Vec<String> {
        match self {
            Value::Chars { dims, bytes } => {
                let len = dims.first().copied().unwrap_or(bytes.len()).max(1);
                bytes
                    .chunks(len)
                    .map(|c| {
                        String::from_utf8_lossy(c)
                            .trim_end_matches(['\0', ' '])
                            .trim()
                            .to_string()
                    })
                    .collect()
            }
            _ => Vec::new(),
        }
    }
}

/// The parameter section: `GROUP:NAME` (upper case) → value.
fn parameters(r: &Reader<'_>, start: usize) -> Result<BTreeMap<String, Value>, OpticalError> {
    let mut groups: BTreeMap<i8, String> = BTreeMap::new();
    let mut params: Vec<(i8, String, Value)> = Vec::new();
    let mut at = start + 4;
    while let Some(&len) = r.b.get(at) {
        let len = (len as i8).unsigned_abs() as usize;
        if len == 0 {
            break;
        }
        let id = r.bytes::<1>(at + 1)?[0] as i8;
        let name = String::from_utf8_lossy(r.b.get(at + 2..at + 2 + len).unwrap_or_default()).to_uppercase();
        let off_at = at + 2 + len;
        let next = r.i16(off_at)?;
        if id < 0 {
            groups.insert(-id, name);
        } else {
            let ty = r.bytes::<1>(off_at + 2)?[0] as i8;
            let nd = r.bytes::<1>(off_at + 3)?[0] as usize;
            let dims: Vec<usize> = (0..nd)
                .map(|k| r.bytes::<1>(off_at + 4 + k).map(|b| b[0] as usize))
                .collect::<Result<_, _>>()?;
            let count: usize = dims.iter().product::<usize>().max(if nd == 0 { 1 } else { 0 });
            let d = off_at + 4 + nd;
            let value = match ty {
                -1 => Value::Chars {
                    bytes: r.b.get(d..d + count).unwrap_or_default().to_vec(),
                    dims,
                },
                1 => Value::Bytes(r.b.get(d..d + count).unwrap_or_default().to_vec()),
                2 => Value::Ints((0..count).map(|k| r.i16(d + 2 * k)).collect::<Result<_, _>>()?),
                4 => Value::Floats((0..count).map(|k| r.f32(d + 4 * k)).collect::<Result<_, _>>()?),
                other => {
                    return Err(OpticalError::new(format!(
                        "parameter {name}: unknown data type {other}"
                    )));
                }
            };
            params.push((id, name, value));
        }
        if next <= 0 {
            break;
        }
        at = off_at + next as usize;
    }
    Ok(params
        .into_iter()
        .map(|(id, name, v)| (format!("{}:{name}", groups.get(&id).cloned().unwrap_or_default()), v))
        .collect())
}

/// Reads the 3D points of a C3D file.
pub fn read(bytes: &[u8]) -> Result<Optical, OpticalError> {
    if bytes.len() < 512 || bytes[1] != 0x50 {
        return Err(OpticalError::new("not a C3D file (no key byte 0x50 at offset 1)"));
    }
    let pstart = (bytes[0] as usize).max(1).saturating_sub(1) * 512;
    let proc_byte = *bytes
        .get(pstart + 3)
        .ok_or_else(|| OpticalError::new("truncated before the parameter section"))?;
    let p = match proc_byte {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Sgi,
        other => {
            return Err(OpticalError::new(format!(
                "unknown processor type {other} (expected 84 Intel, 85 DEC or 86 SGI)"
            )));
        }
    };
    let r = Reader { b: bytes, p };
    let n_points = r.u16(2)? as usize;
    let analog_per_frame = r.u16(4)? as usize;
    let (first, last) = (r.u16(6)? as u64, r.u16(8)? as u64);
    let header_scale = r.f32(12)?;
    let data_block = r.u16(16)? as usize;
    let header_rate = r.f32(20)?;
    let params = parameters(&r, pstart)?;
    let get = |k: &str| params.get(k);
    let scale = get("POINT:SCALE")
        .and_then(Value::first_f64)
        .unwrap_or(header_scale as f64);
    let rate = get("POINT:RATE")
        .and_then(Value::first_f64)
        .unwrap_or(header_rate as f64);
    let used = get("POINT:USED")
        .and_then(Value::first_f64)
        .map_or(n_points, |u| u as u16 as usize);
    let frames = match get("POINT:FRAMES").and_then(Value::first_f64) {
        Some(f) if f as i64 != 0 => f as i64 as u16 as u64,
        _ => last.saturating_sub(first) + 1,
    }
    .max(last.saturating_sub(first) + 1) as usize;
    let mut labels: Vec<String> = get("POINT:LABELS").map(Value::strings).unwrap_or_default();
    for k in 2.. {
        match get(&format!("POINT:LABELS{k}")) {
            Some(v) => labels.extend(v.strings()),
            None => break,
        }
    }
    labels.truncate(used);
    while labels.len() < used {
        labels.push(format!("point{}", labels.len() + 1));
    }
    let float = scale < 0.0;
    let word = if float { 4 } else { 2 };
    let frame_bytes = (4 * used + analog_per_frame) * word;
    let start = data_block.max(1).saturating_sub(1) * 512;
    let available = bytes.len().saturating_sub(start) / frame_bytes.max(1);
    if available < frames {
        return Err(OpticalError::new(format!(
            "truncated: {frames} frames announced, {available} present"
        )));
    }
    let value = |at: usize| -> Result<f64, OpticalError> {
        if float {
            Ok(r.f32(at)? as f64)
        } else {
            Ok(r.i16(at)? as f64 * scale.abs())
        }
    };
    let mut out = Optical {
        rate_hz: rate,
        markers: labels,
        frames: (0..frames as u64).map(|f| first + f).collect(),
        positions: Vec::with_capacity(frames * used),
    };
    for f in 0..frames {
        let base = start + f * frame_bytes;
        for m in 0..used {
            let at = base + 4 * m * word;
            let fourth = if float {
                r.f32(at + 3 * word)? as f64
            } else {
                r.i16(at + 3 * word)? as f64
            };
            let xyz = [value(at)?, value(at + word)?, value(at + 2 * word)?];
            // a negative fourth word marks an invalid point; so do non-finite coordinates
            out.positions
                .push((fourth >= 0.0 && xyz.iter().all(|v| v.is_finite())).then_some(xyz));
        }
    }
    Ok(out)
}

/// Writes `o` as a C3D file: Intel byte order, float32 points (`POINT:SCALE` −1), no
/// analog data; missing points get a negative fourth word. What the simulator produces.
pub fn write(o: &Optical) -> Vec<u8> {
    let n = o.markers.len();
    let frames = o.n_frames();
    let first = o.frames.first().copied().unwrap_or(1).max(1);
    let mut b = vec![0u8; 1024];
    let put16 = |b: &mut Vec<u8>, at: usize, v: u16| b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put32 = |b: &mut Vec<u8>, at: usize, v: f32| b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    // parameters: the POINT group
    let mut p: Vec<u8> = vec![0, 0, 0, 84];
    p.extend_from_slice(&[5, (-1i8) as u8]);
    p.extend_from_slice(b"POINT");
    p.extend_from_slice(&3i16.to_le_bytes());
    p.push(0);
    let label_len = o.markers.iter().map(String::len).max().unwrap_or(1).clamp(1, 30);
    let mut param = |name: &str, ty: i8, dims: &[u8], data: &[u8]| {
        p.push(name.len() as u8);
        p.push(1);
        p.extend_from_slice(name.as_bytes());
        let len = 2 + 2 + dims.len() + data.len() + 1;
        p.extend_from_slice(&(len as i16).to_le_bytes());
        p.push(ty as u8);
        p.push(dims.len() as u8);
        p.extend_from_slice(dims);
        p.extend_from_slice(data);
        p.push(0);
    };
    param("USED", 2, &[], &(n as u16).to_le_bytes());
    param("SCALE", 4, &[], &(-1.0f32).to_le_bytes());
    param("RATE", 4, &[], &(o.rate_hz as f32).to_le_bytes());
    param("FRAMES", 2, &[], &(frames.min(u16::MAX as usize) as u16).to_le_bytes());
    let labels: Vec<u8> = o
        .markers
        .iter()
        .flat_map(|m| {
            let mut v: Vec<u8> = m.bytes().take(label_len).collect();
            v.resize(label_len, b' ');
            v
        })
        .collect();
    param("LABELS", -1, &[label_len as u8, n.min(255) as u8], &labels);
    p.extend_from_slice(&[0, 0]);
    let pblocks = p.len().div_ceil(512);
    p[2] = pblocks as u8;
    p.resize(pblocks * 512, 0);
    b.truncate(512);
    b[0] = 2;
    b[1] = 0x50;
    put16(&mut b, 2, n as u16);
    put16(&mut b, 4, 0);
    put16(&mut b, 6, first.min(u16::MAX as u64) as u16);
    put16(&mut b, 8, (first + frames as u64 - 1).min(u16::MAX as u64) as u16);
    put32(&mut b, 12, -1.0);
    put16(&mut b, 16, (2 + pblocks) as u16);
    put32(&mut b, 20, o.rate_hz as f32);
    b.extend_from_slice(&p);
    for f in 0..frames {
        for m in 0..n {
            let (xyz, fourth) = match o.at(f, m) {
                Some(q) => ([q[0] as f32, q[1] as f32, q[2] as f32], 0.0f32),
                None => ([0.0; 3], -1.0),
            };
            for v in xyz.iter().chain(std::iter::once(&fourth)) {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let len = b.len().div_ceil(512) * 512;
    b.resize(len, 0);
    b
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small C3D file written by hand: Intel, 2 points, 3 frames, int16 or float.
    pub(crate) fn tiny(float: bool, sgi: bool) -> Vec<u8> {
        let mut b = vec![0u8; 512 * 3];
        let put16 = |b: &mut Vec<u8>, at: usize, v: i16| {
            let x = if sgi { v.to_be_bytes() } else { v.to_le_bytes() };
            b[at..at + 2].copy_from_slice(&x);
        };
        let put32 = |b: &mut Vec<u8>, at: usize, v: f32| {
            let x = if sgi { v.to_be_bytes() } else { v.to_le_bytes() };
            b[at..at + 4].copy_from_slice(&x);
        };
        b[0] = 2;
        b[1] = 0x50;
        put16(&mut b, 2, 2);
        put16(&mut b, 4, 0);
        put16(&mut b, 6, 1);
        put16(&mut b, 8, 3);
        let scale = if float { -0.1 } else { 0.1 };
        put32(&mut b, 12, scale);
        put16(&mut b, 16, 3);
        put32(&mut b, 20, 100.0);
        // parameters
        let p = 512;
        b[p + 2] = 1;
        b[p + 3] = if sgi { 86 } else { 84 };
        let mut at = p + 4;
        // group POINT, id 1
        let group = |b: &mut Vec<u8>, at: &mut usize| {
            b[*at] = 5;
            b[*at + 1] = (-1i8) as u8;
            b[*at + 2..*at + 7].copy_from_slice(b"POINT");
            put16(b, *at + 7, 3);
            b[*at + 9] = 0;
            *at += 10;
        };
        group(&mut b, &mut at);
        // a parameter: name, type, dims, data
        let param = |b: &mut Vec<u8>, at: &mut usize, name: &str, ty: i8, dims: &[u8], data: &[u8]| {
            let n = name.len();
            b[*at] = n as u8;
            b[*at + 1] = 1;
            b[*at + 2..*at + 2 + n].copy_from_slice(name.as_bytes());
            let off = *at + 2 + n;
            let len = 2 + 2 + dims.len() + data.len() + 1;
            put16(b, off, len as i16);
            b[off + 2] = ty as u8;
            b[off + 3] = dims.len() as u8;
            b[off + 4..off + 4 + dims.len()].copy_from_slice(dims);
            let d = off + 4 + dims.len();
            b[d..d + data.len()].copy_from_slice(data);
            b[d + data.len()] = 0;
            *at = off + len;
        };
        let f32b = |v: f32| if sgi { v.to_be_bytes() } else { v.to_le_bytes() };
        let i16b = |v: i16| if sgi { v.to_be_bytes() } else { v.to_le_bytes() };
        param(&mut b, &mut at, "SCALE", 4, &[], &f32b(scale));
        param(&mut b, &mut at, "RATE", 4, &[], &f32b(100.0));
        param(&mut b, &mut at, "USED", 2, &[], &i16b(2));
        param(&mut b, &mut at, "FRAMES", 2, &[], &i16b(3));
        param(&mut b, &mut at, "LABELS", -1, &[4, 2], b"LASIRASI");
        // data from block 3
        let d = 1024;
        let w = if float { 4 } else { 2 };
        for f in 0..3usize {
            for m in 0..2usize {
                for k in 0..4usize {
                    let at = d + ((f * 2 + m) * 4 + k) * w;
                    let v = if k == 3 {
                        if f == 1 && m == 1 { -1.0 } else { 0.0 }
                    } else {
                        (100 * f + 10 * m + k) as f32 + 0.5
                    };
                    if float {
                        put32(&mut b, at, v);
                    } else {
                        put16(&mut b, at, (v / 0.1).round() as i16);
                    }
                }
            }
        }
        b
    }

    #[test]
    fn int_and_float_files_of_either_byte_order_read_the_same_points() {
        for sgi in [false, true] {
            let (i, f) = (read(&tiny(false, sgi)).unwrap(), read(&tiny(true, sgi)).unwrap());
            for o in [&i, &f] {
                assert_eq!(o.markers, ["LASI", "RASI"]);
                assert_eq!(o.frames, [1, 2, 3]);
                assert_eq!(o.rate_hz, 100.0);
                assert_eq!(o.at(1, 1), None, "invalid point");
                let p = o.at(2, 1).unwrap();
                assert!((p[0] - 210.5).abs() < 0.06 && (p[2] - 212.5).abs() < 0.06, "{p:?}");
            }
        }
    }

    #[test]
    fn dec_floats_are_vax_f_floats() {
        // 1.0 as a VAX F-float: 0x4080 0x0000 as 16-bit little-endian words
        let r = Reader {
            b: &[0x80, 0x40, 0x00, 0x00],
            p: Processor::Dec,
        };
        assert_eq!(r.f32(0).unwrap(), 1.0);
    }

    #[test]
    fn truncated_and_foreign_files_are_refused() {
        let b = tiny(false, false);
        let e = read(&b[..1060]).unwrap_err();
        assert!(e.what.contains("3 frames announced"), "{e}");
        assert!(read(&[0u8; 600]).unwrap_err().what.contains("not a C3D file"));
    }
}
