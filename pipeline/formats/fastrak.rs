//! What the FASTRAK ASCII and binary readers share: their settings, the cycle clock that
//! gives every record its slot time, and the decoding of a validated record's body.
//!
//! **Time.** A FASTRAK record has no timestamp. In continuous mode the tracker runs at
//! `rate_hz` (120 Hz) and samples the active stations one after another, in numerical
//! order, one per slot (FORMATS.md "120 Hz"). A record therefore belongs to cycle `c` and
//! slot `k` (its station's rank among the active stations), and its nominal time is
//! `(c · n_active + k) / rate_hz`. A new cycle starts whenever a station's rank is not
//! greater than the previous one's. Rejected lines whose header is readable take part in
//! this bookkeeping (they did occupy their slot), so a corrupted line does not shift the
//! cycles after it. A whole cycle lost without trace cannot be detected and shifts later
//! times by one cycle; that limitation is inherent to the format.

use std::collections::BTreeMap;

use super::fields::Scale;
use super::output_list::{Field, Layout, OrientationSource, Precision};
use crate::common::geometry::{Vec3, quat_from_axes, quat_from_fastrak_euler_deg, reported_wxyz, wxyz};
use crate::formats::records::{Record, RecordBuf};

/// Settings a FASTRAK reader needs, resolved from the study.
#[derive(Clone, Debug, PartialEq)]
pub struct FastrakSettings {
    /// Active stations, ascending (the tracker's sampling order).
    pub stations: Vec<u8>,
    /// Each active station's layout.
    pub layouts: BTreeMap<u8, Layout>,
    /// Millimetres per raw position unit, exactly (254/10 for inches, 10 for centimetres).
    pub scale: Scale,
    /// Tracker slot rate: records per second over all stations.
    pub rate_hz: f64,
    /// Re-split fused lines when both halves validate.
    pub resplit_fused: bool,
}

impl FastrakSettings {
    /// The stations whose quaternion (item 11) the readers keep as reported.
    pub fn reported_quaternions(&self) -> Vec<u8> {
        self.layouts
            .iter()
            .filter(|(_, l)| matches!(l.orientation, OrientationSource::Quaternion(_)))
            .map(|(&s, _)| s)
            .collect()
    }

    /// Each active station's layout, indexed by station number (for the readers' hot path).
    pub fn layout_table(&self) -> [Option<Layout>; 10] {
        let mut table: [Option<Layout>; 10] = Default::default();
        for (&s, l) in &self.layouts {
            if let Some(slot) = table.get_mut(s as usize) {
                *slot = Some(l.clone());
            }
        }
        table
    }
}

/// What both FASTRAK readers keep: the settings, each active station's layout by station
/// number, and the cycle clock that gives records their slot time.
#[derive(Clone, Debug)]
pub struct ReaderState {
    pub settings: FastrakSettings,
    pub layouts: Layouts,
    pub clock: CycleClock,
}

/// Each active station's layout, by station number.
#[derive(Clone, Debug)]
pub struct Layouts([Option<Layout>; 10]);

impl Layouts {
    /// The layout of an active station (`None`: not active).
    pub fn get(&self, station: u8) -> Option<&Layout> {
        self.0.get(station as usize).and_then(Option::as_ref)
    }
}

impl ReaderState {
    pub fn new(settings: FastrakSettings) -> ReaderState {
        let layouts = Layouts(settings.layout_table());
        let clock = CycleClock::new(&settings.stations, settings.rate_hz);
        ReaderState {
            settings,
            layouts,
            clock,
        }
    }
}

/// Assigns cycles and nominal times to records in stream order.
#[derive(Clone, Debug)]
pub struct CycleClock {
    rank: [Option<u8>; 10],
    n_active: u64,
    rate_hz: f64,
    cycle: u64,
    last: Option<u8>,
}

impl CycleClock {
    pub fn new(stations: &[u8], rate_hz: f64) -> CycleClock {
        let mut rank = [None; 10];
        for (k, &s) in stations.iter().enumerate() {
            if (s as usize) < rank.len() {
                rank[s as usize] = Some(k as u8);
            }
        }
        CycleClock {
            rank,
            n_active: stations.len() as u64,
            rate_hz,
            cycle: 0,
            last: None,
        }
    }

    /// Appends an accepted record of `station` (at `(line, byte offset)`) at its slot in
    /// the cycle.
    pub fn accept(
        &mut self,
        out: &mut RecordBuf,
        at: (u64, u64),
        station: u8,
        status: u8,
        (p, q): ([f64; 3], [f64; 4]),
    ) {
        let (cycle, time_s) = self.tick(station).expect("an active station");
        out.push(&Record {
            line: at.0,
            byte_offset: at.1,
            station,
            status,
            cycle,
            time_s,
            p,
            q,
        });
    }

    /// A rejected record with a readable header keeps its slot: the clock moves on.
    pub fn skip(&mut self, station: u8) {
        self.tick(station);
    }

    /// Whether `station` is active.
    pub fn is_active(&self, station: u8) -> bool {
        self.rank.get(station as usize).copied().flatten().is_some()
    }

    /// Advances the clock to a record of `station`; returns its cycle and nominal time.
    /// Inactive stations leave the clock unchanged and return `None`.
    pub fn tick(&mut self, station: u8) -> Option<(u64, f64)> {
        let k = self.rank.get(station as usize).copied().flatten()?;
        if let Some(last) = self.last
            && k <= last
        {
            self.cycle += 1;
        }
        self.last = Some(k);
        let slot = self.cycle * self.n_active + u64::from(k);
        Some((self.cycle, slot as f64 / self.rate_hz))
    }
}

/// Whether three bytes are a valid pose-record header `0[1-4][ A-Za-z]`.
#[inline]
pub fn valid_header(b: &[u8]) -> bool {
    b.len() >= 3 && b[0] == b'0' && (b'1'..=b'4').contains(&b[1]) && (b[2] == b' ' || b[2].is_ascii_alphabetic())
}

/// How a record's numbers are stored.
pub trait NumberReader {
    /// Value `i` of `field` in `record`, or `None` if it is not a valid number.
    fn value(&self, record: &[u8], field: Field, i: usize) -> Option<f64> {
        self.scaled(record, field, i, Scale::ONE)
    }
    /// The same value times `scale` (exactly rounded for decimal text).
    fn scaled(&self, record: &[u8], field: Field, i: usize, scale: Scale) -> Option<f64>;
}

/// ASCII fixed-width fields.
pub struct AsciiNumbers;
impl NumberReader for AsciiNumbers {
    #[inline]
    fn scaled(&self, record: &[u8], field: Field, i: usize, scale: Scale) -> Option<f64> {
        let d = match field.precision {
            Precision::Fixed => {
                super::fields::parse_fixed_decimal(record.get(field.offset + 7 * i..field.offset + 7 * i + 7)?)
            }
            Precision::Extended => {
                super::fields::parse_extended_decimal(record.get(field.offset + 13 * i..field.offset + 13 * i + 13)?)
            }
            Precision::Digit => super::fields::parse_fixed_decimal(record.get(field.offset + i..field.offset + i + 1)?),
        };
        d.map(|d| d.to_f64(scale))
    }
}

/// Binary little-endian float32 fields.
pub struct BinaryNumbers;
impl NumberReader for BinaryNumbers {
    #[inline]
    fn scaled(&self, record: &[u8], field: Field, i: usize, scale: Scale) -> Option<f64> {
        let at = field.offset + 4 * i;
        if at + 4 > record.len() {
            return None;
        }
        let v = super::fields::read_f32_le(record, at);
        // an f32 times an integer below 2^29 is exact in f64: one rounding, in the division
        v.is_finite().then(|| v * scale.num as f64 / scale.den as f64)
    }
}

/// Why a record of the right length was not accepted.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyError {
    /// A field is not a number (offset of the field).
    Field(usize),
    /// A value is out of its physical range, or a rotation is degenerate.
    Value(String),
}

/// Decodes position (mm) and orientation of a record whose header and length are valid.
/// Absent items give NaN.
#[inline]
pub fn decode_body<N: NumberReader>(
    rec: &[u8],
    layout: &Layout,
    scale: Scale,
    num: &N,
) -> Result<([f64; 3], [f64; 4]), BodyError> {
    for &s in &layout.spaces {
        if rec[s] != b' ' {
            return Err(BodyError::Field(s));
        }
    }
    let three = |f: Field| -> Result<[f64; 3], BodyError> {
        Ok([
            num.value(rec, f, 0).ok_or(BodyError::Field(f.offset))?,
            num.value(rec, f, 1).ok_or(BodyError::Field(f.offset))?,
            num.value(rec, f, 2).ok_or(BodyError::Field(f.offset))?,
        ])
    };
    let p = match layout.position {
        Some(f) => {
            let get = |i| num.scaled(rec, f, i, scale).ok_or(BodyError::Field(f.offset));
            [get(0)?, get(1)?, get(2)?]
        }
        None => [f64::NAN; 3],
    };
    let q = match layout.orientation {
        OrientationSource::None => [f64::NAN; 4],
        OrientationSource::Quaternion(f) => {
            let mut v = [0.0; 4];
            for (i, slot) in v.iter_mut().enumerate() {
                *slot = num.value(rec, f, i).ok_or(BodyError::Field(f.offset))?;
            }
            let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !(0.9..=1.1).contains(&norm) {
                return Err(BodyError::Value(format!("quaternion norm {norm:.4}, expected 1")));
            }
            // kept as reported (normalised when read back: `RecordBuf::normalise`)
            reported_wxyz(v[0], v[1], v[2], v[3]).expect("norm checked")
        }
        OrientationSource::Euler(f) => {
            let [az, el, roll] = three(f)?;
            if az.abs() > 180.0 + 1e-6 || el.abs() > 90.0 + 1e-6 || roll.abs() > 180.0 + 1e-6 {
                return Err(BodyError::Value(format!(
                    "Euler angles ({az}, {el}, {roll})° out of range (azimuth and roll within ±180°, elevation within ±90°)"
                )));
            }
            wxyz(&quat_from_fastrak_euler_deg(az, el, roll))
        }
        OrientationSource::Axes(axes) => {
            let mut v: [Option<Vec3>; 3] = [None; 3];
            for (slot, f) in v.iter_mut().zip(axes) {
                if let Some(f) = f {
                    let a = three(f)?;
                    *slot = Some(Vec3::new(a[0], a[1], a[2]));
                }
            }
            let [x, y, z] = match v {
                [Some(x), Some(y), Some(z)] => [x, y, z],
                [None, Some(y), Some(z)] => [y.cross(&z), y, z],
                [Some(x), None, Some(z)] => [x, z.cross(&x), z],
                [Some(x), Some(y), None] => [x, y, x.cross(&y)],
                _ => unreachable!("layouts have at least two axes"),
            };
            match quat_from_axes(x, y, z) {
                Some(q) => wxyz(&q),
                None => {
                    return Err(BodyError::Value("direction cosines do not form a rotation".into()));
                }
            }
        }
    };
    for (item, f) in &layout.other_numeric {
        for i in 0..item.values() {
            if num.value(rec, *f, i).is_none() {
                return Err(BodyError::Field(f.offset));
            }
        }
    }
    Ok((p, q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_cycles_and_slot_times() {
        let mut c = CycleClock::new(&[1, 2, 3, 4], 120.0);
        let seq: Vec<_> = [1, 2, 3, 4, 1, 2, 4, 1].iter().map(|&s| c.tick(s).unwrap()).collect();
        let cycles: Vec<u64> = seq.iter().map(|s| s.0).collect();
        assert_eq!(cycles, vec![0, 0, 0, 0, 1, 1, 1, 2]);
        // station 4 of cycle 1 is slot 7
        assert!((seq[6].1 - 7.0 / 120.0).abs() < 1e-15);
        assert!(c.tick(3).is_some());
        assert_eq!(c.tick(9), None);
        // a repeated station starts a new cycle
        let mut c = CycleClock::new(&[1, 2], 120.0);
        assert_eq!(c.tick(2).unwrap().0, 0);
        assert_eq!(c.tick(2).unwrap().0, 1);
    }

    #[test]
    fn headers() {
        assert!(valid_header(b"01 "));
        assert!(valid_header(b"04D"));
        assert!(!valid_header(b"05 "));
        assert!(!valid_header(b"21 "));
        assert!(!valid_header(b"01"));
        assert!(!valid_header(b"01-"));
    }
}
