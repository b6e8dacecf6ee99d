//! The pairs stage's keys (`stages.pairs`): how frames are aligned before their pair errors
//! are computed.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// How frames are aligned.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum AlignMode {
    /// Each station's pose as recorded, at its own instant (the thesis' practice).
    None,
    /// Each station's trajectory interpolated to the frame's common time.
    Interpolate,
}

impl AlignMode {
    pub fn name(self) -> &'static str {
        match self {
            AlignMode::None => "none",
            AlignMode::Interpolate => "interpolate",
        }
    }
}

/// Parameters of the pairs stage.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawPairs {
    /// `interpolate`: each station's trajectory resampled to the frame's common time
    /// (cubic positions, spherical orientations; frames next to gaps dropped); `none`: the
    /// poses as sampled, 8.3 ms apart (the thesis).
    #[serde(default = "default_align")]
    pub align: AlignMode,
}

fn default_align() -> AlignMode {
    AlignMode::Interpolate
}

impl Default for RawPairs {
    fn default() -> Self {
        RawPairs { align: default_align() }
    }
}
