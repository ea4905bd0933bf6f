//! atlas.csv: one row per run, numbers in their shortest round-trip form
//! (the file is bit-exact and reads back to the same values); a categorical
//! axis's column holds its RON literal.

use std::io::Write;
use std::path::Path;

/// Columns before the axis values.
const LEAD: [&str; 2] = ["index", "point"];
/// Columns after the axis values.
const TAIL: [&str; 16] = [
    "backend",
    "ndo",
    "np",
    "nc",
    "status",
    "fall_cause",
    "steps",
    "rms_deg",
    "max_deg",
    "peak_torque_nm",
    "contact_violations",
    "tick_p50_ms",
    "tick_max_ms",
    "wall_s",
    "note",
    "end",
];

/// An axis column: its name (the field path) and, for a categorical axis,
/// its literals (the row holds the index, the file the literal).
#[derive(Debug, Clone, PartialEq)]
pub struct Col {
    pub name: String,
    pub literals: Option<Vec<String>>,
}

impl Col {
    fn cell(&self, v: f64) -> String {
        match &self.literals {
            Some(l) => l.get(v as usize).cloned().unwrap_or_default(),
            None => num(v),
        }
    }
    fn parse(&self, s: &str) -> Result<f64, String> {
        match &self.literals {
            Some(l) => l
                .iter()
                .position(|x| x == s)
                .map(|i| i as f64)
                .ok_or_else(|| format!("`{s}` is not a value of axis `{}`", self.name)),
            None => parse_num(s),
        }
    }
}

/// One run's row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub index: usize,
    pub point: usize,
    /// One per axis (as in the spec: a step fraction stays a fraction; a
    /// categorical axis's literal by its index).
    pub values: Vec<f64>,
    pub backend: String,
    pub ndo: bool,
    pub np: usize,
    pub nc: usize,
    /// completed, completed_with_violations, fell, numerical_failure,
    /// incomplete, or error (setup error, panic, time limit).
    pub status: String,
    pub fall_cause: String,
    pub steps: usize,
    pub rms_deg: f64,
    pub max_deg: f64,
    pub peak_torque_nm: f64,
    pub contact_violations: usize,
    pub tick_p50_ms: f64,
    pub tick_max_ms: f64,
    pub wall_s: f64,
    pub note: String,
}

impl Row {
    /// Whether the run walked every step inside the contact conditions.
    pub fn success(&self) -> bool {
        self.status == "completed"
    }
}

/// The header for these axes.
pub fn header(axes: &[Col]) -> Vec<String> {
    LEAD.iter()
        .map(|s| s.to_string())
        .chain(axes.iter().map(|c| c.name.clone()))
        .chain(TAIL.iter().map(|s| s.to_string()))
        .collect()
}

/// A number: shortest round-trip form, empty when not finite.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        String::new()
    }
}

fn cells(axes: &[Col], r: &Row) -> Vec<String> {
    let mut c = vec![r.index.to_string(), r.point.to_string()];
    c.extend(axes.iter().zip(&r.values).map(|(a, &v)| a.cell(v)));
    c.extend([
        r.backend.clone(),
        if r.ndo { "on" } else { "off" }.to_string(),
        r.np.to_string(),
        r.nc.to_string(),
        r.status.clone(),
        r.fall_cause.clone(),
        r.steps.to_string(),
        num(r.rms_deg),
        num(r.max_deg),
        num(r.peak_torque_nm),
        r.contact_violations.to_string(),
        num(r.tick_p50_ms),
        num(r.tick_max_ms),
        num(r.wall_s),
        r.note.clone(),
        // a complete row ends with this marker: a row cut by a kill has not
        "end".to_string(),
    ]);
    c
}

/// Append rows to an open CSV (header written by [`create`]).
pub fn append<W: Write>(w: &mut csv::Writer<W>, axes: &[Col], r: &Row) -> std::io::Result<()> {
    w.write_record(cells(axes, r))?;
    w.flush()
}

/// A writer that appends to `path`, writing the header when the file is new
/// or empty.
pub fn open_append(path: &Path, axes: &[Col]) -> std::io::Result<csv::Writer<std::fs::File>> {
    let fresh = std::fs::metadata(path)
        .map(|m| m.len() == 0)
        .unwrap_or(true);
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let mut w = crate::output::csv_writer(f);
    if fresh {
        w.write_record(header(axes))?;
        w.flush()?;
    }
    Ok(w)
}

/// Write all rows (sorted by the caller) to `path`, atomically.
pub fn write_all(path: &Path, axes: &[Col], rows: &[Row]) -> std::io::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    let cells = rows.iter().map(|r| cells(axes, r));
    crate::batch::write_csv(std::fs::File::create(&tmp)?, header(axes), cells)?;
    std::fs::rename(tmp, path)
}

fn parse_num(s: &str) -> Result<f64, String> {
    if s.is_empty() {
        Ok(f64::NAN)
    } else {
        s.parse().map_err(|_| format!("`{s}` is not a number"))
    }
}

fn parse_row(rec: &csv::StringRecord, axes: &[Col]) -> Result<Row, String> {
    let n_axes = axes.len();
    let want = LEAD.len() + n_axes + TAIL.len();
    if rec.len() != want || rec.get(want - 1) != Some("end") {
        return Err(format!("{} cells, not a complete row", rec.len()));
    }
    let int = |i: usize| -> Result<usize, String> {
        rec[i]
            .parse()
            .map_err(|_| format!("`{}` is not a count", &rec[i]))
    };
    let t = LEAD.len() + n_axes;
    Ok(Row {
        index: int(0)?,
        point: int(1)?,
        values: axes
            .iter()
            .enumerate()
            .map(|(k, a)| a.parse(&rec[LEAD.len() + k]))
            .collect::<Result<_, _>>()?,
        backend: rec[t].to_string(),
        ndo: &rec[t + 1] == "on",
        np: int(t + 2)?,
        nc: int(t + 3)?,
        status: rec[t + 4].to_string(),
        fall_cause: rec[t + 5].to_string(),
        steps: int(t + 6)?,
        rms_deg: parse_num(&rec[t + 7])?,
        max_deg: parse_num(&rec[t + 8])?,
        peak_torque_nm: parse_num(&rec[t + 9])?,
        contact_violations: int(t + 10)?,
        tick_p50_ms: parse_num(&rec[t + 11])?,
        tick_max_ms: parse_num(&rec[t + 12])?,
        wall_s: parse_num(&rec[t + 13])?,
        note: rec[t + 14].to_string(),
    })
}

/// The complete rows of an atlas.csv written for these axes (a row cut short
/// by a kill is dropped; a later duplicate of an index is dropped), sorted by
/// index. A missing file has no rows; a file of other axes is an error.
pub fn read(path: &Path, axes: &[Col]) -> Result<Vec<Row>, String> {
    let f = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
    };
    let mut r = csv::ReaderBuilder::new()
        .flexible(true)
        .has_headers(false)
        .from_reader(f);
    let mut recs = r.records();
    match recs.next() {
        None => return Ok(Vec::new()),
        Some(Ok(h)) if h.iter().eq(header(axes).iter().map(String::as_str)) => {}
        Some(_) => {
            return Err(format!(
                "{}: its columns are not those of this atlas (axes {})",
                path.display(),
                axes.iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        }
    }
    let mut rows: Vec<Row> = recs
        .filter_map(Result::ok)
        .filter_map(|rec| parse_row(&rec, axes).ok())
        .collect();
    crate::batch::by_index(&mut rows, |r| r.index);
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize) -> Row {
        Row {
            index: i,
            point: i / 2,
            values: vec![0.1 + 0.2, -1e-9 * i as f64],
            backend: "riccati-rti".into(),
            ndo: i.is_multiple_of(2),
            np: 20,
            nc: 10,
            status: "fell".into(),
            fall_cause: "hip below 0.4 m, \"early\"\nline 2".into(),
            steps: 3,
            rms_deg: 1.0 / 3.0,
            max_deg: f64::NAN,
            peak_torque_nm: 99.5,
            contact_violations: 1,
            tick_p50_ms: 0.25,
            tick_max_ms: 2.0,
            wall_s: 0.5,
            note: String::new(),
        }
    }

    fn col(name: &str) -> Col {
        Col {
            name: name.into(),
            literals: None,
        }
    }

    #[test]
    fn a_categorical_column_holds_the_literal_and_reads_back_to_its_index() {
        let dir = std::env::temp_dir().join(format!("atlas-table-cat-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("atlas.csv");
        let cat = Col {
            name: "plant.pushes[0].point".into(),
            literals: Some(vec!["Hip".into(), "TrunkTop".into()]),
        };
        let axes = vec![cat.clone(), col("c[0]")];
        let mut r = row(0);
        r.values[0] = 1.0;
        write_all(&p, &axes, &[r.clone()]).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            text.lines().nth(1).unwrap().starts_with("0,0,TrunkTop,"),
            "{text}"
        );
        let back = read(&p, &axes).unwrap();
        assert_eq!(back[0].values, r.values);
        // a literal that is not one of the axis's is not a row of this atlas
        std::fs::write(&p, text.replace("TrunkTop", "Knee")).unwrap();
        assert!(read(&p, &axes).unwrap().is_empty());
        assert_eq!(
            cat.parse("Knee").unwrap_err(),
            "`Knee` is not a value of axis `plant.pushes[0].point`"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rows_read_back_bit_for_bit_and_a_cut_row_is_dropped() {
        let dir = std::env::temp_dir().join(format!("atlas-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("atlas.csv");
        let axes = vec![col("a.b"), col("c[0]")];
        let _ = std::fs::remove_file(&p);
        {
            let mut w = open_append(&p, &axes).unwrap();
            for i in [3, 1, 2, 1] {
                append(&mut w, &axes, &row(i)).unwrap();
            }
        }
        // a row cut in the middle by a kill
        let mut text = std::fs::read_to_string(&p).unwrap();
        text.push_str("4,2,0.3,-0.0,riccati-rti,on,20,10,compl");
        std::fs::write(&p, text).unwrap();
        let rows = read(&p, &axes).unwrap();
        let c: Vec<Vec<String>> = rows.iter().map(|r| cells(&axes, r)).collect();
        assert_eq!(c, [1, 2, 3].map(|i| cells(&axes, &row(i))));
        assert_eq!(rows[1].fall_cause, row(2).fall_cause);
        assert!(rows[0].max_deg.is_nan());
        assert_eq!(rows[0].values[0].to_bits(), (0.1f64 + 0.2).to_bits());
        let other = vec![col("x")];
        assert!(read(&p, &other).unwrap_err().contains("columns"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
