//! The run plan: a study becomes levels of tasks. Levels run one after the other; the
//! tasks of a level are independent and run in parallel:
//!
//! 0. `ingest` — every session;
//! 1. `pairs` — once per calibration/validation session and alignment mode some variant
//!    uses (shared by the variants);
//! 2. `filter` — per variant and calibration/validation session;
//! 3. `fit` — per variant, unless it applies a given model file (and only with
//!    calibration sessions);
//! 4. `apply` — per variant and session (measurement sessions only when there is a model);
//! 5. `summarize` — per variant with a corrected calibration or validation session;
//! 6. `study_tables` — once, over the summarized variants.
//!
//! A task *requires* tasks that must all have succeeded (otherwise it is skipped with the
//! reason) and *uses* tasks of which at least one must have succeeded (the fit uses the
//! calibration sessions' filters, a summary the variant's applies): those that failed are
//! left out and named.

use std::collections::BTreeSet;

use crate::config::raw::RawRole;
use crate::config::study::Study;
use crate::pairs::config::AlignMode;
use crate::run::task::Task;

/// A task in a plan, with the tasks (indices into the plan) it depends on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Planned {
    pub task: Task,
    /// Tasks that must have succeeded.
    pub requires: Vec<usize>,
    /// Tasks whose successes it uses (at least one must have succeeded).
    pub uses: Vec<usize>,
}

/// The tasks, in levels: a level runs after the previous one.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Plan {
    pub tasks: Vec<Planned>,
    /// Task indices of each level.
    pub levels: Vec<Vec<usize>>,
}

impl Plan {
    fn add(&mut self, level: usize, task: Task, requires: Vec<usize>, uses: Vec<usize>) -> usize {
        while self.levels.len() <= level {
            self.levels.push(Vec::new());
        }
        self.tasks.push(Planned { task, requires, uses });
        let i = self.tasks.len() - 1;
        self.levels[level].push(i);
        i
    }

    /// The index of `task` in the plan.
    pub fn find(&self, task: &Task) -> Option<usize> {
        self.tasks.iter().position(|t| t.task == *task)
    }

    fn index(&self, task: Task) -> usize {
        self.find(&task).expect("planned at an earlier level")
    }
}

/// The plan of a study.
pub fn plan(study: &Study) -> Plan {
    let mut p = Plan::default();
    let n = study.sessions.len();
    for session in 0..n {
        p.add(0, Task::Ingest { session }, vec![], vec![]);
    }
    let paired = |s: usize| study.sessions[s].role != RawRole::Measurement && study.object.is_some();
    let modes: BTreeSet<AlignMode> = study.variants.iter().map(|v| v.stages.align).collect();
    for session in (0..n).filter(|&s| paired(s)) {
        for &align in &modes {
            let ingest = p.index(Task::Ingest { session });
            p.add(1, Task::Pairs { session, align }, vec![ingest], vec![]);
        }
    }
    let mut summaries = Vec::new();
    for (variant, v) in study.variants.iter().enumerate() {
        let align = v.stages.align;
        for session in (0..n).filter(|&s| paired(s)) {
            let pairs = p.index(Task::Pairs { session, align });
            p.add(2, Task::Filter { variant, session }, vec![pairs], vec![]);
        }
        let calibration: Vec<usize> = (0..n)
            .filter(|&s| paired(s) && study.sessions[s].role == RawRole::Calibration)
            .map(|session| p.index(Task::Filter { variant, session }))
            .collect();
        let fit = (v.stages.apply.model.is_none() && !calibration.is_empty())
            .then(|| p.add(3, Task::Fit { variant }, vec![], calibration));
        let has_model = fit.is_some() || v.stages.apply.model.is_some();
        let mut applied = Vec::new();
        for session in 0..n {
            if study.sessions[session].role == RawRole::Measurement && !has_model {
                continue; // ingest only: nothing to correct it with
            }
            let mut requires: Vec<usize> = fit.into_iter().collect();
            requires.push(if paired(session) {
                p.index(Task::Filter { variant, session })
            } else {
                p.index(Task::Ingest { session })
            });
            let a = p.add(4, Task::Apply { variant, session }, requires, vec![]);
            if paired(session) {
                applied.push(a);
            }
        }
        if !applied.is_empty() {
            summaries.push(p.add(5, Task::Summarize { variant }, vec![], applied));
        }
    }
    if !summaries.is_empty() {
        p.add(6, Task::StudyTables, vec![], summaries);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::stage::Stage;

    /// A study of the given sessions (`(id, role)`) and variants (`set` blocks of YAML).
    fn study(sessions: &[(&str, &str)], variants: &str, stages: &str) -> Study {
        let dir = tempfile::tempdir().unwrap();
        let mut yaml = format!(
            "version: 1\nname: t\ntracker: {{format: fastrak_ascii, stations: [1, 2, 3, 4], units: in}}\n{}sessions:\n",
            crate::simulate::session::tetrahedron_yaml(200.0)
        );
        for (id, role) in sessions {
            std::fs::write(dir.path().join(format!("{id}.log")), b"").unwrap();
            yaml.push_str(&format!("  - {{id: {id}, role: {role}, file: {id}.log}}\n"));
        }
        yaml.push_str(stages);
        yaml.push_str(variants);
        crate::config::load::load_str(&yaml, "t.yaml", dir.path())
            .expect("valid")
            .study
    }

    fn labels(s: &Study, p: &Plan, level: usize) -> Vec<String> {
        p.levels[level].iter().map(|&i| p.tasks[i].task.label(s)).collect()
    }

    #[test]
    fn levels_follow_the_data_and_depend_on_what_they_read() {
        let s = study(
            &[("cal", "calibration"), ("val", "validation"), ("m", "measurement")],
            "",
            "",
        );
        let p = plan(&s);
        assert_eq!(p.levels.len(), 7);
        // sessions are sorted by id: cal, m, val
        assert_eq!(labels(&s, &p, 0), ["ingest cal", "ingest m", "ingest val"]);
        assert_eq!(
            labels(&s, &p, 1),
            ["pairs cal", "pairs val"],
            "measurements have no pairs"
        );
        assert_eq!(labels(&s, &p, 2), ["filter default/cal", "filter default/val"]);
        assert_eq!(labels(&s, &p, 3), ["fit default"]);
        assert_eq!(
            labels(&s, &p, 4),
            ["apply default/cal", "apply default/m", "apply default/val"]
        );
        assert_eq!(labels(&s, &p, 5), ["summarize default"]);
        assert_eq!(labels(&s, &p, 6), ["study_tables"]);
        let get = |t: Task| &p.tasks[p.find(&t).unwrap()];
        let idx = |t: Task| p.find(&t).unwrap();
        // the fit uses the calibration sessions' filters only
        assert_eq!(
            get(Task::Fit { variant: 0 }).uses,
            [idx(Task::Filter { variant: 0, session: 0 })]
        );
        // a measurement's apply needs the fit and its ingest; a validation's, its filter
        assert_eq!(
            get(Task::Apply { variant: 0, session: 1 }).requires,
            [idx(Task::Fit { variant: 0 }), idx(Task::Ingest { session: 1 })]
        );
        assert_eq!(
            get(Task::Apply { variant: 0, session: 2 }).requires,
            [
                idx(Task::Fit { variant: 0 }),
                idx(Task::Filter { variant: 0, session: 2 })
            ]
        );
        // the summary uses the paired sessions' applies, not the measurement's
        assert_eq!(
            get(Task::Summarize { variant: 0 }).uses,
            [
                idx(Task::Apply { variant: 0, session: 0 }),
                idx(Task::Apply { variant: 0, session: 2 })
            ]
        );
        // every dependency points to an earlier level
        let level_of = |i: usize| p.levels.iter().position(|l| l.contains(&i)).unwrap();
        for (i, t) in p.tasks.iter().enumerate() {
            for &j in t.requires.iter().chain(&t.uses) {
                assert!(
                    level_of(j) < level_of(i),
                    "{:?} depends on {:?}",
                    t.task,
                    p.tasks[j].task
                );
            }
            assert_eq!(t.task.stage(), Stage::ALL[level_of(i)]);
        }
    }

    #[test]
    fn alignment_modes_are_paired_once_and_shared_by_the_variants() {
        let variants = "variants:\n  - {name: a, set: {pairs.align: none}}\n  - {name: b, set: {pairs.align: none, fit.degree: 3}}\n  - {name: c}\n";
        let s = study(&[("cal", "calibration"), ("val", "validation")], variants, "");
        let p = plan(&s);
        assert_eq!(
            labels(&s, &p, 1),
            [
                "pairs cal (align none)",
                "pairs cal",
                "pairs val (align none)",
                "pairs val"
            ]
        );
        let none = p
            .find(&Task::Pairs {
                session: 0,
                align: AlignMode::None,
            })
            .unwrap();
        for v in [0, 1] {
            let f = p.find(&Task::Filter { variant: v, session: 0 }).unwrap();
            assert_eq!(p.tasks[f].requires, [none]);
        }
        assert_eq!(p.levels[3].len(), 3, "a fit per variant");
    }

    #[test]
    fn a_given_model_needs_no_fit_and_measurements_alone_need_no_pairs() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.json");
        std::fs::write(&model, "{}").unwrap();
        let stages = format!("stages:\n  apply: {{model: {}}}\n", model.display());
        let s = study(&[("cal", "calibration"), ("m", "measurement")], "", &stages);
        let p = plan(&s);
        assert!(p.tasks.iter().all(|t| t.task.stage() != Stage::Fit));
        let apply = p.find(&Task::Apply { variant: 0, session: 1 }).unwrap();
        assert_eq!(p.tasks[apply].requires, [p.find(&Task::Ingest { session: 1 }).unwrap()]);

        let s = study(&[("m", "measurement")], "", "");
        let p = plan(&s);
        let stages: Vec<Stage> = p.tasks.iter().map(|t| t.task.stage()).collect();
        assert_eq!(stages, [Stage::Ingest], "no model to apply, nothing to summarize");
    }
}
