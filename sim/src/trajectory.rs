//! Trajectory generation, following the release's procedure: sample a start-goal pair of
//! end-effector positions, solve IK with random orientations, draw a straight joint-space line of
//! 21 waypoints and deform it (Dragan-style) until it is far enough from the line and from the
//! pair's other trajectories.
//!
//! Everything draws from the RNG passed in, so a pair is a pure function of (scene, config, RNG).

use crate::error::{Result, SimError};
use crate::ik::{IkOptions, IkSolver, IkTarget, random_orientation};
use crate::robot::{JointVector, NUM_JOINTS, PandaModel};
use crate::scene::{ObjectKind, Scene, check_range};
use crate::state::WAYPOINTS;
use parry3d::math::Vector;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Joint configurations of the 21 waypoints of a trajectory.
pub type JointPath = [JointVector; WAYPOINTS];

/// Sampling box of start and goal end-effector positions (world frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Workspace {
    /// x range (m).
    pub x: [f64; 2],
    /// y range (m).
    pub y: [f64; 2],
    /// z range (m).
    pub z: [f64; 2],
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace {
            x: [-1.1, -0.1],
            y: [-0.5, 0.5],
            z: [0.725, 1.675],
        }
    }
}

/// Everything that controls trajectory generation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeneratorConfig {
    /// Where starts and goals are sampled.
    pub workspace: Workspace,
    /// Reject start-goal pairs closer than this (m).
    pub min_pair_distance: f64,
    /// "Interesting" filter: pairs whose laptop-proximity sum is below this ...
    pub interest_threshold: f64,
    /// ... are rejected with this probability.
    pub uninteresting_reject_probability: f64,
    /// Accept a deformed trajectory when its summed joint-space distance to the straight line and
    /// to every kept trajectory of the pair is at least this (rad).
    pub deviation_threshold: f64,
    /// Reject trajectories with a waypoint outside the joint limits.
    pub joint_limits: bool,
    /// Reject trajectories whose arm penetrates the table, laptop or human.
    pub collision_check: bool,
    /// IK settings.
    pub ik: IkOptions,
    /// Deformation draws per IK solution before new orientations are drawn.
    pub max_deformation_attempts: usize,
    /// Orientation draws per trajectory before the pair is given up.
    pub max_orientation_draws: usize,
    /// Start-goal pairs tried before generation fails.
    pub max_pair_attempts: usize,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        GeneratorConfig {
            workspace: Workspace::default(),
            min_pair_distance: 0.7,
            interest_threshold: 1.0,
            uninteresting_reject_probability: 0.95,
            deviation_threshold: 8.0,
            joint_limits: true,
            collision_check: false,
            ik: IkOptions::default(),
            max_deformation_attempts: 400,
            max_orientation_draws: 20,
            max_pair_attempts: 2000,
        }
    }
}

fn invalid(key: &str, message: String) -> SimError {
    SimError::InvalidConfig {
        key: key.to_string(),
        message,
    }
}

impl GeneratorConfig {
    /// Checks every value; errors name the key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_range(&format!("{prefix}.workspace.x"), self.workspace.x)?;
        check_range(&format!("{prefix}.workspace.y"), self.workspace.y)?;
        check_range(&format!("{prefix}.workspace.z"), self.workspace.z)?;
        let nonneg = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    &format!("{prefix}.{key}"),
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        nonneg("min_pair_distance", self.min_pair_distance)?;
        nonneg("deviation_threshold", self.deviation_threshold)?;
        if !self.interest_threshold.is_finite() {
            return Err(invalid(
                &format!("{prefix}.interest_threshold"),
                "must be finite".into(),
            ));
        }
        let p = self.uninteresting_reject_probability;
        if !(0.0..=1.0).contains(&p) {
            return Err(invalid(
                &format!("{prefix}.uninteresting_reject_probability"),
                format!("must be in [0, 1], got {p}"),
            ));
        }
        let ik = &self.ik;
        for (key, v) in [
            ("ik.damping", ik.damping),
            ("ik.position_tolerance", ik.position_tolerance),
            ("ik.orientation_tolerance", ik.orientation_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    &format!("{prefix}.{key}"),
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        for (key, v) in [
            ("ik.max_iterations", ik.max_iterations),
            ("ik.attempts", ik.attempts),
            ("max_deformation_attempts", self.max_deformation_attempts),
            ("max_orientation_draws", self.max_orientation_draws),
            ("max_pair_attempts", self.max_pair_attempts),
        ] {
            if v == 0 {
                return Err(invalid(
                    &format!("{prefix}.{key}"),
                    "must be at least 1".into(),
                ));
            }
        }
        Ok(())
    }
}

/// Counters of one generation run; they add up over pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GenerationStats {
    /// Start-goal pairs drawn.
    pub pairs_proposed: u64,
    /// Pairs rejected as closer than `min_pair_distance`.
    pub pairs_rejected_close: u64,
    /// Pairs rejected by the "interesting" filter.
    pub pairs_rejected_uninteresting: u64,
    /// Pairs rejected because IK or deformation failed within the budgets.
    pub pairs_rejected_unsolvable: u64,
    /// Pairs accepted.
    pub pairs_accepted: u64,
    /// IK solves attempted.
    pub ik_solves: u64,
    /// IK solves that converged within tolerance.
    pub ik_successes: u64,
    /// Largest accepted IK position error (m).
    pub ik_max_position_error: f64,
    /// Largest accepted IK orientation error (rad).
    pub ik_max_orientation_error: f64,
    /// Deformed candidates drawn.
    pub deformations_tried: u64,
    /// Candidates rejected for leaving the joint limits.
    pub rejected_joint_limits: u64,
    /// Candidates rejected as too close to the line or to another trajectory.
    pub rejected_deviation: u64,
    /// Candidates rejected for penetrating an obstacle (collision check on).
    pub rejected_collision: u64,
    /// Trajectories accepted.
    pub trajectories: u64,
    /// Accepted trajectories with a waypoint where the arm penetrates the table.
    pub penetrating_table: u64,
    /// ... the laptop.
    pub penetrating_laptop: u64,
    /// ... the human.
    pub penetrating_human: u64,
}

impl GenerationStats {
    /// Adds `other`'s counters into `self`.
    pub fn merge(&mut self, other: &GenerationStats) {
        self.pairs_proposed += other.pairs_proposed;
        self.pairs_rejected_close += other.pairs_rejected_close;
        self.pairs_rejected_uninteresting += other.pairs_rejected_uninteresting;
        self.pairs_rejected_unsolvable += other.pairs_rejected_unsolvable;
        self.pairs_accepted += other.pairs_accepted;
        self.ik_solves += other.ik_solves;
        self.ik_successes += other.ik_successes;
        self.ik_max_position_error = self.ik_max_position_error.max(other.ik_max_position_error);
        self.ik_max_orientation_error = self
            .ik_max_orientation_error
            .max(other.ik_max_orientation_error);
        self.deformations_tried += other.deformations_tried;
        self.rejected_joint_limits += other.rejected_joint_limits;
        self.rejected_deviation += other.rejected_deviation;
        self.rejected_collision += other.rejected_collision;
        self.trajectories += other.trajectories;
        self.penetrating_table += other.penetrating_table;
        self.penetrating_laptop += other.penetrating_laptop;
        self.penetrating_human += other.penetrating_human;
    }

    /// Fraction of IK solves that converged.
    pub fn ik_success_rate(&self) -> f64 {
        if self.ik_solves == 0 {
            0.0
        } else {
            self.ik_successes as f64 / self.ik_solves as f64
        }
    }
}

/// One generated trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratedTrajectory {
    /// Joint configuration of every waypoint.
    pub joints: JointPath,
    /// Hand orientation targeted at the start (x, y, z, w).
    pub start_orientation: [f64; 4],
    /// Hand orientation targeted at the goal (x, y, z, w).
    pub goal_orientation: [f64; 4],
}

/// One start-goal pair and its trajectories.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratedPair {
    /// Start end-effector position.
    pub start: [f64; 3],
    /// Goal end-effector position.
    pub goal: [f64; 3],
    /// The pair's trajectories.
    pub trajectories: Vec<GeneratedTrajectory>,
}

/// Straight joint-space line of 21 waypoints from `a` to `b`.
pub fn straight_line(a: &JointVector, b: &JointVector) -> JointPath {
    std::array::from_fn(|w| {
        let t = w as f64 / (WAYPOINTS - 1) as f64;
        std::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
    })
}

/// The shortest-path reference of a trajectory (the paper's "reference trajectory"): the
/// straight joint-space line between its first and last waypoints, as 21 x 19 states whose
/// object dimensions are copied from the trajectory's first state. `joints` is the trajectory's
/// 21 x 7 joint angles, `states` its 21 x 19 states.
pub fn reference_states(model: &PandaModel, joints: &[f32], states: &[f32]) -> Result<Vec<f32>> {
    use crate::state::StateLayout;
    if joints.len() != WAYPOINTS * NUM_JOINTS || states.len() != WAYPOINTS * StateLayout::DIM {
        return Err(SimError::InvalidConfig {
            key: "reference_states".into(),
            message: format!(
                "expected {} joint angles and {} state values, got {} and {}",
                WAYPOINTS * NUM_JOINTS,
                WAYPOINTS * StateLayout::DIM,
                joints.len(),
                states.len()
            ),
        });
    }
    let q = |w: usize| -> JointVector {
        std::array::from_fn(|j| f64::from(joints[w * NUM_JOINTS + j]))
    };
    let line = straight_line(&q(0), &q(WAYPOINTS - 1));
    let mut out = Vec::with_capacity(states.len());
    for q in &line {
        let hand = model.hand_pose(q);
        let mut s = [0f32; StateLayout::DIM];
        for j in 0..3 {
            s[StateLayout::EEF_POSITION.start + j] = hand.eef[j] as f32;
            for i in 0..3 {
                s[StateLayout::rotation(j, i)] = hand.rotation.col(i)[j] as f32;
            }
        }
        s[StateLayout::HUMAN.start..]
            .copy_from_slice(&states[StateLayout::HUMAN.start..StateLayout::DIM]);
        out.extend_from_slice(&s);
    }
    Ok(out)
}

/// Summed per-waypoint Euclidean joint-space distance between two paths (rad).
pub fn path_distance(a: &JointPath, b: &JointPath) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            p.iter()
                .zip(q)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// Smallest and largest deformation width (the release's randint(8, 19): 8..=18).
const WIDTH_MIN: usize = 8;
const WIDTH_MAX: usize = 18;

/// Deformation profiles H_n = R^-1 e1 scaled to norm sqrt(n), for every width n.
#[derive(Clone, Debug)]
pub struct DeformationProfiles {
    profiles: Vec<Vec<f64>>,
}

impl Default for DeformationProfiles {
    fn default() -> Self {
        Self::new()
    }
}

impl DeformationProfiles {
    /// Computes the profiles of every width.
    pub fn new() -> Self {
        let profiles = (WIDTH_MIN..=WIDTH_MAX).map(Self::profile).collect();
        DeformationProfiles { profiles }
    }

    /// H for width `n`: A is (n+2) x n with 1 on the diagonal, -2 one below and 1 two below;
    /// R = A^T A; H = R^-1 e1, scaled to norm sqrt(n).
    pub fn profile(n: usize) -> Vec<f64> {
        let mut a = vec![vec![0.0; n]; n + 2];
        for i in 0..n {
            a[i][i] = 1.0;
            a[i + 1][i] = -2.0;
            a[i + 2][i] = 1.0;
        }
        // R = A^T A, augmented with e1, solved by Gaussian elimination (R is SPD).
        let mut m = vec![vec![0.0; n + 1]; n];
        for i in 0..n {
            for j in 0..n {
                m[i][j] = (0..n + 2).map(|k| a[k][i] * a[k][j]).sum();
            }
        }
        m[0][n] = 1.0;
        for col in 0..n {
            let pivot_row = m[col].clone();
            for row in m.iter_mut().skip(col + 1) {
                let f = row[col] / pivot_row[col];
                if f != 0.0 {
                    for (r, p) in row.iter_mut().zip(&pivot_row).skip(col) {
                        *r -= f * p;
                    }
                }
            }
        }
        let mut x = vec![0.0; n];
        for row in (0..n).rev() {
            let s: f64 = (row + 1..n).map(|k| m[row][k] * x[k]).sum();
            x[row] = (m[row][n] - s) / m[row][row];
        }
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x.iter().map(|v| v * (n as f64).sqrt() / norm).collect()
    }

    /// Applies k ~ {1,2,3} random deformations to `path` (start and goal waypoints untouched).
    pub fn deform<R: Rng>(&self, path: &mut JointPath, rng: &mut R) {
        let k = rng.random_range(1..=3);
        for _ in 0..k {
            let alpha: f64 = rng.random_range(-0.1..0.1);
            let n = rng.random_range(WIDTH_MIN..=WIDTH_MAX);
            let u: [f64; NUM_JOINTS] = std::array::from_fn(|_| {
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
            });
            // The release's randint(1, 21 - n): start in 1..=20-n, so the goal stays fixed.
            let start = rng.random_range(1..WAYPOINTS - n);
            let h = &self.profiles[n - WIDTH_MIN];
            for (w, hw) in h.iter().enumerate() {
                for j in 0..NUM_JOINTS {
                    path[start + w][j] += alpha * hw * u[j];
                }
            }
        }
    }
}

fn sample_in<R: Rng>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..r[1])
    }
}

/// Generates trajectories for one scene.
pub struct PairGenerator<'a> {
    model: &'a PandaModel,
    scene: &'a Scene,
    config: GeneratorConfig,
    profiles: &'a DeformationProfiles,
    solver: IkSolver<'a>,
}

impl<'a> PairGenerator<'a> {
    /// A generator for `scene` with the arm `model`.
    pub fn new(
        model: &'a PandaModel,
        scene: &'a Scene,
        config: GeneratorConfig,
        profiles: &'a DeformationProfiles,
    ) -> Self {
        PairGenerator {
            model,
            scene,
            config,
            profiles,
            solver: IkSolver::new(model, config.ik),
        }
    }

    /// Laptop-proximity sum over the 21 points of the straight xyz line (the release's filter).
    fn interest(&self, start: [f64; 3], goal: [f64; 3]) -> f64 {
        let [lx, ly, _] = self.scene.config.laptop;
        (0..WAYPOINTS)
            .map(|w| {
                let t = w as f64 / (WAYPOINTS - 1) as f64;
                let x = start[0] + t * (goal[0] - start[0]);
                let y = start[1] + t * (goal[1] - start[1]);
                0.8 - (x - lx).hypot(y - ly)
            })
            .sum()
    }

    /// Draws start-goal pairs until one yields `count` trajectories.
    pub fn generate<R: Rng>(
        &mut self,
        count: usize,
        rng: &mut R,
    ) -> Result<(GeneratedPair, GenerationStats)> {
        let mut stats = GenerationStats::default();
        let ws = self.config.workspace;
        for _ in 0..self.config.max_pair_attempts {
            stats.pairs_proposed += 1;
            let mut draw = || {
                [
                    sample_in(rng, ws.x),
                    sample_in(rng, ws.y),
                    sample_in(rng, ws.z),
                ]
            };
            let start = draw();
            let goal = draw();
            let d = ((start[0] - goal[0]).powi(2)
                + (start[1] - goal[1]).powi(2)
                + (start[2] - goal[2]).powi(2))
            .sqrt();
            if d < self.config.min_pair_distance {
                stats.pairs_rejected_close += 1;
                continue;
            }
            if self.interest(start, goal) < self.config.interest_threshold
                && rng.random::<f64>() < self.config.uninteresting_reject_probability
            {
                stats.pairs_rejected_uninteresting += 1;
                continue;
            }
            match self.trajectories(start, goal, count, rng, &mut stats) {
                Some(trajectories) => {
                    stats.pairs_accepted += 1;
                    stats.trajectories += trajectories.len() as u64;
                    for t in &trajectories {
                        self.count_penetrations(&t.joints, &mut stats);
                    }
                    return Ok((
                        GeneratedPair {
                            start,
                            goal,
                            trajectories,
                        },
                        stats,
                    ));
                }
                None => stats.pairs_rejected_unsolvable += 1,
            }
        }
        Err(SimError::Generation(format!(
            "no start-goal pair yielded {count} trajectories in {} attempts (see the scenario's generator settings)",
            self.config.max_pair_attempts
        )))
    }

    fn solve<R: Rng>(
        &mut self,
        position: [f64; 3],
        rng: &mut R,
        stats: &mut GenerationStats,
    ) -> Option<(JointVector, [f64; 4])> {
        let orientation = random_orientation(rng);
        let target = IkTarget {
            position: Vector::new(position[0], position[1], position[2]),
            orientation,
        };
        stats.ik_solves += 1;
        let sol = self.solver.solve(&target, rng)?;
        stats.ik_successes += 1;
        stats.ik_max_position_error = stats.ik_max_position_error.max(sol.position_error);
        stats.ik_max_orientation_error = stats.ik_max_orientation_error.max(sol.orientation_error);
        Some((sol.joints, orientation.to_array()))
    }

    fn trajectories<R: Rng>(
        &mut self,
        start: [f64; 3],
        goal: [f64; 3],
        count: usize,
        rng: &mut R,
        stats: &mut GenerationStats,
    ) -> Option<Vec<GeneratedTrajectory>> {
        let mut kept: Vec<GeneratedTrajectory> = Vec::with_capacity(count);
        for t in 0..count {
            let mut accepted = None;
            for draw in 0..self.config.max_orientation_draws {
                let s = self.solve(start, rng, stats);
                let g = match s {
                    Some(_) => self.solve(goal, rng, stats),
                    None => None,
                };
                let (Some((qs, os)), Some((qg, og))) = (s, g) else {
                    // As the release: a pair whose first IK fails is rejected.
                    if t == 0 && draw == 0 {
                        return None;
                    }
                    continue;
                };
                let line = straight_line(&qs, &qg);
                if let Some(path) = self.deformed(&line, &kept, rng, stats) {
                    accepted = Some(GeneratedTrajectory {
                        joints: path,
                        start_orientation: os,
                        goal_orientation: og,
                    });
                    break;
                }
            }
            kept.push(accepted?);
        }
        Some(kept)
    }

    fn deformed<R: Rng>(
        &self,
        line: &JointPath,
        kept: &[GeneratedTrajectory],
        rng: &mut R,
        stats: &mut GenerationStats,
    ) -> Option<JointPath> {
        let limits = *self.model.limits();
        let threshold = self.config.deviation_threshold;
        for _ in 0..self.config.max_deformation_attempts {
            stats.deformations_tried += 1;
            let mut path = *line;
            self.profiles.deform(&mut path, rng);
            if self.config.joint_limits && !path.iter().all(|q| limits.contains(q)) {
                stats.rejected_joint_limits += 1;
                continue;
            }
            if path_distance(&path, line) < threshold
                || kept
                    .iter()
                    .any(|k| path_distance(&path, &k.joints) < threshold)
            {
                stats.rejected_deviation += 1;
                continue;
            }
            if self.config.collision_check
                && path.iter().any(|q| {
                    self.scene
                        .arm_penetrates(self.model, q, &ObjectKind::OBSTACLES)
                })
            {
                stats.rejected_collision += 1;
                continue;
            }
            return Some(path);
        }
        None
    }

    fn count_penetrations(&self, path: &JointPath, stats: &mut GenerationStats) {
        let mut hit = [false; 3];
        for q in path {
            let p = self.scene.arm_penetration(self.model, q);
            hit[0] |= p.table;
            hit[1] |= p.laptop;
            hit[2] |= p.human;
        }
        stats.penetrating_table += hit[0] as u64;
        stats.penetrating_laptop += hit[1] as u64;
        stats.penetrating_human += hit[2] as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ObjectConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_reference_of_a_straight_joint_line_is_itself() {
        use crate::state::StateLayout;
        let model = PandaModel::new().unwrap();
        let a = model.limits().middle();
        let mut b = a;
        b[0] += 0.4;
        b[3] -= 0.3;
        let line = straight_line(&a, &b);
        let mut joints = Vec::new();
        let mut states = Vec::new();
        for q in &line {
            joints.extend(q.iter().map(|v| *v as f32));
            let hand = model.hand_pose(q);
            let mut s = [0f32; StateLayout::DIM];
            for j in 0..3 {
                s[j] = hand.eef[j] as f32;
                for i in 0..3 {
                    s[StateLayout::rotation(j, i)] = hand.rotation.col(i)[j] as f32;
                }
            }
            s[12..].copy_from_slice(&[-0.5, -0.8, 0.9, -0.6, 0.1, 0.7, 0.625]);
            states.extend_from_slice(&s);
        }
        let reference = reference_states(&model, &joints, &states).unwrap();
        assert_eq!(reference.len(), states.len());
        for (r, s) in reference.iter().zip(&states) {
            assert!((r - s).abs() < 1e-5, "{r} vs {s}");
        }
        assert!(reference_states(&model, &joints[..7], &states).is_err());
    }

    #[test]
    fn profiles_have_norm_sqrt_n_and_solve_r() {
        for n in WIDTH_MIN..=WIDTH_MAX {
            let h = DeformationProfiles::profile(n);
            let norm: f64 = h.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - (n as f64).sqrt()).abs() < 1e-9);
            // R h is proportional to e1.
            let mut a = vec![vec![0.0; n]; n + 2];
            for i in 0..n {
                a[i][i] = 1.0;
                a[i + 1][i] = -2.0;
                a[i + 2][i] = 1.0;
            }
            let ah: Vec<f64> = (0..n + 2)
                .map(|k| (0..n).map(|j| a[k][j] * h[j]).sum())
                .collect();
            let rh: Vec<f64> = (0..n)
                .map(|i| (0..n + 2).map(|k| a[k][i] * ah[k]).sum())
                .collect();
            assert!(rh[0] > 0.0);
            for v in &rh[1..] {
                assert!(v.abs() < 1e-9 * rh[0]);
            }
        }
    }

    #[test]
    fn generated_pair_meets_every_acceptance_rule() {
        let model = PandaModel::new().unwrap();
        let scene = Scene::new(ObjectConfig::default());
        let profiles = DeformationProfiles::new();
        let config = GeneratorConfig::default();
        let mut generator = PairGenerator::new(&model, &scene, config, &profiles);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (pair, stats) = generator.generate(5, &mut rng).unwrap();
        assert_eq!(pair.trajectories.len(), 5);
        let d = (0..3)
            .map(|i| (pair.start[i] - pair.goal[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(d >= 0.7);
        for (i, t) in pair.trajectories.iter().enumerate() {
            let line = straight_line(&t.joints[0], &t.joints[WAYPOINTS - 1]);
            assert!(path_distance(&t.joints, &line) >= 8.0);
            for other in &pair.trajectories[..i] {
                assert!(path_distance(&t.joints, &other.joints) >= 8.0);
            }
            assert!(t.joints.iter().all(|q| model.limits().contains(q)));
            let s = model.hand_pose(&t.joints[0]).eef;
            let g = model.hand_pose(&t.joints[WAYPOINTS - 1]).eef;
            assert!((s - Vector::from_array(pair.start)).length() <= 1e-3);
            assert!((g - Vector::from_array(pair.goal)).length() <= 1e-3);
        }
        assert_eq!(stats.trajectories, 5);
        assert!(stats.ik_successes >= 10 && stats.ik_solves >= stats.ik_successes);
        // Same RNG seed, same pair.
        let mut generator = PairGenerator::new(&model, &scene, config, &profiles);
        let again = generator
            .generate(5, &mut ChaCha8Rng::seed_from_u64(11))
            .unwrap();
        assert_eq!(again.0, pair);
    }

    #[test]
    fn collision_check_rejects_penetrating_trajectories() {
        let model = PandaModel::new().unwrap();
        let scene = Scene::new(ObjectConfig::default());
        let profiles = DeformationProfiles::new();
        let config = GeneratorConfig {
            collision_check: true,
            ..GeneratorConfig::default()
        };
        let mut generator = PairGenerator::new(&model, &scene, config, &profiles);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (pair, stats) = generator.generate(5, &mut rng).unwrap();
        for t in &pair.trajectories {
            for q in &t.joints {
                assert!(!scene.arm_penetrates(&model, q, &ObjectKind::OBSTACLES));
            }
        }
        assert_eq!(
            stats.penetrating_table + stats.penetrating_laptop + stats.penetrating_human,
            0
        );
    }
}
