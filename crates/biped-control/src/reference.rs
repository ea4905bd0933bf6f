//! traj-gen's reference gait as the controller's [`HorizonReference`].

use nmpc_core::{HorizonReference, RefPoint};
use traj_gen::Reference;

/// Adapter: traj-gen's reference as the controller's horizon reference.
pub struct ReferenceAdapter<'a>(pub &'a Reference);

impl HorizonReference for ReferenceAdapter<'_> {
    fn point(&self, step: usize, t: f64) -> RefPoint {
        let s = sample_labels(self.0, step, t);
        RefPoint {
            theta: s.theta,
            thetadot: s.thetadot,
            thetaddot: s.thetaddot,
            phase: s.phase,
        }
    }
    fn touchdown(&self, step: usize) -> Option<f64> {
        // the last touchdown ends the run: it is not predicted
        let steps = self.0.steps();
        if step + 1 < steps.len() {
            Some(steps[step].touchdown)
        } else {
            None
        }
    }
}

/// The reference of step `step` at `t` in that step's labels, never failing:
/// an extrapolation that leaves the workspace is clamped to the step's span.
pub fn sample_labels(r: &Reference, step: usize, t: f64) -> traj_gen::RefSample {
    let steps = r.steps();
    let k = step.min(steps.len().saturating_sub(1));
    r.sample_step(k, t).unwrap_or_else(|_| {
        let sc = &steps[k];
        r.sample_step(k, t.clamp(sc.start, sc.touchdown))
            .unwrap_or_else(|_| r.sample(t))
    })
}
