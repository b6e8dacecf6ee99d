//! One unit of work: a stage applied to exactly what it needs (a session, a variant, both,
//! an alignment mode), as an enum whose variants hold their own keys.

use crate::config::study::Study;
use crate::pairs::config::AlignMode;
use crate::run::stage::Stage;

/// A task. Sessions and variants are indices into `study.sessions` and `study.variants`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Task {
    Ingest { session: usize },
    Pairs { session: usize, align: AlignMode },
    Filter { variant: usize, session: usize },
    Fit { variant: usize },
    Apply { variant: usize, session: usize },
    Summarize { variant: usize },
    StudyTables,
}

impl Task {
    pub fn stage(&self) -> Stage {
        match self {
            Task::Ingest { .. } => Stage::Ingest,
            Task::Pairs { .. } => Stage::Pairs,
            Task::Filter { .. } => Stage::Filter,
            Task::Fit { .. } => Stage::Fit,
            Task::Apply { .. } => Stage::Apply,
            Task::Summarize { .. } => Stage::Summarize,
            Task::StudyTables => Stage::StudyTables,
        }
    }

    /// The session it works on, if it works on one.
    pub fn session(&self) -> Option<usize> {
        match *self {
            Task::Ingest { session }
            | Task::Pairs { session, .. }
            | Task::Filter { session, .. }
            | Task::Apply { session, .. } => Some(session),
            Task::Fit { .. } | Task::Summarize { .. } | Task::StudyTables => None,
        }
    }

    /// The variant it belongs to, if it belongs to one.
    pub fn variant(&self) -> Option<usize> {
        match *self {
            Task::Filter { variant, .. }
            | Task::Fit { variant }
            | Task::Apply { variant, .. }
            | Task::Summarize { variant } => Some(variant),
            Task::Ingest { .. } | Task::Pairs { .. } | Task::StudyTables => None,
        }
    }

    /// What it works on: `cal`, `cal (align none)`, `default`, `default/val_a`, or empty
    /// for the study tables.
    pub fn subject(&self, study: &Study) -> String {
        let s = |i: usize| study.sessions[i].id.as_str();
        let v = |i: usize| study.variants[i].name.as_str();
        match *self {
            Task::Ingest { session } => s(session).to_string(),
            Task::Pairs { session, align } => match align {
                AlignMode::None => format!("{} (align none)", s(session)),
                AlignMode::Interpolate => s(session).to_string(),
            },
            Task::Filter { variant, session } | Task::Apply { variant, session } => {
                format!("{}/{}", v(variant), s(session))
            }
            Task::Fit { variant } | Task::Summarize { variant } => v(variant).to_string(),
            Task::StudyTables => String::new(),
        }
    }

    /// The label every report and stamp uses: `ingest cal`, `apply default/val_a`,
    /// `study_tables`.
    pub fn label(&self, study: &Study) -> String {
        let subject = self.subject(study);
        if subject.is_empty() {
            self.stage().name().to_string()
        } else {
            format!("{} {subject}", self.stage().name())
        }
    }
}
