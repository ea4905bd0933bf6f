//! `cargo xtask solve`: solve one OCP instance (written by `cargo xtask ocp`,
//! schema in docs/ocp-schema.md) with a backend and report the result.
//!
//! Start: if the instance has an `initial_guess`, the iterate's torques are
//! that guess and its states a rollout of it (multipliers zero); otherwise,
//! or with `--cold`, the backend's cold start (torques = `tau_ref` clipped
//! into the torque box, states = their rollout). Backends run with their
//! default settings (the instance carries the problem, not solver settings).
//!
//! `--evaluate` does not solve: it reports the cost and the limit violations
//! of the single-shooting rollout of the instance's `initial_guess` (status
//! `evaluated`), to check another solver's torques with this code's model.
//!
//! Exit codes: 0 whenever the backend returned a report (whatever its
//! status), 2 for bad input (unreadable file, malformed instance, unknown
//! backend, invalid problem), 1 when the backend is not built or fails.

use crate::walk_cmd::Backend;
use crate::CmdError;
use nmpc_core::ocp::SolveRecord;
use nmpc_core::{Iterate, Ocp, OcpInstance, SolveError, SolveReport, Vec10, Vec5};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Smallest width of the name column of the text report.
const NAME_COLUMN: usize = 28;

#[derive(clap::Args)]
pub struct Args {
    /// The instance (JSON, from `cargo xtask ocp`).
    #[arg(long)]
    pub ocp: PathBuf,
    /// Backend, with its default settings.
    #[arg(long, value_enum, default_value_t = Backend::Sqp)]
    pub backend: Backend,
    /// Ignore the instance's `initial_guess` and start cold.
    #[arg(long)]
    pub cold: bool,
    /// Do not solve: evaluate the instance's `initial_guess` (cost and limit
    /// violations of its single-shooting rollout), e.g. another solver's answer.
    #[arg(long, conflicts_with = "cold")]
    pub evaluate: bool,
    /// Print exactly one JSON object instead of the text report.
    #[arg(long)]
    pub json: bool,
}

/// Read and check an instance file. Errors are usage errors (exit code 2)
/// that name the file and the field.
pub fn load_instance(path: &std::path::Path) -> Result<(OcpInstance, Ocp), CmdError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CmdError::usage(format!("cannot read instance {}: {e}", path.display())))?;
    let inst: OcpInstance = serde_json::from_str(&text).map_err(|e| {
        CmdError::usage(format!(
            "{}: not a valid OCP instance (schema in docs/ocp-schema.md): {e}",
            path.display()
        ))
    })?;
    let ocp = Ocp::from_instance(&inst)
        .map_err(|e| CmdError::usage(format!("{}: invalid OCP instance: {e}", path.display())))?;
    Ok((inst, ocp))
}

pub fn run(args: Args) -> Result<(), CmdError> {
    if args.evaluate {
        return evaluate(&args);
    }
    let settings = args.backend.settings();
    let (inst, ocp) = load_instance(&args.ocp)?;
    let mut backend = settings.build().map_err(|e| match e {
        SolveError::NotBuilt { .. } => CmdError::failed(e.to_string()),
        other => CmdError::failed(format!("cannot build backend `{}`: {other}", args.backend)),
    })?;
    let mut ws = nmpc_core::prediction::PredictionWorkspace::new(&ocp.model);
    let mut it = Iterate::default();
    let mut start = "cold";
    if let (Some(g), false) = (&inst.initial_guess, args.cold) {
        let u: Vec<Vec5> = g.iter().map(|t| Vec5::from(*t)).collect();
        let mut xs = vec![Vec10::zeros(); ocp.np()];
        if ocp.rollout(&mut ws, &u, &mut xs).is_ok()
            && xs.iter().all(|x| x.iter().all(|v| v.is_finite()))
        {
            it = Iterate {
                u,
                x: xs,
                lambda_dyn: vec![Vec10::zeros(); ocp.np()],
                valid: true,
            };
            start = "initial_guess";
        } else {
            start = "cold (the rollout of initial_guess failed)";
        }
    }
    let report: SolveReport = backend.solve(&ocp, &mut it).map_err(|e| match e {
        SolveError::InvalidProblem(m) => {
            CmdError::usage(format!("{}: invalid problem: {m}", args.ocp.display()))
        }
        other => CmdError::failed(format!("{} failed: {other}", args.backend)),
    })?;
    // the torques evaluated by a fresh single-shooting rollout: the figure to
    // compare with any other solver
    let checked = SolveRecord::rollout_check(&ocp, &mut ws, &it.u);
    let status = report.status.as_str();
    let record = SolveRecord::new(
        &ocp,
        args.backend.name(),
        start,
        status,
        &report,
        &it,
        checked,
    );
    emit(&args, &record)
}

/// `--evaluate`: the rollout of the instance's `initial_guess`, no solve.
fn evaluate(args: &Args) -> Result<(), CmdError> {
    let (inst, ocp) = load_instance(&args.ocp)?;
    let g = inst.initial_guess.as_ref().ok_or_else(|| {
        CmdError::usage(format!(
            "{}: --evaluate needs an `initial_guess` (the Nc torques to evaluate)",
            args.ocp.display()
        ))
    })?;
    let u: Vec<Vec5> = g.iter().map(|t| Vec5::from(*t)).collect();
    let mut ws = nmpc_core::prediction::PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    let t = std::time::Instant::now();
    let ok = ocp.rollout(&mut ws, &u, &mut xs).is_ok();
    let mut report = SolveReport::new(nmpc_core::SolveStatus::Converged);
    let (status, cost, viol) = if ok {
        let (v, worst) = ocp.violations(&u, &xs, None);
        report.worst_violations = worst;
        (report.max_slack, report.worst_slacks) = ocp.slacks(&xs);
        ("evaluated", ocp.cost(&u, &xs), v)
    } else {
        ("rollout_failed", f64::NAN, f64::NAN)
    };
    report.cost = cost;
    report.max_violation = viol;
    report.function_evals = ocp.np();
    report.solve_time = t.elapsed().as_secs_f64();
    let it = Iterate {
        u,
        x: xs,
        lambda_dyn: Vec::new(),
        valid: ok,
    };
    let checked = (finite(cost), finite(viol));
    let record = SolveRecord::new(
        &ocp,
        "evaluate",
        "initial_guess",
        status,
        &report,
        &it,
        checked,
    );
    emit(args, &record)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn emit(args: &Args, record: &SolveRecord) -> Result<(), CmdError> {
    if args.json {
        let text = serde_json::to_string(record)
            .map_err(|e| CmdError::failed(format!("serializing the report: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", text_report(&args.ocp, record));
    }
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}"))
        .unwrap_or_else(|| "n/a".into())
}

/// The text report of `o` for the instance at `path`.
fn text_report(path: &std::path::Path, o: &SolveRecord) -> String {
    let mut s = String::new();
    // a String's fmt::Write never fails
    macro_rules! out {
        ($($a:tt)*) => {{
            let _ = writeln!(s, $($a)*);
        }};
    }
    // one name column for the violations and the slacks, as wide as the
    // longest name (`friction cone rear +, stage 12`), at least 28
    let w = o
        .worst_violations
        .iter()
        .chain(&o.worst_slacks)
        .map(|v| v.name.chars().count())
        .fold(NAME_COLUMN, usize::max);
    out!(
        "instance          {} (t0 = {:.6} s, Np = {}, Nc = {})",
        path.display(),
        o.t0,
        o.np,
        o.nc
    );
    if o.backend == "evaluate" {
        out!("backend           none: --evaluate (rollout of initial_guess, no solve)");
    } else {
        out!(
            "backend           {} (default settings), start {}",
            o.backend,
            o.start
        );
    }
    out!("status            {}", o.status);
    out!("cost              {}", opt(o.cost));
    out!(
        "iterations        {} (QP interior-point iterations {}, stage evaluations {})",
        o.iterations,
        o.qp_iterations,
        o.function_evals
    );
    out!(
        "solve time        {:.3} ms (linearize {:.3}, qp {:.3}, line search {:.3})",
        o.solve_time_ms,
        o.times_ms.linearize,
        o.times_ms.qp,
        o.times_ms.line_search
    );
    out!("max violation     {}", opt(o.max_violation));
    out!("kkt residual      {}", opt(o.kkt_residual));
    out!(
        "rollout of tau    cost {}, max limit violation {}",
        opt(o.rollout_cost),
        opt(o.rollout_max_violation)
    );
    if o.worst_violations.is_empty() {
        out!("worst violations  none");
    } else {
        out!("worst violations");
        for v in &o.worst_violations {
            out!("  {:<w$} {:.3e}", v.name, v.amount);
        }
    }
    if !o.worst_slacks.is_empty() {
        // joint-limit slacks are angles; contact slacks forces or moments
        let unit = if o.worst_slacks.iter().all(|v| v.name.starts_with('q')) {
            "rad"
        } else {
            "rad, N or N m by row"
        };
        out!("soft-limit slacks (largest {:.3e} {unit})", o.max_slack);
        for v in &o.worst_slacks {
            out!("  {:<w$} {:.3e}", v.name, v.amount);
        }
    }
    out!("torques [N m]     (tau1 ankle, tau2 stance knee, tau3 stance hip, tau4 swing hip, tau5 swing knee)");
    for (i, t) in o.tau.iter().enumerate() {
        out!(
            "  tau_{i:<3} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4}",
            t[0],
            t[1],
            t[2],
            t[3],
            t[4]
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use nmpc_core::ocp::{TimesMs, SOLVE_SCHEMA};
    use nmpc_core::Violation;

    fn record(violations: &[&str], slacks: &[&str]) -> SolveRecord {
        let named = |names: &[&str]| -> Vec<Violation> {
            names
                .iter()
                .enumerate()
                .map(|(i, n)| Violation {
                    name: (*n).into(),
                    amount: 1e-3 / (i + 1) as f64,
                })
                .collect()
        };
        SolveRecord {
            schema: SOLVE_SCHEMA.into(),
            backend: "sqp".into(),
            start: "cold".into(),
            t0: 0.5,
            np: 20,
            nc: 10,
            status: "converged".into(),
            cost: Some(1.0),
            iterations: 3,
            qp_iterations: 0,
            function_evals: 60,
            solve_time_ms: 1.0,
            times_ms: TimesMs {
                linearize: 0.5,
                qp: 0.4,
                line_search: 0.1,
                total: 1.0,
            },
            max_violation: Some(1e-3),
            kkt_residual: None,
            worst_violations: named(violations),
            max_slack: 1e-3,
            worst_slacks: named(slacks),
            rollout_cost: Some(1.0),
            rollout_max_violation: Some(1e-3),
            tau: vec![[0.0; 5]; 10],
            x: vec![[0.0; 10]; 20],
        }
    }

    /// Column (in characters) where the amount starts on each listed line
    /// (the indented lines of the violation and slack sections).
    fn amount_columns(text: &str, names: &[&str]) -> Vec<usize> {
        text.lines()
            .filter_map(|l| {
                let n = names.iter().find(|n| l.starts_with(&format!("  {n} ")))?;
                let rest = &l[2 + n.len()..];
                Some(2 + n.chars().count() + rest.len() - rest.trim_start().len())
            })
            .collect()
    }

    #[test]
    fn the_name_column_fits_the_longest_contact_row_name() {
        let long = "friction cone rear +, stage 12";
        let longer = "centre of pressure heel slack, stage 19";
        let viol = ["normal force, stage 3", long, "q2 lower, stage 1"];
        let slack = ["q4 lower slack, stage 4", longer];
        let text = text_report(std::path::Path::new("x.json"), &record(&viol, &slack));
        let all: Vec<&str> = viol.iter().chain(&slack).copied().collect();
        let cols = amount_columns(&text, &all);
        assert_eq!(cols.len(), all.len(), "every row listed:\n{text}");
        // one column for both sections, one space past the longest name
        let want = 2 + longer.len() + 1;
        assert!(
            cols.iter().all(|&c| c == want),
            "{cols:?} != {want}:\n{text}"
        );
        // short names keep the 28-character column
        let short = ["normal force, stage 3"];
        let text = text_report(std::path::Path::new("x.json"), &record(&short, &[]));
        assert_eq!(amount_columns(&text, &short), vec![2 + NAME_COLUMN + 1]);
    }
}
