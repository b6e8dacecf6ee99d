//! The study tables' rows: every variant's overall summary rows side by side, and the
//! mean and SD across the repeats of a variant group.

use crate::common::columns::{DecodeError, NamedTable};
use crate::config::variants::Variant;
use std::collections::BTreeMap;

use crate::summarize::tables::{Stats, mean_sd};

/// The statistics of a summary row, in column order.
pub const STATS: [&str; 6] = ["mean", "sd", "rms", "median", "p95", "max"];

/// One overall row of a variant's summary.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantRow {
    pub variant: String,
    pub group: String,
    pub sweep: String,
    pub repeat: usize,
    /// The overridden parameters, as JSON.
    pub params: String,
    pub session: String,
    pub role: String,
    pub scope: String,
    pub metric: String,
    /// Calibration frames the fit used (0 with a given model).
    pub frames: usize,
    /// The fit's method (`difference`, `gradient`, `direct`; empty with a given model).
    pub method: String,
    pub before: Stats,
    pub after: Stats,
}

impl VariantRow {
    pub fn reduction_pct(&self) -> f64 {
        100.0 * (self.before.mean - self.after.mean) / self.before.mean
    }
}

/// The overall rows of a variant's summary table (`summary.parquet`, read back), with the
/// calibration frames and fit method from its model file (when it has one).
pub fn rows_of(v: &Variant, t: &NamedTable, model: Option<&serde_json::Value>) -> Result<Vec<VariantRow>, DecodeError> {
    let mut rows = Vec::new();
    let n = t.u64s("n")?;
    let (session, role, scope, group, metric) = (
        t.strs("session")?,
        t.strs("role")?,
        t.strs("scope")?,
        t.strs("group")?,
        t.strs("metric")?,
    );
    let stat = |when: &str| -> Result<Vec<&[f64]>, DecodeError> {
        STATS.iter().map(|k| Ok(t.f64s(&format!("{when}_{k}"))?)).collect()
    };
    let (b, a) = (stat("before")?, stat("after")?);
    let frames = model
        .and_then(|m| m.pointer("/fit/frames").and_then(serde_json::Value::as_u64))
        .unwrap_or(0) as usize;
    let method = model
        .and_then(|m| m.pointer("/fit/method").and_then(serde_json::Value::as_str))
        .unwrap_or("")
        .to_string();
    let params = serde_json::to_string(&serde_json::Map::from_iter(
        v.params.iter().map(|(k, val)| (k.clone(), val.clone())),
    ))
    .expect("serialisable");
    for i in 0..n.len() {
        if group[i] != "overall" {
            continue;
        }
        let mk = |x: &[&[f64]]| Stats {
            n: n[i] as usize,
            mean: x[0][i],
            sd: x[1][i],
            rms: x[2][i],
            median: x[3][i],
            p95: x[4][i],
            max: x[5][i],
        };
        rows.push(VariantRow {
            variant: v.name.clone(),
            group: v.group.clone(),
            sweep: v.sweep.clone().unwrap_or_default(),
            repeat: v.repeat,
            params: params.clone(),
            session: session[i].clone(),
            role: role[i].clone(),
            scope: scope[i].clone(),
            metric: metric[i].clone(),
            frames,
            method: method.clone(),
            before: mk(&b),
            after: mk(&a),
        });
    }
    Ok(rows)
}

/// The repeats of one variant group, for one session, scope and metric.
#[derive(Clone, Debug, PartialEq)]
pub struct RepeatRow {
    pub group: String,
    pub sweep: String,
    pub params: String,
    pub session: String,
    pub role: String,
    pub scope: String,
    pub metric: String,
    pub repeats: usize,
    pub frames: (f64, f64),
    pub before_mean: (f64, f64),
    /// Mean and SD across repeats of each statistic after correction.
    pub after: [(f64, f64); 6],
    pub reduction_pct: (f64, f64),
}

/// Groups `rows` by variant group (in first-seen order), session, scope and metric.
pub fn repeat_rows(rows: &[VariantRow]) -> Vec<RepeatRow> {
    let mut order: Vec<(String, String, String, String)> = Vec::new();
    let mut by: BTreeMap<(String, String, String, String), Vec<&VariantRow>> = BTreeMap::new();
    for r in rows {
        let key = (r.group.clone(), r.session.clone(), r.scope.clone(), r.metric.clone());
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        by.entry(key).or_default().push(r);
    }
    order
        .into_iter()
        .map(|key| {
            let g = &by[&key];
            let ms = |f: &dyn Fn(&VariantRow) -> f64| mean_sd(&g.iter().map(|r| f(r)).collect::<Vec<_>>());
            let params = {
                // the repeats differ only in their seeds: the first repeat's parameters
                g[0].params.clone()
            };
            RepeatRow {
                group: key.0.clone(),
                sweep: g[0].sweep.clone(),
                params,
                session: key.1.clone(),
                role: g[0].role.clone(),
                scope: key.2.clone(),
                metric: key.3.clone(),
                repeats: g.len(),
                frames: ms(&|r| r.frames as f64),
                before_mean: ms(&|r| r.before.mean),
                after: std::array::from_fn(|k| ms(&|r| r.after.values()[k])),
                reduction_pct: ms(&|r| r.reduction_pct()),
            }
        })
        .collect()
}
