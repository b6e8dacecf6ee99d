//! The line printed for each finished task.

use pipeline::apply::task::ApplyOutcome;
use pipeline::fit::task::FitOutcome;
use pipeline::ingest::optical::OpticalOutcome;
use pipeline::ingest::task::IngestOutcome;
use pipeline::run::report::{TaskError, TaskOutput, TaskReport};

/// A clock offset less certain than this gets a warning at ingest, s.
const CLOCK_WARNING_S: f64 = 5e-3;

/// `1234567` as `1,234,567`.
pub fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// What a task's line says: its label, how it ended, what it found, how long it took, and
/// why it ran when a previous run had left it otherwise.
pub fn task_line(r: &TaskReport) -> String {
    let head = format!("{:<34}", r.label);
    let secs = r.duration.as_secs_f64();
    let line = match &r.result {
        Ok(TaskOutput::Reused(_)) => return format!("{head} reused (unchanged)"),
        Ok(TaskOutput::Ingest(o, optical)) => format!(
            "{head} ok  {}{}  {secs:.2} s",
            ingest(o),
            optical.as_deref().map_or(String::new(), self::optical)
        ),
        Ok(TaskOutput::Pairs(o)) => format!("{head} ok  {} frames, {} aligned  {secs:.2} s", o.frames, o.aligned),
        Ok(TaskOutput::Filter(o)) => {
            let dropped: Vec<String> = o.dropped.iter().map(|(k, v)| format!("{k} {v}")).collect();
            let why = if dropped.is_empty() {
                String::new()
            } else {
                format!(" (dropped: {})", dropped.join(", "))
            };
            format!("{head} ok  {} of {} frames kept{why}  {secs:.2} s", o.kept, o.frames)
        }
        Ok(TaskOutput::Fit(o)) => fit(&head, o, secs),
        Ok(TaskOutput::Apply(o)) => format!("{head} ok  {}  {secs:.2} s", apply(o)),
        Ok(TaskOutput::Summarize(_)) => format!("{head} ok  {secs:.2} s"),
        Ok(TaskOutput::StudyTables(c)) => format!("{head} ok  {} variant(s)  {secs:.2} s", c.variants),
        Err(e) if e.is_interruption() => format!("{head} interrupted"),
        Err(e @ (TaskError::Skipped(_) | TaskError::Waiting(_) | TaskError::NotSelected(_))) => format!("{head} {e}"),
        Err(e) => format!("{head} FAILED  {e}"),
    };
    match &r.why {
        Some(why) if r.result.is_ok() && why != "new" => format!("{line}  [{why}]"),
        _ => line,
    }
}

fn ingest(o: &IngestOutcome) -> String {
    format!(
        "{:>9} records {:>8} frames {:>5} defective lines",
        thousands(o.records),
        thousands(o.frames.frames),
        o.defective
    )
}

fn optical(x: &OpticalOutcome) -> String {
    let truth = match (&x.truth, &x.truth_problem) {
        (Some(t), _) => format!(
            "; clock offset {:.4} ± {:.4} s{}; registration residual {:.2} mm over {} sensor positions",
            t.offset_s,
            t.offset_uncertainty_s,
            if t.offset_uncertainty_s > CLOCK_WARNING_S {
                " (the recording's parts disagree by more than 5 ms: do the clocks drift? check them, or set optical.offset_s)"
            } else {
                ""
            },
            t.registration_residual_mm,
            t.registration_sensors
        ),
        (None, Some(p)) => format!("; no clock or registration: {p}"),
        (None, None) => String::new(),
    };
    format!(
        "; optical: {} frames at {} Hz, {} markers, dropped {} (too few markers) + {} (residual){truth}",
        thousands(x.frames as u64),
        x.rate_hz,
        x.markers,
        thousands(x.too_few_markers as u64),
        thousands(x.residual as u64),
    )
}

fn fit(head: &str, o: &FitOutcome, secs: f64) -> String {
    let warnings: String = o
        .warnings
        .iter()
        .map(|w| format!("\n{:34}     warning: {w}", ""))
        .collect();
    format!(
        "{head} ok  {} frames; {} residuals: rotation {:.3} -> {:.3} deg, position {:.3} -> {:.3} mm (RMS)  {secs:.2} s{warnings}",
        o.frames, o.residuals, o.orientation_rms.0, o.orientation_rms.1, o.position_rms.0, o.position_rms.1
    )
}

fn apply(o: &ApplyOutcome) -> String {
    let mut m = o.means.map_or(String::new(), |(b, a)| {
        format!(
            "; mean distance {:.2} -> {:.2} mm, rotation {:.2} -> {:.2} deg",
            b[0], a[0], b[1], a[1]
        )
    });
    if let Some(t) = &o.truth {
        m.push_str(&format!(
            "; against the optical truth: position {:.2} -> {:.2} mm, orientation {:.2} -> {:.2} deg",
            t.mean_position_mm[0], t.mean_position_mm[1], t.mean_orientation_deg[0], t.mean_orientation_deg[1]
        ));
    }
    format!(
        "{} records corrected, {} refused, {:.1}% outside the calibration box{m}",
        thousands(o.stats.corrected),
        o.stats.refused,
        100.0 * o.stats.outside_fraction()
    )
}
