//! The export grid: nodes at integer multiples of the spacing (mm, transmitter frame), the
//! first at or above the box's minimum on each axis, the last at or below its maximum.

use crate::model::file::Model;

/// An axis-aligned box, mm: `[min, max]` per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Box3 {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Box3 {
    /// The box of the calibration data: the union of the zones' boxes.
    pub fn calibration(model: &Model) -> Box3 {
        let mut b = Box3 {
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        };
        for z in &model.zones {
            for a in 0..3 {
                b.min[a] = b.min[a].min(z.box_min_mm[a]);
                b.max[a] = b.max[a].max(z.box_max_mm[a]);
            }
        }
        b
    }

    /// `XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX`.
    pub fn parse(s: &str) -> Result<Box3, String> {
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|_| format!("{x:?} is not a number")))
            .collect::<Result<_, _>>()?;
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "expected six finite numbers XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX (mm), found {s:?}"
            ));
        }
        let b = Box3 {
            min: [v[0], v[2], v[4]],
            max: [v[1], v[3], v[5]],
        };
        if (0..3).any(|a| b.min[a] >= b.max[a]) {
            return Err(format!("each minimum must be below its maximum, found {s:?}"));
        }
        Ok(b)
    }

    /// Whether `other` lies inside this box.
    pub fn contains_box(&self, other: &Box3) -> bool {
        (0..3).all(|a| other.min[a] >= self.min[a] && other.max[a] <= self.max[a])
    }

    /// Whether the two boxes share a point.
    pub fn overlaps(&self, other: &Box3) -> bool {
        (0..3).all(|a| other.min[a] <= self.max[a] && other.max[a] >= self.min[a])
    }
}

/// The grid: node `(i, j, k)` at `((k0 + i) s, (k1 + j) s, (k2 + k) s)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    pub spacing_mm: f64,
    /// The first node's multiple of the spacing on each axis.
    pub first: [i64; 3],
    pub sizes: [usize; 3],
}

/// Why there is no grid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("--spacing must be a positive number of millimetres, found {0}")]
    Spacing(f64),
    #[error("the box holds no node at multiples of {spacing} mm on the {axis} axis ({min} to {max} mm)")]
    Empty {
        spacing: f64,
        axis: char,
        min: f64,
        max: f64,
    },
    #[error(
        "{nodes} nodes ({} × {} × {}) exceed the limit of {limit}: use a larger --spacing (about {suggest:.0} mm) or raise --max-nodes",
        sizes[0], sizes[1], sizes[2]
    )]
    TooMany {
        nodes: u128,
        sizes: [u128; 3],
        limit: u64,
        suggest: f64,
    },
}

impl Grid {
    /// The nodes of `b` at multiples of `spacing`, at most `max_nodes` of them.
    pub fn covering(b: &Box3, spacing: f64, max_nodes: u64) -> Result<Grid, GridError> {
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(GridError::Spacing(spacing));
        }
        let mut first = [0i64; 3];
        let mut sizes = [0u128; 3];
        for a in 0..3 {
            let lo = (b.min[a] / spacing).ceil();
            let hi = (b.max[a] / spacing).floor();
            if hi < lo || !lo.is_finite() || !hi.is_finite() {
                return Err(GridError::Empty {
                    spacing,
                    axis: ['x', 'y', 'z'][a],
                    min: b.min[a],
                    max: b.max[a],
                });
            }
            first[a] = lo as i64;
            sizes[a] = (hi - lo) as u128 + 1;
        }
        let nodes = sizes.iter().product::<u128>();
        if nodes > u128::from(max_nodes) {
            let volume: f64 = (0..3).map(|a| b.max[a] - b.min[a]).product();
            return Err(GridError::TooMany {
                nodes,
                sizes,
                limit: max_nodes,
                suggest: (volume / max_nodes as f64).cbrt().max(spacing),
            });
        }
        Ok(Grid {
            spacing_mm: spacing,
            first,
            sizes: sizes.map(|s| s as usize),
        })
    }

    pub fn nodes(&self) -> usize {
        self.sizes.iter().product()
    }

    /// The position of node `(i, j, k)`, mm (an exact multiple of the spacing).
    pub fn node(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let idx = [i, j, k];
        std::array::from_fn(|a| (self.first[a] + idx[a] as i64) as f64 * self.spacing_mm)
    }

    /// The first node (NRRD's `space origin`).
    pub fn origin(&self) -> [f64; 3] {
        self.node(0, 0, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodes_are_multiples_of_the_spacing_inside_the_box() {
        let b = Box3::parse("-10,25,0,20,-5.5,5").unwrap();
        let g = Grid::covering(&b, 10.0, 1000).unwrap();
        assert_eq!(g.first, [-1, 0, 0]);
        assert_eq!(g.sizes, [4, 3, 1]);
        assert_eq!(g.origin(), [-10.0, 0.0, 0.0]);
        assert_eq!(g.node(3, 2, 0), [20.0, 20.0, 0.0]);
        assert_eq!(g.nodes(), 12);
        // 25.4 mm: the nodes are whole inches
        let g = Grid::covering(&Box3::parse("0,254,0,254,0,254").unwrap(), 25.4, 2000).unwrap();
        assert_eq!(g.sizes, [11, 11, 11]);
        assert_eq!(g.node(10, 0, 0)[0], 10.0 * 25.4);
    }

    #[test]
    fn bad_spacings_boxes_and_grids_are_refused() {
        let b = Box3::parse("0,100,0,100,0,100").unwrap();
        for s in [0.0, -1.0, f64::NAN] {
            assert!(matches!(Grid::covering(&b, s, 10), Err(GridError::Spacing(_))));
        }
        let e = Grid::covering(&b, 1.0, 1000).unwrap_err().to_string();
        assert!(
            e.contains("1030301 nodes (101 × 101 × 101) exceed the limit of 1000"),
            "{e}"
        );
        assert!(e.contains("about 10 mm"), "{e}");
        assert!(matches!(
            Grid::covering(&Box3::parse("1,2,0,100,0,100").unwrap(), 10.0, 1000),
            Err(GridError::Empty { axis: 'x', .. })
        ));
        assert!(Box3::parse("0,1,2").is_err());
        assert!(Box3::parse("5,1,0,1,0,1").unwrap_err().contains("below its maximum"));
        let inner = Box3::parse("10,20,10,20,10,20").unwrap();
        assert!(b.contains_box(&inner) && b.overlaps(&inner));
        let far = Box3::parse("200,300,0,1,0,1").unwrap();
        assert!(!b.overlaps(&far) && !b.contains_box(&far));
    }
}
