//! Progress as the run goes: indicatif bars on a terminal (one per running task, bytes
//! read for the ingests), or one line per finished task.

use std::collections::HashMap;
use std::sync::Mutex;

use pipeline::config::study::Study;
use pipeline::run::report::{Observer, TaskReport};
use pipeline::run::task::Task;

use super::lines::task_line;

/// One line per finished task.
pub struct Lines;

impl Observer for Lines {
    fn finished(&self, _study: &Study, r: &TaskReport) {
        eprintln!("{}", task_line(r));
    }
}

/// indicatif bars, one per running task.
pub struct Bars {
    multi: indicatif::MultiProgress,
    pub overall: indicatif::ProgressBar,
    bars: Mutex<HashMap<Task, indicatif::ProgressBar>>,
}

impl Bars {
    pub fn new(total: u64) -> Bars {
        let multi = indicatif::MultiProgress::new();
        let overall = multi.add(indicatif::ProgressBar::new(total));
        overall.set_style(
            indicatif::ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} tasks {elapsed}")
                .expect("template")
                .progress_chars("=> "),
        );
        overall.set_prefix("run");
        Bars {
            multi,
            overall,
            bars: Default::default(),
        }
    }
}

impl Observer for Bars {
    fn started(&self, study: &Study, task: &Task) {
        let bar = if let Task::Ingest { session } = *task {
            let len = std::fs::metadata(&study.sessions[session].path).map_or(0, |m| m.len());
            let bar = self
                .multi
                .insert_before(&self.overall, indicatif::ProgressBar::new(len));
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix:>9} {msg:<24} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec}",
                )
                .expect("template")
                .progress_chars("=> "),
            );
            bar
        } else {
            let bar = self
                .multi
                .insert_before(&self.overall, indicatif::ProgressBar::new_spinner());
            bar.set_style(
                indicatif::ProgressStyle::with_template("{prefix:>9} {msg:<24} {spinner} {elapsed}").expect("template"),
            );
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            bar
        };
        bar.set_prefix(task.stage().name());
        bar.set_message(task.subject(study));
        self.bars.lock().expect("lock").insert(*task, bar);
    }

    fn progress(&self, task: &Task, done: u64) {
        if let Some(b) = self.bars.lock().expect("lock").get(task) {
            b.set_position(done);
        }
    }

    fn finished(&self, _study: &Study, r: &TaskReport) {
        if let Some(b) = self.bars.lock().expect("lock").remove(&r.task) {
            b.finish_and_clear();
        }
        self.multi.suspend(|| eprintln!("{}", task_line(r)));
        self.overall.inc(1);
    }
}
