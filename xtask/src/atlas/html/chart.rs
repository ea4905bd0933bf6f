//! The line charts of atlas.html: per axis the success rate with its Wilson
//! interval and the RMS error of the completed runs, and the survivable push
//! against its onset.

use super::super::spec::Resolved;
use super::super::table::Row;
use super::{esc, short, wilson, Bins};
use std::fmt::Write as _;

/// A series of a line chart: name, colour, points (x, y, optional interval).
pub(in crate::atlas) type Series = (String, &'static str, Vec<(f64, f64, Option<(f64, f64)>)>);

/// The x and y ranges of a chart's data, or `None` without data; a
/// categorical x (`ticks`: its literals at 0, 1, …) spans every literal.
fn ranges(series: &[Series], y01: bool, ticks: Option<&[String]>) -> Option<[f64; 4]> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y, ci) in series.iter().flat_map(|s| s.2.iter()) {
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
        return None;
    }
    if let Some(t) = ticks {
        (x0, x1) = (-0.5, t.len() as f64 - 0.5);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    Some([x0, x1, y0, y1])
}

/// A line chart (points with optional intervals). With `ticks` the x axis
/// is categorical: a labelled tick per literal, points not joined.
fn chart(
    title: &str,
    (xname, yname): (&str, &str),
    series: &[Series],
    y01: bool,
    ticks: Option<&[String]>,
) -> String {
    let (w, h, l, r, t, b) = (380.0, 230.0, 56.0, 12.0, 26.0, 44.0);
    let Some([x0, x1, y0, y1]) = ranges(series, y01, ticks) else {
        return format!("<p class=\"note\">{}: no data</p>", esc(title));
    };
    let px = |x: f64| l + (w - l - r) * (x - x0) / (x1 - x0);
    let py = |y: f64| h - b - (h - t - b) * (y - y0) / (y1 - y0);
    let mut s = format!("<svg class=\"chart\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\"><text x=\"{l}\" y=\"16\" class=\"t\">{}</text>", esc(title));
    let _ = write!(
        s,
        "<rect x=\"{l}\" y=\"{t}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>",
        w - l - r,
        h - t - b
    );
    let xticks: Vec<(f64, String)> = match ticks {
        Some(lits) => lits
            .iter()
            .enumerate()
            .map(|(k, n)| (k as f64, esc(n)))
            .collect(),
        None => (0..=4)
            .map(|k| x0 + (x1 - x0) * k as f64 / 4.0)
            .map(|x| (x, short(x)))
            .collect(),
    };
    for (xv, label) in xticks {
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" class=\"xl\">{label}</text>",
            px(xv),
            h - b + 14.0
        );
    }
    for k in 0..=4 {
        let yv = y0 + (y1 - y0) * k as f64 / 4.0;
        let _ = write!(
            s,
            "<text x=\"{}\" y=\"{}\" class=\"yl\">{}</text>",
            l - 4.0,
            py(yv) + 4.0,
            short(yv)
        );
    }
    let _ = write!(s, "<text x=\"{l}\" y=\"{}\" class=\"an\">{}</text><text x=\"8\" y=\"{}\" class=\"an\" transform=\"rotate(-90 8 {})\">{}</text>", h - 8.0, esc(xname), h / 2.0, h / 2.0, esc(yname));
    for (k, (name, colour, p)) in series.iter().enumerate() {
        if ticks.is_none() {
            let line: Vec<String> = p
                .iter()
                .map(|&(x, y, _)| format!("{:.1},{:.1}", px(x), py(y)))
                .collect();
            let _ = write!(
                s,
                "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>",
                line.join(" ")
            );
        }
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

pub(in crate::atlas) const ON: &str = "#2166ac";
pub(in crate::atlas) const OFF: &str = "#e08214";

/// Success rate (Wilson) and RMS of the completed runs along axis `i`.
pub(in crate::atlas) fn axis_curves(res: &Resolved, rows: &[&Row], i: usize) -> String {
    let name = &res.axis_names()[i];
    let bins = Bins::of_axis(res, rows, i);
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
        chart(
            "success rate (Wilson 95 %)",
            (name, "rate"),
            &rate,
            true,
            bins.labels()
        ),
        chart(
            "RMS tracking error of completed runs",
            (name, "deg"),
            &rms,
            false,
            bins.labels()
        )
    )
}

/// Indices of the push-force and push-onset axes, when the atlas has both.
pub(in crate::atlas) fn push_axes(res: &Resolved) -> Option<(usize, usize)> {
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
pub(in crate::atlas) fn boundary(res: &Resolved, rows: &[&Row], f: usize, o: usize) -> String {
    let series = boundary_series(rows, f, o);
    let n = res.axis_names();
    chart(
        "survivable push: largest force with every run walking",
        (&onset_label(res, o), &n[f]),
        &series,
        false,
        None,
    )
}

/// The label of the onset axis `o`.
pub(in crate::atlas) fn onset_label(res: &Resolved, o: usize) -> String {
    let n = res.axis_names();
    match res.spec.axes[o].of_step {
        Some(k) => format!("{} (fraction of step {k})", n[o]),
        None => n[o].clone(),
    }
}

/// The boundary's series: per observer setting and force sign, the largest
/// force held at each onset.
pub(in crate::atlas) fn boundary_series(rows: &[&Row], f: usize, o: usize) -> Vec<Series> {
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
