//! SVG figures of a walk, made with plotters (the seed paper's Figures 2-8 and
//! the solve time): rendered to strings, written to `DIR/plots/` and inlined
//! into `DIR/report.html`. Never opens a window.

use crate::plot_cmd::RunData;
use biped_model::{BipedModel, Vec5};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::{Path, PathBuf};
use walker_sim::LogRow;

/// File stems of every figure, in report order (`DIR/plots/NAME.svg`).
pub const FIGURE_NAMES: [&str; 7] = [
    "joint_angles",
    "hip_path",
    "tip_path",
    "tracking_error",
    "torques",
    "disturbance",
    "solve_time",
];

/// One rendered figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem (one of [`FIGURE_NAMES`]).
    pub name: &'static str,
    /// Title (also the heading in the report).
    pub title: String,
    /// The SVG document.
    pub svg: String,
}

/// A plotting failure (message of the plotters error).
#[derive(Debug)]
pub struct PlotError(pub String);

impl<E: std::error::Error> From<E> for PlotError {
    fn from(e: E) -> Self {
        Self(e.to_string())
    }
}

impl From<PlotError> for std::io::Error {
    fn from(e: PlotError) -> Self {
        std::io::Error::other(format!("plotting: {}", e.0))
    }
}

type Res<T> = Result<T, PlotError>;
type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// The runs of a comparison: the one with the observer feedback on and the
/// one without (either may be missing).
#[derive(Debug, Clone, Copy)]
pub struct Pair<'a> {
    /// Observer feedback on.
    pub with: Option<&'a RunData>,
    /// Observer feedback off.
    pub without: Option<&'a RunData>,
    /// The run the command was asked for (its limits are drawn).
    pub primary: &'a RunData,
}

impl<'a> Pair<'a> {
    /// Sort a primary run and an optional companion by their observer feedback.
    pub fn new(primary: &'a RunData, companion: Option<&'a RunData>) -> Self {
        let mut p = Self {
            with: None,
            without: None,
            primary,
        };
        for r in std::iter::once(primary).chain(companion) {
            let slot = if r.ndo() { &mut p.with } else { &mut p.without };
            if slot.is_none() {
                *slot = Some(r);
            }
        }
        p
    }

    /// The run that lasted longest (its reference and DSP intervals are
    /// drawn: they cover the whole plotted time).
    fn longest(&self) -> &'a RunData {
        let mut best = self.primary;
        for r in [self.with, self.without].into_iter().flatten() {
            if r.rows.last().map(|x| x.t) > best.rows.last().map(|x| x.t) {
                best = r;
            }
        }
        best
    }

    /// Runs in drawing order (without first, so the NDO run lies on top), with
    /// their colour and legend label.
    fn runs(&self) -> Vec<(&'a RunData, RGBColor, &'static str)> {
        let mut v = Vec::new();
        if let Some(r) = self.without {
            v.push((r, WITHOUT, "without NDO"));
        }
        if let Some(r) = self.with {
            v.push((r, WITH, "with NDO"));
        }
        v
    }
}

const WITH: RGBColor = RGBColor(31, 119, 180);
const WITHOUT: RGBColor = RGBColor(235, 120, 20);

/// A light tint of a run's colour, for that run's reference.
fn light(c: RGBColor) -> RGBColor {
    let mix = |v: u8| (f64::from(v) + 0.6 * (255.0 - f64::from(v))).round() as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}
const LIMIT: RGBColor = RGBColor(200, 30, 30);
const TRUTH: RGBColor = RGBColor(20, 20, 20);
const FONT: &str = "sans-serif";

const THETA_NAMES: [&str; 5] = [
    "θ1 stance shank",
    "θ2 stance thigh",
    "θ3 trunk",
    "θ4 swing thigh",
    "θ5 swing shank",
];
const TAU_NAMES: [&str; 5] = [
    "τ1 ankle",
    "τ2 stance knee",
    "τ3 stance hip",
    "τ4 swing hip",
    "τ5 swing knee",
];

/// A polyline set with one style.
#[derive(Clone)]
struct Trace {
    label: String,
    color: RGBColor,
    width: u32,
    dashed: bool,
    segs: Vec<Vec<(f64, f64)>>,
}

impl Trace {
    fn new(label: &str, color: RGBColor, width: u32, segs: Vec<Vec<(f64, f64)>>) -> Self {
        Self {
            label: label.to_string(),
            color,
            width,
            dashed: false,
            segs,
        }
    }
    fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
    fn legend(&self) -> Legend {
        Legend {
            label: self.label.clone(),
            color: self.color,
            width: self.width,
            dashed: self.dashed,
            band: false,
        }
    }
}

/// A legend entry of a figure.
#[derive(Clone)]
struct Legend {
    label: String,
    color: RGBColor,
    width: u32,
    dashed: bool,
    band: bool,
}

fn dsp_legend() -> Legend {
    Legend {
        label: "double support (DSP)".into(),
        color: RGBColor(90, 90, 90),
        width: 1,
        dashed: false,
        band: true,
    }
}

/// Polylines of `f(row)`, broken where the step (and so the labelling) changes.
fn by_step(rows: &[LogRow], f: impl Fn(&LogRow) -> (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut segs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut last = usize::MAX;
    for r in rows {
        let p = f(r);
        if !(p.0.is_finite() && p.1.is_finite()) {
            continue;
        }
        if r.step != last || segs.is_empty() {
            segs.push(Vec::new());
            last = r.step;
        }
        if let Some(s) = segs.last_mut() {
            s.push(p);
        }
    }
    segs
}

/// Intervals [t0, t1) where the run was in double support.
pub fn dsp_intervals(rows: &[LogRow]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    for (i, r) in rows.iter().enumerate() {
        let dsp = crate::output::is_dsp(r);
        match (dsp, start) {
            (true, None) => start = Some(r.t),
            (false, Some(s)) => {
                out.push((s, r.t));
                start = None;
            }
            _ => {}
        }
        if i + 1 == rows.len() {
            if let Some(s) = start {
                out.push((s, r.t));
            }
        }
    }
    out
}

/// A data range with 5 % padding (never empty).
fn padded(lo: f64, hi: f64) -> Range<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return -1.0..1.0;
    }
    let span = hi - lo;
    if span <= 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        let d = 1e-3_f64.max(lo.abs() * 0.05);
        return (lo - d)..(hi + d);
    }
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

/// The y range of the data, plus `include`. With `robust`, isolated peaks
/// (impacts) that would squash the rest are left outside and clipped.
/// Returns the range and whether anything is clipped.
fn y_range(ys: &[f64], include: &[f64], robust: bool) -> (Range<f64>, bool) {
    let mut s: Vec<f64> = ys.iter().copied().filter(|v| v.is_finite()).collect();
    if s.is_empty() {
        s.push(0.0);
    }
    s.sort_by(f64::total_cmp);
    let (mut lo, mut hi) = (s[0], s[s.len() - 1]);
    if robust && s.len() > 50 {
        let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
        let (a, b) = (q(0.002), q(0.998));
        if (b - a) < 0.5 * (hi - lo) {
            let m = 0.15 * (b - a).max(1e-9);
            lo = lo.max(a - m);
            hi = hi.min(b + m);
        }
    }
    for &v in include {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let r = padded(lo, hi);
    let clipped = ys
        .iter()
        .any(|&v| v.is_finite() && (v < r.start || v > r.end));
    (r, clipped)
}

/// Tick labels with as many decimals as the tick spacing needs, and no "-0".
fn tick_format(r: &Range<f64>, ticks: usize) -> impl Fn(&f64) -> String {
    let step = (r.end - r.start).abs() / ticks.max(1) as f64;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    } else {
        2
    };
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            "0".to_string()
        } else {
            s
        }
    }
}

/// One chart panel.
struct Panel {
    title: String,
    x_desc: String,
    y_desc: String,
    traces: Vec<Trace>,
    bands: Vec<(f64, f64)>,
    /// Values the y range must include (limit lines).
    include: Vec<f64>,
    robust: bool,
    zero_line: bool,
    /// Fixed x range (else from the data).
    x_range: Option<Range<f64>>,
    /// Start the y axis at zero.
    y_from_zero: bool,
}

impl Panel {
    fn new(title: impl Into<String>, x_desc: &str, y_desc: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            traces: Vec::new(),
            bands: Vec::new(),
            include: Vec::new(),
            robust: false,
            zero_line: false,
            x_range: None,
            y_from_zero: false,
        }
    }

    fn draw(&self, area: &Area) -> Res<()> {
        let pts = || self.traces.iter().flat_map(|t| t.segs.iter().flatten());
        let xr = self.x_range.clone().unwrap_or_else(|| {
            let (lo, hi) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
            if self.x_desc.starts_with("t ") {
                lo..hi.max(lo + 1e-3)
            } else {
                padded(lo, hi)
            }
        });
        let ys: Vec<f64> = pts().map(|p| p.1).collect();
        let mut include = self.include.clone();
        if self.y_from_zero {
            include.push(0.0);
        }
        let (mut yr, clipped) = y_range(&ys, &include, self.robust);
        if self.y_from_zero {
            yr.start = 0.0;
        }
        let title = if clipped {
            format!("{} (isolated peaks clipped)", self.title)
        } else {
            self.title.clone()
        };
        let mut chart = ChartBuilder::on(area)
            .margin(6)
            .margin_right(16)
            .caption(title, (FONT, 15))
            .x_label_area_size(34)
            .y_label_area_size(62)
            .build_cartesian_2d(xr.clone(), yr.clone())?;
        let (fx, fy) = (tick_format(&xr, 12), tick_format(&yr, 6));
        chart
            .configure_mesh()
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .light_line_style(RGBColor(242, 242, 242))
            .bold_line_style(RGBColor(218, 218, 218))
            .x_desc(self.x_desc.as_str())
            .y_desc(self.y_desc.as_str())
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .x_labels(12)
            .y_labels(6)
            .max_light_lines(4)
            .draw()?;
        let band_fill = RGBAColor(90, 90, 90, 0.10).filled();
        chart.draw_series(
            self.bands
                .iter()
                .filter(|(a, b)| *b > xr.start && *a < xr.end)
                .map(|&(a, b)| {
                    Rectangle::new(
                        [(a.max(xr.start), yr.start), (b.min(xr.end), yr.end)],
                        band_fill,
                    )
                }),
        )?;
        if self.zero_line && yr.start < 0.0 && yr.end > 0.0 {
            chart.draw_series(LineSeries::new(
                [(xr.start, 0.0), (xr.end, 0.0)],
                RGBColor(120, 120, 120).stroke_width(1),
            ))?;
        }
        let clamp = |p: &(f64, f64)| (p.0, p.1.clamp(yr.start, yr.end));
        for tr in &self.traces {
            let style = tr.color.stroke_width(tr.width);
            for seg in &tr.segs {
                let pts: Vec<(f64, f64)> = seg.iter().map(clamp).collect();
                if tr.dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 7, 5, style))?;
                } else {
                    chart.draw_series(LineSeries::new(pts, style))?;
                }
            }
        }
        Ok(())
    }
}

const LEGEND_ROW: u32 = 26;

fn text_w(s: &str) -> i32 {
    (s.chars().count() as f64 * 7.0).round() as i32
}

fn item_w(l: &Legend) -> i32 {
    36 + text_w(&l.label) + 26
}

/// Legend entries wrapped into rows that fit `width`.
fn legend_rows(items: &[Legend], width: u32) -> Vec<Vec<Legend>> {
    let mut rows: Vec<Vec<Legend>> = Vec::new();
    let mut used = 0;
    for l in items {
        let w = item_w(l);
        if rows.is_empty() || used + w > width as i32 - 16 {
            rows.push(Vec::new());
            used = 0;
        }
        used += w;
        if let Some(r) = rows.last_mut() {
            r.push(l.clone());
        }
    }
    rows
}

/// Draw centred legend rows.
fn draw_legend(area: &Area, rows: &[Vec<Legend>]) -> Res<()> {
    let (w, _) = area.dim_in_pixel();
    let font = TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    for (i, items) in rows.iter().enumerate() {
        let y = (i as u32 * LEGEND_ROW + LEGEND_ROW / 2) as i32;
        let total: i32 = items.iter().map(item_w).sum();
        let mut x = ((w as i32 - total) / 2).max(8);
        for l in items {
            let style = l.color.stroke_width(l.width.max(2));
            if l.band {
                area.draw(&Rectangle::new(
                    [(x, y - 7), (x + 28, y + 7)],
                    RGBAColor(90, 90, 90, 0.18).filled(),
                ))?;
            } else if l.dashed {
                for k in 0..3 {
                    let a = x + k * 10;
                    area.draw(&PathElement::new(vec![(a, y), (a + 6, y)], style))?;
                }
            } else {
                area.draw(&PathElement::new(vec![(x, y), (x + 28, y)], style))?;
            }
            area.draw(&Text::new(l.label.clone(), (x + 36, y), font.clone()))?;
            x += item_w(l);
        }
    }
    Ok(())
}

/// Render a figure of `rows × cols` panels under a title and a legend row.
fn render(
    title: &str,
    size: (u32, u32),
    legend: &[Legend],
    panels: &[Panel],
    cols: usize,
) -> Res<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)?;
        let body = root.titled(title, (FONT, 20))?;
        let rows = legend_rows(legend, size.0);
        let (leg, body) = body.split_vertically(rows.len() as u32 * LEGEND_ROW + 4);
        draw_legend(&leg, &rows)?;
        let grid_rows = panels.len().div_ceil(cols.max(1));
        let areas = body.split_evenly((grid_rows, cols.max(1)));
        for (p, a) in panels.iter().zip(areas.iter()) {
            p.draw(a)?;
        }
        root.present()?;
    }
    Ok(svg)
}

fn deg(v: f64) -> f64 {
    v.to_degrees()
}

/// World path of a joint point of the reference (nominal model, forward
/// kinematics of θ_ref from the row's stance foot).
fn reference_point(model: &BipedModel, r: &LogRow, hip: bool) -> (f64, f64) {
    let p = model.points(&Vec5::from(r.theta_ref));
    let q = if hip { p.hip } else { p.tip };
    (r.stance_foot_x + q[0], q[1])
}

/// Five stacked panels of a per-joint quantity.
fn five_panels(
    pair: &Pair,
    names: &[&str; 5],
    unit: &str,
    mut traces_of: impl FnMut(usize) -> Vec<Trace>,
    mut tweak: impl FnMut(usize, &mut Panel),
) -> Vec<Panel> {
    let bands = dsp_intervals(&pair.longest().rows);
    (0..5)
        .map(|k| {
            let mut p = Panel::new(
                names[k],
                "t [s]",
                format!(
                    "{} [{unit}]",
                    &names[k][..names[k].find(' ').unwrap_or(names[k].len())]
                ),
            );
            p.traces = traces_of(k);
            p.bands = bands.clone();
            tweak(k, &mut p);
            p
        })
        .collect()
}

const W: u32 = 1000;
const PANEL_H: u32 = 215;

fn stacked_size(n: u32) -> (u32, u32) {
    (W, 70 + n * PANEL_H)
}

fn legend_of(traces: &[Trace], bands: bool) -> Vec<Legend> {
    let mut v: Vec<Legend> = traces.iter().map(Trace::legend).collect();
    if bands {
        v.push(dsp_legend());
    }
    v
}

fn scenario_tag(pair: &Pair) -> String {
    format!("scenario {}", pair.primary.scenario.name)
}

/// Joint angles with the reference (seed Fig. 2-3). Each run is drawn over
/// its own reference (re-phased at that run's touchdowns, which differ when
/// the runs touch down at different times), a wide light line of the run's
/// colour.
fn joint_angles(pair: &Pair) -> Res<Figure> {
    let runs: Vec<(&[LogRow], RGBColor, &str)> = pair
        .runs()
        .into_iter()
        .map(|(run, c, l)| (run.rows.as_slice(), c, l))
        .collect();
    let trace_set = |k: usize| angle_traces(&runs, k);
    let panels = five_panels(pair, &THETA_NAMES, "deg", trace_set, |_, _| {});
    let title = format!("Joint angles and reference ({})", scenario_tag(pair));
    let legend = legend_of(&trace_set(0), true);
    Ok(Figure {
        name: "joint_angles",
        svg: render(&title, stacked_size(5), &legend, &panels, 1)?,
        title,
    })
}

/// The traces of joint `k`: each run's own reference (wide, light), then
/// each run's angles.
fn angle_traces(runs: &[(&[LogRow], RGBColor, &str)], k: usize) -> Vec<Trace> {
    let mut t = Vec::new();
    for &(rows, c, l) in runs {
        t.push(Trace::new(
            &format!("reference θ_ref ({l})"),
            light(c),
            5,
            by_step(rows, |r| (r.t, deg(r.theta_ref[k]))),
        ));
    }
    for &(rows, c, l) in runs {
        t.push(Trace::new(
            l,
            c,
            2,
            by_step(rows, |r| (r.t, deg(r.theta[k]))),
        ));
    }
    t
}

/// Hip or swing-tip world path (seed Fig. 4-5), each run over its own
/// (re-phased) reference.
fn path(pair: &Pair, hip: bool) -> Res<Figure> {
    let mut traces = Vec::new();
    if let Ok(m) = BipedModel::new(pair.primary.scenario.model) {
        for (run, c, l) in pair.runs() {
            traces.push(Trace::new(
                &format!("reference, FK of θ_ref ({l})"),
                light(c),
                5,
                by_step(&run.rows, |r| reference_point(&m, r, hip)),
            ));
        }
    }
    for (run, c, l) in pair.runs() {
        traces.push(Trace::new(
            l,
            c,
            2,
            by_step(&run.rows, |r| {
                let p = if hip { r.hip } else { r.tip };
                (p[0], p[1])
            }),
        ));
    }
    let (what, name) = if hip {
        ("Hip", "hip_path")
    } else {
        ("Swing-tip", "tip_path")
    };
    let mut p = Panel::new(format!("{what} path in the world frame"), "x [m]", "y [m]");
    p.traces = traces;
    let legend = legend_of(&p.traces, false);
    let title = format!("{what} path ({})", scenario_tag(pair));
    Ok(Figure {
        name,
        svg: render(&title, (W, 440), &legend, &[p], 1)?,
        title,
    })
}

/// θ − θ_ref (seed Fig. 6).
fn tracking_error(pair: &Pair) -> Res<Figure> {
    let runs = pair.runs();
    let trace_set = |k: usize| {
        runs.iter()
            .map(|&(run, c, l)| {
                let rms = run.rms_deg()[k];
                Trace::new(
                    &format!("{l} (RMS {rms:.3}°)"),
                    c,
                    2,
                    by_step(&run.rows, |r| (r.t, deg(r.theta[k] - r.theta_ref[k]))),
                )
            })
            .collect::<Vec<_>>()
    };
    let panels = five_panels(pair, &THETA_NAMES, "deg", trace_set, |k, p| {
        p.zero_line = true;
        p.y_desc = format!("θ{} − θ{}_ref [deg]", k + 1, k + 1);
        p.title = format!("{}: tracking error", THETA_NAMES[k]);
        if !runs.is_empty() {
            p.title += " — RMS ";
            p.title += &runs
                .iter()
                .map(|(r, _, l)| format!("{l} {:.3}°", r.rms_deg()[k]))
                .collect::<Vec<_>>()
                .join(", ");
        }
    });
    let legend: Vec<Legend> = runs
        .iter()
        .map(|&(r, c, l)| Legend {
            label: format!("{l} (RMS all joints {:.3}°)", r.rms_all_deg()),
            color: c,
            width: 2,
            dashed: false,
            band: false,
        })
        .chain([dsp_legend()])
        .collect();
    let title = format!("Tracking error θ − θ_ref ({})", scenario_tag(pair));
    Ok(Figure {
        name: "tracking_error",
        svg: render(&title, stacked_size(5), &legend, &panels, 1)?,
        title,
    })
}

/// Applied actuator torques with their limits (seed Fig. 7).
fn torques(pair: &Pair) -> Res<Figure> {
    let runs = pair.runs();
    let lim = pair.primary.scenario.controller.limits;
    let t_range = t_range(pair);
    let trace_set = |k: usize| {
        let mut v: Vec<Trace> = runs
            .iter()
            .map(|&(run, c, l)| Trace::new(l, c, 2, by_step(&run.rows, |r| (r.t, r.tau[k]))))
            .collect();
        for (b, name) in [(lim.tau_max[k], "limit"), (lim.tau_min[k], "limit")] {
            v.push(
                Trace::new(
                    name,
                    LIMIT,
                    1,
                    vec![vec![(t_range.start, b), (t_range.end, b)]],
                )
                .dashed(),
            );
        }
        v
    };
    let panels = five_panels(pair, &TAU_NAMES, "N m", trace_set, |k, p| {
        p.include = vec![lim.tau_min[k], lim.tau_max[k]];
        p.zero_line = true;
        p.title = format!("{} (applied, after saturation)", TAU_NAMES[k]);
    });
    let mut legend = legend_of(&trace_set(0), true);
    legend.remove(legend.len() - 2); // one "limit" entry
    let title = format!("Joint torques and limits ({})", scenario_tag(pair));
    Ok(Figure {
        name: "torques",
        svg: render(&title, stacked_size(5), &legend, &panels, 1)?,
        title,
    })
}

fn t_range(pair: &Pair) -> Range<f64> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (r, _, _) in pair.runs() {
        if let (Some(a), Some(b)) = (r.rows.first(), r.rows.last()) {
            lo = lo.min(a.t);
            hi = hi.max(b.t);
        }
    }
    if !(lo.is_finite() && hi > lo) {
        return 0.0..1.0;
    }
    lo..hi
}

/// Disturbance estimate against the true lumped disturbance (seed Fig. 8).
fn disturbance(pair: &Pair) -> Res<Figure> {
    let run = pair.with.unwrap_or(pair.primary);
    let trace_set = |k: usize| {
        vec![
            Trace::new(
                "true lumped disturbance T_d",
                TRUTH,
                3,
                by_step(&run.rows, |r| (r.t, r.td_true[k])),
            ),
            Trace::new(
                "NDO estimate T̂_d",
                WITH,
                2,
                by_step(&run.rows, |r| (r.t, r.td_hat[k])),
            ),
        ]
    };
    let names: [&str; 5] = std::array::from_fn(|k| match k {
        0 => "T_d1 (θ1 stance shank)",
        1 => "T_d2 (θ2 stance thigh)",
        2 => "T_d3 (θ3 trunk)",
        3 => "T_d4 (θ4 swing thigh)",
        _ => "T_d5 (θ5 swing shank)",
    });
    let panels = five_panels(pair, &names, "N m", trace_set, |_, p| {
        p.robust = true;
        p.zero_line = true;
    });
    let fb = if run.ndo() {
        match run.num("disturbance_estimate_rms_error_nm") {
            Some(e) => format!("observer fed back, SSP RMS error {e:.3} N m"),
            None => "observer fed back".into(),
        }
    } else {
        "observer not fed back".into()
    };
    let title = format!(
        "Generalized disturbance: estimate vs truth ({}, {fb})",
        scenario_tag(pair)
    );
    let legend = legend_of(&trace_set(0), true);
    Ok(Figure {
        name: "disturbance",
        svg: render(&title, stacked_size(5), &legend, &panels, 1)?,
        title,
    })
}

/// NMPC solve time per control tick.
fn solve_time(pair: &Pair) -> Res<Figure> {
    let mut p = Panel::new(
        "NMPC solve time per control tick",
        "t [s]",
        "solve time [ms]",
    );
    for (run, c, l) in pair.runs() {
        let [p50, p95, max] = run.solve_ms();
        p.traces.push(Trace::new(
            &format!("{l} (p50 {p50:.2}, p95 {p95:.2}, max {max:.2} ms)"),
            c,
            1,
            vec![run.rows.iter().map(|r| (r.t, r.solve_ms)).collect()],
        ));
    }
    let period = pair.primary.scenario.simulation.control_period * 1e3;
    let tr = t_range(pair);
    p.traces.push(
        Trace::new(
            &format!("control period {period:.0} ms"),
            LIMIT,
            1,
            vec![vec![(tr.start, period), (tr.end, period)]],
        )
        .dashed(),
    );
    p.bands = dsp_intervals(&pair.longest().rows);
    p.y_from_zero = true;
    p.include = vec![period];
    let legend = legend_of(&p.traces, true);
    let title = format!("Solve time ({})", scenario_tag(pair));
    Ok(Figure {
        name: "solve_time",
        svg: render(&title, (W, 420), &legend, &[p], 1)?,
        title,
    })
}

/// Render every figure (order of [`FIGURE_NAMES`]).
///
/// # Errors
/// A plotters failure.
pub fn render_all(pair: &Pair) -> Result<Vec<Figure>, PlotError> {
    let figures = vec![
        joint_angles(pair)?,
        path(pair, true)?,
        path(pair, false)?,
        tracking_error(pair)?,
        torques(pair)?,
        disturbance(pair)?,
        solve_time(pair)?,
    ];
    debug_assert!(figures.iter().map(|f| f.name).eq(FIGURE_NAMES));
    Ok(figures)
}

/// Write the figures to `dir/plots/NAME.svg`; returns the paths.
pub fn write_all(dir: &Path, figures: &[Figure]) -> std::io::Result<Vec<PathBuf>> {
    let d = dir.join("plots");
    std::fs::create_dir_all(&d)?;
    figures
        .iter()
        .map(|f| {
            let p = d.join(format!("{}.svg", f.name));
            std::fs::write(&p, &f.svg)?;
            Ok(p)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dsp_intervals_close_at_the_next_ssp_row_and_at_the_end() {
        let rows = crate::report::tests::synthetic_rows(&[true, true, false, false, true, true]);
        let iv = dsp_intervals(&rows);
        assert_eq!(iv, vec![(0.0, 0.02), (0.04, 0.05)]);
    }

    #[test]
    fn each_run_is_drawn_over_its_own_reference() {
        let a = crate::report::tests::synthetic_rows(&[true, false, false]);
        let mut b = a.clone();
        for (i, r) in b.iter_mut().enumerate() {
            // re-phased differently: another reference
            r.theta_ref[2] = 0.1 * (i as f64 + 1.0);
        }
        let runs = [
            (a.as_slice(), WITHOUT, "without NDO"),
            (b.as_slice(), WITH, "with NDO"),
        ];
        let t = angle_traces(&runs, 2);
        assert_eq!(t.len(), 4);
        let points = |tr: &Trace| tr.segs.concat();
        let expect = |rows: &[LogRow]| -> Vec<(f64, f64)> {
            rows.iter().map(|r| (r.t, deg(r.theta_ref[2]))).collect()
        };
        assert_eq!(points(&t[0]), expect(&a));
        assert_eq!(points(&t[1]), expect(&b));
        assert_ne!(points(&t[0]), points(&t[1]));
        assert!(t[0].label.contains("without") && t[1].label.contains("with NDO"));
    }

    #[test]
    fn tick_labels_have_no_negative_zero() {
        let f = tick_format(&(-0.2..0.3), 6);
        assert_eq!(f(&-0.0), "0");
        assert_eq!(f(&-1e-17), "0");
        assert_eq!(f(&0.05), "0.05");
        let f = tick_format(&(0.0..12.0), 12);
        assert_eq!(f(&2.0), "2");
    }

    #[test]
    fn robust_range_clips_an_isolated_peak_only() {
        let mut ys: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        let (r, clipped) = y_range(&ys, &[], true);
        assert!(!clipped && r.start < -0.99 && r.end > 0.99);
        ys[500] = 40.0;
        let (r, clipped) = y_range(&ys, &[], true);
        assert!(clipped && r.end < 2.0, "{r:?}");
        let (r, _) = y_range(&ys, &[-100.0, 100.0], true);
        assert!(r.start <= -100.0 && r.end >= 100.0);
    }
}
