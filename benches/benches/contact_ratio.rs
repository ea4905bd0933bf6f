//! Issue #16's speed budget as what it is, a ratio, measured paired.
//!
//! The issue budgets the tick with every contact group on against the tick
//! without rows, on the machine its figures came from: `riccati_rti`
//! 0.3 ms against 0.14 ms (2.2×), `sqp_converged` 3 ms against 0.97 ms
//! (3.1×; docs/benchmarks.md, the first 20x10 table). On a shared machine
//! whose speed drifts over seconds (CPU steal), two criterion medians taken
//! a minute apart do not give that ratio reliably. This bench measures it
//! paired: for each instance and backend, two replays of the same recorded
//! ticks, one with the contact rows and one without, run whole sequences of
//! [`TICKS`] ticks in turn (order A B B A, so a linear drift cancels), and
//! each round gives one ratio `time(with) / time(without)`; the table
//! reports the median ratio and its 10–90 % range over the rounds, and the
//! median time per tick of each side.
//!
//! Instances: the paper run's ticks with [`paper_contact_groups`] (rows
//! violated on many ticks), and the long-sole walk over its push
//! ([`record_walk`]) with its own groups. Rounds: `BIPED_RATIO_ROUNDS`
//! (default 20).
//!
//! `cargo bench -p benches --bench contact_ratio`

use benches::{
    contact_backends, paper_contact_groups, percentile, record, record_walk, Recording, Replay,
    TICKS,
};
use nmpc_core::ContactConstraints;
use std::hint::black_box;

/// The budget of a backend (ratio to the tick without rows).
fn budget(backend: &str) -> Option<f64> {
    match backend {
        "riccati_rti" => Some(0.3 / 0.1362),
        "sqp_converged" => Some(3.0 / 0.9666),
        _ => None,
    }
}

/// The time of one whole sequence (the `control` calls only) [s].
fn sequence(r: &mut Replay) -> f64 {
    (0..TICKS)
        .map(|_| {
            let (out, dt) = r.tick();
            black_box(out);
            dt.as_secs_f64()
        })
        .sum()
}

/// One instance and backend: the per-round ratios and the times per tick
/// with and without rows [ms].
fn paired(
    rec: &Recording,
    backend: &nmpc_core::BackendSettings,
    groups: ContactConstraints,
    rounds: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut with = rec.settings.clone();
    with.solver = backend.clone();
    with.contact = groups;
    let mut without = with.clone();
    without.contact = ContactConstraints::default();
    let mut a = Replay::with_settings(rec, with, false);
    let mut z = Replay::with_settings(rec, without, false);
    // one untimed sequence each: caches, allocations, the warm start
    sequence(&mut a);
    sequence(&mut z);
    let (mut ratio, mut ta, mut tz) = (Vec::new(), Vec::new(), Vec::new());
    for round in 0..rounds {
        let (x, y) = if round % 2 == 0 {
            let x = sequence(&mut a);
            (x, sequence(&mut z))
        } else {
            let y = sequence(&mut z);
            (sequence(&mut a), y)
        };
        ratio.push(x / y);
        ta.push(x * 1e3 / TICKS as f64);
        tz.push(y * 1e3 / TICKS as f64);
    }
    (ratio, ta, tz)
}

fn main() {
    // `cargo bench` passes `--bench` (and any filter): nothing to choose here
    let rounds = match std::env::var("BIPED_RATIO_ROUNDS") {
        Err(_) => 20,
        Ok(v) => match v.parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("BIPED_RATIO_ROUNDS must be a whole number ≥ 1, got `{v}`");
                std::process::exit(2);
            }
        },
    };
    let paper = record();
    let walk = record_walk();
    let walk_groups = walk.settings.contact;
    println!("paired contact-row cost, 20x10, {rounds} rounds of {TICKS} ticks per side");
    println!();
    println!("| instance | backend | ms/tick with rows | ms/tick without | ratio, median | ratio, 10–90 % | issue budget |");
    println!("|---|---|---|---|---|---|---|");
    for (instance, rec, groups) in [
        ("paper replay", &paper, paper_contact_groups()),
        ("long-sole walk", &walk, walk_groups),
    ] {
        for (name, b) in contact_backends() {
            let (ratio, ta, tz) = paired(rec, &b, groups, rounds);
            println!(
                "| {instance} | `{name}` | {:.3} | {:.3} | {:.2} | {:.2}–{:.2} | {} |",
                percentile(&ta, 0.5),
                percentile(&tz, 0.5),
                percentile(&ratio, 0.5),
                percentile(&ratio, 0.1),
                percentile(&ratio, 0.9),
                budget(name).map_or("—".to_string(), |v| format!("≤ {v:.2}")),
            );
        }
    }
}
