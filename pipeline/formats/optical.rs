//! Optical recordings (FORMATS.md section 3): Vicon Nexus CSV exports and C3D files, read
//! into one in-memory type, [`Optical`]: per frame, each marker's position in mm or
//! nothing (a gap, a marker the cameras did not see, an invalid C3D point).

pub mod c3d;
pub mod vicon_csv;

/// An optical recording's markers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Optical {
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Marker labels, as written (`Subject:Marker` in Nexus CSV, `POINT:LABELS` in C3D).
    pub markers: Vec<String>,
    /// Frame numbers, as written (Nexus counts from 1; C3D from its first frame).
    pub frames: Vec<u64>,
    /// `positions[f * markers.len() + m]`, mm in the optical lab frame; `None` = missing.
    pub positions: Vec<Option<[f64; 3]>>,
}

impl Optical {
    pub fn n_frames(&self) -> usize {
        self.frames.len()
    }

    /// The position of marker `m` in frame `f`.
    pub fn at(&self, f: usize, m: usize) -> Option<[f64; 3]> {
        self.positions[f * self.markers.len() + m]
    }

    /// Frames in which marker `m` is missing.
    pub fn missing(&self, m: usize) -> usize {
        (0..self.n_frames()).filter(|&f| self.at(f, m).is_none()).count()
    }

    /// Index of a marker by label, also accepting the label without its `Subject:` prefix.
    pub fn marker(&self, label: &str) -> Option<usize> {
        self.markers
            .iter()
            .position(|m| m == label)
            .or_else(|| self.markers.iter().position(|m| m.rsplit(':').next() == Some(label)))
    }
}

/// Why an optical file cannot be read: where, and what was expected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}{what}", line.map_or(String::new(), |l| format!("line {l}: ")))]
pub struct OpticalError {
    /// 1-based line (CSV) when it applies.
    pub line: Option<usize>,
    pub what: String,
}

impl OpticalError {
    pub(crate) fn at(line: usize, what: impl Into<String>) -> OpticalError {
        OpticalError {
            line: Some(line),
            what: what.into(),
        }
    }
    pub(crate) fn new(what: impl Into<String>) -> OpticalError {
        OpticalError {
            line: None,
            what: what.into(),
        }
    }
}

/// Reads a Nexus CSV (or tab-separated `.txt`) or a C3D file, by content: C3D files have
/// the key byte 0x50 at offset 1.
pub fn read(bytes: &[u8]) -> Result<Optical, OpticalError> {
    if bytes.len() >= 512 && bytes[1] == 0x50 {
        c3d::read(bytes)
    } else {
        let text = std::str::from_utf8(bytes).map_err(|e| OpticalError::new(format!("neither C3D nor text: {e}")))?;
        vicon_csv::read(text)
    }
}
