//! `cargo xtask model`: evaluate the model at one state.
//!
//! ```text
//! cargo xtask model --theta a,b,c,d,e --thetadot a,b,c,d,e [--tau a,b,c,d,e] [--params FILE] [--json]
//! ```
//!
//! Angles in radians, rates in rad/s, `--tau` the actuator torques τ [N m]
//! (ankle, stance knee, stance hip, swing hip, swing knee), applied as the
//! generalized torque `T = Rᵀ τ` (default zero). `--params` is a RON file of
//! `biped_model::ModelParams` (default: spec Section 2). Prints D, H, G, J,
//! J̇θ̇, the joint points, the SSP acceleration, the DSP acceleration and foot
//! force, and the impact map (θ̇ taken as the pre-impact rates), as text or,
//! with `--json`, as one JSON object.

use crate::CmdError;
use biped_model::{
    actuator_to_generalized, BipedData, BipedModel, ImpactResult, JointPoints, Mat25, Mat5,
    ModelParams, Phase, Vec2, Vec5,
};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Absolute link angles θ1..θ5 [rad], comma-separated (spec Section 1).
    #[arg(long, value_name = "a,b,c,d,e", allow_hyphen_values = true)]
    theta: String,
    /// Absolute link rates θ̇1..θ̇5 [rad/s], comma-separated.
    #[arg(long, value_name = "a,b,c,d,e", allow_hyphen_values = true)]
    thetadot: String,
    /// Actuator torques τ [N m] (ankle, stance knee, stance hip, swing hip,
    /// swing knee), comma-separated; applied as T = Rᵀ τ. Default zero.
    #[arg(long, value_name = "a,b,c,d,e", allow_hyphen_values = true)]
    tau: Option<String>,
    /// RON file with the model parameters (biped_model::ModelParams).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Parse exactly five comma-separated finite numbers given to `flag`.
fn parse_vec5(flag: &str, text: &str) -> Result<Vec5, CmdError> {
    let tokens: Vec<&str> = text.split(',').map(str::trim).collect();
    let mut values = Vec::with_capacity(tokens.len());
    for (i, tok) in tokens.iter().enumerate() {
        let v: f64 = tok.parse().map_err(|_| {
            CmdError::usage(format!(
                "--{flag}: `{tok}` (item {} of {}) is not a number",
                i + 1,
                tokens.len()
            ))
        })?;
        if !v.is_finite() {
            return Err(CmdError::usage(format!(
                "--{flag}: `{tok}` (item {} of {}) is not a finite number",
                i + 1,
                tokens.len()
            )));
        }
        values.push(v);
    }
    if values.len() != 5 {
        return Err(CmdError::usage(format!(
            "--{flag} needs 5 comma-separated numbers, got {}",
            values.len()
        )));
    }
    Ok(Vec5::from_column_slice(&values))
}

/// Read and validate a RON parameter file; errors name the file (and the field).
fn load_params(path: &Path) -> Result<ModelParams, CmdError> {
    let shown = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CmdError::usage(format!("--params: cannot read `{shown}`: {e}")))?;
    let params: ModelParams =
        ron::from_str(&text).map_err(|e| CmdError::usage(format!("--params: `{shown}`: {e}")))?;
    params
        .validate()
        .map_err(|e| CmdError::usage(format!("--params: `{shown}`: invalid parameter: {e}")))?;
    Ok(params)
}

/// Everything the command reports.
struct Report {
    d: Mat5,
    h: Vec5,
    g: Vec5,
    j: Mat25,
    jdot_thetadot: Vec2,
    points: JointPoints,
    ssp_thetaddot: Vec5,
    dsp_thetaddot: Vec5,
    dsp_lambda: Vec2,
    impact: ImpactResult,
}

fn evaluate(
    model: &BipedModel,
    theta: &Vec5,
    thetadot: &Vec5,
    torque: &Vec5,
) -> Result<Report, CmdError> {
    let mut data = BipedData::new(model);
    let ssp = model
        .forward_dynamics(&mut data, Phase::Ssp, theta, thetadot, torque)
        .map_err(|e| CmdError::failed(format!("SSP forward dynamics: {e}")))?;
    let dsp = model
        .forward_dynamics(&mut data, Phase::Dsp, theta, thetadot, torque)
        .map_err(|e| {
            CmdError::failed(format!(
                "DSP forward dynamics: {e} (the swing-tip Jacobian loses rank when all \
                 four leg links are aligned)"
            ))
        })?;
    let dsp_lambda = data.lambda;
    let impact = model
        .impact(&mut data, theta, thetadot)
        .map_err(|e| CmdError::failed(format!("impact map: {e}")))?;
    // last: leave data holding the terms at (θ, θ̇)
    model.compute_terms(&mut data, theta, thetadot);
    let report = Report {
        d: data.d,
        h: data.h,
        g: data.g,
        j: data.j,
        jdot_thetadot: data.jdot_thetadot,
        points: model.points(theta),
        ssp_thetaddot: ssp,
        dsp_thetaddot: dsp,
        dsp_lambda,
        impact,
    };
    // finite inputs and successful factorizations can still overflow near a
    // singular configuration; JSON cannot carry that, so refuse it
    let all = report
        .d
        .iter()
        .chain(report.h.iter())
        .chain(report.g.iter())
        .chain(report.j.iter())
        .chain(report.jdot_thetadot.iter())
        .chain(report.ssp_thetaddot.iter())
        .chain(report.dsp_thetaddot.iter())
        .chain(report.dsp_lambda.iter())
        .chain(report.impact.thetadot_plus.iter())
        .chain(report.impact.impulse.iter());
    if all.copied().any(|x| !x.is_finite()) {
        return Err(CmdError::failed(
            "the state is numerically singular: a result is not finite",
        ));
    }
    Ok(report)
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Value {
    Value::Array(
        (0..R)
            .map(|i| json!((0..C).map(|j| m[(i, j)]).collect::<Vec<_>>()))
            .collect(),
    )
}

fn list<const R: usize>(v: &nalgebra::SVector<f64, R>) -> Value {
    json!(v.iter().copied().collect::<Vec<_>>())
}

fn to_json(r: &Report) -> Value {
    let p = &r.points;
    json!({
        "D": rows(&r.d),
        "H": list(&r.h),
        "G": list(&r.g),
        "J": rows(&r.j),
        "Jdot_thetadot": list(&r.jdot_thetadot),
        "points": {
            "knee1": list(&p.knee1),
            "hip": list(&p.hip),
            "top": list(&p.top),
            "knee2": list(&p.knee2),
            "tip": list(&p.tip),
        },
        "ssp_thetaddot": list(&r.ssp_thetaddot),
        "dsp_thetaddot": list(&r.dsp_thetaddot),
        "dsp_lambda": list(&r.dsp_lambda),
        "impact_thetadot_plus": list(&r.impact.thetadot_plus),
        "impact_impulse": list(&r.impact.impulse),
    })
}

fn fmt_row(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter()
        .map(|x| {
            // six decimals; a value that rounds to zero prints as 0, not -0
            let x = if x.abs() < 5e-7 { 0.0 } else { x };
            format!("{x:>13.6}")
        })
        .collect::<Vec<_>>()
        .join("")
}

/// `label` padded to `width` columns, not counting combining marks (the dot of θ̇).
fn pad(label: &str, width: usize) -> String {
    let cols = label
        .chars()
        .filter(|c| !('\u{300}'..='\u{36f}').contains(c))
        .count();
    format!("{label}{}", " ".repeat(width.saturating_sub(cols)))
}

fn to_text(r: &Report, theta: &Vec5, thetadot: &Vec5, tau: &Vec5, torque: &Vec5) -> String {
    let mut s = String::new();
    let mut line = |label: &str, v: String| {
        s.push_str(&format!("{}{v}\n", pad(label, 26)));
    };
    line("θ [rad]", fmt_row(theta.iter().copied()));
    line("θ̇ [rad/s]", fmt_row(thetadot.iter().copied()));
    line("τ (actuators) [N m]", fmt_row(tau.iter().copied()));
    line("T = Rᵀτ [N m]", fmt_row(torque.iter().copied()));
    s.push('\n');
    let mut block = |title: &str, lines: Vec<String>| {
        s.push_str(title);
        s.push('\n');
        for l in lines {
            s.push_str("  ");
            s.push_str(&l);
            s.push('\n');
        }
    };
    block(
        "D (inertia matrix) [kg m²]:",
        (0..5)
            .map(|i| fmt_row((0..5).map(|j| r.d[(i, j)])))
            .collect(),
    );
    block(
        "H (Coriolis/centrifugal) [N m]:",
        vec![fmt_row(r.h.iter().copied())],
    );
    block("G (gravity) [N m]:", vec![fmt_row(r.g.iter().copied())]);
    block(
        "J (swing-tip Jacobian) [m]:",
        (0..2)
            .map(|i| fmt_row((0..5).map(|j| r.j[(i, j)])))
            .collect(),
    );
    block("J̇θ̇ [m/s²]:", vec![fmt_row(r.jdot_thetadot.iter().copied())]);
    let p = &r.points;
    block(
        "joint points (x, y) [m], stance-foot frame:",
        [
            ("knee1", p.knee1),
            ("hip", p.hip),
            ("top", p.top),
            ("knee2", p.knee2),
            ("tip", p.tip),
        ]
        .iter()
        .map(|(n, v)| format!("{n:<7}{}", fmt_row(v.iter().copied())))
        .collect(),
    );
    block(
        "SSP θ̈ [rad/s²]:",
        vec![fmt_row(r.ssp_thetaddot.iter().copied())],
    );
    block(
        "DSP θ̈ [rad/s²]:",
        vec![fmt_row(r.dsp_thetaddot.iter().copied())],
    );
    block(
        "DSP λ (rear-foot force, x y) [N]:",
        vec![fmt_row(r.dsp_lambda.iter().copied())],
    );
    block(
        "impact θ̇⁺ [rad/s]:",
        vec![fmt_row(r.impact.thetadot_plus.iter().copied())],
    );
    block(
        "impact impulse Λ (x y) [N s]:",
        vec![fmt_row(r.impact.impulse.iter().copied())],
    );
    s
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let theta = parse_vec5("theta", &args.theta)?;
    let thetadot = parse_vec5("thetadot", &args.thetadot)?;
    let tau = match &args.tau {
        Some(t) => parse_vec5("tau", t)?,
        None => Vec5::zeros(),
    };
    let params = match &args.params {
        Some(path) => load_params(path)?,
        None => ModelParams::default(),
    };
    let model = BipedModel::new(params)
        .map_err(|e| CmdError::usage(format!("invalid model parameters: {e}")))?;
    let torque = actuator_to_generalized(&tau);
    let report = evaluate(&model, &theta, &thetadot, &torque)?;
    if args.json {
        let text = serde_json::to_string_pretty(&to_json(&report))
            .map_err(|e| CmdError::failed(format!("cannot serialize the JSON output: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", to_text(&report, &theta, &thetadot, &tau, &torque));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_accepts_five_numbers_with_spaces_and_signs() {
        let v = parse_vec5("theta", " 1, -2.5,3e-1 ,+4,0").unwrap();
        assert_eq!(v, Vec5::new(1.0, -2.5, 0.3, 4.0, 0.0));
    }

    #[test]
    fn parse_rejects_wrong_count() {
        let e = parse_vec5("theta", "1,2,3").unwrap_err();
        assert_eq!(e.code, 2);
        assert_eq!(e.msg, "--theta needs 5 comma-separated numbers, got 3");
    }

    #[test]
    fn parse_rejects_bad_and_non_finite_tokens() {
        let e = parse_vec5("tau", "1,2,x3,4,5").unwrap_err();
        assert_eq!(e.code, 2);
        assert!(
            e.msg.contains("--tau") && e.msg.contains("`x3`"),
            "{}",
            e.msg
        );
        let e = parse_vec5("tau", "1,2,,4,5").unwrap_err();
        assert!(
            e.msg.contains("``") && e.msg.contains("item 3"),
            "{}",
            e.msg
        );
        let e = parse_vec5("thetadot", "1,NaN,3,4,5").unwrap_err();
        assert!(e.msg.contains("not a finite number"), "{}", e.msg);
    }

    #[test]
    fn singular_dsp_is_an_error_not_a_panic() {
        // all links vertical: the second row of J vanishes, J D⁻¹ Jᵀ is singular
        let m = BipedModel::new(ModelParams::default()).unwrap();
        let z = Vec5::zeros();
        let e = evaluate(&m, &z, &z, &z)
            .err()
            .expect("singular DSP must fail");
        assert_eq!(e.code, 1);
        assert!(e.msg.contains("DSP"), "{}", e.msg);
    }
}
