//! Sensors and timing between the plant and the control law: encoder
//! quantization, white noise, rates by filtered finite differences, and a
//! computation delay of the applied torque. Everything the controller and
//! the observer see passes through [`SensorModel`]; every torque the plant
//! receives passes through [`ActuatorDelay`]. The log keeps the true state.
//!
//! The model, per sensor sample (the plant step `simulation.dt`):
//!
//! ```text
//! q      = R θ                                  the five actuated joint angles (ankle, knees, hips)
//! q̃      = Q(q + σ_θ n),   Q(x) = δ·round(x/δ), δ = 2π/N     one encoder per joint, N counts/rev
//! θ̃      = R⁻¹ q̃                                what the law sees as angles
//! rates, Measured:        θ̃̇ = R⁻¹ (q̇ + σ_ω n)                (one rate sensor per joint)
//! rates, Differentiated:  r_k = (θ̃_k − θ̃_{k−1}) / h_k,
//!                         θ̃̇_k = θ̃̇_{k−1} + α_k (r_k − θ̃̇_{k−1}),   α_k = 1 − exp(−2π f_c h_k)
//! applied torque          τ_applied,j = τ_commanded,j−d        d = delay / dt plant steps
//! ```
//!
//! `n` are independent standard normal deviates drawn from one PCG stream
//! (`rand_pcg::Pcg64Mcg`) seeded with the scenario's `seed`, in a fixed order
//! (the five angle deviates, then the five rate deviates, of each sample), so
//! a run is reproducible bit for bit; the integer stream is portable, the
//! normal deviates use the platform's `ln`/`exp` in their rare tail branch.
//!
//! See `docs/sensors.md` for the choices (why joint angles, the start of the
//! filter, touchdowns, the delay at a leg switch) and the study.

use crate::scenario::ScenarioError;
use biped_model::{r_inverse, relative_angles, switch_vector, BipedData, BipedModel, Vec5};
use ndo::Measurement;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::VecDeque;

/// Where the law's rates come from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RateSensing {
    /// Measured by a rate sensor on each joint: the true joint rates `q̇`
    /// plus white noise of standard deviation `noise` [rad/s].
    Measured {
        /// σ of the joint-rate noise [rad/s] (0: exact rates).
        noise: f64,
    },
    /// Estimated by finite differences of the measured (quantized, noisy)
    /// angles, low-passed by a first-order filter of cutoff `cutoff_hz`.
    Differentiated {
        /// Cutoff frequency of the first-order low-pass [Hz]; below the
        /// sensor Nyquist frequency `1 / (2 simulation.dt)`.
        cutoff_hz: f64,
    },
}

impl Default for RateSensing {
    fn default() -> Self {
        RateSensing::Measured { noise: 0.0 }
    }
}

/// The `sensors` section of a scenario. Every part is off by default
/// (`sensors: ()` is ideal sensing through the same pipeline).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorSettings {
    /// Encoder resolution [counts per revolution] of each joint angle
    /// (`None`: exact angles). E.g. `Some(131072)` for a 17-bit encoder.
    pub encoder_counts: Option<u64>,
    /// σ of the white noise on each joint angle, added before the
    /// quantization [rad].
    pub angle_noise: f64,
    /// The rates the law sees.
    pub rates: RateSensing,
    /// Computation delay [s]: the torque commanded at a plant step is applied
    /// this much later; a whole multiple of `simulation.dt` (0: none).
    pub delay: f64,
}

impl SensorSettings {
    /// Check every value against the plant step `dt`.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field (`sensors.…`).
    pub fn validate(&self, origin: &str, dt: f64) -> Result<(), ScenarioError> {
        let bad = |field: &str, reason: String| ScenarioError::Invalid {
            origin: origin.to_string(),
            field: format!("sensors.{field}"),
            reason,
        };
        if self.encoder_counts == Some(0) {
            return Err(bad(
                "encoder_counts",
                "must be at least 1 count per revolution (or None for exact angles), got 0".into(),
            ));
        }
        let sigma = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("a standard deviation must be finite and >= 0, got {v}"),
                ))
            }
        };
        sigma("angle_noise", self.angle_noise)?;
        match self.rates {
            RateSensing::Measured { noise } => sigma("rates.noise", noise)?,
            RateSensing::Differentiated { cutoff_hz } => {
                let nyquist = 0.5 / dt;
                if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < nyquist) {
                    return Err(bad(
                        "rates.cutoff_hz",
                        format!("must be > 0 and below the sensor Nyquist frequency 1/(2 simulation.dt) = {nyquist} Hz, got {cutoff_hz}"),
                    ));
                }
            }
        }
        let d = self.delay;
        if !(d.is_finite() && d >= 0.0) {
            return Err(bad("delay", format!("must be finite and >= 0 s, got {d}")));
        }
        let steps = d / dt;
        if (steps - steps.round()).abs() > 1e-9 {
            return Err(bad(
                "delay",
                format!("must be a whole number of plant steps (simulation.dt = {dt} s), got {d} s = {steps} steps"),
            ));
        }
        Ok(())
    }

    /// The delay in plant steps (after [`SensorSettings::validate`]).
    pub fn delay_steps(&self, dt: f64) -> usize {
        (self.delay / dt).round() as usize
    }
}

/// `sensors: (…)` in RON is the section itself (no `Some(…)`); a missing
/// section is `None`, the seed's ideal loop.
pub(crate) fn de_section<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Option<SensorSettings>, D::Error> {
    SensorSettings::deserialize(d).map(Some)
}

/// The inverse of [`de_section`] (used only when the section is present).
pub(crate) fn ser_section<S: Serializer>(
    v: &Option<SensorSettings>,
    s: S,
) -> Result<S::Ok, S::Error> {
    match v {
        Some(x) => x.serialize(s),
        None => s.serialize_none(),
    }
}

/// Sensor figures of a run (in the summary when the scenario has a
/// `sensors` section).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SensingSummary {
    /// Sensor samples taken.
    pub samples: usize,
    /// RMS of the measured minus the true absolute angles, over every
    /// sample and link [rad].
    pub angle_error_rms_rad: f64,
    /// Largest |measured − true| absolute angle [rad].
    pub angle_error_max_rad: f64,
    /// RMS of the seen minus the true absolute rates [rad/s].
    pub rate_error_rms_rad_s: f64,
    /// Largest |seen − true| absolute rate [rad/s].
    pub rate_error_max_rad_s: f64,
    /// The computation delay in plant steps.
    pub delay_steps: usize,
    /// Torque "chatter" per actuator: RMS of Δτ between consecutive applied
    /// plant steps (pairs across a touchdown left out) [N m].
    pub torque_chatter_rms_nm: [f64; 5],
    /// The same over all actuators [N m].
    pub torque_chatter_rms_nm_all: f64,
    /// RMS of the applied torque per actuator over every plant step [N m].
    pub torque_rms_nm: [f64; 5],
    /// Peak |τ| per actuator over every applied plant step [N m] (the
    /// summary's `peak_torque_nm` samples the start of each tick only).
    pub torque_peak_nm: [f64; 5],
}

/// The sensors of the robot: turns the true state of each sample into what
/// the law sees. See the module documentation for the model.
#[derive(Debug, Clone)]
pub struct SensorModel {
    settings: SensorSettings,
    rng: Pcg64Mcg,
    model: BipedModel,
    data: BipedData,
    /// The last sample (what the law sees now).
    last: Measurement,
    /// Time of the last sample [s].
    last_t: f64,
    // error statistics
    samples: usize,
    angle_sq: f64,
    angle_max: f64,
    rate_sq: f64,
    rate_max: f64,
}

impl SensorModel {
    /// The sensors of a run with `settings` (validated), seeded with `seed`,
    /// taking their first sample of the true state (`theta`, `thetadot`) at
    /// time `t`. `nominal` is the controller's model: the rate estimator
    /// maps its estimate through its impact map at a touchdown.
    ///
    /// The rate filter of [`RateSensing::Differentiated`] starts at the true
    /// initial rates (as if it had been running on the gait before `t`).
    pub fn new(
        settings: SensorSettings,
        seed: u64,
        nominal: BipedModel,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
    ) -> Self {
        let data = BipedData::new(&nominal);
        let mut s = Self {
            settings,
            rng: Pcg64Mcg::seed_from_u64(seed),
            model: nominal,
            data,
            last: Measurement::new(*theta, *thetadot),
            last_t: t,
            samples: 0,
            angle_sq: 0.0,
            angle_max: 0.0,
            rate_sq: 0.0,
            rate_max: 0.0,
        };
        let angles = s.measure_angles(theta);
        let rates = match s.settings.rates {
            RateSensing::Measured { noise } => s.measure_rates(thetadot, noise),
            RateSensing::Differentiated { .. } => *thetadot,
        };
        s.last = Measurement::new(angles, rates);
        s.record(theta, thetadot);
        s
    }

    /// The settings.
    pub fn settings(&self) -> &SensorSettings {
        &self.settings
    }

    /// The last sample: what the law sees now.
    pub fn last(&self) -> Measurement {
        self.last
    }

    /// The encoder step `2π / N` [rad] (`None`: exact angles).
    pub fn count(&self) -> Option<f64> {
        self.settings
            .encoder_counts
            .map(|n| std::f64::consts::TAU / n as f64)
    }

    /// Take the sample at time `t` of the true state (`theta`, `thetadot`,
    /// in the plant's current labels). `leg_switch`: a touchdown and leg
    /// switch happened since the last sample (the labels changed; the rate
    /// estimate is carried over through the nominal impact map).
    pub fn sample(
        &mut self,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        leg_switch: bool,
    ) -> Measurement {
        let h = t - self.last_t;
        let angles = self.measure_angles(theta);
        let rates = match self.settings.rates {
            RateSensing::Measured { noise } => self.measure_rates(thetadot, noise),
            RateSensing::Differentiated { cutoff_hz } => {
                if leg_switch {
                    // The touchdown ends the plant step early (h may be a
                    // microsecond) and the rates jump at the impact: no
                    // difference is taken over it. The estimator, told of
                    // the touchdown by the contact, maps its pre-impact
                    // estimate through the nominal impact map at the measured
                    // angles and relabels it; the differences restart from
                    // this sample.
                    let theta_old = switch_vector(&angles);
                    let v = self
                        .model
                        .impact(&mut self.data, &theta_old, &self.last.thetadot)
                        .map_or(self.last.thetadot, |i| i.thetadot_plus);
                    switch_vector(&v)
                } else if h > 0.0 {
                    let raw = (angles - self.last.theta) / h;
                    let alpha = 1.0 - (-std::f64::consts::TAU * cutoff_hz * h).exp();
                    self.last.thetadot + (raw - self.last.thetadot) * alpha
                } else {
                    self.last.thetadot
                }
            }
        };
        self.last = Measurement::new(angles, rates);
        self.last_t = t;
        self.record(theta, thetadot);
        self.last
    }

    /// Quantized, noisy absolute angles from the true ones (through the
    /// joint angles the encoders see).
    fn measure_angles(&mut self, theta: &Vec5) -> Vec5 {
        if self.settings.encoder_counts.is_none() && self.settings.angle_noise == 0.0 {
            return *theta;
        }
        let mut q = relative_angles(theta);
        if self.settings.angle_noise > 0.0 {
            for k in 0..5 {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                q[k] += self.settings.angle_noise * n;
            }
        }
        if let Some(step) = self.count() {
            for k in 0..5 {
                q[k] = (q[k] / step).round() * step;
            }
        }
        r_inverse() * q
    }

    /// Noisy absolute rates from the true ones (noise on the joint rates).
    fn measure_rates(&mut self, thetadot: &Vec5, noise: f64) -> Vec5 {
        if noise == 0.0 {
            return *thetadot;
        }
        let mut qd = relative_angles(thetadot);
        for k in 0..5 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            qd[k] += noise * n;
        }
        r_inverse() * qd
    }

    fn record(&mut self, theta: &Vec5, thetadot: &Vec5) {
        self.samples += 1;
        for k in 0..5 {
            let ea = self.last.theta[k] - theta[k];
            let er = self.last.thetadot[k] - thetadot[k];
            self.angle_sq += ea * ea;
            self.rate_sq += er * er;
            self.angle_max = self.angle_max.max(ea.abs());
            self.rate_max = self.rate_max.max(er.abs());
        }
    }

    /// The error figures so far (the torque figures are the delay line's).
    pub fn summary(&self, delay: &ActuatorDelay) -> SensingSummary {
        let n = (5 * self.samples).max(1) as f64;
        let (chatter, chatter_all, rms) = delay.torque_figures();
        let peak = delay.peak;
        SensingSummary {
            samples: self.samples,
            angle_error_rms_rad: (self.angle_sq / n).sqrt(),
            angle_error_max_rad: self.angle_max,
            rate_error_rms_rad_s: (self.rate_sq / n).sqrt(),
            rate_error_max_rad_s: self.rate_max,
            delay_steps: delay.steps(),
            torque_chatter_rms_nm: chatter,
            torque_chatter_rms_nm_all: chatter_all,
            torque_rms_nm: rms,
            torque_peak_nm: peak,
        }
    }
}

/// The actuator torques of the five actuated joints relabelled at a leg
/// switch, motor by motor: the knees and hips swap legs (with the signs of
/// the joint-angle conventions, `q_new = (·, q₄, −q₃, −q₂, q₁)`), and the new
/// stance ankle, the swing ankle the five-link model never commands, gets 0.
pub fn switch_actuators(tau: &Vec5) -> Vec5 {
    Vec5::new(0.0, tau[4], -tau[3], -tau[2], tau[1])
}

/// The computation delay: a first-in first-out line of `d` plant steps
/// between the law's commanded torque and the plant, plus the figures of
/// the applied torque (chatter: Δτ between consecutive plant steps).
#[derive(Debug, Clone)]
pub struct ActuatorDelay {
    d: usize,
    line: VecDeque<Vec5>,
    /// Applied torque of the previous plant step (`None` after a switch).
    prev: Option<Vec5>,
    dtau_sq: [f64; 5],
    dtau_n: usize,
    tau_sq: [f64; 5],
    tau_n: usize,
    peak: [f64; 5],
}

impl ActuatorDelay {
    /// A delay of `d` plant steps. Before the first command has gone through,
    /// the first command is applied (as if held from before the start).
    pub fn new(d: usize) -> Self {
        Self {
            d,
            line: VecDeque::with_capacity(d + 1),
            prev: None,
            dtau_sq: [0.0; 5],
            dtau_n: 0,
            tau_sq: [0.0; 5],
            tau_n: 0,
            peak: [0.0; 5],
        }
    }

    /// The delay [plant steps].
    pub fn steps(&self) -> usize {
        self.d
    }

    /// The torque commanded for this plant step goes in; the torque the
    /// plant gets over it comes out (the one commanded `d` steps ago).
    pub fn apply(&mut self, commanded: &Vec5) -> Vec5 {
        if self.line.is_empty() {
            for _ in 0..self.d {
                self.line.push_back(*commanded);
            }
        }
        self.line.push_back(*commanded);
        let applied = self.line.pop_front().unwrap_or(*commanded);
        if let Some(p) = self.prev {
            for k in 0..5 {
                let e = applied[k] - p[k];
                self.dtau_sq[k] += e * e;
            }
            self.dtau_n += 1;
        }
        for k in 0..5 {
            self.tau_sq[k] += applied[k] * applied[k];
            self.peak[k] = self.peak[k].max(applied[k].abs());
        }
        self.tau_n += 1;
        self.prev = Some(applied);
        applied
    }

    /// A touchdown switched the legs: the commands still in the line were
    /// given in the old labels; they reach the motors they were sent to
    /// ([`switch_actuators`]).
    pub fn leg_switch(&mut self) {
        for t in self.line.iter_mut() {
            *t = switch_actuators(t);
        }
        self.prev = None;
    }

    /// (chatter per actuator, chatter over all, torque RMS per actuator) [N m].
    fn torque_figures(&self) -> ([f64; 5], f64, [f64; 5]) {
        let n = self.dtau_n.max(1) as f64;
        let m = self.tau_n.max(1) as f64;
        let chatter = std::array::from_fn(|k| (self.dtau_sq[k] / n).sqrt());
        let all = (self.dtau_sq.iter().sum::<f64>() / (5.0 * n)).sqrt();
        (
            chatter,
            all,
            std::array::from_fn(|k| (self.tau_sq[k] / m).sqrt()),
        )
    }
}

/// The sensors and the delay line of one run (the closed loop's hooks).
#[derive(Debug, Clone)]
pub(crate) struct Sensing {
    pub sensors: SensorModel,
    pub delay: ActuatorDelay,
}

impl Sensing {
    /// The first sample of the true initial state, at t = 0.
    pub fn new(
        settings: SensorSettings,
        seed: u64,
        dt: f64,
        nominal: BipedModel,
        theta: &Vec5,
        thetadot: &Vec5,
    ) -> Self {
        Self {
            sensors: SensorModel::new(settings, seed, nominal, 0.0, theta, thetadot),
            delay: ActuatorDelay::new(settings.delay_steps(dt)),
        }
    }

    /// The sensor and torque figures of the run.
    pub fn summary(&self) -> SensingSummary {
        self.sensors.summary(&self.delay)
    }
}
