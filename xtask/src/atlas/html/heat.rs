//! The success-rate heat maps of atlas.html (NDO on, off, on − off) with
//! their colours and the `walk` commands of a cell.

use super::super::spec::Resolved;
use super::super::table::Row;
use super::{esc, rate_of, Bins};
use std::collections::BTreeMap;
use std::fmt::Write as _;

fn rate_colour(r: f64) -> String {
    let c = rate_rgb(r);
    format!("rgb({},{},{})", c[0], c[1], c[2])
}

/// red (0) - yellow (0.5) - green (1)
pub(in crate::atlas) fn rate_rgb(r: f64) -> [u8; 3] {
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
pub(in crate::atlas) fn diff_rgb(d: f64) -> [u8; 3] {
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

/// The three maps (on, off, on − off) of one axis pair and configuration;
/// with `j = None` one row of cells along axis `i` (an atlas of one axis,
/// whose cells then still give their `walk` commands).
pub(in crate::atlas) fn pair_maps(
    res: &Resolved,
    rows: &[&Row],
    i: usize,
    j: Option<usize>,
) -> String {
    let names = res.axis_names();
    let bx = Bins::of_axis(res, rows, i);
    let by = j.map_or_else(Bins::single, |j| Bins::of_axis(res, rows, j));
    let yname = j.map_or("", |j| names[j].as_str());
    let mut grid: BTreeMap<(usize, usize, bool), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        let y = j.map_or(0.0, |j| r.values[j]);
        if let (Some(a), Some(b)) = (bx.index(r.values[i]), by.index(y)) {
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
        s += &heat_map(res, &title, &bx, &by, &names[i], yname, false, &cell);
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
        yname,
        true,
        &cell,
    );
    s + "</div>"
}
