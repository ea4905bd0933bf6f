//! `Scenario::validate`: every value and their consistency, checked in a
//! fixed order (the first failure is reported, naming its field).

use super::{FootModel, Scenario, ScenarioError, SimSettings};
use biped_model::{relative_angles, BipedModel};

pub(super) fn pos(origin: &str, field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            origin,
            field,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

pub(super) fn invalid(origin: &str, field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        origin: origin.to_string(),
        field: field.to_string(),
        reason: reason.into(),
    }
}

impl Scenario {
    /// Check every value and their consistency.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the field.
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        let model =
            BipedModel::new(self.model).map_err(|e| invalid(origin, "model", e.to_string()))?;
        self.validate_plant(origin)?;
        self.controller
            .validate()
            .map_err(|e| invalid(origin, "controller", e.to_string()))?;
        validate_controller_contact(origin, &self.controller.contact, self.plant.foot)?;
        self.observer
            .settings
            .validate()
            .map_err(|e| invalid(origin, "observer.settings", e.to_string()))?;
        self.validate_simulation(origin)?;
        // the gait and the initial state against the legs
        self.gait
            .validate(&model)
            .map_err(|e| invalid(origin, "gait", e.to_string()))?;
        self.validate_initial_state(origin)?;
        traj_gen::Reference::new(&model, &self.gait, &self.initial_state)
            .map_err(|e| invalid(origin, "gait/initial_state", e.to_string()))?;
        Ok(())
    }

    /// `plant`: mismatch, friction, ground, foot, contact tolerance, pushes.
    fn validate_plant(&self, origin: &str) -> Result<(), ScenarioError> {
        let mm = self.plant.mismatch;
        pos(origin, "plant.mismatch.trunk_mass", mm.trunk_mass)?;
        pos(origin, "plant.mismatch.leg_mass", mm.leg_mass)?;
        pos(origin, "plant.mismatch.inertia", mm.inertia)?;
        pos(origin, "plant.mismatch.trunk_inertia", mm.trunk_inertia)?;
        pos(origin, "plant.mismatch.leg_inertia", mm.leg_inertia)?;
        BipedModel::new(self.plant_params())
            .map_err(|e| invalid(origin, "plant.mismatch", e.to_string()))?;
        let f = self.plant.friction;
        for (name, v) in [
            ("coulomb", f.coulomb),
            ("viscous", f.viscous),
            ("level", f.level),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(
                    origin,
                    &format!("plant.friction.{name}"),
                    format!("must be a finite number >= 0, got {v}"),
                ));
            }
        }
        pos(origin, "plant.friction.smoothing", f.smoothing)?;
        pos(origin, "plant.ground_friction", self.plant.ground_friction)?;
        validate_foot(origin, self.plant.foot)?;
        let tol = self.plant.contact.tolerance;
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(invalid(
                origin,
                "plant.contact.tolerance",
                format!("must be a finite duration >= 0 s, got {tol}"),
            ));
        }
        for (i, p) in self.plant.pushes.iter().enumerate() {
            if !p.force.iter().all(|v| v.is_finite()) || !p.start.is_finite() || p.start < 0.0 {
                return Err(invalid(
                    origin,
                    &format!("plant.pushes[{i}]"),
                    "force and start must be finite, start >= 0",
                ));
            }
            pos(origin, &format!("plant.pushes[{i}].duration"), p.duration)?;
        }
        Ok(())
    }

    /// `simulation` (periods, sensors, Baumgarte, arming, falls).
    fn validate_simulation(&self, origin: &str) -> Result<(), ScenarioError> {
        let s = &self.simulation;
        validate_periods(origin, s)?;
        if let Some(sensors) = &self.sensors {
            sensors.validate(origin, s.dt)?;
        }
        if !(s.max_overrun.is_finite() && s.max_overrun >= 0.0) {
            return Err(invalid(origin, "simulation.max_overrun", "must be >= 0"));
        }
        if !s.baumgarte.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(invalid(
                origin,
                "simulation.baumgarte",
                "must be finite and >= 0",
            ));
        }
        if !(s.touchdown_arm_height.is_finite() && s.touchdown_arm_height >= 0.0) {
            return Err(invalid(
                origin,
                "simulation.touchdown_arm_height",
                "must be >= 0",
            ));
        }
        if s.touchdown_arm_height >= self.gait.clearance {
            return Err(invalid(
                origin,
                "simulation.touchdown_arm_height",
                format!(
                    "{} m must be below the gait clearance {} m",
                    s.touchdown_arm_height, self.gait.clearance
                ),
            ));
        }
        let fall = &s.fall;
        pos(
            origin,
            "simulation.fall.min_hip_height",
            fall.min_hip_height,
        )?;
        pos(
            origin,
            "simulation.fall.max_trunk_angle",
            fall.max_trunk_angle,
        )?;
        pos(
            origin,
            "simulation.fall.max_foot_penetration",
            fall.max_foot_penetration,
        )
    }

    /// `initial_state`: finite, and inside every hard relative-angle limit.
    fn validate_initial_state(&self, origin: &str) -> Result<(), ScenarioError> {
        let th = self.initial_state.theta();
        let thd = self.initial_state.thetadot();
        if !th.iter().chain(thd.iter()).all(|v| v.is_finite()) {
            return Err(invalid(
                origin,
                "initial_state",
                "all values must be finite",
            ));
        }
        let q = relative_angles(&th);
        let l = &self.controller.limits;
        // (a soft group may start outside its range: its slack covers it)
        for k in (0..5).filter(|&k| l.q_soft[k] == nmpc_core::Softness::Hard) {
            if q[k] < l.q_min[k] - 1e-9 || q[k] > l.q_max[k] + 1e-9 {
                return Err(invalid(
                    origin,
                    "initial_state.theta_deg",
                    format!(
                        "relative angle q{k} = {:.4} rad violates controller.limits [{}, {}]",
                        q[k], l.q_min[k], l.q_max[k]
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// `controller.contact` against the plant: a centre-of-pressure group needs
/// a flat foot (a point foot has no sole for the CoP to stay on).
fn validate_controller_contact(
    origin: &str,
    contact: &nmpc_core::ContactConstraints,
    foot: FootModel,
) -> Result<(), ScenarioError> {
    if contact.cop.is_some() && foot == FootModel::Point {
        return Err(invalid(
            origin,
            "controller.contact.cop",
            "a centre-of-pressure group needs a flat foot (plant.foot: Flat(heel: .., toe: ..)); \
             the point foot has no sole",
        ));
    }
    Ok(())
}

/// `plant.foot`: a flat foot has finite lengths >= 0 and a length > 0.
fn validate_foot(origin: &str, foot: FootModel) -> Result<(), ScenarioError> {
    let FootModel::Flat { heel, toe } = foot else {
        return Ok(());
    };
    for (name, v) in [("heel", heel), ("toe", toe)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(
                origin,
                &format!("plant.foot.{name}"),
                format!("must be a finite length >= 0 m, got {v}"),
            ));
        }
    }
    if heel + toe <= 0.0 {
        return Err(invalid(
            origin,
            "plant.foot",
            format!("heel + toe must be > 0 m (a foot with a length), got {heel} + {toe}"),
        ));
    }
    Ok(())
}

/// `simulation.dt`, `control_period` and `sensor_period`: positive, whole
/// multiples of each other, `dt` at most 5 ms.
fn validate_periods(origin: &str, s: &SimSettings) -> Result<(), ScenarioError> {
    pos(origin, "simulation.dt", s.dt)?;
    pos(origin, "simulation.control_period", s.control_period)?;
    let whole = |x: f64| (x - x.round()).abs() <= 1e-9 && x.round() >= 1.0;
    let ratio = s.control_period / s.dt;
    if !whole(ratio) {
        return Err(invalid(
            origin,
            "simulation.control_period",
            format!(
                "must be a whole multiple of simulation.dt ({} / {} = {ratio})",
                s.control_period, s.dt
            ),
        ));
    }
    if let Some(sp) = s.sensor_period {
        pos(origin, "simulation.sensor_period", sp)?;
        let r = sp / s.dt;
        let c = s.control_period / sp;
        if !whole(r) {
            return Err(invalid(
                origin,
                "simulation.sensor_period",
                format!(
                    "must be a whole multiple of simulation.dt ({sp} / {} = {r})",
                    s.dt
                ),
            ));
        }
        if !whole(c) {
            return Err(invalid(
                origin,
                "simulation.sensor_period",
                format!(
                    "must divide simulation.control_period ({} / {sp} = {c})",
                    s.control_period
                ),
            ));
        }
    }
    if s.dt > 0.005 {
        return Err(invalid(
            origin,
            "simulation.dt",
            "must be at most 5 ms for the plant integrator",
        ));
    }
    Ok(())
}
