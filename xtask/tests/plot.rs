//! `cargo xtask plot --run DIR`: the figures and report of `walk`, drawn
//! from the run's files.

mod common;
use common::{root, stderr, xtask_at_root};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const FIGURES: [&str; 7] = [
    "joint_angles",
    "hip_path",
    "tip_path",
    "tracking_error",
    "torques",
    "disturbance",
    "solve_time",
];

fn tmp(name: &str) -> PathBuf {
    common::scratch(&format!("xtask-plot-{name}"))
}

/// A one-step paper walk with its companion and report (run once).
fn walked() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tmp("walk");
        let text = std::fs::read_to_string(root().join("scenarios/paper.ron")).unwrap();
        let text = text
            .replace("steps: 10,", "steps: 1,")
            .replace("np: 20, nc: 10", "np: 10, nc: 5");
        let sc = d.join("short.ron");
        std::fs::write(&sc, text).unwrap();
        let out = d.join("run");
        let o = xtask_at_root()
            .args(["walk", "--quiet", "--scenario"])
            .arg(&sc)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "walk: {}", stderr(&o));
        out
    })
}

fn plot(args: &[&std::ffi::OsStr]) -> std::process::Output {
    xtask_at_root().arg("plot").args(args).output().unwrap()
}

fn svg(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join("plots").join(format!("{name}.svg")))
        .unwrap_or_else(|e| panic!("{}/plots/{name}.svg: {e}", dir.display()))
}

#[test]
fn plot_of_a_walk_folder_redraws_the_walk_figures_byte_for_byte() {
    let run = walked();
    let out = tmp("replot");
    let o = plot(&[
        "--run".as_ref(),
        run.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "plot: {}", stderr(&o));
    for name in FIGURES {
        let (a, b) = (svg(run, name), svg(&out, name));
        assert!(a.len() > 1000, "{name} is empty");
        assert!(a == b, "{name}.svg differs between walk and plot");
    }
    // the report too: the summary table, the comparison and the animation
    let page = |d: &Path| std::fs::read_to_string(d.join("report.html")).unwrap();
    assert!(page(run) == page(&out), "report.html differs");
    assert!(
        page(&out).contains("without/with"),
        "the companion is drawn"
    );
}

/// Rewrite a log.csv: `edit(header, cells)` per row, columns by name.
fn rewrite_log(from: &Path, to: &Path, drop: &[&str], nan: impl Fn(&str) -> bool) {
    let mut rd = csv::Reader::from_path(from).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !drop.contains(&header[i].as_str()))
        .collect();
    let mut w = csv::Writer::from_path(to).unwrap();
    w.write_record(keep.iter().map(|&i| &header[i])).unwrap();
    for rec in rd.records() {
        let rec = rec.unwrap();
        let cells: Vec<&str> = keep
            .iter()
            .map(|&i| if nan(&header[i]) { "NaN" } else { &rec[i] })
            .collect();
        w.write_record(cells).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn a_log_with_nan_and_missing_optional_columns_plots() {
    let run = walked();
    let d = tmp("nan");
    // what examples/mujoco_walk.py writes: NaN truth and nominal reference,
    // no phase times; here also no status column, no summary.json or run.json
    rewrite_log(
        &run.join("log.csv"),
        &d.join("log.csv"),
        &[
            "status",
            "linearize_ms",
            "qp_ms",
            "line_search_ms",
            "observer_ms",
        ],
        |c| c.starts_with("td_true") || c.starts_with("theta_ref_nominal"),
    );
    std::fs::copy(run.join("events.csv"), d.join("events.csv")).unwrap();
    let o = plot(&["--run".as_ref(), d.as_os_str()]);
    assert!(o.status.success(), "plot: {}", stderr(&o));
    for name in FIGURES {
        assert!(svg(&d, name).len() > 1000, "{name} is empty");
    }
    // the truth is not drawn (NaN); the angles are the walk's
    let polylines = |s: &str| s.matches("<polyline").count();
    assert!(polylines(&svg(&d, "disturbance")) < polylines(&svg(run, "disturbance")));
    let page = std::fs::read_to_string(d.join("report.html")).unwrap();
    assert!(
        page.contains("<td class=\"n\">—</td>"),
        "missing summary fields are dashes"
    );
}

#[test]
fn a_missing_or_malformed_log_is_a_clear_error() {
    let run = walked();
    let check = |d: &Path, want: &[&str]| {
        let o = plot(&["--run".as_ref(), d.as_os_str()]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(!e.contains("panicked"), "{e}");
        for w in want {
            assert!(e.contains(w), "`{w}` not in: {e}");
        }
    };
    let empty = tmp("missing");
    check(&empty, &["log.csv", "cannot read"]);
    let d = tmp("nocolumn");
    rewrite_log(
        &run.join("log.csv"),
        &d.join("log.csv"),
        &["theta_ref3"],
        |_| false,
    );
    check(&d, &["log.csv", "missing column `theta_ref3`"]);
    let d = tmp("badcell");
    let text = std::fs::read_to_string(run.join("log.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|c| c == "tau2").unwrap();
    let mut cells: Vec<&str> = lines[3].split(',').collect();
    cells[col] = "abc";
    lines[3] = cells.join(",");
    std::fs::write(d.join("log.csv"), lines.join("\n") + "\n").unwrap();
    check(
        &d,
        &[
            "log.csv",
            "line 4",
            "column `tau2`",
            "`abc` is not a number",
        ],
    );
}
