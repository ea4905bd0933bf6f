//! Sensors and timing (the `sensors` section, docs/sensors.md): seeded
//! reproducibility, encoder quantization, rates by filtered finite
//! differences, the computation delay, and the validation of the section.
//! Runs are a few dozen control ticks long.

use biped_model::{
    actuator_to_generalized, generalized_to_actuator, relative_angles, BipedModel, Vec5,
};
use walker_sim::sensors::{ActuatorDelay, SensorModel};
use walker_sim::{LogRow, RateSensing, RunOptions, Scenario, SensorSettings, Simulation};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");
const PAPER_NOISE: &str = include_str!("../../../scenarios/paper-noise.ron");
const PAPER_NOISE_NO_NDO: &str = include_str!("../../../scenarios/paper-noise-no-ndo.ron");

fn paper() -> Scenario {
    Scenario::from_ron(PAPER, "paper.ron").unwrap_or_else(|e| panic!("{e}"))
}

fn paper_noise() -> Scenario {
    Scenario::from_ron(PAPER_NOISE, "paper-noise.ron").unwrap_or_else(|e| panic!("{e}"))
}

/// The first `ticks` control ticks of `sc` (the run is not finished).
fn rows(sc: &Scenario, ticks: usize) -> Vec<LogRow> {
    let mut sim = Simulation::new(sc, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..ticks {
        sim.step();
        assert!(!sim.finished(), "the run ended early: {:?}", sim.events());
    }
    sim.rows().to_vec()
}

/// Every simulated (non-timing) value of a log, as bits.
fn bits(rows: &[LogRow]) -> Vec<u64> {
    let mut v = Vec::new();
    for r in rows {
        v.push(r.t.to_bits());
        v.push(r.step as u64);
        for a in [
            &r.theta,
            &r.thetadot,
            &r.theta_ref,
            &r.tau,
            &r.tau_nmpc,
            &r.td_true,
            &r.td_hat,
        ] {
            v.extend(a.iter().map(|x| x.to_bits()));
        }
        for a in [&r.theta_meas, &r.thetadot_meas].into_iter().flatten() {
            v.extend(a.iter().map(|x| x.to_bits()));
        }
        v.extend(r.hip.iter().chain(&r.tip).map(|x| x.to_bits()));
        v.push(r.iterations as u64);
    }
    v
}

fn max_abs_diff(a: &[f64; 5], b: &[f64; 5]) -> f64 {
    (0..5).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max)
}

#[test]
fn the_same_seed_gives_the_same_noisy_log_bit_for_bit() {
    let sc = paper_noise();
    let a = rows(&sc, 30);
    let b = rows(&sc, 30);
    assert_eq!(bits(&a), bits(&b));
    // and the law did see a noisy state, not the true one
    let seen = |r: &LogRow| (r.theta_meas.unwrap(), r.thetadot_meas.unwrap());
    assert!(a.iter().all(|r| r.theta_meas.is_some()));
    let angle_err = a
        .iter()
        .map(|r| max_abs_diff(&seen(r).0, &r.theta))
        .fold(0.0, f64::max);
    let rate_err = a
        .iter()
        .map(|r| max_abs_diff(&seen(r).1, &r.thetadot))
        .fold(0.0, f64::max);
    assert!(angle_err > 1e-6 && angle_err < 1e-3, "{angle_err}");
    assert!(rate_err > 1e-4 && rate_err < 0.5, "{rate_err}");
}

#[test]
fn another_seed_gives_a_different_log() {
    let sc = paper_noise();
    let mut other = sc.clone();
    other.seed = sc.seed + 1;
    let (a, b) = (rows(&sc, 20), rows(&other, 20));
    assert_eq!(a.len(), b.len());
    assert_ne!(bits(&a), bits(&b));
    // the noise differs from the first sample on, so does the true state
    // once a torque computed from it has acted
    assert_ne!(a[0].theta_meas, b[0].theta_meas);
    assert!(a.iter().zip(&b).any(|(x, y)| x.theta != y.theta));
}

#[test]
fn an_ideal_sensors_section_leaves_the_loop_as_it_was() {
    let none = paper();
    assert_eq!(none.sensors, None);
    let text = PAPER.trim_end().trim_end_matches(')').to_string() + "    sensors: (),\n)\n";
    let ideal = Scenario::from_ron(&text, "paper-ideal-sensors").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ideal.sensors, Some(SensorSettings::default()));
    let (a, b) = (rows(&none, 15), rows(&ideal, 15));
    let strip = |rows: &[LogRow]| {
        let mut v = rows.to_vec();
        for r in &mut v {
            r.theta_meas = None;
            r.thetadot_meas = None;
        }
        bits(&v)
    };
    assert_eq!(strip(&a), strip(&b));
    assert!(a.iter().all(|r| r.theta_meas.is_none()));
    for r in &b {
        assert_eq!(r.theta_meas, Some(r.theta));
        assert_eq!(r.thetadot_meas, Some(r.thetadot));
    }
}

/// Sample `motion(t) = (θ, θ̇)` every `dt` from 0 to `t_end` with sensors
/// `settings`; returns (t, seen, true) of every sample.
fn sample(
    settings: SensorSettings,
    dt: f64,
    t_end: f64,
    initial_rate: Vec5,
    motion: impl Fn(f64) -> (Vec5, Vec5),
) -> Vec<(f64, ndo::Measurement, Vec5, Vec5)> {
    let model = BipedModel::new(paper().model).unwrap();
    let (th0, _) = motion(0.0);
    let mut s = SensorModel::new(settings, 7, model, 0.0, &th0, &initial_rate);
    let n = (t_end / dt).round() as usize;
    (1..=n)
        .map(|k| {
            let t = k as f64 * dt;
            let (th, thd) = motion(t);
            (t, s.sample(t, &th, &thd, false), th, thd)
        })
        .collect()
}

#[test]
fn quantization_error_is_at_most_half_a_count_and_on_the_encoder_grid() {
    let counts = 4096u64; // coarse, so that the grid is visible
    let delta = std::f64::consts::TAU / counts as f64;
    let settings = SensorSettings {
        encoder_counts: Some(counts),
        ..SensorSettings::default()
    };
    let motion = |t: f64| {
        let th = Vec5::new(
            0.02 + 0.3 * t,
            -0.55 + 0.8 * (3.0 * t).sin(),
            0.01 * t,
            -0.18 - 0.5 * t,
            -0.49 + 0.7 * (2.0 * t).cos(),
        );
        (th, Vec5::zeros())
    };
    let mut worst: f64 = 0.0;
    for (_, m, th, _) in sample(settings, 1e-3, 2.0, Vec5::zeros(), motion) {
        let (q_seen, q_true) = (relative_angles(&m.theta), relative_angles(&th));
        for k in 0..5 {
            let c = q_seen[k] / delta;
            assert!(
                (c - c.round()).abs() < 1e-6,
                "q{k} = {} off the grid",
                q_seen[k]
            );
            let e = (q_seen[k] - q_true[k]).abs();
            assert!(
                e <= 0.5 * delta * (1.0 + 1e-9),
                "q{k}: error {e} > half a count"
            );
            worst = worst.max(e);
        }
    }
    // the bound is reached, not just respected by exact angles
    assert!(worst > 0.45 * delta, "{worst}");

    // in the loop: what the law saw is on the grid of a 17-bit encoder
    let mut sc = paper();
    sc.sensors = Some(SensorSettings {
        encoder_counts: Some(1 << 17),
        ..SensorSettings::default()
    });
    let delta = std::f64::consts::TAU / f64::from(1u32 << 17);
    for r in rows(&sc, 10) {
        let q_seen = relative_angles(&Vec5::from(r.theta_meas.unwrap()));
        let q_true = relative_angles(&Vec5::from(r.theta));
        for k in 0..5 {
            let c = q_seen[k] / delta;
            assert!(
                (c - c.round()).abs() < 1e-6,
                "t = {}: q{k} off the grid",
                r.t
            );
            assert!((q_seen[k] - q_true[k]).abs() <= 0.5 * delta * (1.0 + 1e-9));
        }
    }
}

#[test]
fn differentiated_rates_of_a_known_motion_converge() {
    let dt = 1e-3;
    let rates = |fc: f64| SensorSettings {
        rates: RateSensing::Differentiated { cutoff_hz: fc },
        ..SensorSettings::default()
    };
    // a ramp: the finite difference is exact, the filter forgets its wrong
    // start (0 rad/s) as exp(−2π f_c t)
    let b = Vec5::new(0.9, -0.4, 0.1, 1.3, -2.0);
    let ramp = move |t: f64| (Vec5::new(0.01, -0.5, 0.0, -0.2, -0.5) + b * t, b);
    let fc = 20.0;
    for (t, m, _, thd) in sample(rates(fc), dt, 0.25, Vec5::zeros(), ramp) {
        let err = (m.thetadot - thd).norm();
        // the discrete filter decays as (1 − α)^k = exp(−2π f_c t) exactly
        let want = b.norm() * (-std::f64::consts::TAU * fc * t).exp();
        assert!(
            (err - want).abs() <= 1e-9 * b.norm() + 1e-9 * want,
            "t = {t}: {err} vs {want}"
        );
    }
    // a 1 Hz sine: after the start-up, the error is the first-order lag (and
    // half a sample of the difference), and it shrinks with the cutoff
    let w = std::f64::consts::TAU;
    let amp = Vec5::new(0.3, 0.5, 0.05, 0.4, 0.6);
    let sine = move |t: f64| (amp * (w * t).sin(), amp * (w * (w * t).cos()));
    let steady_error = |fc: f64| {
        sample(rates(fc), dt, 3.0, amp * w, sine)
            .iter()
            .filter(|(t, ..)| *t > 1.0)
            .map(|(_, m, _, thd)| (m.thetadot - thd).amax())
            .fold(0.0, f64::max)
    };
    let peak_rate = amp.amax() * w;
    let mut last = f64::INFINITY;
    for fc in [5.0, 20.0, 100.0] {
        let e = steady_error(fc);
        let bound = peak_rate * (w / (std::f64::consts::TAU * fc) + 0.5 * w * dt) * 1.05;
        assert!(e <= bound, "f_c = {fc}: error {e} > {bound}");
        assert!(e < last, "f_c = {fc}: error {e} not below {last}");
        last = e;
    }
    // at 100 Hz: about 1 % of the peak rate (lag 1 %, half a sample 0.3 %)
    assert!(last < 0.015 * peak_rate, "{last}");
}

#[test]
fn the_delay_line_shifts_commands_by_exactly_d_steps() {
    let cmd = |j: usize| Vec5::from_fn(|k, _| (10 * j + k) as f64);
    for d in [0, 1, 3] {
        let mut line = ActuatorDelay::new(d);
        for j in 0..20 {
            let applied = line.apply(&cmd(j));
            assert_eq!(applied, cmd(j.saturating_sub(d)), "d = {d}, step {j}");
        }
    }
}

#[test]
fn the_applied_torque_in_the_loop_is_the_command_of_d_plant_steps_earlier() {
    // a control tick every plant step, so that each log row is one plant
    // step: row k applies what the law commanded at row k − d
    let d = 3;
    let mut sc = paper();
    sc.simulation.control_period = sc.simulation.dt;
    sc.sensors = Some(SensorSettings {
        delay: d as f64 * sc.simulation.dt,
        ..SensorSettings::default()
    });
    sc.validate("delay").unwrap();
    let (lo, hi) = (sc.controller.limits.tau_min, sc.controller.limits.tau_max);
    let mut sim = Simulation::new(&sc, &RunOptions::default()).unwrap();
    // the generalized torque the plant integrated with, step by step
    let mut plant_torque = Vec::new();
    for _ in 0..40 {
        sim.step();
        plant_torque.push(sim.plant().outputs().applied);
    }
    let rows = sim.rows().to_vec();
    // the command of a row: sat(τ_NMPC − R⁻ᵀ T̂_d), as the law forms it
    let commanded: Vec<Vec5> = rows
        .iter()
        .map(|r| {
            let mut c = Vec5::from(r.tau_nmpc) - generalized_to_actuator(&Vec5::from(r.td_hat));
            for k in 0..5 {
                c[k] = c[k].clamp(lo[k], hi[k]);
            }
            c
        })
        .collect();
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(
            Vec5::from(r.tau),
            commanded[k.saturating_sub(d)],
            "row {k} (t = {})",
            r.t
        );
        assert_eq!(
            plant_torque[k],
            actuator_to_generalized(&commanded[k.saturating_sub(d)]),
            "plant step {k}"
        );
    }
    // (and the commands do change from step to step)
    assert!(commanded.windows(2).all(|w| w[0] != w[1]));
}

/// `paper-noise.ron` with its sensors section replaced by `section`.
fn with_sensors(section: &str) -> Result<Scenario, String> {
    let start = PAPER_NOISE
        .find("    sensors: (")
        .expect("a sensors section");
    let text = format!("{}    sensors: ({section}),\n)\n", &PAPER_NOISE[..start]);
    Scenario::from_ron(&text, "bad.ron").map_err(|e| e.to_string())
}

#[test]
fn invalid_sensor_settings_are_refused_with_the_field_named() {
    with_sensors("").expect("an empty section is valid");
    with_sensors("encoder_counts: Some(1), delay: 0.01").expect("valid");
    for (section, field) in [
        ("angle_noise: -1e-5", "sensors.angle_noise"),
        ("angle_noise: NaN", "sensors.angle_noise"),
        ("rates: Measured(noise: -0.1)", "sensors.rates.noise"),
        ("encoder_counts: Some(0)", "sensors.encoder_counts"),
        (
            "rates: Differentiated(cutoff_hz: 0.0)",
            "sensors.rates.cutoff_hz",
        ),
        (
            "rates: Differentiated(cutoff_hz: -50.0)",
            "sensors.rates.cutoff_hz",
        ),
        (
            "rates: Differentiated(cutoff_hz: 500.0)",
            "sensors.rates.cutoff_hz",
        ),
        ("delay: 0.0015", "sensors.delay"),
        ("delay: -0.001", "sensors.delay"),
        ("delay: inf", "sensors.delay"),
    ] {
        let e = with_sensors(section).expect_err(section);
        assert!(
            e.contains(&format!("`{field}`")) && e.starts_with("bad.ron"),
            "{section}: {e}"
        );
    }
    // unknown and mistyped keys: the parser names them
    let e = with_sensors("encoder_bits: 17").unwrap_err();
    assert!(e.contains("encoder_bits"), "{e}");
    let e = with_sensors("encoder_counts: Some(-3)").unwrap_err();
    assert!(e.contains("sensors.encoder_counts"), "{e}");
}

#[test]
fn the_noise_scenarios_are_the_paper_scenario_with_sensors() {
    let paper = paper();
    let noise = paper_noise();
    let no_ndo = Scenario::from_ron(PAPER_NOISE_NO_NDO, "paper-noise-no-ndo.ron").unwrap();
    let s = noise.sensors.expect("paper-noise has sensors");
    assert_eq!(s.encoder_counts, Some(131072));
    assert_eq!(s.rates, RateSensing::Differentiated { cutoff_hz: 50.0 });
    assert_eq!(s.delay_steps(noise.simulation.dt), 1);
    let mut want = paper.clone();
    want.name = noise.name.clone();
    want.description = noise.description.clone();
    want.sensors = noise.sensors;
    assert_eq!(noise, want);
    want.name = no_ndo.name.clone();
    want.description = no_ndo.description.clone();
    want.observer.enabled = false;
    assert_eq!(no_ndo, want);
}
