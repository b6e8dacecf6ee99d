//! NRRD (teem's format, version 4) as pynrrd, ITK/SimpleITK and 3D Slicer read it: an
//! attached header, then the raw little-endian samples. The space is the transmitter
//! frame, millimetres, written as a 3-dimensional space without a name (`space dimension:
//! 3`): ITK and Slicer take such axes as their LPS axes, so everything loaded with the
//! volume must be in the transmitter frame too.

use std::fmt::Write as _;

use crate::export::grid::Grid;

/// What the samples of a volume are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Samples {
    /// Three doubles a node (`kinds: vector domain domain domain`): a displacement field.
    Vector,
    /// One double a node (the uncertainty).
    Scalar,
    /// One unsigned byte a node (a mask).
    Mask,
}

/// The header (with its blank line) of a volume over `grid`; `comments` as `#` lines.
pub fn header(grid: &Grid, samples: Samples, comments: &[String]) -> String {
    let s = grid.spacing_mm;
    let [ox, oy, oz] = grid.origin();
    let [nx, ny, nz] = grid.sizes;
    let mut h = String::from("NRRD0004\n");
    for c in comments {
        for line in c.lines() {
            let _ = writeln!(h, "# {line}");
        }
    }
    let (ty, dims, sizes, dirs, kinds) = match samples {
        Samples::Vector => (
            "double",
            4,
            format!("3 {nx} {ny} {nz}"),
            format!("none ({s},0,0) (0,{s},0) (0,0,{s})"),
            "vector domain domain domain",
        ),
        Samples::Scalar => (
            "double",
            3,
            format!("{nx} {ny} {nz}"),
            format!("({s},0,0) (0,{s},0) (0,0,{s})"),
            "domain domain domain",
        ),
        Samples::Mask => (
            "uchar",
            3,
            format!("{nx} {ny} {nz}"),
            format!("({s},0,0) (0,{s},0) (0,0,{s})"),
            "domain domain domain",
        ),
    };
    let _ = write!(
        h,
        "type: {ty}\ndimension: {dims}\nspace dimension: 3\nsizes: {sizes}\nspace directions: {dirs}\nkinds: {kinds}\nendian: little\nencoding: raw\nspace origin: ({ox},{oy},{oz})\nspace units: \"mm\" \"mm\" \"mm\"\n\n"
    );
    h
}

/// The whole file of a vector volume.
pub fn vector_file(grid: &Grid, values: &[f64], comments: &[String]) -> Vec<u8> {
    values_file(grid, Samples::Vector, values, comments)
}

/// The whole file of a scalar volume (one double a node).
pub fn scalar_file(grid: &Grid, values: &[f64], comments: &[String]) -> Vec<u8> {
    values_file(grid, Samples::Scalar, values, comments)
}

fn values_file(grid: &Grid, samples: Samples, values: &[f64], comments: &[String]) -> Vec<u8> {
    let mut b = header(grid, samples, comments).into_bytes();
    b.reserve(8 * values.len());
    for v in values {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

/// The whole file of a mask.
pub fn mask_file(grid: &Grid, mask: &[u8], comments: &[String]) -> Vec<u8> {
    let mut b = header(grid, Samples::Mask, comments).into_bytes();
    b.extend_from_slice(mask);
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::grid::{Box3, Grid};

    #[test]
    fn the_header_says_sizes_spacing_origin_and_units() {
        let g = Grid::covering(&Box3::parse("-10,10,0,10,0,0.5").unwrap(), 10.0, 100).unwrap();
        let h = header(&g, Samples::Vector, &["made by a test".into()]);
        assert!(
            h.starts_with("NRRD0004\n# made by a test\ntype: double\ndimension: 4\n"),
            "{h}"
        );
        assert!(h.contains("sizes: 3 3 2 1\n"), "{h}");
        assert!(h.contains("space directions: none (10,0,0) (0,10,0) (0,0,10)\n"), "{h}");
        assert!(
            h.contains("space origin: (-10,0,0)\n") && h.ends_with("\"mm\"\n\n"),
            "{h}"
        );
        let f = vector_file(&g, &[1.5; 18], &[]);
        assert_eq!(f.len(), header(&g, Samples::Vector, &[]).len() + 18 * 8);
        assert_eq!(&f[f.len() - 8..], &1.5f64.to_le_bytes());
        let m = mask_file(&g, &[1, 0, 1, 0, 1, 0], &[]);
        assert!(String::from_utf8_lossy(&m).contains("type: uchar\ndimension: 3\nspace dimension: 3\nsizes: 3 2 1\n"));
    }
}
