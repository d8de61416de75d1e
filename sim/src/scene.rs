//! The tabletop scene: table, robot stand, laptop and a standing human as parry3d shapes, the
//! object configurations that place them, and distance/penetration queries against the arm.

use crate::error::{Result, SimError};
use crate::robot::{JointVector, PandaModel};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query;
use parry3d::shape::SharedShape;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Table centre (fixed); the simulation's state stores its x in the table slot.
pub const TABLE_CENTRE: [f64; 3] = [-0.65, 0.0, 0.0];
/// Height of the tabletop surface (m).
pub const TABLE_TOP_Z: f64 = 0.625;
/// Half extents of the tabletop in x and y (m).
pub const TABLE_HALF_XY: [f64; 2] = [0.55, 0.6];
/// Height of the robot stand's top (m).
pub const STAND_TOP_Z: f64 = 0.65;
/// Height of the human's centre (m).
pub const HUMAN_Z: f64 = 0.9;
/// Height of the laptop's centre (m).
pub const LAPTOP_Z: f64 = 0.635;

/// Positions of the movable objects of one scene.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectConfig {
    /// Human centre (x, y, z).
    pub human: [f64; 3],
    /// Laptop centre (x, y, z).
    pub laptop: [f64; 3],
}

impl Default for ObjectConfig {
    /// The release's single default configuration.
    fn default() -> Self {
        ObjectConfig {
            human: [-0.2, -0.6, HUMAN_Z],
            laptop: [-0.4, 0.0, LAPTOP_Z],
        }
    }
}

/// Uniform sampling ranges of the object positions (the paper's, by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectRanges {
    /// Human x range.
    pub human_x: [f64; 2],
    /// Human y range.
    pub human_y: [f64; 2],
    /// Laptop x range.
    pub laptop_x: [f64; 2],
    /// Laptop y range.
    pub laptop_y: [f64; 2],
}

impl Default for ObjectRanges {
    fn default() -> Self {
        ObjectRanges {
            human_x: [-1.2, -0.2],
            human_y: [-1.0, -0.6],
            laptop_x: [-1.0, -0.2],
            laptop_y: [-0.3, 0.3],
        }
    }
}

/// Checks that `range` is finite and ordered; `key` names it in the error.
pub fn check_range(key: &str, range: [f64; 2]) -> Result<()> {
    if !(range[0].is_finite() && range[1].is_finite() && range[0] <= range[1]) {
        return Err(SimError::InvalidConfig {
            key: key.to_string(),
            message: format!("expected a finite [low, high] with low <= high, got {range:?}"),
        });
    }
    Ok(())
}

fn uniform<R: Rng>(rng: &mut R, range: [f64; 2]) -> f64 {
    if range[0] == range[1] {
        range[0]
    } else {
        rng.random_range(range[0]..range[1])
    }
}

impl ObjectRanges {
    /// Validates the ranges; errors name the key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_range(&format!("{prefix}.human_x"), self.human_x)?;
        check_range(&format!("{prefix}.human_y"), self.human_y)?;
        check_range(&format!("{prefix}.laptop_x"), self.laptop_x)?;
        check_range(&format!("{prefix}.laptop_y"), self.laptop_y)
    }

    /// Draws one object configuration.
    pub fn sample<R: Rng>(&self, rng: &mut R) -> ObjectConfig {
        let human = [
            uniform(rng, self.human_x),
            uniform(rng, self.human_y),
            HUMAN_Z,
        ];
        let laptop = [
            uniform(rng, self.laptop_x),
            uniform(rng, self.laptop_y),
            LAPTOP_Z,
        ];
        ObjectConfig { human, laptop }
    }
}

/// What a scene primitive belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// The table.
    Table,
    /// The robot's stand.
    Stand,
    /// The laptop.
    Laptop,
    /// The standing human.
    Human,
}

impl ObjectKind {
    /// The objects a trajectory must not penetrate when collision checking is on.
    pub const OBSTACLES: [ObjectKind; 3] =
        [ObjectKind::Table, ObjectKind::Laptop, ObjectKind::Human];
    /// Every kind, in a fixed order.
    pub const ALL: [ObjectKind; 4] = [
        ObjectKind::Table,
        ObjectKind::Stand,
        ObjectKind::Laptop,
        ObjectKind::Human,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::Table => "table",
            ObjectKind::Stand => "stand",
            ObjectKind::Laptop => "laptop",
            ObjectKind::Human => "human",
        }
    }
}

/// One primitive of the scene.
#[derive(Clone)]
pub struct SceneObject {
    /// The object it belongs to.
    pub kind: ObjectKind,
    /// Its shape, in its own frame.
    pub shape: SharedShape,
    /// Its world pose.
    pub pose: Pose,
}

/// Axis-aligned box primitive: centre and half extents, as drawn by a top view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxFootprint {
    /// Centre (x, y, z).
    pub centre: [f64; 3],
    /// Half extents (x, y, z).
    pub half: [f64; 3],
}

/// The scene built for one object configuration.
#[derive(Clone)]
pub struct Scene {
    /// The object positions it was built from.
    pub config: ObjectConfig,
    objects: Vec<SceneObject>,
    aabbs: Vec<Aabb>,
}

/// Laptop base half extents (m).
pub const LAPTOP_BASE_HALF: [f64; 3] = [0.17, 0.12, 0.01];
/// Radius of the human's body capsule (m).
pub const HUMAN_BODY_RADIUS: f64 = 0.2;
/// Radius of the human's head (m).
pub const HUMAN_HEAD_RADIUS: f64 = 0.11;

fn v(a: [f64; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

impl Scene {
    /// Builds the shapes of the scene for `config`.
    pub fn new(config: ObjectConfig) -> Self {
        let mut objects = Vec::new();
        let mut add = |kind, shape, centre: [f64; 3]| {
            objects.push(SceneObject {
                kind,
                shape,
                pose: Pose::from_translation(v(centre)),
            })
        };
        for b in Self::table_and_stand() {
            let kind = if b.centre[0] == TABLE_CENTRE[0] {
                ObjectKind::Table
            } else {
                ObjectKind::Stand
            };
            add(
                kind,
                SharedShape::cuboid(b.half[0], b.half[1], b.half[2]),
                b.centre,
            );
        }
        let [lx, ly, lz] = config.laptop;
        let [hx, hy, hz] = LAPTOP_BASE_HALF;
        add(
            ObjectKind::Laptop,
            SharedShape::cuboid(hx, hy, hz),
            [lx, ly, lz],
        );
        // Screen standing at the laptop's +y edge.
        add(
            ObjectKind::Laptop,
            SharedShape::cuboid(hx, 0.005, 0.11),
            [lx, ly + hy, lz + hz + 0.11],
        );
        let [px, py, pz] = config.human;
        add(
            ObjectKind::Human,
            SharedShape::capsule(
                Vector::new(0.0, 0.0, -0.8 + HUMAN_BODY_RADIUS),
                Vector::new(0.0, 0.0, 0.45),
                HUMAN_BODY_RADIUS,
            ),
            [px, py, pz],
        );
        add(
            ObjectKind::Human,
            SharedShape::ball(HUMAN_HEAD_RADIUS),
            [px, py, pz + 0.72],
        );
        let aabbs = objects
            .iter()
            .map(|o| o.shape.compute_aabb(&o.pose))
            .collect();
        Scene {
            config,
            objects,
            aabbs,
        }
    }

    /// The fixed boxes: the table (solid from the floor to its top) and the robot stand.
    pub fn table_and_stand() -> [BoxFootprint; 2] {
        [
            BoxFootprint {
                centre: [TABLE_CENTRE[0], TABLE_CENTRE[1], TABLE_TOP_Z * 0.5],
                half: [TABLE_HALF_XY[0], TABLE_HALF_XY[1], TABLE_TOP_Z * 0.5],
            },
            BoxFootprint {
                centre: [0.0, 0.0, STAND_TOP_Z * 0.5],
                half: [0.12, 0.12, STAND_TOP_Z * 0.5],
            },
        ]
    }

    /// The primitives of the scene.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// Signed distance (negative: penetration depth) from the arm at `q` to each object kind,
    /// over all link primitives except the base link's (which rests on the stand).
    pub fn arm_gaps(&self, model: &PandaModel, q: &JointVector) -> ArmGaps {
        let poses = model.link_poses(q);
        let mut gaps = ArmGaps::default();
        for ls in model.shapes().iter().filter(|s| s.link > 0) {
            let pos1 = poses[ls.link] * ls.local_pose;
            for obj in &self.objects {
                let gap = match query::contact(&pos1, &*ls.shape, &obj.pose, &*obj.shape, 10.0) {
                    Ok(Some(c)) => c.dist,
                    _ => query::distance(&pos1, &*ls.shape, &obj.pose, &*obj.shape)
                        .map(|d| d.distance)
                        .unwrap_or(f64::INFINITY),
                };
                let slot = gaps.slot_mut(obj.kind);
                *slot = slot.min(gap);
            }
        }
        gaps
    }

    /// Which objects the arm (base link excluded) penetrates at `q`. Link primitives are culled
    /// against the objects' bounding boxes before the exact test.
    pub fn arm_penetration(&self, model: &PandaModel, q: &JointVector) -> Penetration {
        let poses = model.link_poses(q);
        let mut hit = Penetration::default();
        for ls in model.shapes().iter().filter(|s| s.link > 0) {
            let pos1 = poses[ls.link] * ls.local_pose;
            let aabb1 = ls.shape.compute_aabb(&pos1);
            for (obj, aabb2) in self.objects.iter().zip(&self.aabbs) {
                if hit.get(obj.kind) || !aabb1.intersects(aabb2) {
                    continue;
                }
                if query::intersection_test(&pos1, &*ls.shape, &obj.pose, &*obj.shape)
                    .is_ok_and(|i| i.intersecting)
                {
                    hit.set(obj.kind);
                }
            }
        }
        hit
    }

    /// True when some arm link (base excluded) penetrates one of `kinds` at `q`.
    pub fn arm_penetrates(
        &self,
        model: &PandaModel,
        q: &JointVector,
        kinds: &[ObjectKind],
    ) -> bool {
        let hit = self.arm_penetration(model, q);
        kinds.iter().any(|k| hit.get(*k))
    }
}

/// Which objects the arm penetrates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Penetration {
    /// The table.
    pub table: bool,
    /// The robot stand.
    pub stand: bool,
    /// The laptop.
    pub laptop: bool,
    /// The human.
    pub human: bool,
}

impl Penetration {
    /// Whether `kind` is penetrated.
    pub fn get(&self, kind: ObjectKind) -> bool {
        match kind {
            ObjectKind::Table => self.table,
            ObjectKind::Stand => self.stand,
            ObjectKind::Laptop => self.laptop,
            ObjectKind::Human => self.human,
        }
    }

    fn set(&mut self, kind: ObjectKind) {
        match kind {
            ObjectKind::Table => self.table = true,
            ObjectKind::Stand => self.stand = true,
            ObjectKind::Laptop => self.laptop = true,
            ObjectKind::Human => self.human = true,
        }
    }
}

/// Smallest signed distance from the arm to each object (m; negative = penetration depth).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmGaps {
    /// Gap to the table.
    pub table: f64,
    /// Gap to the robot stand.
    pub stand: f64,
    /// Gap to the laptop.
    pub laptop: f64,
    /// Gap to the human.
    pub human: f64,
}

impl Default for ArmGaps {
    fn default() -> Self {
        ArmGaps {
            table: f64::INFINITY,
            stand: f64::INFINITY,
            laptop: f64::INFINITY,
            human: f64::INFINITY,
        }
    }
}

impl ArmGaps {
    /// The gap to `kind`.
    pub fn get(&self, kind: ObjectKind) -> f64 {
        match kind {
            ObjectKind::Table => self.table,
            ObjectKind::Stand => self.stand,
            ObjectKind::Laptop => self.laptop,
            ObjectKind::Human => self.human,
        }
    }

    fn slot_mut(&mut self, kind: ObjectKind) -> &mut f64 {
        match kind {
            ObjectKind::Table => &mut self.table,
            ObjectKind::Stand => &mut self.stand,
            ObjectKind::Laptop => &mut self.laptop,
            ObjectKind::Human => &mut self.human,
        }
    }

    /// Element-wise minimum.
    pub fn min(self, other: ArmGaps) -> ArmGaps {
        ArmGaps {
            table: self.table.min(other.table),
            stand: self.stand.min(other.stand),
            laptop: self.laptop.min(other.laptop),
            human: self.human.min(other.human),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ik::{IkOptions, IkSolver, IkTarget, NOMINAL_CONFIGURATION};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn sampled_configs_respect_paper_ranges() {
        let ranges = ObjectRanges::default();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..1000 {
            let c = ranges.sample(&mut rng);
            assert!((-1.2..-0.2).contains(&c.human[0]) && (-1.0..-0.6).contains(&c.human[1]));
            assert!((-1.0..-0.2).contains(&c.laptop[0]) && (-0.3..0.3).contains(&c.laptop[1]));
            assert_eq!((c.human[2], c.laptop[2]), (HUMAN_Z, LAPTOP_Z));
        }
    }

    #[test]
    fn ready_pose_is_clear_and_arm_in_table_is_detected() {
        let model = PandaModel::new().unwrap();
        let scene = Scene::new(ObjectConfig::default());
        let gaps = scene.arm_gaps(&model, &NOMINAL_CONFIGURATION);
        assert!(
            gaps.table > 0.0 && gaps.human > 0.0 && gaps.laptop > 0.0,
            "{gaps:?}"
        );
        assert!(!scene.arm_penetrates(&model, &NOMINAL_CONFIGURATION, &ObjectKind::OBSTACLES));
        // Hand pointing down, 5 cm below the tabletop.
        let target = IkTarget {
            position: Vector::new(-0.5, 0.1, TABLE_TOP_Z - 0.05),
            orientation: parry3d::math::Rot3::from_rotation_x(std::f64::consts::PI),
        };
        let mut solver = IkSolver::new(&model, IkOptions::default());
        let down = solver
            .solve(&target, &mut ChaCha8Rng::seed_from_u64(1))
            .expect("target below the tabletop is reachable")
            .joints;
        let gaps = scene.arm_gaps(&model, &down);
        assert!(gaps.table < 0.0, "{gaps:?}");
        assert!(scene.arm_penetrates(&model, &down, &[ObjectKind::Table]));
    }
}
