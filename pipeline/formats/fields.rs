//! Fixed-width numeric fields of FASTRAK ASCII records, parsed strictly and fast.
//!
//! `Sxxx.xx` and `Sx.xxxx` are right-aligned: leading blanks, an optional sign glued to the
//! first digit, digits, one decimal point, digits — nothing else. `Sx.xxxxxESxx` adds an
//! exponent and a blank. Anything else in a field is a defect, so that a line of the right
//! length whose bytes were garbled is rejected instead of silently misread.
//!
//! The value is `mantissa / 10^frac` computed as one correctly rounded f64 division of two
//! exactly representable numbers (mantissas have at most 15 digits here), so parsing is
//! exact to the last bit and independent of the platform.

const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

/// An exact decimal: `(-1)^neg · mantissa · 10^exp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decimal {
    pub neg: bool,
    pub mantissa: u64,
    pub exp: i32,
}

/// A rational scale `num / den` applied exactly before the one rounding to f64 (inches to
/// millimetres is 254/10), so that `-24.74` cm gives exactly the double nearest −247.4 mm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scale {
    pub num: u64,
    pub den: u64,
}

impl Scale {
    pub const ONE: Scale = Scale { num: 1, den: 1 };
    /// The scale as a float (for binary values, which are not decimal).
    pub fn factor(self) -> f64 {
        self.num as f64 / self.den as f64
    }
}

impl Decimal {
    /// The value times `scale`, correctly rounded when the intermediate integers are below
    /// 2^53 (always, for FASTRAK's at most 7 significant digits).
    #[inline]
    pub fn to_f64(self, scale: Scale) -> f64 {
        let m = (self.mantissa * scale.num) as f64;
        let pow = |e: i32| POW10.get(e as usize).copied().unwrap_or_else(|| 10f64.powi(e));
        let v = if self.exp >= 0 {
            m * pow(self.exp) / scale.den as f64
        } else {
            m / (pow(-self.exp) * scale.den as f64)
        };
        if self.neg { -v } else { v }
    }
}

/// Parses a fixed-point field such as `" -24.74"` or `"-0.7601"`.
#[inline]
pub fn parse_fixed_decimal(f: &[u8]) -> Option<Decimal> {
    let mut i = 0;
    let n = f.len();
    while i < n && f[i] == b' ' {
        i += 1;
    }
    let mut neg = false;
    if i < n && (f[i] == b'-' || f[i] == b'+') {
        neg = f[i] == b'-';
        i += 1;
    }
    let mut mant: u64 = 0;
    let mut digits = 0usize;
    let mut frac = 0i32;
    let mut dot = false;
    while i < n {
        let c = f[i];
        if c.is_ascii_digit() {
            mant = mant * 10 + u64::from(c - b'0');
            digits += 1;
            frac += i32::from(dot);
        } else if c == b'.' && !dot {
            dot = true;
        } else {
            return None;
        }
        i += 1;
    }
    if digits == 0 || digits > 15 {
        return None;
    }
    Some(Decimal {
        neg,
        mantissa: mant,
        exp: -frac,
    })
}

/// [`parse_fixed_decimal`] as a float.
#[inline]
pub fn parse_fixed(f: &[u8]) -> Option<f64> {
    parse_fixed_decimal(f).map(|d| d.to_f64(Scale::ONE))
}

/// Parses an extended-precision field `Sx.xxxxxESxx` with one blank (leading or trailing).
#[inline]
pub fn parse_extended_decimal(f: &[u8]) -> Option<Decimal> {
    let mut s = f;
    while let [b' ', rest @ ..] = s {
        s = rest;
    }
    while let [rest @ .., b' '] = s {
        s = rest;
    }
    let e = s.iter().position(|&c| c == b'E' || c == b'e')?;
    let (m, ex) = (&s[..e], &s[e + 1..]);
    if m.is_empty() {
        return None;
    }
    let mut d = parse_fixed_decimal(m)?;
    let (neg_exp, digits) = match ex {
        [b'-', d @ ..] => (true, d),
        [b'+', d @ ..] => (false, d),
        d => (false, d),
    };
    if digits.is_empty() || digits.len() > 2 || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let exp = digits.iter().fold(0i32, |a, &c| a * 10 + i32::from(c - b'0'));
    d.exp += if neg_exp { -exp } else { exp };
    Some(d)
}

/// [`parse_extended_decimal`] as a float.
#[inline]
pub fn parse_extended(f: &[u8]) -> Option<f64> {
    parse_extended_decimal(f).map(|d| d.to_f64(Scale::ONE))
}

/// Reads a little-endian float32 at `offset`.
#[inline]
pub fn read_f32_le(bytes: &[u8], offset: usize) -> f64 {
    let b = [bytes[offset], bytes[offset + 1], bytes[offset + 2], bytes[offset + 3]];
    f64::from(f32::from_le_bytes(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_fields() {
        assert_eq!(parse_fixed(b" -24.74"), Some(-24.74));
        assert_eq!(parse_fixed(b"  14.23"), Some(14.23));
        assert_eq!(parse_fixed(b"-0.7601"), Some(-0.7601));
        assert_eq!(parse_fixed(b" 0.5225"), Some(0.5225));
        assert_eq!(parse_fixed(b"+1.0000"), Some(1.0));
        assert_eq!(parse_fixed(b"    -0."), Some(-0.0));
        assert_eq!(parse_fixed(b"  -1.2-"), None);
        assert_eq!(parse_fixed(b"  1.2 3"), None);
        assert_eq!(parse_fixed(b"  1..23"), None);
        assert_eq!(parse_fixed(b"       "), None);
        assert_eq!(parse_fixed(b"   -   "), None);
        assert_eq!(parse_fixed(b" 12\x003."), None);
    }

    #[test]
    fn fixed_is_correctly_rounded() {
        // The same value the standard library's correctly rounded parser gives.
        for s in ["-24.74", "0.7601", "123.45", "-179.99", "0.0001", "99.99"] {
            let padded = format!("{s:>7}");
            assert_eq!(parse_fixed(padded.as_bytes()), Some(s.parse::<f64>().unwrap()), "{s}");
        }
    }

    #[test]
    fn extended_fields() {
        assert_eq!(parse_extended(b"-2.47400E+01 "), Some(-24.74));
        assert_eq!(parse_extended(b" 5.22500E-01"), Some(0.5225));
        assert_eq!(parse_extended(b" 1.00000E+00 "), Some(1.0));
        assert_eq!(parse_extended(b" 1.00000E+0x"), None);
        assert_eq!(parse_extended(b" 1.00000 +00 "), None);
        assert_eq!(parse_extended(b"         E+00"), None);
        assert_eq!(parse_extended(b"-2.47400E-01 "), Some(-0.2474));
    }

    #[test]
    fn scaled_values_are_correctly_rounded() {
        let inch = Scale { num: 254, den: 10 };
        let cm = Scale { num: 10, den: 1 };
        assert_eq!(parse_fixed_decimal(b" -24.74").unwrap().to_f64(cm), -247.4);
        assert_eq!(parse_fixed_decimal(b"  10.01").unwrap().to_f64(inch), 254.254);
        assert_eq!(parse_extended_decimal(b"-2.47400E+01 ").unwrap().to_f64(cm), -247.4);
    }

    #[test]
    fn f32_little_endian() {
        let mut b = vec![0u8; 2];
        b.extend_from_slice(&1.5f32.to_le_bytes());
        assert_eq!(read_f32_le(&b, 2), 1.5);
    }
}
