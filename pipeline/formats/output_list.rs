//! FASTRAK output lists (the `O` command): which items a station's record holds, and at
//! which byte offsets, in ASCII and in binary mode (FORMATS.md section 1).
//!
//! A record is the 3-byte header (`0`, station digit, status) followed by the items of the
//! station's list, in order. In ASCII mode every numeric field is fixed width (`Sxxx.xx`,
//! `Sx.xxxx`, or `Sx.xxxxxESxx` plus a blank for the extended-precision items); in binary
//! mode every numeric value is a little-endian float32 while items 0 (a space) and 1
//! (CR LF) stay ASCII. Item 16 (stylus switch) is one ASCII digit in ASCII mode; in binary
//! mode we read it as a float32 like every other numeric value — an inference from
//! FORMATS.md ("every numeric value becomes a float32"), not a documented fact.

use std::fmt;

/// One item of an output list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Item {
    /// 0: a space.
    Space,
    /// 1: CR LF, ends the record.
    CrLf,
    /// 2: x, y, z position, `3(Sxxx.xx)`.
    Position,
    /// 3: relative movement x, y, z, `3(Sxxx.xx)`.
    RelativeMovement,
    /// 4: azimuth, elevation, roll in degrees, `3(Sxxx.xx)`.
    Euler,
    /// 5: direction cosines of the receiver's x axis, `3(Sx.xxxx)`.
    XAxis,
    /// 6: direction cosines of the receiver's y axis.
    YAxis,
    /// 7: direction cosines of the receiver's z axis.
    ZAxis,
    /// 11: quaternion q0 (scalar), q1, q2, q3, `4(Sx.xxxx)`.
    Quaternion,
    /// 16: stylus switch, one digit.
    Stylus,
    /// 52, 54, 55, 56, 57, 61: extended precision of 2, 4, 5, 6, 7, 11.
    Extended(Base),
}

/// What an extended-precision item extends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Base {
    Position,
    Euler,
    XAxis,
    YAxis,
    ZAxis,
    Quaternion,
}

/// The item codes FORMATS.md's table lists, for error messages.
pub const KNOWN_ITEMS: &[u16] = &[0, 1, 2, 3, 4, 5, 6, 7, 11, 16, 52, 54, 55, 56, 57, 61];

impl Item {
    /// The item for a code of the `O` command, if it is one we read.
    pub fn from_code(code: u16) -> Option<Item> {
        Some(match code {
            0 => Item::Space,
            1 => Item::CrLf,
            2 => Item::Position,
            3 => Item::RelativeMovement,
            4 => Item::Euler,
            5 => Item::XAxis,
            6 => Item::YAxis,
            7 => Item::ZAxis,
            11 => Item::Quaternion,
            16 => Item::Stylus,
            52 => Item::Extended(Base::Position),
            54 => Item::Extended(Base::Euler),
            55 => Item::Extended(Base::XAxis),
            56 => Item::Extended(Base::YAxis),
            57 => Item::Extended(Base::ZAxis),
            61 => Item::Extended(Base::Quaternion),
            _ => return None,
        })
    }

    /// Number of numeric values the item carries.
    pub fn values(self) -> usize {
        match self {
            Item::Space | Item::CrLf => 0,
            Item::Stylus => 1,
            Item::Quaternion | Item::Extended(Base::Quaternion) => 4,
            _ => 3,
        }
    }

    /// Width of one value in ASCII mode.
    fn ascii_value_width(self) -> usize {
        match self {
            Item::Extended(_) => 13,
            Item::Stylus => 1,
            _ => 7,
        }
    }

    /// Bytes the item takes in an ASCII record.
    pub fn ascii_width(self) -> usize {
        match self {
            Item::Space => 1,
            Item::CrLf => 2,
            _ => self.values() * self.ascii_value_width(),
        }
    }

    /// Bytes the item takes in a binary record.
    pub fn binary_width(self) -> usize {
        match self {
            Item::Space => 1,
            Item::CrLf => 2,
            _ => self.values() * 4,
        }
    }
}

/// How a field is encoded in ASCII mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// `Sxxx.xx` or `Sx.xxxx`: 7 bytes per value.
    Fixed,
    /// `Sx.xxxxxESxx` plus a blank: 13 bytes per value.
    Extended,
    /// One ASCII digit (the stylus switch, item 16).
    Digit,
}

/// A numeric field of a record: where it starts and how it is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    /// Byte offset of the first value, from the start of the record (header included).
    pub offset: usize,
    /// ASCII encoding of the values.
    pub precision: Precision,
}

/// Where the orientation of a record comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrientationSource {
    /// No orientation item in the list.
    None,
    /// Item 11 or 61.
    Quaternion(Field),
    /// Items 5–7 or 55–57; at least two axes (the third is their cross product).
    Axes([Option<Field>; 3]),
    /// Item 4 or 54.
    Euler(Field),
}

/// The byte layout of one station's records, for one encoding.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// The item codes as configured.
    pub codes: Vec<u16>,
    /// Record length including the header and the trailing CR LF if the list has one.
    pub len: usize,
    /// Whether the list ends with item 1.
    pub ends_with_crlf: bool,
    /// Offsets of item 0 (must hold a space).
    pub spaces: Vec<usize>,
    /// Position field (item 2, or 52 which wins when both are present).
    pub position: Option<Field>,
    /// Orientation field, by preference: quaternion, direction cosines, Euler angles.
    pub orientation: OrientationSource,
    /// Numeric fields that are validated but not stored (relative movement, stylus, and
    /// orientation items outranked by a better one).
    pub other_numeric: Vec<(Item, Field)>,
}

/// Why an output list cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ListError {
    #[error("item {0} is not a FASTRAK output item this tool reads (known: {known})", known = known_items())]
    UnknownItem(u16),
    #[error("item 1 (CR LF) must be the last item of an ASCII output list, found at position {0}")]
    CrLfNotLast(usize),
    #[error("an ASCII output list must end with item 1 (CR LF)")]
    NoCrLf,
    #[error("the output list is empty")]
    Empty,
    #[error("item {0} appears twice")]
    Repeated(u16),
}

fn known_items() -> String {
    KNOWN_ITEMS.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", ")
}

/// Encoding of the records in a log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    Ascii,
    Binary,
}

impl Layout {
    /// The layout of a list in the given encoding.
    pub fn new(codes: &[u16], encoding: Encoding) -> Result<Layout, ListError> {
        if codes.is_empty() {
            return Err(ListError::Empty);
        }
        let mut items = Vec::with_capacity(codes.len());
        for &c in codes {
            items.push(Item::from_code(c).ok_or(ListError::UnknownItem(c))?);
        }
        if let Some(pos) = codes.iter().position(|&c| c == 1) {
            if pos + 1 != codes.len() {
                return Err(ListError::CrLfNotLast(pos + 1));
            }
        } else if encoding == Encoding::Ascii {
            return Err(ListError::NoCrLf);
        }
        for (i, &c) in codes.iter().enumerate() {
            if c != 0 && codes[..i].contains(&c) {
                return Err(ListError::Repeated(c));
            }
        }

        let mut offset = 3;
        let mut spaces = Vec::new();
        let mut fields: Vec<(Item, Field)> = Vec::new();
        for &item in &items {
            let width = match encoding {
                Encoding::Ascii => item.ascii_width(),
                Encoding::Binary => item.binary_width(),
            };
            match item {
                Item::Space => spaces.push(offset),
                Item::CrLf => {}
                _ => {
                    let precision = match item {
                        Item::Extended(_) => Precision::Extended,
                        Item::Stylus => Precision::Digit,
                        _ => Precision::Fixed,
                    };
                    fields.push((item, Field { offset, precision }));
                }
            }
            offset += width;
        }
        let find = |plain: Item, ext: Base| {
            fields
                .iter()
                .find(|(i, _)| *i == Item::Extended(ext))
                .or_else(|| fields.iter().find(|(i, _)| *i == plain))
                .map(|(_, f)| *f)
        };
        let position = find(Item::Position, Base::Position);
        let quaternion = find(Item::Quaternion, Base::Quaternion);
        let axes = [
            find(Item::XAxis, Base::XAxis),
            find(Item::YAxis, Base::YAxis),
            find(Item::ZAxis, Base::ZAxis),
        ];
        let euler = find(Item::Euler, Base::Euler);
        let orientation = if let Some(q) = quaternion {
            OrientationSource::Quaternion(q)
        } else if axes.iter().filter(|a| a.is_some()).count() >= 2 {
            OrientationSource::Axes(axes)
        } else if let Some(e) = euler {
            OrientationSource::Euler(e)
        } else {
            OrientationSource::None
        };
        let used: Vec<Field> = position
            .into_iter()
            .chain(match orientation {
                OrientationSource::None => vec![],
                OrientationSource::Quaternion(f) | OrientationSource::Euler(f) => vec![f],
                OrientationSource::Axes(a) => a.iter().flatten().copied().collect(),
            })
            .collect();
        let other_numeric = fields.into_iter().filter(|(_, f)| !used.contains(f)).collect();
        Ok(Layout {
            codes: codes.to_vec(),
            len: offset,
            ends_with_crlf: codes.last() == Some(&1),
            spaces,
            position,
            orientation,
            other_numeric,
        })
    }

    /// Length of an ASCII line once its line ending is removed.
    pub fn line_len(&self) -> usize {
        if self.ends_with_crlf { self.len - 2 } else { self.len }
    }

    /// Whether the list carries an orientation.
    pub fn has_orientation(&self) -> bool {
        self.orientation != OrientationSource::None
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let codes: Vec<String> = self.codes.iter().map(|c| c.to_string()).collect();
        write!(f, "{}", codes.join(","))
    }
}

/// Output lists seen in practice, offered as suggestions when no line of a log has the
/// length its configured list implies.
pub const COMMON_LISTS: &[&[u16]] = &[
    &[2, 4, 1],
    &[0, 2, 0, 0, 11, 1],
    &[2, 11, 1],
    &[2, 1],
    &[2, 4, 16, 1],
    &[2, 5, 6, 7, 1],
    &[52, 54, 1],
    &[52, 61, 1],
    &[2, 11, 0, 1],
];

/// The common lists whose ASCII lines (without CR LF) are `line_len` bytes long.
pub fn lists_with_line_len(line_len: usize) -> Vec<String> {
    COMMON_LISTS
        .iter()
        .filter_map(|c| Layout::new(c, Encoding::Ascii).ok())
        .filter(|l| l.line_len() == line_len)
        .map(|l| {
            format!(
                "[{}]",
                l.codes.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", ")
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factory_default_is_47_bytes() {
        let l = Layout::new(&[2, 4, 1], Encoding::Ascii).unwrap();
        assert_eq!(l.len, 47);
        assert_eq!(l.line_len(), 45);
        assert_eq!(
            l.position,
            Some(Field {
                offset: 3,
                precision: Precision::Fixed
            })
        );
        assert_eq!(
            l.orientation,
            OrientationSource::Euler(Field {
                offset: 24,
                precision: Precision::Fixed
            })
        );
    }

    #[test]
    fn boardlab_list_is_57_bytes() {
        let l = Layout::new(&[0, 2, 0, 0, 11, 1], Encoding::Ascii).unwrap();
        assert_eq!(l.len, 57);
        assert_eq!(l.spaces, vec![3, 25, 26]);
        assert_eq!(l.position.unwrap().offset, 4);
        assert_eq!(
            l.orientation,
            OrientationSource::Quaternion(Field {
                offset: 27,
                precision: Precision::Fixed
            })
        );
    }

    #[test]
    fn vrpn_binary_list_is_32_bytes() {
        let l = Layout::new(&[2, 11, 0], Encoding::Binary).unwrap();
        assert_eq!(l.len, 32);
        assert!(!l.ends_with_crlf);
        assert_eq!(l.spaces, vec![31]);
    }

    #[test]
    fn extended_items_and_preferences() {
        let l = Layout::new(&[2, 52, 4, 61, 16, 1], Encoding::Ascii).unwrap();
        assert_eq!(l.len, 3 + 21 + 39 + 21 + 52 + 1 + 2);
        assert_eq!(l.position.unwrap().precision, Precision::Extended);
        assert!(matches!(l.orientation, OrientationSource::Quaternion(f) if f.precision == Precision::Extended));
        // item 2, item 4 and the stylus are validated but not stored
        assert_eq!(l.other_numeric.len(), 3);
        let axes = Layout::new(&[2, 5, 7, 1], Encoding::Ascii).unwrap();
        assert!(matches!(
            axes.orientation,
            OrientationSource::Axes([Some(_), None, Some(_)])
        ));
    }

    #[test]
    fn bad_lists_are_refused() {
        assert_eq!(Layout::new(&[2, 9, 1], Encoding::Ascii), Err(ListError::UnknownItem(9)));
        assert_eq!(Layout::new(&[2, 1, 4], Encoding::Ascii), Err(ListError::CrLfNotLast(2)));
        assert_eq!(Layout::new(&[2, 4], Encoding::Ascii), Err(ListError::NoCrLf));
        assert_eq!(Layout::new(&[2, 2, 1], Encoding::Ascii), Err(ListError::Repeated(2)));
        assert!(Layout::new(&[2, 4], Encoding::Binary).is_ok());
    }

    #[test]
    fn suggestions_by_length() {
        assert_eq!(lists_with_line_len(55), vec!["[0, 2, 0, 0, 11, 1]".to_string()]);
        assert!(lists_with_line_len(45).contains(&"[2, 4, 1]".to_string()));
    }
}
