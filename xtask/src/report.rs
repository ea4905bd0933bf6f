//! `DIR/report.html`: one self-contained page per walk (summary, the figures
//! inlined, an animation of the stick figure). No network resources.

use crate::plot_cmd::RunData;
use crate::plots::{self, Figure, Pair};
use biped_model::{BipedModel, Vec5};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use walker_sim::RunResult;

/// Most frames embedded in the page.
pub const MAX_FRAMES: usize = 1500;

/// Columns of one animation frame (world frame, metres).
pub const FRAME_COLUMNS: [&str; 14] = [
    "t", "step", "dsp", "foot_x", "knee1_x", "knee1_y", "hip_x", "hip_y", "top_x", "top_y",
    "knee2_x", "knee2_y", "tip_x", "tip_y",
];

/// Stick-figure frames of a run: joint points of the plant (its own
/// parameters) from each row's θ and stance foot, decimated to at most
/// [`MAX_FRAMES`] (first and last row kept).
///
/// # Errors
/// The plant parameters are invalid.
pub fn frames(r: &RunData) -> std::io::Result<Vec<[f64; 14]>> {
    let model = BipedModel::new(r.scenario.plant_params())
        .map_err(|e| std::io::Error::other(format!("plant model: {e}")))?;
    let n = r.rows.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let stride = n.div_ceil(MAX_FRAMES).max(1);
    let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
    if idx.last() != Some(&(n - 1)) {
        if idx.len() >= MAX_FRAMES {
            idx.pop();
        }
        idx.push(n - 1);
    }
    Ok(idx
        .into_iter()
        .map(|i| {
            let row = &r.rows[i];
            let p = model.points(&Vec5::from(row.theta));
            let x0 = row.stance_foot_x;
            [
                row.t,
                row.step as f64,
                if crate::output::is_dsp(row) { 1.0 } else { 0.0 },
                x0,
                x0 + p.knee1[0],
                p.knee1[1],
                x0 + p.hip[0],
                p.hip[1],
                x0 + p.top[0],
                p.top[1],
                x0 + p.knee2[0],
                p.knee2[1],
                x0 + p.tip[0],
                p.tip[1],
            ]
        })
        .collect())
}

/// A number rounded to 4 decimals, shortest form (`0.1`, `-0.0123`, `3`).
fn num4(v: f64) -> String {
    if !v.is_finite() {
        return "null".into();
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// Frames as a compact JSON array of arrays.
pub fn frames_json(frames: &[[f64; 14]]) -> String {
    let mut s = String::with_capacity(frames.len() * 90);
    s.push('[');
    for (i, f) in frames.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push('[');
        for (j, v) in f.iter().enumerate() {
            if j > 0 {
                s.push(',');
            }
            s.push_str(&num4(*v));
        }
        s.push(']');
    }
    s.push(']');
    s
}

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

fn f3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "n/a".into()
    }
}

fn list(v: &[f64; 5], digits: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.digits$}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// An SVG document as an inline HTML element (no XML namespace URL: HTML
/// parsers put `<svg>` in the SVG namespace by themselves).
fn inline_svg(svg: &str) -> String {
    let s = svg.replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1);
    let s = s.trim_start();
    match s.strip_prefix("<?xml") {
        Some(rest) => rest
            .find("?>")
            .map(|i| rest[i + 2..].trim_start().to_string())
            .unwrap_or_default(),
        None => s.to_string(),
    }
}

fn ndo_label(s: &RunData) -> &'static str {
    if s.ndo() {
        "with NDO"
    } else {
        "without NDO"
    }
}

/// A summary field formatted by `f`, or "—" when the summary lacks it
/// (another simulator's summary.json).
fn or_dash(s: &RunData, path: &str, f: impl Fn(f64) -> String) -> String {
    s.num(path).map(f).unwrap_or_else(|| "—".into())
}

/// A text summary field (escaped), or "—".
fn text(s: &RunData, path: &str) -> String {
    s.field(path)
        .and_then(serde_json::Value::as_str)
        .map(esc)
        .unwrap_or_else(|| "—".into())
}

/// A 5-vector summary field, or "—".
fn list_of(s: &RunData, path: &str, digits: usize) -> String {
    let v: Option<Vec<f64>> = s
        .field(path)
        .and_then(|v| v.as_array())
        .and_then(|a| a.iter().map(serde_json::Value::as_f64).collect());
    match v {
        Some(v) if v.len() == 5 => list(&std::array::from_fn(|k| v[k]), digits),
        _ => "—".into(),
    }
}

/// Two or three summary fields joined by " / " (each "—" when missing).
fn slash(s: &RunData, paths: &[&str], f: impl Fn(f64) -> String) -> String {
    paths
        .iter()
        .map(|p| or_dash(s, p, &f))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn int(v: f64) -> String {
    format!("{v}")
}

/// The summary table: the run, and the companion if there is one.
fn summary_table(primary: &RunData, companion: Option<&RunData>) -> String {
    let runs: Vec<&RunData> = std::iter::once(primary).chain(companion).collect();
    let lim = primary.scenario.controller.limits;
    let mut h = String::from("<table class=\"summary\"><tr><th>quantity</th>");
    for (i, s) in runs.iter().enumerate() {
        let _ = write!(
            h,
            "<th>{}{}</th>",
            ndo_label(s),
            if i == 0 {
                " (this run)"
            } else {
                " (companion)"
            }
        );
    }
    h.push_str("</tr>\n");
    let mut row = |name: &str, f: &dyn Fn(&RunData) -> String| {
        let _ = write!(h, "<tr><th>{}</th>", esc(name));
        for s in &runs {
            let _ = write!(h, "<td class=\"n\">{}</td>", f(s));
        }
        h.push_str("</tr>\n");
    };
    row("status", &|s| {
        let st = text(s, "status");
        format!("<span class=\"st-{st}\">{st}</span>")
    });
    if runs.iter().any(|s| s.field("cause").is_some()) {
        row("why it is not completed", &|s| {
            format!("<div class=\"wrap st-bad\">{}</div>", text(s, "cause"))
        });
    }
    row("steps completed / planned", &|s| {
        slash(s, &["steps_completed", "steps_planned"], int)
    });
    row("simulated time [s]", &|s| {
        or_dash(s, "sim_time_s", |v| format!("{v:.2}"))
    });
    row("RMS tracking error, all joints [deg]", &|s| {
        format!("<b>{}</b>", f3(s.rms_all_deg()))
    });
    row("RMS tracking error θ1…θ5 [deg]", &|s| {
        list(&s.rms_deg(), 3)
    });
    row("max tracking error [deg]", &|s| {
        or_dash(s, "max_tracking_error_deg", f3)
    });
    row(
        "RMS / max error against the nominal schedule (before re-phasing) [deg]",
        &|s| {
            slash(
                s,
                &[
                    "rms_tracking_error_nominal_deg_all",
                    "max_tracking_error_nominal_deg",
                ],
                f3,
            )
        },
    );
    row("touchdown timing error |Δt| mean / max [ms]", &|s| {
        slash(
            s,
            &[
                "touchdown_timing_error_ms.mean_abs",
                "touchdown_timing_error_ms.max_abs",
            ],
            |v| format!("{v:.1}"),
        )
    });
    row("step length error |Δx| mean / max [m]", &|s| {
        slash(
            s,
            &[
                "step_length_error_m.mean_abs",
                "step_length_error_m.max_abs",
            ],
            |v| format!("{v:.4}"),
        )
    });
    row("re-phasing failures", &|s| {
        or_dash(s, "rephase_failures", int)
    });
    row("peak |τ1…τ5| [N m]", &|s| {
        list_of(s, "peak_torque_nm", 1)
    });
    row("torque limits τ1…τ5 [N m]", &|_| {
        (0..5)
            .map(|k| format!("±{:.0}", lim.tau_max[k].abs().max(lim.tau_min[k].abs())))
            .collect::<Vec<_>>()
            .join(" / ")
    });
    row("plant steps with a saturated actuator", &|s| {
        or_dash(s, "torque_saturation_count", int)
    });
    row("solve time p50 / p95 / max [ms]", &|s| {
        let [a, b, c] = s.solve_ms();
        format!("{a:.2} / {b:.2} / {c:.2}")
    });
    row("solver failures / not converged / fallbacks", &|s| {
        slash(
            s,
            &["solver_failures", "solver_not_converged", "fallbacks"],
            int,
        )
    });
    row("mean SQP iterations per tick", &|s| {
        or_dash(s, "mean_iterations", |v| format!("{v:.2}"))
    });
    row("NDO estimate RMS error, SSP [N m]", &|s| {
        let key = "disturbance_estimate_rms_error_nm";
        match (s.num(key), s.summary.get(key)) {
            (Some(v), _) => f3(v),
            // another simulator's summary: not known
            (None, None) => "—".into(),
            (None, Some(_)) => "— (not fed back)".into(),
        }
    });
    row("contact violations (count / total time)", &|s| {
        format!(
            "{} / {}",
            or_dash(s, "contact_violations", int),
            or_dash(s, "contact_violation_time_s", |v| format!(
                "{:.1} ms",
                v * 1e3
            ))
        )
    });
    row("joint-limit violations", &|s| {
        or_dash(s, "joint_limit_violations", int)
    });
    row("soft-limit ticks / largest slack [rad]", &|s| {
        format!(
            "{} / {}",
            or_dash(s, "soft_limit_ticks", int),
            or_dash(s, "max_slack_rad", |v| format!("{v:.4}"))
        )
    });
    row("max centre-of-pressure offset [m]", &|s| {
        or_dash(s, "max_cop_offset_m", f3)
    });
    row("real-time factor (sim / wall)", &|s| {
        or_dash(s, "real_time_factor", |v| format!("{v:.2}"))
    });
    row("backend", &|s| text(s, "backend"));
    h.push_str("</table>\n");
    h
}

/// RMS tracking error over all joints [deg] of the rows with `t <= t_max`.
fn rms_until(r: &RunData, t_max: f64) -> f64 {
    let (mut sq, mut n) = (0.0, 0usize);
    for row in r.rows.iter().filter(|row| row.t <= t_max) {
        for k in 0..5 {
            let e = (row.theta[k] - row.theta_ref[k]).to_degrees();
            sq += e * e;
        }
        n += 5;
    }
    if n == 0 {
        f64::NAN
    } else {
        (sq / n as f64).sqrt()
    }
}

/// The comparison sentence (RMS error without / with the observer). When the
/// runs lasted differently long (one fell), the RMS over the common time span
/// is added: the whole-run values are then not comparable.
pub fn comparison(primary: &RunResult, companion: Option<&RunResult>) -> Option<String> {
    let c = companion.map(RunData::from_run);
    comparison_of(&RunData::from_run(primary), c.as_ref())
}

/// [`comparison`] of runs read from files or converted.
pub fn comparison_of(primary: &RunData, companion: Option<&RunData>) -> Option<String> {
    let c = companion?;
    let (with, without) = if primary.ndo() {
        (primary, c)
    } else {
        (c, primary)
    };
    if with.ndo() == without.ndo() {
        return None;
    }
    let ratio = |a: f64, b: f64| {
        let r = b / a;
        if a > 0.0 && r.is_finite() {
            format!("{r:.2}")
        } else {
            "n/a".into()
        }
    };
    let (a, b) = (with.rms_all_deg(), without.rms_all_deg());
    let num = |r: &RunData, k: &str| r.num(k).unwrap_or(f64::NAN);
    let time = |r: &RunData| {
        r.num("sim_time_s")
            .or_else(|| r.rows.last().map(|x| x.t))
            .unwrap_or(f64::NAN)
    };
    let status = |r: &RunData| {
        r.field("status")
            .and_then(serde_json::Value::as_str)
            .unwrap_or("unknown")
            .to_string()
    };
    let (wt, ot) = (time(with), time(without));
    let mut line = format!(
        "RMS tracking error {a:.3} deg with NDO, {b:.3} deg without NDO (without/with = {}); max error {:.3} vs {:.3} deg; status {} ({:.2} s) vs {} ({:.2} s)",
        ratio(a, b),
        num(with, "max_tracking_error_deg"),
        num(without, "max_tracking_error_deg"),
        status(with),
        wt,
        status(without),
        ot,
    );
    let t_common = wt.min(ot);
    if (wt - ot).abs() > primary.scenario.simulation.control_period {
        let (a2, b2) = (rms_until(with, t_common), rms_until(without, t_common));
        let _ = write!(
            line,
            "; over the common first {t_common:.2} s: {a2:.3} vs {b2:.3} deg (without/with = {})",
            ratio(a2, b2)
        );
    }
    Some(line)
}

const STYLE: &str = r#"
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:16px auto;max-width:1060px;padding:0 12px;color:#222;line-height:1.4}
h1{font-size:1.5em;margin-bottom:.2em} h2{margin-top:1.6em;border-bottom:1px solid #ddd}
.muted{color:#666}
table{border-collapse:collapse;margin:.5em 0}
td,th{border:1px solid #d4d4d4;padding:3px 9px;text-align:left;vertical-align:top}
th{background:#f5f5f5;font-weight:600}
td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
div.wrap{max-width:380px;font-size:.9em;white-space:normal;text-align:left}
table.summary th:first-child{white-space:nowrap}
.st-completed{color:#17701a;font-weight:600}.st-fell,.st-incomplete,.st-numerical_failure,.st-completed_with_violations,.st-bad{color:#b00;font-weight:600}
.cmp{background:#eef5fb;border-left:4px solid #1f77b4;padding:6px 10px}
.fig svg{max-width:100%;height:auto;display:block;margin:0 auto 8px}
#anim{display:flex;gap:18px;flex-wrap:wrap;align-items:flex-start}
#cv{border:1px solid #ccc;max-width:100%;background:#fff}
#side{min-width:190px;font-variant-numeric:tabular-nums}
#side .big{font-size:1.25em;margin:2px 0}
#controls{margin-top:8px;display:flex;gap:10px;align-items:center;flex-wrap:wrap}
#slider{width:520px;max-width:70vw}
.key{display:inline-block;width:22px;height:5px;vertical-align:middle;margin-right:6px}
button{min-width:72px;padding:3px 10px}
body.snap{margin:0;padding:0} body.snap > :not(#animsec){display:none}
body.snap #animsec > :not(#anim){display:none} body.snap #side,body.snap #controls{display:none}
body.snap #cv{border:none}
"#;

const SCRIPT: &str = r#"
(function(){
const F = JSON.parse(document.getElementById('frames').textContent);
if (!F.length) return;
const cv = document.getElementById('cv'), g = cv.getContext('2d');
const slider = document.getElementById('slider'), btn = document.getElementById('play');
const speed = document.getElementById('speed');
const vt = document.getElementById('vt'), vs = document.getElementById('vstep'), vp = document.getElementById('vphase');
const steps = +cv.dataset.steps;
const t0 = F[0][0], t1 = F[F.length-1][0];
slider.min = t0; slider.max = t1; slider.step = 0.001;
let t = t0, playing = false, last = null;
function find(x){
  let lo = 0, hi = F.length - 1;
  if (x <= F[0][0]) return 0;
  if (x >= F[hi][0]) return hi;
  while (hi - lo > 1){ const m = (lo + hi) >> 1; if (F[m][0] <= x) lo = m; else hi = m; }
  return lo;
}
function pose(x){
  const i = find(x), a = F[i], b = F[Math.min(i + 1, F.length - 1)];
  if (b === a || b[1] !== a[1] || b[0] <= a[0]) return a;
  const s = Math.min(1, Math.max(0, (x - a[0]) / (b[0] - a[0])));
  return a.map((v, j) => j < 4 ? v : v + (b[j] - v) * s);
}
const STANCE = '#1f77b4', SWING = '#e4571b', TRUNK = '#333';
function draw(f, x){
  const W = cv.width, H = cv.height, S = 330, gy = H - 56;
  const cam = f[6];
  const X = v => W / 2 + (v - cam) * S, Y = v => gy - v * S;
  g.clearRect(0, 0, W, H);
  g.fillStyle = '#f3eee4'; g.fillRect(0, gy, W, H - gy);
  g.strokeStyle = '#555'; g.lineWidth = 2;
  g.beginPath(); g.moveTo(0, gy); g.lineTo(W, gy); g.stroke();
  g.font = '12px sans-serif'; g.fillStyle = '#555'; g.lineWidth = 1;
  const xa = cam - W / 2 / S, xb = cam + W / 2 / S;
  for (let k = Math.ceil(xa * 10); k <= Math.floor(xb * 10); k++){
    const px = X(k / 10), big = k % 5 === 0;
    g.beginPath(); g.moveTo(px, gy); g.lineTo(px, gy + (big ? 11 : 5)); g.stroke();
    if (big) g.fillText((k / 10).toFixed(1) + ' m', px - 14, gy + 25);
  }
  // hip trail over the last 2 s
  const i1 = find(x), i0 = find(x - 2);
  g.strokeStyle = 'rgba(31,119,180,0.35)'; g.lineWidth = 1.5; g.beginPath();
  for (let i = i0; i <= i1; i++){ const p = F[i]; if (i === i0) g.moveTo(X(p[6]), Y(p[7])); else g.lineTo(X(p[6]), Y(p[7])); }
  g.stroke();
  const P = i => [X(f[i]), Y(f[i + 1])];
  const foot = [X(f[3]), Y(0)], k1 = P(4), hip = P(6), top = P(8), k2 = P(10), tip = P(12);
  function chain(pts, col, w){
    g.strokeStyle = col; g.lineWidth = w; g.lineCap = 'round'; g.lineJoin = 'round';
    g.beginPath(); g.moveTo(pts[0][0], pts[0][1]);
    for (const p of pts.slice(1)) g.lineTo(p[0], p[1]);
    g.stroke();
  }
  function dot(p, r, col){ g.fillStyle = col; g.beginPath(); g.arc(p[0], p[1], r, 0, 2 * Math.PI); g.fill(); }
  function tri(p, col, filled){
    g.beginPath(); g.moveTo(p[0], p[1]); g.lineTo(p[0] - 9, p[1] + 14); g.lineTo(p[0] + 9, p[1] + 14); g.closePath();
    if (filled){ g.fillStyle = col; g.fill(); } else { g.strokeStyle = col; g.lineWidth = 2; g.stroke(); }
  }
  chain([hip, k2, tip], SWING, 7);
  chain([foot, k1, hip], STANCE, 7);
  chain([hip, top], TRUNK, 10);
  dot(top, 9, TRUNK);
  for (const p of [k1, k2]){ dot(p, 4.5, '#fff'); g.strokeStyle = '#333'; g.lineWidth = 1.5; g.beginPath(); g.arc(p[0], p[1], 4.5, 0, 2 * Math.PI); g.stroke(); }
  dot(hip, 6, TRUNK);
  tri(foot, STANCE, true);
  if (f[2] > 0.5) tri([tip[0], Y(0)], SWING, false);
  g.font = '13px sans-serif';
  [['stance leg', STANCE], ['swing leg', SWING]].forEach(([name, col], i) => {
    const y = 18 + 18 * i;
    g.strokeStyle = col; g.lineWidth = 5; g.beginPath(); g.moveTo(W - 120, y - 4); g.lineTo(W - 96, y - 4); g.stroke();
    g.fillStyle = '#222'; g.fillText(name, W - 88, y);
  });
  g.fillStyle = '#222'; g.font = '15px sans-serif';
  g.fillText('t = ' + x.toFixed(2) + ' s   step ' + (f[1] + 1) + '/' + steps + '   ' + (f[2] > 0.5 ? 'DSP' : 'SSP'), 12, 22);
}
function render(){
  const f = pose(t);
  draw(f, t);
  slider.value = t;
  vt.textContent = t.toFixed(3);
  vs.textContent = (f[1] + 1) + ' of ' + steps;
  vp.textContent = f[2] > 0.5 ? 'DSP (double support)' : 'SSP (single support)';
}
function setPlaying(p){ playing = p; last = null; btn.textContent = p ? 'Pause' : 'Play'; }
btn.addEventListener('click', () => { if (!playing && t >= t1) t = t0; setPlaying(!playing); });
slider.addEventListener('input', () => { t = parseFloat(slider.value); render(); });
document.addEventListener('keydown', e => {
  if (e.code === 'Space' && e.target === document.body){ e.preventDefault(); btn.click(); }
});
function loop(ts){
  if (playing){
    if (last !== null){
      t += Math.min(0.1, (ts - last) / 1000) * parseFloat(speed.value);
      if (t >= t1){ t = t1; setPlaying(false); }
    }
    last = ts;
    render();
  }
  requestAnimationFrame(loop);
}
// #t=2.5 opens the page at that time; #snapshot=2.5 shows only the figure
const m = /(t|snapshot)=([0-9.]+)/.exec(location.hash);
if (m){ t = Math.min(t1, Math.max(t0, parseFloat(m[2]))); if (m[1] === 'snapshot') document.body.classList.add('snap'); }
render();
requestAnimationFrame(loop);
})();
"#;

/// Build the page.
///
/// # Errors
/// The plant parameters are invalid.
pub fn html(
    primary: &RunData,
    companion: Option<&RunData>,
    figures: &[Figure],
) -> std::io::Result<String> {
    let fr = frames(primary)?;
    let s = primary;
    let sc = &primary.scenario;
    let mut h = String::with_capacity(1 << 20);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>walk report: {}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n",
        esc(&sc.name)
    );
    let _ = write!(
        h,
        "<h1>Walk report: {}</h1>\n<p>{}</p>\n<p class=\"muted\">backend {} · observer feedback {} · {} steps planned · control period {} ms · Np = {}, Nc = {} · plant mismatch trunk ×{}, legs ×{}, inertia ×{}</p>\n",
        esc(&sc.name),
        esc(&sc.description),
        text(s, "backend"),
        if s.ndo() { "on" } else { "off" },
        sc.gait.steps,
        sc.simulation.control_period * 1e3,
        sc.controller.horizon.np,
        sc.controller.horizon.nc,
        sc.plant.mismatch.trunk_mass,
        sc.plant.mismatch.leg_mass,
        sc.plant.mismatch.inertia,
    );
    h.push_str("<h2>Summary</h2>\n");
    h.push_str(&summary_table(primary, companion));
    match comparison_of(primary, companion) {
        Some(c) => {
            let _ = writeln!(h, "<p class=\"cmp\">{}</p>", esc(&c));
        }
        None => h.push_str(
            "<p class=\"muted\">No companion run (<code>--no-compare</code>): the figures show this run only.</p>\n",
        ),
    }
    // animation
    let _ = write!(
        h,
        "<section id=\"animsec\">\n<h2>Animation</h2>\n<div id=\"anim\">\n<canvas id=\"cv\" width=\"780\" height=\"440\" data-steps=\"{}\"></canvas>\n<div id=\"side\">\n<div class=\"big\">t = <span id=\"vt\">0</span> s</div>\n<div class=\"big\">step <span id=\"vstep\"></span></div>\n<div class=\"big\" id=\"vphase\"></div>\n<p><span class=\"key\" style=\"background:#1f77b4\"></span>stance leg<br><span class=\"key\" style=\"background:#e4571b\"></span>swing leg<br><span class=\"key\" style=\"background:#333\"></span>trunk<br>▲ filled: stance foot<br>△ open: rear foot (double support)<br><span class=\"key\" style=\"background:rgba(31,119,180,.35);height:2px\"></span>hip path, last 2 s</p>\n<p class=\"muted\">{} ({}): the plant's joint points, {} frames; ticks every 0.1 m.<br>Space: play/pause.</p>\n</div>\n</div>\n<div id=\"controls\"><button id=\"play\">Play</button><input id=\"slider\" type=\"range\" min=\"0\" max=\"1\" step=\"0.001\" value=\"0\" aria-label=\"time\"><label>speed <select id=\"speed\"><option value=\"0.1\">0.1×</option><option value=\"0.25\">0.25×</option><option value=\"0.5\">0.5×</option><option value=\"1\" selected>1×</option><option value=\"2\">2×</option><option value=\"4\">4×</option></select></label></div>\n</section>\n",
        s.num("steps_planned")
            .map(|v| format!("{v}"))
            .unwrap_or_else(|| sc.gait.steps.to_string()),
        esc(&sc.name),
        ndo_label(s),
        fr.len()
    );
    let _ = writeln!(
        h,
        "<script id=\"frames\" type=\"application/json\" data-count=\"{}\" data-columns=\"{}\">{}</script>",
        fr.len(),
        FRAME_COLUMNS.join(","),
        frames_json(&fr)
    );
    let _ = writeln!(h, "<script>{SCRIPT}</script>");
    // figures
    h.push_str("<h2>Figures</h2>\n<p class=\"muted\">Grey bands: double support. Also in <code>plots/</code> as SVG files.</p>\n");
    for f in figures {
        let _ = writeln!(
            h,
            "<section class=\"fig\" id=\"fig-{}\">\n<h3>{}</h3>\n{}</section>",
            f.name,
            esc(&f.title),
            inline_svg(&f.svg)
        );
    }
    // events
    let _ = writeln!(
        h,
        "<h2>Events</h2>\n<details><summary>{} events of this run</summary>\n<table><tr><th>t [s]</th><th>step</th><th>kind</th><th>detail</th></tr>",
        primary.events.len()
    );
    for e in &primary.events {
        let _ = writeln!(
            h,
            "<tr><td class=\"n\">{:.4}</td><td class=\"n\">{}</td><td>{}</td><td>{}</td></tr>",
            e.t,
            e.step,
            esc(&e.kind),
            esc(&e.detail)
        );
    }
    h.push_str("</table></details>\n<p class=\"muted\">Drawn from this run's files by biped-nmpc's xtask (<code>cargo xtask walk</code> writes it; <code>cargo xtask plot --run DIR</code> draws it again).</p>\n</body>\n</html>\n");
    Ok(h)
}

/// Render the figures, write `dir/plots/*.svg` and `dir/report.html`.
/// Returns the path of the report.
///
/// # Errors
/// Plotting or writing failed.
pub fn write_report(
    dir: &Path,
    primary: &RunResult,
    companion: Option<&RunResult>,
) -> std::io::Result<PathBuf> {
    let c = companion.map(RunData::from_run);
    write_report_of(dir, &RunData::from_run(primary), c.as_ref())
}

/// [`write_report`] of runs read from files (`cargo xtask plot`) or converted.
///
/// # Errors
/// Plotting or writing failed.
pub fn write_report_of(
    dir: &Path,
    primary: &RunData,
    companion: Option<&RunData>,
) -> std::io::Result<PathBuf> {
    let figures = plots::render_all(&Pair::new(primary, companion))?;
    plots::write_all(dir, &figures)?;
    let page = html(primary, companion, &figures)?;
    let p = dir.join("report.html");
    std::fs::write(&p, page)?;
    Ok(p)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::sync::OnceLock;
    use walker_sim::{LogRow, RunOptions, Simulation};

    fn paper_one_step() -> walker_sim::Scenario {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.ron");
        let text = std::fs::read_to_string(path).expect("scenarios/paper.ron");
        let mut sc = walker_sim::Scenario::from_ron(&text, path).expect("paper scenario");
        sc.gait.steps = 1;
        // a shorter horizon keeps the test fast; the report does not depend on it
        sc.controller.horizon.np = 10;
        sc.controller.horizon.nc = 5;
        sc
    }

    fn run(sc: &walker_sim::Scenario, ndo: bool) -> RunResult {
        Simulation::new(
            sc,
            &RunOptions {
                ndo: Some(ndo),
                ..RunOptions::default()
            },
        )
        .expect("simulation")
        .run(|_, _| {})
    }

    /// The paper scenario cut to one step, with and without NDO (run once per test binary).
    pub(crate) fn one_step_runs() -> &'static (RunResult, RunResult) {
        static RUNS: OnceLock<(RunResult, RunResult)> = OnceLock::new();
        RUNS.get_or_init(|| {
            let sc = paper_one_step();
            (run(&sc, true), run(&sc, false))
        })
    }

    /// Rows 10 ms apart, in double support where `dsp` says so (copies of
    /// real rows of either phase, so that they hold whatever type the
    /// phase has).
    pub(crate) fn synthetic_rows(dsp: &[bool]) -> Vec<LogRow> {
        let rows = &one_step_runs().0.rows;
        let template = |want: bool| {
            rows.iter()
                .find(|r| crate::output::is_dsp(r) == want)
                .expect("a one-step walk has rows of both phases")
        };
        let (ssp, dsp_row) = (template(false), template(true));
        dsp.iter()
            .enumerate()
            .map(|(i, &d)| LogRow {
                t: i as f64 * 0.01,
                step: 0,
                stance_foot_x: 0.0,
                ..if d { dsp_row } else { ssp }.clone()
            })
            .collect()
    }

    fn frame_count(page: &str) -> usize {
        let open = "<script id=\"frames\"";
        let a = page.find(open).expect("frames script");
        let a = a + page[a..].find('>').expect("tag end") + 1;
        let b = a + page[a..].find("</script>").expect("script end");
        let v: serde_json::Value = serde_json::from_str(&page[a..b]).expect("frames are JSON");
        let arr = v.as_array().expect("array");
        assert!(arr
            .iter()
            .all(|f| f.as_array().map(|x| x.len()) == Some(FRAME_COLUMNS.len())));
        arr.len()
    }

    #[test]
    fn report_of_a_one_step_walk_is_self_contained() {
        let (with, without) = one_step_runs();
        assert!(with.summary.ndo && !without.summary.ndo);
        assert!(!with.rows.is_empty() && with.rows.len() <= MAX_FRAMES);
        let dir = std::env::temp_dir().join(format!("xtask-report-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = write_report(&dir, with, Some(without)).expect("report");
        let page = std::fs::read_to_string(&path).expect("report.html");
        assert_eq!(frame_count(&page), with.rows.len());
        assert_eq!(page.matches("<svg").count(), plots::FIGURE_NAMES.len());
        assert!(!page.contains("http"), "the page links a network resource");
        assert!(page.contains("without/with"));
        for name in plots::FIGURE_NAMES {
            let p = dir.join("plots").join(format!("{name}.svg"));
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{} missing or empty", p.display());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn frames_are_decimated_and_keep_both_ends() {
        let (with, _) = one_step_runs();
        let mut rows = synthetic_rows(&[false; 4001]);
        rows[4000].t = 99.0;
        let r = RunResult {
            rows,
            events: Vec::new(),
            ..with.clone()
        };
        let r = RunData::from_run(&r);
        let f = frames(&r).expect("frames");
        assert!(
            f.len() <= MAX_FRAMES && f.len() > MAX_FRAMES / 2,
            "{}",
            f.len()
        );
        assert_eq!(f[0][0], 0.0);
        assert_eq!(f[f.len() - 1][0], 99.0);
        // the stance foot at the world origin, the hip above it
        assert_eq!(f[0][3], 0.0);
        assert!(f[0][7] > 0.4);
        let page = html(&r, None, &[]).expect("page");
        assert_eq!(frame_count(&page), f.len());
        assert!(!page.contains("http"));
    }

    #[test]
    fn numbers_are_rounded_to_four_decimals() {
        assert_eq!(num4(-0.00001), "0");
        assert_eq!(num4(1.23456), "1.2346");
        assert_eq!(num4(2.0), "2");
        assert_eq!(num4(-0.5), "-0.5");
        assert_eq!(num4(f64::NAN), "null");
    }
}
