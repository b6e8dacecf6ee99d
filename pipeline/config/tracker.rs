//! Tracker settings validated: the study's `tracker` block, a session's overrides, and
//! the column mapping of tabular exports.

use std::collections::{BTreeMap, BTreeSet};

use crate::config::problem::{Findings, Problem, YamlPath};
use crate::config::raw::{
    RawDelimiter, RawFormat, RawLengthUnit, RawTableMapping, RawTimeUnit, RawTracker, RawTrackerOverride,
};
use crate::config::study::Tracker;
use crate::formats::output_list::{Encoding, Layout};
use crate::formats::table::{GroupSettings, TableOrientation, TableSettings, TimeUnit};

/// The study's tracker settings with a session's overrides applied.
pub fn merged_tracker(base: &RawTracker, o: Option<&RawTrackerOverride>) -> RawTracker {
    let mut t = base.clone();
    if let Some(o) = o {
        if let Some(v) = &o.stations {
            t.stations = v.clone();
        }
        if let Some(v) = o.format {
            t.format = v;
        }
        if let Some(v) = &o.output_list {
            t.output_list = v.clone();
        }
        if let Some(v) = &o.station_output_lists {
            t.station_output_lists = v.clone();
        }
        if let Some(v) = o.units {
            t.units = Some(v);
        }
        if let Some(v) = o.rate_hz {
            t.rate_hz = v;
        }
        if let Some(v) = &o.table {
            t.table = Some(v.clone());
        }
    }
    t
}

/// Validates tracker settings given outside a study (`pipeline apply`); problems are
/// returned with their keys.
pub fn tracker_from_raw(t: &RawTracker) -> Result<Tracker, Vec<Problem>> {
    let mut f = Findings::default();
    let at = |k: &str| YamlPath::root().key("tracker").key(k);
    match validate_tracker(t, &at, true, &mut f) {
        Some(tr) if f.errors.is_empty() => Ok(tr),
        _ => Err(f.errors),
    }
}

/// Validates the tracker settings; `at` is where each field is written
/// (the study's `tracker` or a session's override).
pub fn validate_tracker(
    t: &RawTracker,
    at: &dyn Fn(&str) -> YamlPath,
    require_units: bool,
    f: &mut Findings,
) -> Option<Tracker> {
    let errors_before = f.errors.len();
    check_stations(t, at, f);
    if !(t.rate_hz.is_finite() && t.rate_hz > 0.0) {
        f.errors
            .push(Problem::error(at("rate_hz"), "the slot rate must be positive").found(t.rate_hz.to_string()));
    }
    let fastrak = matches!(t.format, RawFormat::FastrakAscii | RawFormat::FastrakBinary);
    check_units(t, at, fastrak && require_units, f);
    let (lists, layouts) = output_lists(t, at, fastrak, f);
    let table = match (t.format, &t.table) {
        (RawFormat::Table, None) => {
            f.errors
                .push(Problem::error(at("table"), "format `table` needs a column mapping").expected("tracker.table"));
            None
        }
        (RawFormat::Table, Some(m)) => validate_table(m, t, &|k: &str| at("table").key(k), f),
        (_, Some(_)) => {
            f.warnings.push(Problem::warning(
                at("table"),
                "a column mapping is ignored for FASTRAK formats",
            ));
            None
        }
        _ => None,
    };
    (f.errors.len() == errors_before).then(|| Tracker {
        format: t.format,
        stations: t.stations.clone(),
        lists,
        layouts,
        units: t.units,
        rate_hz: t.rate_hz,
        table,
        raw: t.clone(),
    })
}

/// Active stations: at least one, FASTRAK's 1 to 4, ascending.
fn check_stations(t: &RawTracker, at: &dyn Fn(&str) -> YamlPath, f: &mut Findings) {
    if t.stations.is_empty() {
        f.errors
            .push(Problem::error(at("stations"), "no active station").expected("a list such as [1, 2, 3, 4]"));
    }
    for (i, &s) in t.stations.iter().enumerate() {
        if !(1..=4).contains(&s) {
            f.errors.push(
                Problem::error(at("stations").index(i), "not a FASTRAK station")
                    .found(s.to_string())
                    .expected("1, 2, 3 or 4"),
            );
        }
    }
    if t.stations.windows(2).any(|w| w[0] >= w[1]) {
        f.errors.push(
            Problem::error(
                at("stations"),
                "stations must be listed once each, in ascending order (the order FASTRAK samples them)",
            )
            .found(format!("{:?}", t.stations)),
        );
    }
}

/// FASTRAK logs record inches or centimetres, and do not say which: the unit is required
/// (`fastrak`: the format is a FASTRAK one and the unit is needed here) and must be one of
/// those two.
fn check_units(t: &RawTracker, at: &dyn Fn(&str) -> YamlPath, fastrak: bool, f: &mut Findings) {
    match t.units {
        None if fastrak => f.errors.push(
            Problem::error(at("units"), "units are required for FASTRAK logs")
                .expected("`in` (the tracker's default) or `cm` (after the `u` command)")
                .hint("a FASTRAK log does not record which unit was active"),
        ),
        Some(u @ (RawLengthUnit::Millimetre | RawLengthUnit::Metre))
            if matches!(t.format, RawFormat::FastrakAscii | RawFormat::FastrakBinary) =>
        {
            f.errors.push(
                Problem::error(at("units"), "a FASTRAK log records inches or centimetres, nothing else")
                    .found(u.name())
                    .expected("`in` (the tracker's default) or `cm` (after the `u` command)"),
            )
        }
        _ => {}
    }
}

/// Each active station's output list, and for FASTRAK formats its layout (problems where
/// the list is written; warnings for lists without a position or an orientation).
fn output_lists(
    t: &RawTracker,
    at: &dyn Fn(&str) -> YamlPath,
    fastrak: bool,
    f: &mut Findings,
) -> (BTreeMap<u8, Vec<u16>>, BTreeMap<u8, Layout>) {
    let encoding = if t.format == RawFormat::FastrakBinary {
        Encoding::Binary
    } else {
        Encoding::Ascii
    };
    let mut lists: BTreeMap<u8, Vec<u16>> = t.stations.iter().map(|&s| (s, t.output_list.clone())).collect();
    let mut seen = BTreeSet::new();
    for (i, sl) in t.station_output_lists.iter().enumerate() {
        if !t.stations.contains(&sl.station) {
            f.errors.push(
                Problem::error(
                    at("station_output_lists").index(i).key("station"),
                    "station is not active",
                )
                .found(sl.station.to_string())
                .expected(format!("one of tracker.stations {:?}", t.stations)),
            );
        }
        if !seen.insert(sl.station) {
            f.errors.push(Problem::error(
                at("station_output_lists").index(i).key("station"),
                format!("station {} has two output lists", sl.station),
            ));
        }
        lists.insert(sl.station, sl.output_list.clone());
    }
    let mut layouts = BTreeMap::new();
    if !fastrak {
        return (lists, layouts);
    }
    let check = |list: &Vec<u16>, path: YamlPath, f: &mut Findings| match Layout::new(list, encoding) {
        Ok(l) => {
            if l.position.is_none() {
                f.warnings.push(Problem::warning(
                    path.clone(),
                    "the output list has no position item (2 or 52)",
                ));
            }
            if !l.has_orientation() {
                f.warnings.push(Problem::warning(
                    path,
                    "the output list has no orientation item (4, 5–7, 11 or their extended forms)",
                ));
            }
            Some(l)
        }
        Err(e) => {
            f.errors
                .push(Problem::error(path, e.to_string()).found(format!("{list:?}")));
            None
        }
    };
    let default_layout = check(&t.output_list, at("output_list"), f);
    for (i, sl) in t.station_output_lists.iter().enumerate() {
        if let Some(l) = check(
            &sl.output_list,
            at("station_output_lists").index(i).key("output_list"),
            f,
        ) {
            layouts.insert(sl.station, l);
        }
    }
    if let Some(l) = default_layout {
        for &s in &t.stations {
            layouts.entry(s).or_insert_with(|| l.clone());
        }
    }
    (lists, layouts)
}

fn validate_table(
    m: &RawTableMapping,
    t: &RawTracker,
    at: &dyn Fn(&str) -> YamlPath,
    f: &mut Findings,
) -> Option<TableSettings> {
    let before = f.errors.len();
    if m.header_line == 0 {
        f.errors
            .push(Problem::error(at("header_line"), "lines are numbered from 1"));
    }
    if m.groups.is_empty() {
        f.errors
            .push(Problem::error(at("groups"), "no column group").expected("at least one group of position columns"));
    }
    let many = m.groups.len() > 1;
    if many && m.station_column.is_some() {
        f.errors.push(Problem::error(
            at("station_column"),
            "a station column and several groups exclude each other (side-by-side groups each name their station)",
        ));
    }
    let mut groups = Vec::new();
    let mut stations_seen = BTreeSet::new();
    for (i, g) in m.groups.iter().enumerate() {
        let gp = at("groups").index(i);
        match (g.station, &m.station_column) {
            (None, None) => f.errors.push(
                Problem::error(gp.key("station"), "the group needs a station")
                    .hint("or set tracker.table.station_column"),
            ),
            (Some(_), Some(_)) => f.errors.push(Problem::error(
                gp.key("station"),
                "give either the group's station or tracker.table.station_column, not both",
            )),
            _ => {}
        }
        if let Some(s) = g.station {
            if !t.stations.contains(&s) {
                f.errors.push(
                    Problem::error(gp.key("station"), "station is not active")
                        .found(s.to_string())
                        .expected(format!("one of tracker.stations {:?}", t.stations)),
                );
            }
            if !stations_seen.insert(s) {
                f.errors.push(Problem::error(
                    gp.key("station"),
                    format!("station {s} has two column groups"),
                ));
            }
        }
        let orientation = match (&g.quaternion_wxyz, &g.euler_deg) {
            (Some(q), None) => TableOrientation::QuaternionWxyz(q.clone()),
            (None, Some(e)) => TableOrientation::EulerDeg(e.clone()),
            (None, None) => {
                f.warnings.push(Problem::warning(
                    gp.clone(),
                    "no orientation columns: records will have no orientation",
                ));
                TableOrientation::None
            }
            (Some(_), Some(_)) => {
                f.errors.push(Problem::error(
                    gp.key("euler_deg"),
                    "give quaternion_wxyz or euler_deg, not both",
                ));
                TableOrientation::None
            }
        };
        groups.push(GroupSettings {
            station: g.station,
            position: g.position.clone(),
            mm_per_unit: g.position_unit.mm(),
            orientation,
        });
    }
    let delimiter = match m.delimiter {
        RawDelimiter::Auto => None,
        RawDelimiter::Comma => Some(b','),
        RawDelimiter::Tab => Some(b'\t'),
        RawDelimiter::Semicolon => Some(b';'),
        RawDelimiter::Whitespace => Some(b' '),
    };
    (f.errors.len() == before).then(|| TableSettings {
        delimiter,
        header_line: m.header_line,
        comment_prefix: m.comment_prefix.clone(),
        time: m.time.as_ref().map(|tc| {
            let unit = match tc.unit {
                RawTimeUnit::S => TimeUnit::S,
                RawTimeUnit::Ms => TimeUnit::Ms,
                RawTimeUnit::Us => TimeUnit::Us,
                RawTimeUnit::Ns => TimeUnit::Ns,
            };
            (tc.column.clone(), unit)
        }),
        sample_column: m.sample_column.clone(),
        station_column: m.station_column.clone(),
        groups,
        stations: t.stations.clone(),
        rate_hz: t.rate_hz,
    })
}
