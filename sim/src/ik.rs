//! Inverse kinematics: damped least squares on the rapier multibody's end-effector Jacobian, with
//! joint limits and seeded random restarts.
//!
//! Every attempt starts from a configuration chosen by the caller's RNG (or the fixed nominal
//! configuration for the first attempt), never from state left over by an earlier call, so a
//! solve is a pure function of (target, options, RNG state).

use crate::robot::{JointVector, NUM_JOINTS, PandaModel};
use rand::Rng;
use rapier3d::math::{Jacobian, Vector};
use rapier3d::na::{SMatrix, SVector};
use rapier3d::parry::math::Rot3;
use serde::{Deserialize, Serialize};

/// Panda's usual "ready" configuration, the first starting point of every solve.
pub const NOMINAL_CONFIGURATION: JointVector = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Settings of the IK solver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkOptions {
    /// Damping of the least-squares step.
    pub damping: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Attempts per solve: the nominal start, then random starts within the joint limits.
    pub attempts: usize,
    /// Accept only solutions whose end-effector point is within this distance (m).
    pub position_tolerance: f64,
    /// Accept only solutions whose hand orientation is within this angle (rad).
    pub orientation_tolerance: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            damping: 0.05,
            max_iterations: 60,
            attempts: 6,
            position_tolerance: 1e-3,
            orientation_tolerance: 1e-3,
        }
    }
}

/// A pose target for the end-effector point and the hand frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkTarget {
    /// Target end-effector point in world coordinates.
    pub position: Vector,
    /// Target hand orientation.
    pub orientation: Rot3,
}

/// A converged IK solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint configuration, within the joint limits.
    pub joints: JointVector,
    /// Remaining end-effector position error (m).
    pub position_error: f64,
    /// Remaining orientation error (rad).
    pub orientation_error: f64,
    /// Attempts used (1 = converged from the nominal start).
    pub attempts: usize,
}

/// Reusable IK solver bound to one arm model.
pub struct IkSolver<'a> {
    model: &'a PandaModel,
    options: IkOptions,
    jacobian: Jacobian<f64>,
}

fn pose_error(
    model: &PandaModel,
    q: &JointVector,
    target: &IkTarget,
    jac: &mut Jacobian<f64>,
) -> SVector<f64, 6> {
    let hand = model.hand_pose_and_jacobian(q, jac);
    let dp = target.position - hand.eef;
    let mut dq = target.orientation * hand.quaternion.inverse();
    if dq.w < 0.0 {
        dq = -dq;
    }
    let dr = dq.to_scaled_axis();
    SVector::<f64, 6>::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

impl<'a> IkSolver<'a> {
    /// A solver for `model` with `options`.
    pub fn new(model: &'a PandaModel, options: IkOptions) -> Self {
        IkSolver {
            model,
            options,
            jacobian: Jacobian::zeros(NUM_JOINTS),
        }
    }

    /// Solves for `target`; random restarts draw from `rng`. `None` when no attempt converged
    /// within the tolerances.
    pub fn solve<R: Rng>(&mut self, target: &IkTarget, rng: &mut R) -> Option<IkSolution> {
        let limits = *self.model.limits();
        if !self.model.reach().may_reach(
            target.position,
            target.orientation,
            self.model.eef_local(),
        ) {
            return None;
        }
        for attempt in 0..self.options.attempts {
            let mut q = if attempt == 0 {
                NOMINAL_CONFIGURATION
            } else {
                std::array::from_fn(|i| rng.random_range(limits.lower[i]..=limits.upper[i]))
            };
            if let Some(mut sol) = self.descend(&mut q, target) {
                sol.attempts = attempt + 1;
                return Some(sol);
            }
        }
        None
    }

    /// Damped least squares from `q`; returns a solution once within tolerance.
    fn descend(&mut self, q: &mut JointVector, target: &IkTarget) -> Option<IkSolution> {
        let limits = *self.model.limits();
        let lambda2 = self.options.damping * self.options.damping;
        let mut checkpoint = f64::INFINITY;
        for it in 0..self.options.max_iterations {
            let err = pose_error(self.model, q, target, &mut self.jacobian);
            let pos = err.fixed_rows::<3>(0).norm();
            let rot = err.fixed_rows::<3>(3).norm();
            if pos <= self.options.position_tolerance && rot <= self.options.orientation_tolerance {
                return Some(IkSolution {
                    joints: *q,
                    position_error: pos,
                    orientation_error: rot,
                    attempts: 0,
                });
            }
            // Give up on an attempt that stopped improving far from the target.
            if it % 10 == 0 {
                let total = pos + 0.1 * rot;
                if total > 0.8 * checkpoint && total > 0.01 {
                    return None;
                }
                checkpoint = total;
            }
            let j: SMatrix<f64, 6, NUM_JOINTS> = SMatrix::from_fn(|r, c| self.jacobian[(r, c)]);
            let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * lambda2;
            let y = jjt.cholesky()?.solve(&err);
            let dq = j.transpose() * y;
            let step = dq.amax();
            let scale = if step > 0.5 { 0.5 / step } else { 1.0 };
            for i in 0..NUM_JOINTS {
                q[i] += scale * dq[i];
            }
            limits.clamp(q);
        }
        None
    }
}

/// A uniformly random unit quaternion (Shoemake's method).
pub fn random_orientation<R: Rng>(rng: &mut R) -> Rot3 {
    let u1: f64 = rng.random();
    let u2: f64 = rng.random::<f64>() * std::f64::consts::TAU;
    let u3: f64 = rng.random::<f64>() * std::f64::consts::TAU;
    let a = (1.0 - u1).sqrt();
    let b = u1.sqrt();
    Rot3::from_xyzw(a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos()).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn reachable_targets(model: &PandaModel, n: usize, seed: u64) -> Vec<IkTarget> {
        let limits = *model.limits();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let q: JointVector =
                    std::array::from_fn(|i| rng.random_range(limits.lower[i]..=limits.upper[i]));
                let hand = model.hand_pose(&q);
                IkTarget {
                    position: hand.eef,
                    orientation: hand.quaternion,
                }
            })
            .collect()
    }

    #[test]
    fn solves_reachable_targets_to_tolerance_within_limits() {
        let model = PandaModel::new().unwrap();
        let options = IkOptions::default();
        let mut solver = IkSolver::new(&model, options);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let targets = reachable_targets(&model, 200, 2);
        let mut solved = 0;
        for t in &targets {
            if let Some(sol) = solver.solve(t, &mut rng) {
                solved += 1;
                assert!(model.limits().contains(&sol.joints));
                let hand = model.hand_pose(&sol.joints);
                assert!((hand.eef - t.position).length() <= 1e-3);
                assert!(hand.quaternion.angle_between(t.orientation) <= 1e-3 + 1e-9);
            }
        }
        assert!(solved >= 180, "only {solved}/200 reachable targets solved");
    }

    #[test]
    fn reach_bound_never_rejects_a_reachable_target() {
        let model = PandaModel::new().unwrap();
        let reach = model.reach();
        assert!((reach.radius - 0.8074).abs() < 1e-3, "{}", reach.radius);
        for t in reachable_targets(&model, 5000, 8) {
            assert!(reach.may_reach(t.position, t.orientation, model.eef_local()));
        }
        let far = IkTarget {
            position: Vector::new(-1.1, 0.5, 1.675),
            orientation: Rot3::IDENTITY,
        };
        assert!(!reach.may_reach(far.position, far.orientation, model.eef_local()));
    }

    #[test]
    fn same_seed_gives_same_solution() {
        let model = PandaModel::new().unwrap();
        let targets = reachable_targets(&model, 20, 3);
        let run = || {
            let mut solver = IkSolver::new(&model, IkOptions::default());
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            targets
                .iter()
                .map(|t| solver.solve(t, &mut rng).map(|s| s.joints))
                .collect::<Vec<_>>()
        };
        let first = run();
        // Reachable targets are solved (a run whose every solve fails would compare equal).
        let solved = first.iter().filter(|s| s.is_some()).count();
        assert!(solved >= 18, "{solved} of {} targets solved", first.len());
        assert_eq!(first, run());
    }

    #[test]
    fn random_orientations_are_unit_and_spread() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut mean_z = 0.0;
        for _ in 0..2000 {
            let q = random_orientation(&mut rng);
            assert!((q.length() - 1.0).abs() < 1e-12);
            mean_z += (q * Vector::Z).z;
        }
        assert!((mean_z / 2000.0).abs() < 0.05);
    }
}
