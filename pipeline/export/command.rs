//! The shell of `pipeline export-field`: loads the model (a model file of another format
//! version is refused by [`crate::model::load::load`]), builds the grid over the
//! calibration box or the given one, samples the field and writes the NRRD files
//! atomically: `FILE.nrrd`, and `FILE-extrapolated.nrrd` (a mask, 1 where a node is
//! extrapolated: no calibration sensor position within `--extrapolation-mm`, as apply's
//! `extrapolated`) when any node is.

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
    /// A node is extrapolated when no calibration sensor position is within this, mm.
    pub extrapolation_mm: f64,
    pub out: PathBuf,
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    pub grid: Grid,
    pub files: Vec<PathBuf>,
    /// Nodes extrapolated, and nodes the model refuses.
    pub extrapolated: usize,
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
    #[error("--what uncertainty: the model has no covariance (a direct fit): refit it with an object-only method")]
    NoUncertainty,
    #[error("--extrapolation-mm {0}: expected a distance more than 0 and at most 1000 mm")]
    Extrapolation(f64),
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
    if !(req.extrapolation_mm.is_finite() && req.extrapolation_mm > 0.0 && req.extrapolation_mm <= 1000.0) {
        return Err(ExportError::Extrapolation(req.extrapolation_mm));
    }
    let compiled = model
        .compile()
        .with_reach(req.extrapolation_mm)
        .map_err(|e| ModelError::Invalid {
            path: req.model.display().to_string(),
            source: e.into(),
        })?;
    if req.what == What::Uncertainty && !compiled.uncertainty.as_ref().is_some_and(|u| u.has_covariance()) {
        return Err(ExportError::NoUncertainty);
    }
    let sampled = field::sample(&compiled, &grid, req.what);
    let what = match req.what {
        What::Displacement => "displacement corrected(p) - p of a record measured at each node (mm)",
        What::Orientation => {
            "orientation: the rotation the correction applies at each node, as a rotation vector (degrees)"
        }
        What::Uncertainty => "uncertainty: the 95% bound of the correction's own position error at each node (mm)",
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
    let bytes = match req.what {
        What::Uncertainty => nrrd::scalar_file(&grid, &sampled.values, &comments),
        _ => nrrd::vector_file(&grid, &sampled.values, &comments),
    };
    crate::io::atomic::write_atomic(&req.out, &bytes).map_err(|e| IoError::file(&req.out, e))?;
    let mut files = vec![req.out.clone()];
    let extrapolated = sampled.extrapolated.iter().filter(|&&o| o == 1).count();
    let mask = mask_path(&req.out);
    if extrapolated > 0 {
        let c = vec![
            format!(
                "pipeline {} export-field: 1 where the node is extrapolated (no calibration sensor position within {} mm)",
                env!("CARGO_PKG_VERSION"),
                req.extrapolation_mm
            ),
            comments[2].clone(),
        ];
        crate::io::atomic::write_atomic(&mask, &nrrd::mask_file(&grid, &sampled.extrapolated, &c))
            .map_err(|e| IoError::file(&mask, e))?;
        files.push(mask);
    } else {
        // a mask of an earlier export would describe another grid
        crate::io::atomic::remove(&mask).map_err(|e| IoError::file(&mask, e))?;
    }
    Ok(Exported {
        grid,
        files,
        extrapolated,
        refused: sampled.refused,
        warnings,
    })
}
