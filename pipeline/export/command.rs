//! The shell of `pipeline export-field`: loads the model (a model file of another format
//! version is refused by [`crate::model::load::load`]), builds the grid over the
//! calibration box or the given one, samples the field and writes the NRRD files
//! atomically: `FILE.nrrd`, and `FILE-extrapolated.nrrd` (a mask, 1 where a node lies
//! outside its zone's calibration box) when any node does.

use std::path::{Path, PathBuf};

use crate::export::field::{self, What};
use crate::export::grid::{Box3, Grid, GridError};
use crate::export::nrrd;
use crate::io::error::IoError;
use crate::model::file::ModelError;

/// The default limit of nodes (ten million: 240 MB of doubles).
pub const MAX_NODES: u64 = 10_000_000;

/// What to export, and where.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportRequest {
    pub model: PathBuf,
    pub spacing_mm: f64,
    pub what: What,
    /// The box to cover (default: the calibration box).
    pub bounds: Option<Box3>,
    pub max_nodes: u64,
    pub out: PathBuf,
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    pub grid: Grid,
    pub files: Vec<PathBuf>,
    /// Nodes outside their zone's calibration box, and nodes the model refuses.
    pub outside: usize,
    pub refused: usize,
    pub warnings: Vec<String>,
}

/// Why nothing was exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(
        "--box {} lies entirely outside the calibration volume ({}): the correction there would be pure extrapolation",
        show(.asked), show(.calibration)
    )]
    OutsideVolume { asked: Box3, calibration: Box3 },
    #[error(transparent)]
    Io(#[from] IoError),
}

fn show(b: &Box3) -> String {
    format!(
        "x {:.1}..{:.1}, y {:.1}..{:.1}, z {:.1}..{:.1} mm",
        b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2]
    )
}

/// `FILE-extrapolated.nrrd` next to `FILE.nrrd`.
pub fn mask_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("field".into(), |s| s.to_string_lossy().into_owned());
    out.with_file_name(format!("{stem}-extrapolated.nrrd"))
}

/// Exports the field `req` asks for.
pub fn export(req: &ExportRequest) -> Result<Exported, ExportError> {
    let (model, text) = crate::model::load::load_with_text(&req.model)?;
    let calibration = Box3::calibration(&model);
    let mut warnings = Vec::new();
    let bounds = match req.bounds {
        None => calibration,
        Some(b) if !calibration.overlaps(&b) => {
            return Err(ExportError::OutsideVolume { asked: b, calibration });
        }
        Some(b) => {
            if !calibration.contains_box(&b) {
                warnings.push(format!(
                    "warning: --box {} reaches beyond the calibration volume ({}): the nodes outside it are extrapolated (marked in {})",
                    show(&b),
                    show(&calibration),
                    mask_path(&req.out).display()
                ));
            }
            b
        }
    };
    let grid = Grid::covering(&bounds, req.spacing_mm, req.max_nodes)?;
    let compiled = model.compile();
    let sampled = field::sample(&compiled, &grid, req.what);
    let what = match req.what {
        What::Displacement => "displacement corrected(p) - p of a record measured at each node (mm)",
        What::Orientation => {
            "orientation: the rotation the correction applies at each node, as a rotation vector (degrees)"
        }
    };
    let comments = vec![
        format!("pipeline {} export-field: {what}", env!("CARGO_PKG_VERSION")),
        "space: the tracker's transmitter frame, mm; nodes at multiples of the spacing".to_string(),
        format!(
            "model: {} (blake3 {})",
            req.model.display(),
            blake3::hash(text.as_bytes()).to_hex()
        ),
    ];
    crate::io::atomic::write_atomic(&req.out, &nrrd::vector_file(&grid, &sampled.values, &comments))
        .map_err(|e| IoError::file(&req.out, e))?;
    let mut files = vec![req.out.clone()];
    let outside = sampled.outside.iter().filter(|&&o| o == 1).count();
    let mask = mask_path(&req.out);
    if outside > 0 {
        let c = vec![
            format!(
                "pipeline {} export-field: 1 where the node lies outside its zone's calibration box (extrapolated)",
                env!("CARGO_PKG_VERSION")
            ),
            comments[2].clone(),
        ];
        crate::io::atomic::write_atomic(&mask, &nrrd::mask_file(&grid, &sampled.outside, &c))
            .map_err(|e| IoError::file(&mask, e))?;
        files.push(mask);
    } else {
        // a mask of an earlier export would describe another grid
        crate::io::atomic::remove(&mask).map_err(|e| IoError::file(&mask, e))?;
    }
    Ok(Exported {
        grid,
        files,
        outside,
        refused: sampled.refused,
        warnings,
    })
}
