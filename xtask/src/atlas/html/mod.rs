//! atlas.html: one self-contained page (inline SVG, a few lines of script,
//! no network resources). Success means status `completed`: every step
//! walked inside the contact conditions.
//!
//! - success-rate heat maps over each pair of axes, per backend and horizon:
//!   observer on, off, and their difference (on − off), side by side; a cell
//!   pools the runs of the other axes;
//! - the survivable-push boundary against push onset (when the atlas has a
//!   `plant.pushes[i].force[..]` and a `plant.pushes[i].start` axis): the
//!   largest force F such that every run with a force of the same sign and
//!   at most |F| succeeded;
//! - per axis, the success rate with its Wilson 95 % interval and the RMS
//!   tracking error of the completed runs;
//! - a click on a cell shows the `cargo xtask walk` commands that repeat its
//!   runs.
//!
//! Axes with at most 12 distinct values are binned by value; others (sampled
//! designs) into 8 equal bins; a categorical axis has one bin per literal.
//!
//! Components: `bins` (axis bins, Wilson intervals, number labels), `heat`
//! (the heat maps and their colours), `chart` (line charts: the one-axis
//! curves and the push boundary); this file the page and its tables.

mod bins;
mod chart;
mod heat;

pub(super) use bins::{short, wilson, Bins};
pub(super) use chart::{boundary_series, onset_label, push_axes};
pub(super) use heat::{diff_rgb, rate_rgb};

use super::spec::Resolved;
use super::table::Row;
use std::collections::BTreeMap;
use std::fmt::Write as _;

pub(super) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Backend and horizon of a row.
pub(super) type Config = (String, usize, usize);

pub(super) fn configs(rows: &[Row]) -> BTreeMap<Config, Vec<&Row>> {
    let mut m: BTreeMap<Config, Vec<&Row>> = BTreeMap::new();
    for r in rows {
        m.entry((r.backend.clone(), r.np, r.nc))
            .or_default()
            .push(r);
    }
    m
}

pub(super) fn rate_of(rows: &[&Row]) -> Option<f64> {
    (!rows.is_empty())
        .then(|| rows.iter().filter(|r| r.success()).count() as f64 / rows.len() as f64)
}

const STYLE: &str = "body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222}h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em}h3{font-size:1em}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}.row{display:flex;flex-wrap:wrap;gap:12px}svg text{font-size:11px}.t{font-weight:600}.yl{text-anchor:end}.xl{text-anchor:middle}.v{text-anchor:middle;font-size:10px}.an{fill:#555}.cell{cursor:pointer}.cell:hover rect{stroke:#000;stroke-width:2}#cmd{position:sticky;bottom:0;background:#f6f6f6;border:1px solid #bbb;padding:8px;white-space:pre-wrap;min-height:2em}.note{color:#666}";

const SCRIPT: &str = "document.addEventListener('click',function(e){var c=e.target.closest('[data-cmd]');if(c){document.getElementById('cmd').textContent=c.getAttribute('data-cmd');}});";

/// Per configuration and observer setting: runs, success, Wilson interval, median RMS.
/// Name, runs, completed, Wilson interval, errors, median RMS.
type SummaryRow = (String, usize, usize, (f64, f64), usize, f64);

fn summary_rows(rows: &[Row]) -> Vec<SummaryRow> {
    let mut out = Vec::new();
    for ((b, np, nc), rs) in configs(rows) {
        for ndo in [true, false] {
            let cell: Vec<&&Row> = rs.iter().filter(|r| r.ndo == ndo).collect();
            if cell.is_empty() {
                continue;
            }
            let k = cell.iter().filter(|r| r.success()).count();
            let errors = cell.iter().filter(|r| r.status == "error").count();
            let mut rms: Vec<f64> = cell
                .iter()
                .filter(|r| r.success())
                .map(|r| r.rms_deg)
                .collect();
            rms.sort_by(f64::total_cmp);
            let med = if rms.is_empty() {
                f64::NAN
            } else {
                rms[rms.len() / 2]
            };
            let name = format!("{b} {np}x{nc} NDO {}", if ndo { "on" } else { "off" });
            out.push((name, cell.len(), k, wilson(k, cell.len()), errors, med));
        }
    }
    out
}

/// The success table as Markdown (printed at the end of a run).
pub fn text_summary(res: &Resolved, rows: &[Row]) -> String {
    let mut s = format!(
        "atlas `{}`: {} of {} runs\n\n| configuration | runs | completed | rate [95 % CI] | errors | median RMS [deg] |\n|---|---|---|---|---|---|\n",
        res.spec.name,
        rows.len(),
        res.runs.len()
    );
    for (name, n, k, (lo, hi), e, med) in summary_rows(rows) {
        let _ = writeln!(
            s,
            "| {name} | {n} | {k} | {:.2} [{lo:.2}, {hi:.2}] | {e} | {med:.3} |",
            k as f64 / n as f64
        );
    }
    s
}

/// The page.
pub fn page(res: &Resolved, rows: &[Row]) -> String {
    let mut h = format!("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>atlas: {0}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>Robustness atlas: {0}</h1>\n<p>{1}</p>\n", esc(&res.spec.name), esc(&res.spec.description));
    let _ = write!(h, "<p>Base scenario <code>{}</code>; {} design points × {} settings = {} runs, {} in this table. Success = status <code>completed</code>. Click a cell for the <code>cargo xtask walk</code> commands that repeat its runs.</p>\n<table><tr><th>configuration</th><th>runs</th><th>completed</th><th>rate [95 % CI]</th><th>errors</th><th>median RMS [deg]</th></tr>", esc(&res.spec.scenario), res.points.len(), res.runs.len() / res.points.len().max(1), res.runs.len(), rows.len());
    for (name, n, k, (lo, hi), e, med) in summary_rows(rows) {
        let _ = write!(h, "<tr><td>{name}</td><td>{n}</td><td>{k}</td><td>{:.2} [{lo:.2}, {hi:.2}]</td><td>{e}</td><td>{}</td></tr>", k as f64 / n as f64, short(med));
    }
    h += "</table>\n";
    let d = res.spec.axes.len();
    for ((b, np, nc), rs) in configs(rows) {
        let _ = writeln!(h, "<h2>{b}, horizon {np}x{nc}</h2>");
        if let Some((f, o)) = push_axes(res) {
            h += "<h3>Survivable push against onset</h3>";
            h += &chart::boundary(res, &rs, f, o);
        }
        for i in 0..d {
            for j in i + 1..d.min(4) {
                let _ = writeln!(
                    h,
                    "<h3>Success rate over {} × {}</h3>",
                    esc(&res.spec.axes[i].path),
                    esc(&res.spec.axes[j].path)
                );
                h += &heat::pair_maps(res, &rs, i, Some(j));
            }
        }
        if d == 1 {
            let _ = writeln!(
                h,
                "<h3>Success rate along {}</h3>",
                esc(&res.spec.axes[0].path)
            );
            h += &heat::pair_maps(res, &rs, 0, None);
        }
        for i in 0..d {
            let _ = writeln!(h, "<h3>Along {}</h3>", esc(&res.spec.axes[i].path));
            h += &chart::axis_curves(res, &rs, i);
        }
    }
    h += "<pre id=\"cmd\">(click a cell)</pre>\n";
    let _ = writeln!(h, "<script>{SCRIPT}</script>\n</body>\n</html>");
    h
}
