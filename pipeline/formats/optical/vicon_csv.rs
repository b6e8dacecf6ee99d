//! Vicon Nexus CSV exports (FORMATS.md section 3): the `Trajectories` section.
//!
//! A section is its name (row 1, often padded with delimiters), its rate in Hz (row 2),
//! the `Subject:Marker` labels in the X column of each triplet (row 3), column names
//! (`Frame, Sub Frame, X, Y, Z, …`, row 4) and units (row 5), then data rows until a blank
//! row or the next section. Delimiters are commas or tabs (decided by the header row);
//! rows made only of delimiters before a section are skipped; empty cells are gaps (a
//! marker not seen: the whole triplet is missing); numbers may use E-notation. Positions
//! must be in mm (the unit row says so, or the file is refused).

use super::{Optical, OpticalError};

fn split(line: &str, delim: char) -> Vec<&str> {
    line.trim_end_matches(['\r', '\n'])
        .split(delim)
        .map(str::trim)
        .collect()
}

fn blank(cells: &[&str]) -> bool {
    cells.iter().all(|c| c.is_empty())
}

/// The markers of a Trajectories header and the column each one's X, Y, Z triplet starts
/// at (`start`: the section's line, for the errors).
fn marker_columns(
    start: usize,
    labels: &[&str],
    names: &[&str],
    units: &[&str],
) -> Result<(Vec<String>, Vec<usize>), OpticalError> {
    let mut markers = Vec::new();
    let mut columns = Vec::new();
    for (c, l) in labels.iter().enumerate() {
        if l.is_empty() {
            continue;
        }
        if names.get(c).is_none_or(|n| !n.eq_ignore_ascii_case("X")) {
            return Err(OpticalError::at(
                start + 4,
                format!("marker {l:?} (column {}) does not start an X, Y, Z triplet", c + 1),
            ));
        }
        if let Some(u) = units.get(c).filter(|u| !u.is_empty() && !u.eq_ignore_ascii_case("mm")) {
            return Err(OpticalError::at(
                start + 5,
                format!("marker {l:?} is in {u:?}; positions must be in mm"),
            ));
        }
        markers.push(l.to_string());
        columns.push(c);
    }
    if markers.is_empty() {
        return Err(OpticalError::at(
            start + 3,
            "no marker label in the Trajectories section",
        ));
    }
    Ok((markers, columns))
}

/// Reads the `Trajectories` section of a Nexus CSV export.
pub fn read(text: &str) -> Result<Optical, OpticalError> {
    let lines: Vec<&str> = text.lines().collect();
    let delim = if lines.iter().take(10).any(|l| l.contains('\t')) {
        '\t'
    } else {
        ','
    };
    let start = lines
        .iter()
        .position(|l| {
            split(l, delim)
                .first()
                .is_some_and(|c| c.eq_ignore_ascii_case("Trajectories"))
        })
        .ok_or_else(|| OpticalError::new("no `Trajectories` section: not a Vicon Nexus CSV export"))?;
    let row = |i: usize| -> Result<Vec<&str>, OpticalError> {
        lines
            .get(i)
            .map(|l| split(l, delim))
            .ok_or_else(|| OpticalError::at(i + 1, "the Trajectories section ends inside its header"))
    };
    let rate_cells = row(start + 1)?;
    let rate_hz: f64 = rate_cells
        .first()
        .and_then(|c| c.parse().ok())
        .filter(|r: &f64| r.is_finite() && *r > 0.0)
        .ok_or_else(|| {
            OpticalError::at(
                start + 2,
                format!(
                    "expected the section's rate in Hz, found {:?}",
                    rate_cells.first().unwrap_or(&"")
                ),
            )
        })?;
    let labels = row(start + 2)?;
    let names = row(start + 3)?;
    let units = row(start + 4)?;
    if names.first().is_none_or(|c| !c.eq_ignore_ascii_case("Frame")) {
        return Err(OpticalError::at(
            start + 4,
            format!(
                "expected the column names `Frame, Sub Frame, X, Y, Z, …`, found {:?}",
                names.first().unwrap_or(&"")
            ),
        ));
    }
    let (markers, columns) = marker_columns(start, &labels, &names, &units)?;
    let mut out = Optical {
        rate_hz,
        markers,
        frames: Vec::new(),
        positions: Vec::new(),
    };
    for (i, line) in lines.iter().enumerate().skip(start + 5) {
        let cells = split(line, delim);
        if blank(&cells) {
            break; // the end of the section
        }
        let frame: u64 = cells[0]
            .parse()
            .map_err(|_| OpticalError::at(i + 1, format!("expected a frame number, found {:?}", cells[0])))?;
        out.frames.push(frame);
        for &c in &columns {
            let get = |k: usize| cells.get(c + k).copied().unwrap_or("");
            let (x, y, z) = (get(0), get(1), get(2));
            if x.is_empty() && y.is_empty() && z.is_empty() {
                out.positions.push(None);
                continue;
            }
            let num = |s: &str, axis: &str| -> Result<f64, OpticalError> {
                s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                    OpticalError::at(
                        i + 1,
                        format!("column {}: expected a number ({axis}), found {s:?}", c + 1),
                    )
                })
            };
            out.positions.push(Some([num(x, "X")?, num(y, "Y")?, num(z, "Z")?]));
        }
    }
    if out.frames.is_empty() {
        return Err(OpticalError::at(start + 6, "the Trajectories section has no data row"));
    }
    Ok(out)
}

/// Writes a Nexus-style CSV export (Trajectories only) of `o`: what the simulator produces
/// and what [`read`] reads back (missing markers as empty cells).
pub fn write(o: &Optical) -> String {
    use std::fmt::Write as _;
    let n = o.markers.len();
    let mut s = String::from("Trajectories\n");
    let _ = writeln!(s, "{}", o.rate_hz);
    s.push_str(",,");
    s.push_str(&o.markers.iter().map(|m| format!("{m},,,")).collect::<String>());
    s.pop();
    s.push('\n');
    s.push_str("Frame,Sub Frame");
    s.push_str(&",X,Y,Z".repeat(n));
    s.push_str("\n,");
    s.push_str(&",mm,mm,mm".repeat(n));
    s.push('\n');
    for (f, frame) in o.frames.iter().enumerate() {
        let _ = write!(s, "{frame},0");
        for m in 0..n {
            match o.at(f, m) {
                Some(p) => {
                    let _ = write!(s, ",{:.3},{:.3},{:.3}", p[0], p[1], p[2]);
                }
                None => s.push_str(",,,"),
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = ",,,\nTrajectories,,,,,,,,\n100,,,,,,,,\n,,S:a,,,S:b,,,\nFrame,Sub Frame,X,Y,Z,X,Y,Z\n,,mm,mm,mm,mm,mm,mm\n1,0,1.5,2,3,4,5,6\n2,0,,,,4.1e0,5,6\n\nDevices\n1000\n";

    #[test]
    fn sections_gaps_and_e_notation() {
        let o = read(SAMPLE).unwrap();
        assert_eq!(o.rate_hz, 100.0);
        assert_eq!(o.markers, ["S:a", "S:b"]);
        assert_eq!(o.frames, [1, 2]);
        assert_eq!(o.at(0, 0), Some([1.5, 2.0, 3.0]));
        assert_eq!(o.at(1, 0), None);
        assert_eq!(o.at(1, 1), Some([4.1, 5.0, 6.0]));
        assert_eq!(o.marker("b"), Some(1));
        let tabs = SAMPLE.replace(',', "\t");
        assert_eq!(read(&tabs).unwrap(), o);
    }

    #[test]
    fn bad_files_say_where_and_what() {
        let e = read(&SAMPLE.replace("100,", "fast,")).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.what.contains("rate in Hz"), "{e}");
        let e = read(&SAMPLE.replace("4.1e0", "x")).unwrap_err();
        assert_eq!(e.line, Some(8));
        assert!(e.to_string().starts_with("line 8: column 6: expected a number"), "{e}");
        let e = read(&SAMPLE.replace(",,mm,mm,mm", ",,m,m,m")).unwrap_err();
        assert!(e.what.contains("must be in mm"), "{e}");
        assert!(read("a,b\n1,2\n").unwrap_err().what.contains("no `Trajectories`"));
    }
}
