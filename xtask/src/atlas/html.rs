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
//! designs) into 8 equal bins.

use super::spec::Resolved;
use super::table::Row;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Wilson score interval of k successes in n at 95 %.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z) = (n as f64, k as f64 / n as f64, 1.96f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// Bins of one axis.
pub(super) struct Bins {
    /// Representative value (the value, or the bin centre).
    pub(super) centres: Vec<f64>,
    /// Bin edges when binned by range.
    edges: Option<(f64, f64)>,
}

impl Bins {
    pub(super) fn new(values: impl Iterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        if v.len() <= 12 {
            return Self {
                centres: v,
                edges: None,
            };
        }
        let (lo, hi) = (v[0], v[v.len() - 1]);
        let w = (hi - lo) / 8.0;
        Self {
            centres: (0..8).map(|i| lo + w * (i as f64 + 0.5)).collect(),
            edges: Some((lo, hi)),
        }
    }
    pub(super) fn index(&self, x: f64) -> Option<usize> {
        match self.edges {
            None => self.centres.iter().position(|&c| c == x),
            Some((lo, hi)) => {
                let i = ((x - lo) / (hi - lo) * 8.0).floor();
                (i.is_finite()).then_some((i.max(0.0) as usize).min(7))
            }
        }
    }
    pub(super) fn label(&self, i: usize) -> String {
        short(self.centres[i])
    }
}

fn short(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{x:.2e}")
    } else {
        let s = format!("{x:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

fn esc(s: &str) -> String {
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

fn rate_colour(r: f64) -> String {
    let c = rate_rgb(r);
    format!("rgb({},{},{})", c[0], c[1], c[2])
}

/// red (0) - yellow (0.5) - green (1)
pub(super) fn rate_rgb(r: f64) -> [u8; 3] {
    let lerp = |a: [f64; 3], b: [f64; 3], t: f64| {
        [0, 1, 2].map(|i| (a[i] + (b[i] - a[i]) * t).round() as u8)
    };
    let (red, yel, grn) = (
        [215.0, 48.0, 39.0],
        [254.0, 224.0, 139.0],
        [26.0, 152.0, 80.0],
    );
    if r < 0.5 {
        lerp(red, yel, r * 2.0)
    } else {
        lerp(yel, grn, r * 2.0 - 1.0)
    }
}

fn diff_colour(d: f64) -> String {
    let m = diff_rgb(d);
    format!("rgb({},{},{})", m[0], m[1], m[2])
}

/// blue: the observer helps; red: it hurts; white: no difference
pub(super) fn diff_rgb(d: f64) -> [u8; 3] {
    let t = d.clamp(-1.0, 1.0).abs();
    let c = if d >= 0.0 {
        [33.0, 102.0, 172.0]
    } else {
        [178.0, 24.0, 43.0]
    };
    [0, 1, 2].map(|i| (255.0 + (c[i] - 255.0) * t).round() as u8)
}

/// Commands of a cell's runs, for its `data-cmd`.
fn cell_cmds(res: &Resolved, runs: &[&Row]) -> String {
    let mut s = String::new();
    for r in runs.iter().take(6) {
        if let Some(run) = res.runs.get(r.index) {
            let _ = writeln!(
                s,
                "# run {} ({}, {}): {}",
                r.index,
                if r.ndo { "NDO on" } else { "NDO off" },
                r.status,
                r.fall_cause
            );
            let _ = writeln!(s, "{}", res.walk_command(run));
        }
    }
    if runs.len() > 6 {
        let _ = writeln!(
            s,
            "# … and {} more runs in this cell (atlas.csv)",
            runs.len() - 6
        );
    }
    esc(&s)
}

/// One heat map: `cell(ix, iy)` gives (value in [0,1] or [-1,1], label, runs).
#[allow(clippy::too_many_arguments)]
fn heat_map<'a>(
    res: &Resolved,
    title: &str,
    bx: &Bins,
    by: &Bins,
    xname: &str,
    yname: &str,
    diff: bool,
    cell: &dyn Fn(usize, usize) -> Option<(f64, String, Vec<&'a Row>)>,
) -> String {
    let (cw, ch, left, top) = (44.0, 26.0, 70.0, 28.0);
    let (w, h) = (
        left + cw * bx.centres.len() as f64 + 10.0,
        top + ch * by.centres.len() as f64 + 44.0,
    );
    let mut s = format!("<svg class=\"map\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\"><text x=\"{left}\" y=\"16\" class=\"t\">{}</text>", esc(title));
    for iy in 0..by.centres.len() {
        // y grows upward
        let y = top + ch * (by.centres.len() - 1 - iy) as f64;
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" class=\"yl\">{}</text>",
            left - 4.0,
            y + ch * 0.65,
            by.label(iy)
        );
        for ix in 0..bx.centres.len() {
            let x = left + cw * ix as f64;
            match cell(ix, iy) {
                Some((v, label, runs)) => {
                    let fill = if diff { diff_colour(v) } else { rate_colour(v) };
                    let _ = write!(s, "<g class=\"cell\" data-cmd=\"{}\"><rect x=\"{x}\" y=\"{y}\" width=\"{cw}\" height=\"{ch}\" fill=\"{fill}\"/><text x=\"{}\" y=\"{}\" class=\"v\">{label}</text></g>", cell_cmds(res, &runs), x + cw / 2.0, y + ch * 0.65);
                }
                None => {
                    let _ = write!(
                        s,
                        "<rect x=\"{x}\" y=\"{y}\" width=\"{cw}\" height=\"{ch}\" fill=\"#eee\"/>"
                    );
                }
            }
        }
    }
    let yb = top + ch * by.centres.len() as f64;
    for ix in 0..bx.centres.len() {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" class=\"xl\">{}</text>",
            left + cw * (ix as f64 + 0.5),
            yb + 14.0,
            bx.label(ix)
        );
    }
    let _ = write!(
        s,
        "<text x=\"{left}\" y=\"{}\" class=\"an\">x: {} · y: {}</text></svg>",
        yb + 34.0,
        esc(xname),
        esc(yname)
    );
    s
}

pub(super) fn rate_of(rows: &[&Row]) -> Option<f64> {
    (!rows.is_empty())
        .then(|| rows.iter().filter(|r| r.success()).count() as f64 / rows.len() as f64)
}

/// The three maps (on, off, on − off) of one axis pair and configuration.
fn pair_maps(res: &Resolved, rows: &[&Row], i: usize, j: usize) -> String {
    let names = res.axis_names();
    let bx = Bins::new(rows.iter().map(|r| r.values[i]));
    let by = Bins::new(rows.iter().map(|r| r.values[j]));
    let mut grid: BTreeMap<(usize, usize, bool), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        if let (Some(a), Some(b)) = (bx.index(r.values[i]), by.index(r.values[j])) {
            grid.entry((a, b, r.ndo)).or_default().push(r);
        }
    }
    let mut s = String::from("<div class=\"row\">");
    let present = |ndo: bool| rows.iter().any(|r| r.ndo == ndo);
    for ndo in [true, false].into_iter().filter(|&n| present(n)) {
        let title = format!("success rate, NDO {}", if ndo { "on" } else { "off" });
        let cell = |a: usize, b: usize| {
            let runs = grid.get(&(a, b, ndo))?;
            let r = rate_of(runs)?;
            Some((r, format!("{:.0}", 100.0 * r), runs.clone()))
        };
        s += &heat_map(res, &title, &bx, &by, &names[i], &names[j], false, &cell);
    }
    let cell = |a: usize, b: usize| {
        let on = grid.get(&(a, b, true))?;
        let off = grid.get(&(a, b, false))?;
        let d = rate_of(on)? - rate_of(off)?;
        let both: Vec<&Row> = on.iter().chain(off.iter()).copied().collect();
        Some((d, format!("{:+.0}", 100.0 * d), both))
    };
    if !(present(true) && present(false)) {
        return s + "</div>";
    }
    s += &heat_map(
        res,
        "on − off [points]",
        &bx,
        &by,
        &names[i],
        &names[j],
        true,
        &cell,
    );
    s + "</div>"
}

/// A series of a line chart: name, colour, points (x, y, optional interval).
pub(super) type Series = (String, &'static str, Vec<(f64, f64, Option<(f64, f64)>)>);

fn chart(title: &str, xname: &str, yname: &str, series: &[Series], y01: bool) -> String {
    let (w, h, l, r, t, b) = (380.0, 230.0, 56.0, 12.0, 26.0, 44.0);
    let pts = series.iter().flat_map(|s| s.2.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y, ci) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        let (lo, hi) = ci.unwrap_or((y, y));
        y0 = y0.min(lo.min(y));
        y1 = y1.max(hi.max(y));
    }
    if y01 {
        (y0, y1) = (0.0, 1.0);
    }
    if !x0.is_finite() || !y0.is_finite() {
        return format!("<p class=\"note\">{}: no data</p>", esc(title));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let px = |x: f64| l + (w - l - r) * (x - x0) / (x1 - x0);
    let py = |y: f64| h - b - (h - t - b) * (y - y0) / (y1 - y0);
    let mut s = format!("<svg class=\"chart\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\"><text x=\"{l}\" y=\"16\" class=\"t\">{}</text>", esc(title));
    let _ = write!(
        s,
        "<rect x=\"{l}\" y=\"{t}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>",
        w - l - r,
        h - t - b
    );
    for k in 0..=4 {
        let (xv, yv) = (
            x0 + (x1 - x0) * k as f64 / 4.0,
            y0 + (y1 - y0) * k as f64 / 4.0,
        );
        let _ = write!(s, "<text x=\"{}\" y=\"{}\" class=\"xl\">{}</text><text x=\"{}\" y=\"{}\" class=\"yl\">{}</text>", px(xv), h - b + 14.0, short(xv), l - 4.0, py(yv) + 4.0, short(yv));
    }
    let _ = write!(s, "<text x=\"{l}\" y=\"{}\" class=\"an\">{}</text><text x=\"8\" y=\"{}\" class=\"an\" transform=\"rotate(-90 8 {})\">{}</text>", h - 8.0, esc(xname), h / 2.0, h / 2.0, esc(yname));
    for (k, (name, colour, p)) in series.iter().enumerate() {
        let line: Vec<String> = p
            .iter()
            .map(|&(x, y, _)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect();
        let _ = write!(
            s,
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>",
            line.join(" ")
        );
        for &(x, y, ci) in p {
            if let Some((lo, hi)) = ci {
                let _ = write!(s, "<line x1=\"{0:.1}\" x2=\"{0:.1}\" y1=\"{1:.1}\" y2=\"{2:.1}\" stroke=\"{colour}\"/>", px(x), py(lo), py(hi));
            }
            let _ = write!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\" fill=\"{colour}\"/>",
                px(x),
                py(y)
            );
        }
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" fill=\"{colour}\" class=\"lg\">{}</text>",
            l + 8.0,
            t + 14.0 + 14.0 * k as f64,
            esc(name)
        );
    }
    s + "</svg>"
}

pub(super) const ON: &str = "#2166ac";
pub(super) const OFF: &str = "#e08214";

/// Success rate (Wilson) and RMS of the completed runs along axis `i`.
fn axis_curves(res: &Resolved, rows: &[&Row], i: usize) -> String {
    let name = &res.axis_names()[i];
    let bins = Bins::new(rows.iter().map(|r| r.values[i]));
    let mut rate: Vec<Series> = Vec::new();
    let mut rms: Vec<Series> = Vec::new();
    for (ndo, colour) in [(true, ON), (false, OFF)] {
        let mut pr = Vec::new();
        let mut pm = Vec::new();
        for (b, &x) in bins.centres.iter().enumerate() {
            let cell: Vec<&&Row> = rows
                .iter()
                .filter(|r| r.ndo == ndo && bins.index(r.values[i]) == Some(b))
                .collect();
            if cell.is_empty() {
                continue;
            }
            let k = cell.iter().filter(|r| r.success()).count();
            pr.push((x, k as f64 / cell.len() as f64, Some(wilson(k, cell.len()))));
            let ok: Vec<f64> = cell
                .iter()
                .filter(|r| r.success() && r.rms_deg.is_finite())
                .map(|r| r.rms_deg)
                .collect();
            if !ok.is_empty() {
                pm.push((x, ok.iter().sum::<f64>() / ok.len() as f64, None));
            }
        }
        let label = format!("NDO {}", if ndo { "on" } else { "off" });
        if !pr.is_empty() {
            rate.push((label.clone(), colour, pr));
        }
        if !pm.is_empty() {
            rms.push((label, colour, pm));
        }
    }
    format!(
        "<div class=\"row\">{}{}</div>",
        chart("success rate (Wilson 95 %)", name, "rate", &rate, true),
        chart(
            "RMS tracking error of completed runs",
            name,
            "deg",
            &rms,
            false
        )
    )
}

/// Indices of the push-force and push-onset axes, when the atlas has both.
pub(super) fn push_axes(res: &Resolved) -> Option<(usize, usize)> {
    let n = res.axis_names();
    let f = n
        .iter()
        .position(|p| p.starts_with("plant.pushes[") && p.contains(".force"))?;
    let o = n
        .iter()
        .position(|p| p.starts_with("plant.pushes[") && p.ends_with(".start"))?;
    Some((f, o))
}

/// The survivable push at each onset: per sign, the largest |F| below which
/// every run succeeded.
fn boundary(res: &Resolved, rows: &[&Row], f: usize, o: usize) -> String {
    let series = boundary_series(rows, f, o);
    let n = res.axis_names();
    chart(
        "survivable push: largest force with every run walking",
        &onset_label(res, o),
        &n[f],
        &series,
        false,
    )
}

/// The label of the onset axis `o`.
pub(super) fn onset_label(res: &Resolved, o: usize) -> String {
    let n = res.axis_names();
    match res.spec.axes[o].of_step {
        Some(k) => format!("{} (fraction of step {k})", n[o]),
        None => n[o].clone(),
    }
}

/// The boundary's series: per observer setting and force sign, the largest
/// force held at each onset.
pub(super) fn boundary_series(rows: &[&Row], f: usize, o: usize) -> Vec<Series> {
    let bf = Bins::new(rows.iter().map(|r| r.values[f]));
    let bo = Bins::new(rows.iter().map(|r| r.values[o]));
    let mut series: Vec<Series> = Vec::new();
    for (ndo, colour) in [(true, ON), (false, OFF)] {
        for sign in [1.0, -1.0] {
            let mut p = Vec::new();
            for (b, &onset) in bo.centres.iter().enumerate() {
                let mut forces: Vec<(usize, f64)> = bf
                    .centres
                    .iter()
                    .copied()
                    .enumerate()
                    .filter(|(_, v)| v * sign >= 0.0)
                    .collect();
                forces.sort_by(|a, b| (a.1 * sign).total_cmp(&(b.1 * sign)));
                let mut held = None;
                for (fi, fv) in forces {
                    let cell: Vec<&&Row> = rows
                        .iter()
                        .filter(|r| {
                            r.ndo == ndo
                                && bo.index(r.values[o]) == Some(b)
                                && bf.index(r.values[f]) == Some(fi)
                        })
                        .collect();
                    if cell.is_empty() {
                        continue;
                    }
                    if cell.iter().all(|r| r.success()) {
                        held = Some(fv)
                    } else {
                        break;
                    }
                }
                if let Some(v) = held {
                    p.push((onset, v, None));
                }
            }
            if p.iter().any(|q| q.1 != 0.0) {
                let dir = if sign > 0.0 { "+" } else { "−" };
                series.push((
                    format!("NDO {} ({dir})", if ndo { "on" } else { "off" }),
                    colour,
                    p,
                ));
            }
        }
    }
    series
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
            h += &boundary(res, &rs, f, o);
        }
        for i in 0..d {
            for j in i + 1..d.min(4) {
                let _ = writeln!(
                    h,
                    "<h3>Success rate over {} × {}</h3>",
                    esc(&res.spec.axes[i].path),
                    esc(&res.spec.axes[j].path)
                );
                h += &pair_maps(res, &rs, i, j);
            }
        }
        for i in 0..d {
            let _ = writeln!(h, "<h3>Along {}</h3>", esc(&res.spec.axes[i].path));
            h += &axis_curves(res, &rs, i);
        }
    }
    h += "<pre id=\"cmd\">(click a cell)</pre>\n";
    let _ = writeln!(h, "<script>{SCRIPT}</script>\n</body>\n</html>");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_formula_at_known_points() {
        // 0 of 10: [0, 0.2775]; 10 of 10: [0.7225, 1]; 5 of 10: [0.2366, 0.7634]
        let (lo, hi) = wilson(0, 10);
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson(10, 10);
        assert!(
            (lo - 0.7225).abs() < 1e-4 && (hi - 1.0).abs() < 1e-12,
            "{lo}"
        );
        let (lo, hi) = wilson(5, 10);
        assert!(
            (lo - 0.2366).abs() < 1e-4 && (hi - 0.7634).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn bins_keep_few_values_and_range_many() {
        let b = Bins::new([3.0, 1.0, 2.0, 1.0].into_iter());
        assert_eq!(b.centres, [1.0, 2.0, 3.0]);
        assert_eq!(b.index(2.0), Some(1));
        assert_eq!(b.index(2.5), None);
        let b = Bins::new((0..100).map(|i| i as f64));
        assert_eq!(b.centres.len(), 8);
        assert_eq!(b.index(0.0), Some(0));
        assert_eq!(b.index(99.0), Some(7));
        assert_eq!(b.index(50.0), Some(4));
    }
}
