//! # ndo: the enhanced nonlinear disturbance observer for SSP and DSP
//!
//! The seed paper's central contribution (seed eqs. 8–20, spec Section 12): an
//! observer that estimates the lumped disturbance torque `T_d` (model
//! mismatch, friction, external forces) from joint angles and rates only, with
//! separate forms for single and double support, and hands the estimate to
//! the controller.
//!
//! **All torques in this crate are generalized torques**, conjugate to the
//! absolute angles θ (`T = Rᵀ τ`, spec Section 6), not actuator torques.
//!
//! ## Plant as seen by the observer
//!
//! Bars denote the nominal model (the controller's), `T̄` the generalized torque
//! actually applied:
//!
//! ```text
//! SSP:  D̄(θ) θ̈ + H̄(θ, θ̇) + Ḡ(θ) = T̄ + T_d
//! DSP:  D̄(θ) θ̈ + H̄(θ, θ̇) + Ḡ(θ) = T̄ + T_d + Jᵀ λ,     J θ̈ + J̇ θ̇ = 0
//! ```
//!
//! ## The observer (spec Section 12)
//!
//! With the auxiliary vector `p(θ̇) = c θ̇` and the gain `L = ∂p/∂θ̇ · D̄⁻¹ =
//! c D̄⁻¹` (the paper's `L = c I` acting on `D̄ θ̈`; `c` is the paper's
//! "coefficient c"):
//!
//! ```text
//! SSP:  φ̇ = c D̄⁻¹ ( H̄ + Ḡ − T̄ − c θ̇ − φ ),            T̂_d = φ + c θ̇
//! DSP:  φ̇ = c D̄⁻¹ ( H̄ + Ḡ − T̃ − c θ̇ − φ ),   T̃ = T̄ + Jᵀ λ̄
//!       λ̄ = −(J D̄⁻¹ Jᵀ)⁻¹ [ J̇θ̇ + J D̄⁻¹ (T_NMPC − H̄ − Ḡ) ]    (spec Section 8, e set to 0)
//! control:  T̄ = T_NMPC − T̂_d            (seed eq. 19; τ = τ_NMPC − R⁻ᵀ T̂_d)
//! ```
//!
//! Corrections to the seed (spec Section 12): "J̄(θ)" in (12) and δJ in (9)
//! mean the inertia D̄; the "H̄ θ̇" of (17) is the vector H̄; the partitioned
//! form (18) drops J̇θ̇ and needs ω̇, so the closed form of Section 8 is used.
//! The step (12) → (14) is exact for constant c.
//!
//! ## Error dynamics, stability, bandwidth
//!
//! `dT̂/dt = φ̇ + c θ̈ = c D̄⁻¹ (T_d − T̂)`: the plant's θ̈ enters only through
//! `c θ̇` in the output, so the observer never needs an acceleration. With
//! `e = T_d − T̂`:
//!
//! ```text
//! ė = Ṫ_d − c D̄⁻¹ e          (SSP; = −c D̄⁻¹ e for a constant disturbance)
//! ```
//!
//! * Stability (the paper's argument): `V = eᵀ D̄ e` gives `V̇ = eᵀ (Ḋ − 2c I) e`,
//!   negative when `c > λ_max(Ḋ)/2` (about 10 for this robot at gait speeds).
//!   This is a *sufficient* stability bound, not a bandwidth. Remark: for a
//!   constant disturbance `V = eᵀ e` gives `d|e|²/dt = −2c eᵀ D̄⁻¹ e ≤
//!   −(2c/λ_max(D̄)) |e|²` for *every* `c > 0`, whatever Ḋ; for a varying
//!   disturbance `|e|` is ultimately bounded by `λ_max(D̄) sup|Ṫ_d| / c`.
//! * Bandwidth: with D̄ frozen, the error along the eigenvector `v_i` of D̄
//!   decays at `c / λ_i(D̄)`. The slowest mode is the whole-body lean,
//!   `λ_max(D̄) ≈ 5.6 kg m²`: c = 10 gives it only 1.8 rad/s. The time to 5 %
//!   of the initial error is at most `t_5% = ln 20 · λ_max(D̄) / c`.
//!
//! ## Discretization (implicit, A-stable)
//!
//! Backward Euler in φ with the newest rate in the `c θ̇` term (causal: θ̇_{k+1}
//! is measured before T̂_{k+1} is used), D̄, H̄, Ḡ at `(θ_k, θ̇_k)`:
//!
//! ```text
//! (D̄_k + h c I) φ_{k+1} = D̄_k φ_k + h c (H̄_k + Ḡ_k − T̃_k − c θ̇_{k+1}),     T̂_{k+1} = φ_{k+1} + c θ̇_{k+1}
//! ⇔ (D̄_k + h c I) T̂_{k+1} = D̄_k T̂_k + c D̄_k (θ̇_{k+1} − θ̇_k) + h c (H̄_k + Ḡ_k − T̃_k)
//! ```
//!
//! With the plant increment `D̄_k (θ̇_{k+1} − θ̇_k) = h (T̄_k + T_d − H̄_k − Ḡ_k) + O(h²)`
//! the discrete error is `e_{k+1} = (D̄_k + h c I)⁻¹ D̄_k e_k` (+ an O(h) bias):
//! eigenvalues `λ_i / (λ_i + h c) ∈ (0, 1)` for every `h, c > 0`, no
//! oscillation, and the Euclidean norm contracts by at least
//! `λ_max / (λ_max + h c)` per step, whether or not T̂ is fed back.
//!
//! The explicit alternatives fail at large `h c`: forward Euler gives
//! `e_{k+1} = (I − h c D̄⁻¹) e_k`, unstable once `h c > 2 λ_min(D̄)`
//! (`λ_min ≈ 0.029 kg m²`, so c > 59 at h = 1 ms); the implicit formula with θ̇_k
//! instead of θ̇_{k+1} in the `c θ̇` term is stable open loop, but with the
//! estimate fed back (`T̄_k = T_NMPC,k − T̂_k`) its extra term
//! `h c² (θ̇_{k+1} − θ̇_k)` brings in `−h² c² D̄⁻¹ e_k` and the multiplier is again
//! `1 − h c / λ_i`: the robot falls. `tests/discretization.rs` shows both.
//!
//! ## Double support: what is observable
//!
//! In DSP the true contact force is `λ = λ(T̄ + T_d)` and the observer uses
//! `λ̄ = λ(T_NMPC)`. With `W = J D̄⁻¹ Jᵀ` and the estimate fed back,
//! `λ − λ̄ = −W⁻¹ J D̄⁻¹ e`, so
//!
//! ```text
//! ė = −c D̄⁻¹ Q e,    Q = I − Jᵀ W⁻¹ J D̄⁻¹,    D̄⁻¹ Q = N (Nᵀ D̄ N)⁻¹ Nᵀ
//! ```
//!
//! with N an orthonormal basis of null(J) (the three velocity directions of the
//! closed chain). `Q` is the projector along range(Jᵀ) that is orthogonal in
//! the D̄⁻¹ (kinetic-energy) metric on forces. Hence:
//!
//! * **not observable**: components of the disturbance along range(Jᵀ). A
//!   disturbance `T_d + Jᵀ μ` produces exactly the same motion as `T_d` (the
//!   rear-foot force absorbs it, `λ → λ − μ`): it looks like a rear-foot force,
//!   and no observer of θ, θ̇ can tell them apart. The error keeps such a
//!   component for as long as the DSP lasts.
//! * **observable**: `Nᵀ e`, the disturbance's generalized force on the
//!   constrained motion, converges, `d(Nᵀe)/dt = −c (Nᵀ D̄ N)⁻¹ Nᵀ e`, at rates
//!   `c / λ_i(Nᵀ D̄ N) ≥ c / λ_max(D̄)` (Cauchy interlacing). The discrete map
//!   is stable for every `h c` as well.
//! * Without feedback (`T̄ = T_NMPC`) the estimate converges to `Q T_d`.
//!
//! In the next SSP the range(Jᵀ) part becomes observable again and converges
//! at the SSP rates.
//!
//! ## Leg switch
//!
//! The estimate is a generalized force and relabels like one:
//! `T̂_new = T_switch T̂_old`, then `φ_new = T̂_new − c θ̇_new`. Relabelling φ
//! instead would make the estimate jump by `c T_switch (θ̇⁺ − θ̇⁻)` (tens of N m
//! at c = 200). Call [`DisturbanceObserver::update`] with the pre-impact
//! measurement at the impact instant, then
//! [`DisturbanceObserver::on_leg_switch`] with the post-switch measurement, so
//! the observer never differences rates across the impact. Lift-off (DSP →
//! SSP) needs nothing: no relabelling, no velocity jump; the next update
//! simply gets `Phase::Ssp`.
//!
//! ## Optional: generalized-momentum observer
//!
//! [`ObserverKind::Momentum`] (beyond the paper; spec Section 12, last
//! paragraph). With `p = D̄ θ̇` and `Ḋ = C + Cᵀ`, `ṗ = T̄ + T_d + C̄ᵀ θ̇ − Ḡ`
//! (+ `Jᵀλ` in DSP). The residual
//!
//! ```text
//! r = K ( p − p₀ − ∫ (T̃ + C̄ᵀ θ̇ − Ḡ + r) dt ),     T̂_d = r,     ṙ = K (T_d − r)
//! ```
//!
//! has `ė = −K e` with the same rate K in every mode. Discrete form (backward
//! Euler in r, β at `(θ_k, θ̇_k)`):
//! `r_{k+1} = [r_k + K (p_{k+1} − p_k − h β_k)] / (1 + h K)`,
//! `β_k = T̃_k + C̄_kᵀ θ̇_k − Ḡ_k`, `T̃` as for the paper form (with `Jᵀ λ̄` in DSP).
//! Its discrete error is `e_{k+1} = e_k / (1 + h K)` in SSP; in DSP `Q e`
//! decays at that rate and `(I − Q) e` is not observable.
//!
//! ## Output limit
//!
//! [`ObserverSettings::estimate_limit`] clips the handed-out estimate
//! component-wise (a safety setting); the internal state is not clipped.
//!
//! ## No accelerations
//!
//! The only sensor input is [`Measurement`] `{ theta, thetadot }` (exactly two
//! fields); the API has no way to pass an acceleration.
//!
//! ## Example
//!
//! ```
//! use biped_model::{seed_initial_state, BipedModel, ModelParams, Phase, Vec5};
//! use ndo::{DisturbanceObserver, Measurement, ObserverSettings};
//!
//! let model = BipedModel::new(ModelParams::default()).unwrap();
//! let mut obs = DisturbanceObserver::new(model, ObserverSettings::paper(100.0)).unwrap();
//! let (theta, thetadot) = seed_initial_state();
//! obs.reset(&Measurement::new(theta, thetadot)).unwrap();
//! let t_nmpc = Vec5::zeros();
//! let applied = t_nmpc - obs.estimate();
//! // ... the plant runs for h = 1 ms under `applied`, then:
//! let meas_next = Measurement::new(theta, thetadot);
//! let t_hat = obs.update(&meas_next, &applied, &t_nmpc, Phase::Ssp, 1e-3).unwrap();
//! assert!(t_hat.iter().all(|x| x.is_finite()));
//! ```

mod observer;
mod settings;

pub use observer::{DisturbanceObserver, Measurement};
pub use settings::{ObserverKind, ObserverSettings};

use biped_model::DynamicsError;
use thiserror::Error;

/// A failure of the observer. Every failing call leaves the observer unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum NdoError {
    /// A setting is out of range; `field` is its dotted path.
    #[error("`{field}` must be a finite number > 0, got {value}")]
    InvalidSetting {
        /// Dotted field path, e.g. `kind.Paper.gain`, `estimate_limit`.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// An input (named) contains NaN or ±∞, or the result would.
    #[error("non-finite observer input `{0}`")]
    NonFinite(&'static str),
    /// The sample time is not > 0.
    #[error("sample time `h` must be > 0, got {0}")]
    InvalidSampleTime(f64),
    /// `update` or `on_leg_switch` before the first `reset`.
    #[error("observer used before `reset` gave it a first measurement")]
    NotReset,
    /// The nominal dynamics could not be evaluated.
    #[error("nominal dynamics: {0}")]
    Dynamics(#[from] DynamicsError),
}
