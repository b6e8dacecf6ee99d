//! Zones (METHOD.md section 7): concentric shells by distance from the transmitter, each
//! with its own polynomials, and what to do with frames whose sensors fall in different
//! zones. Zone `k` holds the distances `[b_{k−1}, b_k)` for the ascending boundaries `b`
//! (zone 0 starts at 0, the last has no upper bound). The partition of frames into zones
//! is the filter stage's (`filter::partition`); the model evaluates per zone.

/// What to do with frames whose sensors fall in different zones.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Straddling {
    /// Keep them: all zones are fitted together, the straddling pairs fixing the offsets
    /// between zones (no jump at the boundary).
    Joint,
    /// Drop them and fit each zone alone (the thesis; the correction can jump at the boundary).
    Drop,
}

impl Straddling {
    pub fn name(self) -> &'static str {
        match self {
            Straddling::Joint => "joint",
            Straddling::Drop => "drop",
        }
    }
}

/// The zones of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Zones {
    /// Ascending boundaries, mm (empty: one zone).
    pub boundaries_mm: Vec<f64>,
}

impl Zones {
    pub fn one() -> Zones {
        Zones {
            boundaries_mm: Vec::new(),
        }
    }

    pub fn count(&self) -> usize {
        self.boundaries_mm.len() + 1
    }

    /// The zone of a distance from the transmitter.
    #[inline]
    pub fn of(&self, r_mm: f64) -> usize {
        self.boundaries_mm.partition_point(|&b| b <= r_mm)
    }

    /// `[lower, upper)` of zone `k`, mm (`None` for no upper bound).
    pub fn range(&self, k: usize) -> (f64, Option<f64>) {
        let lo = if k == 0 { 0.0 } else { self.boundaries_mm[k - 1] };
        (lo, self.boundaries_mm.get(k).copied())
    }

    /// A label such as `0–400 mm` or `400 mm+`.
    pub fn label(&self, k: usize) -> String {
        match self.range(k) {
            (lo, Some(hi)) => format!("{lo:.0}–{hi:.0} mm"),
            (lo, None) => format!("{lo:.0} mm+"),
        }
    }
}
