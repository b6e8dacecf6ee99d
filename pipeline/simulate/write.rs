//! Raw log writers for simulated records: FASTRAK ASCII (fixed-width fields exactly as
//! FORMATS.md describes them), FASTRAK binary, and a one-row-per-station CSV table.

use crate::common::geometry::{Quat, Vec3, fastrak_euler_deg};
use crate::formats::fastrak_binary::encode_record;
use crate::formats::output_list::{Encoding, Layout};

/// `Sxxx.xx` / `Sx.xxxx`: right-aligned in 7 bytes; `None` if it does not fit.
pub fn fixed(v: f64, decimals: usize) -> Option<String> {
    let s = format!("{:>7.*}", decimals, v);
    // "-0.00" is what the tracker prints for tiny negatives too; keep Rust's output as is
    (s.len() == 7).then_some(s)
}

/// `Sx.xxxxxESxx` plus a trailing blank: 13 bytes.
pub fn extended(v: f64) -> String {
    // below the format's range (FASTRAK values are never this small): a zero
    if v.abs() < 1e-20 {
        return " 0.00000E+00 ".to_string();
    }
    let sign = if v < 0.0 { '-' } else { ' ' };
    let a = v.abs();
    let mut exp = a.log10().floor() as i32;
    let mut mant = a / 10f64.powi(exp);
    // rounding to 5 decimals may carry into the next power of ten
    if (mant * 1e5).round() / 1e5 >= 10.0 {
        exp += 1;
        mant = a / 10f64.powi(exp);
    }
    let es = if exp < 0 { '-' } else { '+' };
    format!("{sign}{mant:.5}E{es}{:02} ", exp.abs())
}

/// What one record holds, in raw units.
pub struct RawValues {
    pub station: u8,
    pub status: u8,
    /// Position in raw units.
    pub p: Vec3,
    /// Position change since the station's previous record, raw units (item 3).
    pub dp: Vec3,
    pub q: Quat,
}

fn item_values(code: u16, r: &RawValues) -> Vec<f64> {
    let m = r.q.to_rotation_matrix().into_inner();
    let e = fastrak_euler_deg(&r.q);
    match code {
        2 | 52 => vec![r.p.x, r.p.y, r.p.z],
        3 => vec![r.dp.x, r.dp.y, r.dp.z],
        4 | 54 => e.to_vec(),
        5 | 55 => m.column(0).iter().copied().collect(),
        6 | 56 => m.column(1).iter().copied().collect(),
        7 | 57 => m.column(2).iter().copied().collect(),
        11 | 61 => vec![r.q.w, r.q.i, r.q.j, r.q.k],
        16 => vec![0.0],
        _ => vec![],
    }
}

/// One ASCII record with its CR LF, or `None` if a value does not fit its field.
pub fn ascii_record(layout: &Layout, r: &RawValues) -> Option<Vec<u8>> {
    let mut s = String::with_capacity(layout.len);
    s.push('0');
    s.push(char::from(b'0' + r.station));
    s.push(char::from(r.status));
    for &code in &layout.codes {
        match code {
            0 => s.push(' '),
            1 => s.push_str("\r\n"),
            16 => s.push('0'),
            2..=4 => {
                for v in item_values(code, r) {
                    s.push_str(&fixed(v, 2)?);
                }
            }
            5 | 6 | 7 | 11 => {
                for v in item_values(code, r) {
                    s.push_str(&fixed(v, 4)?);
                }
            }
            _ => {
                for v in item_values(code, r) {
                    s.push_str(&extended(v));
                }
            }
        }
    }
    debug_assert_eq!(s.len(), layout.len);
    Some(s.into_bytes())
}

/// One binary record.
pub fn binary_record(codes: &[u16], r: &RawValues) -> Vec<u8> {
    let layout = Layout::new(codes, Encoding::Binary).expect("validated list");
    encode_record(&layout, r.station, r.status, [r.p.x, r.p.y, r.p.z], &|c| {
        item_values(c, r)
    })
}

/// The CSV header of the simulator's table format.
pub const TABLE_HEADER: &str = "sensor,sample,time_ms,x,y,z,qw,qx,qy,qz\r\n";

/// One CSV row: station, sample (cycle), host time in ms, position, quaternion.
pub fn table_row(r: &RawValues, cycle: u64, time_s: f64) -> Vec<u8> {
    format!(
        "{},{},{:.3},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6}\r\n",
        r.station,
        cycle,
        time_s * 1e3,
        r.p.x,
        r.p.y,
        r.p.z,
        r.q.w,
        r.q.i,
        r.q.j,
        r.q.k
    )
    .into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::fields::{parse_extended, parse_fixed};

    #[test]
    fn field_formats_round_trip() {
        assert_eq!(fixed(-24.74, 2).unwrap(), " -24.74");
        assert_eq!(fixed(0.5225, 4).unwrap(), " 0.5225");
        assert_eq!(fixed(-0.7601, 4).unwrap(), "-0.7601");
        assert!(fixed(-1000.0, 2).is_none());
        for v in [-24.74, 0.5225, 123.456, -0.000123, 9.999996, 1e-19] {
            let e = extended(v);
            assert_eq!(e.len(), 13, "{e:?}");
            let back = parse_extended(e.as_bytes()).unwrap();
            assert!((back - v).abs() <= 1e-5 * v.abs().max(1e-300), "{v} {e:?} {back}");
        }
        assert_eq!(parse_fixed(fixed(-24.74, 2).unwrap().as_bytes()), Some(-24.74));
        assert_eq!(parse_extended(extended(1e-30).as_bytes()), Some(0.0));
    }
}
