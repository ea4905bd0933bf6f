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
use nmpc_core::{Iterate, Ocp, OcpInstance, SolveError, SolveReport, Vec10, Vec5, Violation};
use serde::Serialize;
use std::path::PathBuf;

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

/// Phase times [ms].
#[derive(Serialize)]
struct TimesMs {
    linearize: f64,
    qp: f64,
    line_search: f64,
    total: f64,
}

/// The `--json` output (`biped-nmpc/solve/1`, docs/ocp-schema.md).
#[derive(Serialize)]
struct SolveOutput<'a> {
    schema: &'static str,
    backend: &'a str,
    start: &'static str,
    t0: f64,
    np: usize,
    nc: usize,
    status: &'static str,
    cost: Option<f64>,
    iterations: usize,
    qp_iterations: usize,
    function_evals: usize,
    solve_time_ms: f64,
    times_ms: TimesMs,
    max_violation: Option<f64>,
    kkt_residual: Option<f64>,
    worst_violations: &'a [Violation],
    /// Largest slack of the soft limits (0 when all are hard) [rad].
    max_slack: f64,
    worst_slacks: &'a [Violation],
    rollout_cost: Option<f64>,
    rollout_max_violation: Option<f64>,
    tau: Vec<[f64; 5]>,
    x: Vec<[f64; 10]>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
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

fn arr5(v: &Vec5) -> [f64; 5] {
    std::array::from_fn(|k| v[k])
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
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    let (rollout_cost, rollout_viol) =
        if it.u.len() == ocp.nc() && ocp.rollout(&mut ws, &it.u, &mut xs).is_ok() {
            let (v, _) = ocp.violations(&it.u, &xs, None);
            (finite(ocp.cost(&it.u, &xs)), finite(v))
        } else {
            (None, None)
        };
    emit(
        &args,
        args.backend.name(),
        start,
        &ocp,
        &report,
        &it,
        rollout_cost,
        rollout_viol,
    )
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
    emit_with_status(
        args,
        "evaluate",
        "initial_guess",
        status,
        &ocp,
        &report,
        &it,
        finite(cost),
        finite(viol),
    )
}

fn emit(
    args: &Args,
    backend: &str,
    start: &'static str,
    ocp: &Ocp,
    report: &SolveReport,
    it: &Iterate,
    rollout_cost: Option<f64>,
    rollout_viol: Option<f64>,
) -> Result<(), CmdError> {
    emit_with_status(
        args,
        backend,
        start,
        report.status.as_str(),
        ocp,
        report,
        it,
        rollout_cost,
        rollout_viol,
    )
}

fn emit_with_status(
    args: &Args,
    backend: &str,
    start: &'static str,
    status: &'static str,
    ocp: &Ocp,
    report: &SolveReport,
    it: &Iterate,
    rollout_cost: Option<f64>,
    rollout_viol: Option<f64>,
) -> Result<(), CmdError> {
    let out = SolveOutput {
        schema: "biped-nmpc/solve/1",
        backend,
        start,
        t0: ocp.t0,
        np: ocp.np(),
        nc: ocp.nc(),
        status,
        cost: finite(report.cost),
        iterations: report.iterations,
        qp_iterations: report.qp_iterations,
        function_evals: report.function_evals,
        solve_time_ms: report.solve_time * 1e3,
        times_ms: TimesMs {
            linearize: report.times.linearize * 1e3,
            qp: report.times.qp * 1e3,
            line_search: report.times.line_search * 1e3,
            total: report.times.total * 1e3,
        },
        max_violation: finite(report.max_violation),
        kkt_residual: finite(report.kkt_residual),
        worst_violations: &report.worst_violations,
        max_slack: report.max_slack,
        worst_slacks: &report.worst_slacks,
        rollout_cost,
        rollout_max_violation: rollout_viol,
        tau: it.u.iter().map(arr5).collect(),
        x: it.x.iter().map(|x| std::array::from_fn(|k| x[k])).collect(),
    };
    if args.json {
        let text = serde_json::to_string(&out)
            .map_err(|e| CmdError::failed(format!("serializing the report: {e}")))?;
        println!("{text}");
    } else {
        print_text(args, &out);
    }
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}"))
        .unwrap_or_else(|| "n/a".into())
}

fn print_text(args: &Args, o: &SolveOutput) {
    println!(
        "instance          {} (t0 = {:.6} s, Np = {}, Nc = {})",
        args.ocp.display(),
        o.t0,
        o.np,
        o.nc
    );
    if o.backend == "evaluate" {
        println!("backend           none: --evaluate (rollout of initial_guess, no solve)");
    } else {
        println!(
            "backend           {} (default settings), start {}",
            o.backend, o.start
        );
    }
    println!("status            {}", o.status);
    println!("cost              {}", opt(o.cost));
    println!(
        "iterations        {} (QP interior-point iterations {}, stage evaluations {})",
        o.iterations, o.qp_iterations, o.function_evals
    );
    println!(
        "solve time        {:.3} ms (linearize {:.3}, qp {:.3}, line search {:.3})",
        o.solve_time_ms, o.times_ms.linearize, o.times_ms.qp, o.times_ms.line_search
    );
    println!("max violation     {}", opt(o.max_violation));
    println!("kkt residual      {}", opt(o.kkt_residual));
    println!(
        "rollout of tau    cost {}, max limit violation {}",
        opt(o.rollout_cost),
        opt(o.rollout_max_violation)
    );
    if o.worst_violations.is_empty() {
        println!("worst violations  none");
    } else {
        println!("worst violations");
        for v in o.worst_violations {
            println!("  {:<28} {:.3e}", v.name, v.amount);
        }
    }
    if !o.worst_slacks.is_empty() {
        println!("soft-limit slacks (largest {:.3e} rad)", o.max_slack);
        for v in o.worst_slacks {
            println!("  {:<28} {:.3e}", v.name, v.amount);
        }
    }
    println!("torques [N m]     (tau1 ankle, tau2 stance knee, tau3 stance hip, tau4 swing hip, tau5 swing knee)");
    for (i, t) in o.tau.iter().enumerate() {
        println!(
            "  tau_{i:<3} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4}",
            t[0], t[1], t[2], t[3], t[4]
        );
    }
}
