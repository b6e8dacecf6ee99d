//! The stages, a closed set in the order data flows through them, named after their
//! folders and YAML keys (`--stage` and `--force-stage` take these names).

/// One stage of the pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    /// Raw file → records, frames, diagnostics (and optical poses, clock, registration).
    Ingest,
    /// Station time alignment and pair errors.
    Pairs,
    /// Filters and zones (the `filter` and `partition` keys).
    Filter,
    /// The model.
    Fit,
    /// Corrected poses and pair errors after correction.
    Apply,
    /// A variant's summary tables and figures.
    Summarize,
    /// The study's tables across variants (`OUT/study/`).
    StudyTables,
}

impl Stage {
    pub const ALL: [Stage; 7] = [
        Stage::Ingest,
        Stage::Pairs,
        Stage::Filter,
        Stage::Fit,
        Stage::Apply,
        Stage::Summarize,
        Stage::StudyTables,
    ];

    /// The stage's name: its folder, its YAML key where it has one.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
            Stage::Pairs => "pairs",
            Stage::Filter => "filter",
            Stage::Fit => "fit",
            Stage::Apply => "apply",
            Stage::Summarize => "summarize",
            Stage::StudyTables => "study_tables",
        }
    }

    /// The stage called `name`.
    pub fn from_name(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }

    /// What it does, in a few words (for `--help`).
    pub fn about(self) -> &'static str {
        match self {
            Stage::Ingest => "raw file to records, frames, diagnostics",
            Stage::Pairs => "station time alignment and pair errors",
            Stage::Filter => "filters and zones",
            Stage::Fit => "the model",
            Stage::Apply => "corrected poses and pair errors after correction",
            Stage::Summarize => "a variant's summary tables and figures",
            Stage::StudyTables => "the study's tables across variants",
        }
    }

    /// The version of the stage's outputs: bumped when the same inputs and configuration
    /// would give other bytes (a rerun then redoes that stage everywhere).
    pub fn version(self) -> u32 {
        match self {
            Stage::Ingest => crate::ingest::task::STAGE_VERSION,
            Stage::Pairs => crate::pairs::task::STAGE_VERSION,
            Stage::Filter => crate::filter::task::STAGE_VERSION,
            Stage::Fit => crate::fit::task::STAGE_VERSION,
            Stage::Apply => crate::apply::task::STAGE_VERSION,
            Stage::Summarize => crate::summarize::task::STAGE_VERSION,
            Stage::StudyTables => crate::study_tables::task::STAGE_VERSION,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_are_distinct() {
        for s in Stage::ALL {
            assert_eq!(Stage::from_name(s.name()), Some(s));
        }
        assert_eq!(Stage::from_name("summary"), None);
        let mut names: Vec<&str> = Stage::ALL.iter().map(|s| s.name()).collect();
        names.dedup();
        assert_eq!(names.len(), Stage::ALL.len());
        assert!(Stage::ALL.windows(2).all(|w| w[0] < w[1]), "in data-flow order");
    }
}
