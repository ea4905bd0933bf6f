//! NMPC cost per control tick, warm-started, over a realistic closed-loop
//! sequence, and layer by layer.
//!
//! Setup (once, untimed): the paper scenario (`scenarios/paper.ron`, its own
//! horizon Np = 20, Nc = 10) is run in closed loop with
//! `walker_sim::Simulation` up to t = 0.29 s; then for 101 consecutive control
//! ticks (t ≈ 0.29..1.30 s: late single support, the touchdown near 1.02 s
//! with its event-triggered tick, double support, lift-off near 1.26 s) the
//! inputs of each tick — `(t, step, phase, x0)` and a clone of the
//! (re-phased) reference — are recorded.
//!
//! The same ticks are replayed at every horizon (the controller's settings
//! with `horizon.np`/`nc` replaced), so all horizons and backends see the same
//! states. Recording a closed loop per horizon (`RunOptions::horizon`) is not
//! possible here: at Np = 10, Nc = 5 the paper run lands 119 ms late at
//! t = 1.099 s and ends there (the reference cannot be re-phased: the swing
//! knee would straighten), before the sequence is complete.
//!
//! Timed: `nmpc/<backend>/<Np>x<Nc>` replays those ticks through one
//! `NmpcController` with that backend and horizon: each iteration is one
//! `NmpcController::control` call on the next recorded tick, which is what
//! the closed loop does per tick (build the OCP from the reference, shift and
//! relabel the previous iterate, solve, clip). The controller, its iterate
//! and the backend workspace carry over from tick to tick. Tick 0 only primes
//! the warm start and is never timed; at the end of the sequence a new
//! controller is built and primed (untimed) and the replay starts again. At
//! setup, the replayed OCPs at 20x10 are checked to be the closed loop's own.
//! Backends:
//!
//! - `sqp_converged`: the scenario's settings (converged mode, `max_iter` 10);
//! - `sqp_condensed`: the same with the dense condensed QP (states eliminated;
//!   `SqpSettings::qp_form`), to measure against the sparse form;
//! - `sqp_rti`: the same, one real-time iteration per tick, whole tick timed
//!   (linearization + QP + update);
//! - `sqp_rti_feedback`: as the closed loop runs RTI: after each tick the
//!   controller prepares the next one from the predicted state
//!   (`NmpcController::prepare`, untimed); the timed `control` call is the
//!   feedback phase only (measured state → torque). Its solution quality is
//!   not representative here: the replayed next state follows the recording
//!   controller's torque, not the one this controller predicted with;
//! - `riccati_converged`, `riccati_rti`, `riccati_rti_feedback`: the same
//!   three with the Riccati interior-point QP solver (issue 9), also at
//!   (10, 10) and (20, 20);
//! - `slsqp`: NLopt SLSQP, default settings (only with `--features slsqp`).
//!
//! Layers (20x10, one mid-sequence OCP at its converged solution):
//! `nmpc/linearize_horizon/20x10` linearizes all Np stages (RK4 with exact
//! sensitivities, as one SQP iteration does); `nmpc/qp_solve/20x10` is the QP
//! part of an RTI tick (QP assembly, clarabel update and solve) as timed by
//! the backend's own `PhaseTimes::qp`, summed over the replayed ticks
//! (clarabel is private to nmpc-core, so this is how it is isolated).
//!
//! Before timing, the setup replays the sequence once per backend and prints
//! per-tick statistics to stderr: status counts, the per-tick solve-time
//! distribution, and the relative cost difference to `sqp_converged` (costs
//! of the torques by a fresh rollout: the "same cost" check of sqp vs slsqp).

use benches::{
    contact_backends, paper_contact_groups, percentile, record, record_walk, Recording, Replay,
    TICKS,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use nmpc_core::prediction::PredictionWorkspace;
use nmpc_core::{
    BackendSettings, Iterate, NmpcSettings, Ocp, SqpMode, SqpSettings, StageLinearization, Vec10,
};
use std::hint::black_box;
use std::time::Duration;

/// Horizons of every backend; the `riccati` variants also run the two
/// without move blocking, (10, 10) and (20, 20).
const HORIZONS: [(usize, usize); 5] = [(10, 5), (10, 10), (20, 10), (20, 20), (40, 20)];

/// A benchmarked backend: name, settings, whether the next tick is prepared.
type Variant = (&'static str, BackendSettings, bool);

fn variants(rec: &Recording) -> Vec<Variant> {
    let conv = match &rec.settings.solver {
        BackendSettings::Sqp(s) => s.clone(),
        _ => SqpSettings::default(),
    };
    let rti = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        rti_steps: 1,
        ..conv.clone()
    };
    #[allow(unused_mut)]
    let mut v = vec![
        ("sqp_converged", BackendSettings::Sqp(conv.clone()), false),
        (
            "sqp_condensed",
            BackendSettings::Sqp(SqpSettings {
                qp_form: nmpc_core::QpForm::Condensed,
                ..conv.clone()
            }),
            false,
        ),
        ("sqp_rti", BackendSettings::Sqp(rti.clone()), false),
        ("sqp_rti_feedback", BackendSettings::Sqp(rti.clone()), true),
        ("riccati_converged", BackendSettings::Riccati(conv), false),
        ("riccati_rti", BackendSettings::Riccati(rti.clone()), false),
        ("riccati_rti_feedback", BackendSettings::Riccati(rti), true),
    ];
    #[cfg(feature = "slsqp")]
    v.push((
        "slsqp",
        BackendSettings::Slsqp(nmpc_core::SlsqpSettings::default()),
        false,
    ));
    v
}

/// One untimed replay per backend: faithfulness check and per-tick statistics.
fn report_sequence(rec: &Recording, np: usize, nc: usize) {
    let mut reference: Vec<(f64, &'static str)> = Vec::new();
    for (name, b, prep) in variants(rec) {
        let mut r = Replay::new(rec, (np, nc), &b, prep);
        let same_horizon = (np, nc) == (rec.settings.horizon.np, rec.settings.horizon.nc);
        let mut times = Vec::new();
        let mut costs = Vec::new();
        let mut status_of = Vec::new();
        let mut problems = Vec::new();
        let mut statuses = std::collections::BTreeMap::<&str, usize>::new();
        let mut ws = PredictionWorkspace::new(&rec.model);
        let mut xs = vec![Vec10::zeros(); np];
        let mut checked = 0;
        for k in 1..=TICKS {
            let (out, dt) = r.tick();
            let c = &r.ctrl;
            if name == "sqp_converged" && same_horizon {
                if let Some(o) = &rec.ocps[k] {
                    assert!(
                        c.ocp().to_instance(None) == o.to_instance(None),
                        "the replay of tick {k} built another OCP than the closed loop"
                    );
                    checked += 1;
                }
            }
            *statuses.entry(out.status.as_str()).or_default() += 1;
            status_of.push(out.status.as_str());
            problems.push(c.ocp().clone());
            times.push(dt.as_secs_f64() * 1e3);
            // cost of the torques by a fresh rollout (comparable across backends)
            let ocp = c.ocp();
            let u = &c.iterate().u;
            ocp.rollout(&mut ws, u, &mut xs).expect("rollout");
            costs.push(ocp.cost(u, &xs));
        }
        let note = if name == "sqp_converged" {
            reference = costs
                .iter()
                .copied()
                .zip(status_of.iter().copied())
                .collect();
            if same_horizon {
                format!("; {checked} ticks checked equal to the closed loop's OCP")
            } else {
                String::new()
            }
        } else {
            let rel: Vec<f64> = costs
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b.0) / b.0.abs())
                .collect();
            if name == "slsqp" {
                // the converged backends must agree: list every tick where they do not
                for (k, r) in rel.iter().enumerate().filter(|(_, r)| r.abs() > 1e-4) {
                    let o = &problems[k];
                    eprintln!(
                        "  disagreement at tick {} (t = {:.6} s, step {}): sqp_converged {} cost {:.6e}, slsqp {} cost {:.6e} (rel {r:+.2e}); reproduce: cargo xtask ocp --at {:.6} --horizon {np},{nc}",
                        k + 1,
                        o.t0,
                        rec.ticks[k + 1].step,
                        reference[k].1,
                        reference[k].0,
                        status_of[k],
                        costs[k],
                        o.t0
                    );
                }
            }
            format!(
                "; cost vs sqp_converged: median {:+.2e}, max |rel| {:.2e}",
                percentile(&rel, 0.5),
                rel.iter().fold(0.0f64, |m, v| m.max(v.abs()))
            )
        };
        eprintln!(
            "nmpc {np}x{nc} {name}: per-tick control [ms] p50 {:.3} p95 {:.3} max {:.3} mean {:.3}; statuses {statuses:?}{note}",
            percentile(&times, 0.5),
            percentile(&times, 0.95),
            times.iter().fold(0.0f64, |m, v| m.max(*v)),
            times.iter().sum::<f64>() / times.len() as f64,
        );
    }
}

fn bench_ticks(c: &mut Criterion) {
    let rec = record();
    let mut group = c.benchmark_group("nmpc");
    group.sampling_mode(SamplingMode::Flat);
    for (np, nc) in HORIZONS {
        report_sequence(&rec, np, nc);
        for (name, b, prep) in variants(&rec) {
            if !name.starts_with("riccati") && np == nc {
                continue;
            }
            group.sample_size(if name == "slsqp" && np >= 40 { 10 } else { 20 });
            let mut replay = Replay::new(&rec, (np, nc), &b, prep);
            group.bench_function(BenchmarkId::new(name, format!("{np}x{nc}")), |bch| {
                bch.iter_custom(|iters| timed_ticks(&mut replay, iters))
            });
        }
    }
    group.finish();
}

fn bench_layers(c: &mut Criterion) {
    let (np, nc) = (20, 10);
    let rec = record();
    let ocps = replayed_ocps(&rec, (np, nc));
    // a mid-sequence OCP at its converged solution
    let ocp = &ocps[TICKS / 2];
    assert_eq!((ocp.np(), ocp.nc()), (np, nc));
    let mut backend = rec.settings.solver.build().expect("backend");
    let mut it = Iterate::default();
    let r = backend.solve(ocp, &mut it).expect("solve");
    assert!(r.status.is_usable(), "{r:?}");
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut lin = vec![StageLinearization::default(); np];
    let mut group = c.benchmark_group("nmpc");
    group.bench_function(
        BenchmarkId::new("linearize_horizon", format!("{np}x{nc}")),
        |b| {
            b.iter(|| {
                let mut xprev = black_box(ocp.x0);
                for j in 0..np {
                    ocp.linearize_stage(&mut ws, j, &xprev, &it.u[ocp.input_index(j)], &mut lin[j])
                        .expect("linearize");
                    xprev = it.x[j];
                }
                black_box(&lin);
            })
        },
    );
    // the QP part of real-time iterations over the replayed ticks, by the backend's own timer
    let rti = variants(&rec)
        .into_iter()
        .find(|v| v.0 == "sqp_rti")
        .expect("sqp_rti")
        .1;
    let mut replay = Replay::new(&rec, (np, nc), &rti, false);
    group.sample_size(20);
    group.sampling_mode(SamplingMode::Flat);
    group.bench_function(BenchmarkId::new("qp_solve", format!("{np}x{nc}")), |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let (out, _) = replay.tick();
                let qp = out.report.map(|r| r.times.qp).unwrap_or(0.0);
                total += Duration::from_secs_f64(qp);
            }
            total
        })
    });
    group.finish();
}

/// The OCPs of a replay of the recording (converged sqp).
fn replayed_ocps(rec: &Recording, horizon: (usize, usize)) -> Vec<Ocp> {
    let (_, b, _) = variants(rec).swap_remove(0);
    let mut r = Replay::new(rec, horizon, &b, false);
    (1..=TICKS)
        .map(|_| {
            r.tick();
            r.ctrl.ocp().clone()
        })
        .collect()
}

/// One untimed replay: statuses, SQP and interior-point iterations per
/// tick (what the contact rows' cost per tick comes from), to stderr.
fn report_iterations(rec: &Recording, settings: &NmpcSettings, name: &str) {
    let mut r = Replay::with_settings(rec, settings.clone(), false);
    let mut statuses = std::collections::BTreeMap::<&str, usize>::new();
    let (mut sqp, mut qp, mut with_ipm) = (0, 0, 0);
    for _ in 1..=TICKS {
        let (out, _) = r.tick();
        *statuses.entry(out.status.as_str()).or_default() += 1;
        if let Some(rep) = out.report {
            sqp += rep.iterations;
            qp += rep.qp_iterations;
            // the equality shortcut counts 0 (clarabel) or 1 (riccati)
            with_ipm += usize::from(rep.qp_iterations > rep.iterations);
        }
    }
    let t = TICKS as f64;
    eprintln!(
        "nmpc 20x10 {name}: statuses {statuses:?}; per tick: SQP iterations {:.2}, QP interior-point iterations {:.2} ({:.2} per QP); ticks with an interior point {with_ipm}",
        sqp as f64 / t,
        qp as f64 / t,
        qp as f64 / sqp.max(1) as f64
    );
}

/// The time of the next `iters` ticks of `replay` (`control` calls only).
fn timed_ticks(replay: &mut Replay, iters: u64) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        let (out, dt) = replay.tick();
        total += dt;
        black_box(out);
    }
    total
}

/// Print the iterations of one untimed replay ([`report_iterations`]), then
/// time `nmpc/<id>/20x10`: one `control` call per recorded tick.
fn bench_replay(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    rec: &Recording,
    settings: NmpcSettings,
    prepare: bool,
    id: &str,
) {
    report_iterations(rec, &settings, id);
    let mut replay = Replay::with_settings(rec, settings, prepare);
    group.bench_function(BenchmarkId::new(id, "20x10"), |bch| {
        bch.iter_custom(|iters| timed_ticks(&mut replay, iters))
    });
}

/// Issue #16: every contact group on ([`paper_contact_groups`]), 20x10: `nmpc/<backend>_contact/20x10`. Before
/// timing, one untimed replay per backend prints its statuses and SQP and
/// interior-point iterations per tick ([`report_iterations`]).
fn bench_contact(c: &mut Criterion) {
    let rec = record();
    let mut group = c.benchmark_group("nmpc");
    group.sampling_mode(SamplingMode::Flat);
    group.sample_size(20);
    for (name, b, prep) in variants(&rec) {
        if !matches!(name, "sqp_converged" | "riccati_converged" | "riccati_rti") {
            continue;
        }
        let mut settings = rec.settings.clone();
        settings.solver = b.clone();
        settings.contact = paper_contact_groups();
        bench_replay(&mut group, &rec, settings, prep, &format!("{name}_contact"));
    }
    group.finish();
}

/// Issue #16 on an instance the rows are made for: the closed loop of
/// `scenarios/long-sole-push-contact.ron` over its hip push
/// ([`record_walk`]), with that scenario's groups. Unlike `bench_contact`, whose
/// replayed paper states need a centre of pressure beyond the sole, the
/// states here are those of a controller that plans with the rows.
/// `nmpc/<backend>_contact_walk/20x10`; iterations are printed first.
///
/// The same ticks with the rows off, `nmpc/<backend>_walk/20x10`, are the
/// denominator of this instance's cost ratio: the budget is a ratio
/// to the tick without contact rows (0.3 ms against 0.14 ms for
/// `riccati_rti`, 3 ms against 0.97 ms for `sqp_converged`, both measured on
/// the machine of docs/benchmarks.md's first tables), so both sides of it
/// must come from one run on the same states.
fn bench_contact_walk(c: &mut Criterion) {
    let rec = record_walk();
    let mut group = c.benchmark_group("nmpc");
    group.sampling_mode(SamplingMode::Flat);
    group.sample_size(20);
    for (name, b) in contact_backends() {
        let mut settings = rec.settings.clone();
        settings.solver = b;
        bench_replay(
            &mut group,
            &rec,
            settings.clone(),
            false,
            &format!("{name}_contact_walk"),
        );
        settings.contact = Default::default();
        bench_replay(&mut group, &rec, settings, false, &format!("{name}_walk"));
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_ticks,
    bench_layers,
    bench_contact,
    bench_contact_walk
);
criterion_main!(benches);
