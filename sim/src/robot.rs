//! The Franka Panda arm: URDF parsing, the rapier3d multibody built from it, forward kinematics,
//! the end-effector Jacobian and the links' collision shapes.
//!
//! The multibody is kept at its zero configuration; a joint configuration is applied as a
//! displacement for each query, so every query is a pure function of its input and the model can
//! be shared across threads.

use crate::error::{Result, SimError};
use rapier3d::dynamics::{
    GenericJointBuilder, JointAxesMask, JointAxis, Multibody, MultibodyJointHandle,
    MultibodyJointSet, RigidBodyBuilder, RigidBodyHandle, RigidBodySet,
};
use rapier3d::geometry::ColliderSet;
use rapier3d::math::{Jacobian, Pose, Vector};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::parry::math::{Mat3, Rot3};
use rapier3d::parry::shape::SharedShape;
use std::collections::HashMap;

/// Number of actuated joints of the arm.
pub const NUM_JOINTS: usize = 7;

/// A configuration of the arm's seven joints, in radians.
pub type JointVector = [f64; NUM_JOINTS];

/// The Panda URDF written for this project (see `sim/assets/panda.urdf`).
pub const PANDA_URDF: &str = include_str!("../assets/panda.urdf");

/// World pose of the robot's base link: fixed at (0, 0, 0.675), identity orientation.
pub const BASE_POSITION: [f64; 3] = [0.0, 0.0, 0.675];

/// Names of the actuated joints, in chain order; a URDF must define all of them.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];

/// Name of the hand link whose frame and centre of mass define the end effector.
pub const HAND_LINK: &str = "panda_hand";

/// Lower and upper position limit of every joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower limits, radians.
    pub lower: JointVector,
    /// Upper limits, radians.
    pub upper: JointVector,
}

impl JointLimits {
    /// True when every joint lies within its limits.
    pub fn contains(&self, q: &JointVector) -> bool {
        q.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// Clamps every joint into its limits.
    pub fn clamp(&self, q: &mut JointVector) {
        for (i, v) in q.iter_mut().enumerate() {
            *v = v.clamp(self.lower[i], self.upper[i]);
        }
    }

    /// Midpoint of the limits.
    pub fn middle(&self) -> JointVector {
        std::array::from_fn(|i| 0.5 * (self.lower[i] + self.upper[i]))
    }
}

/// World pose of the hand: its frame and the end-effector point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandPose {
    /// Orientation of the hand frame (columns are its local axes in world coordinates).
    pub rotation: Mat3,
    /// Same orientation as a unit quaternion.
    pub quaternion: Rot3,
    /// Origin of the hand frame in world coordinates.
    pub frame_origin: Vector,
    /// End-effector point: the hand link's centre of mass, 0.04 m along the hand frame's z axis.
    pub eef: Vector,
}

/// One collision primitive attached to a link of the arm.
#[derive(Clone)]
pub struct LinkShape {
    /// Index of the link in [`PandaModel::link_names`].
    pub link: usize,
    /// Name of the URDF collision element (or the link's name when unnamed).
    pub name: String,
    /// The primitive, in its own frame.
    pub shape: SharedShape,
    /// Pose of the primitive in the link frame.
    pub local_pose: Pose,
}

/// The arm model: a rapier3d multibody built from a URDF, queried without dynamics stepping.
#[derive(Clone)]
pub struct PandaModel {
    bodies: RigidBodySet,
    multibody: Multibody,
    /// Multibody link ids from the root to the hand.
    hand_branch: Vec<usize>,
    /// Multibody link id of each URDF link of the chain, in chain order.
    link_ids: Vec<usize>,
    link_names: Vec<String>,
    limits: JointLimits,
    shapes: Vec<LinkShape>,
    /// End-effector point in the hand frame (the hand link's centre of mass).
    eef_local: Vector,
    reach: ReachBound,
}

/// A necessary condition for reachability, from the Panda's structure: the shoulder (link 2's
/// origin, on joints 1 and 2) is fixed, and the distances shoulder-elbow (link 2 to link 4),
/// elbow-wrist (link 4 to link 5) and wrist-flange (link 6 to link 7) do not depend on the joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachBound {
    /// World position of the shoulder.
    pub shoulder: Vector,
    /// Largest possible distance from the shoulder to link 7's origin.
    pub radius: f64,
    /// Link 7's origin in the hand frame.
    pub link7_in_hand: Vector,
}

impl ReachBound {
    /// False when no configuration can put the end-effector point at `position` with the hand
    /// at `orientation` (`eef_local` is the end-effector point in the hand frame).
    pub fn may_reach(&self, position: Vector, orientation: Rot3, eef_local: Vector) -> bool {
        let link7 = position + orientation * (self.link7_in_hand - eef_local);
        (link7 - self.shoulder).length() <= self.radius + 1e-9
    }
}

fn urdf_pose(pose: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    // URDF: R = Rz(yaw) * Ry(pitch) * Rx(roll).
    let rot = Rot3::from_euler(rapier3d::parry::glamx::EulerRot::ZYX, yaw, pitch, roll);
    Pose::from_parts(Vector::new(x, y, z), rot)
}

fn link_shape(geometry: &urdf_rs::Geometry) -> Option<SharedShape> {
    match geometry {
        urdf_rs::Geometry::Capsule { radius, length } => {
            let h = (*length) * 0.5;
            Some(SharedShape::capsule(
                Vector::new(0.0, 0.0, -h),
                Vector::new(0.0, 0.0, h),
                *radius,
            ))
        }
        urdf_rs::Geometry::Sphere { radius } => Some(SharedShape::ball(*radius)),
        urdf_rs::Geometry::Box { size } => Some(SharedShape::cuboid(
            size.0[0] * 0.5,
            size.0[1] * 0.5,
            size.0[2] * 0.5,
        )),
        urdf_rs::Geometry::Cylinder { radius, length } => {
            Some(SharedShape::cylinder(*length * 0.5, *radius))
        }
        urdf_rs::Geometry::Mesh { .. } => None,
    }
}

/// The serial chain of a URDF from its root to the hand: its joints and links, root first. An
/// error names a missing joint or link, a cycle, or a chain that does not move exactly the
/// Panda's seven joints in order.
fn serial_chain<'r>(
    robot: &'r urdf_rs::Robot,
    links: &HashMap<&str, &urdf_rs::Link>,
    model_err: &dyn Fn(String) -> SimError,
) -> Result<(Vec<&'r urdf_rs::Joint>, Vec<&'r str>)> {
    // Walk from the hand up to the root: a serial chain.
    let joint_of_child: HashMap<&str, &'r urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    for name in JOINT_NAMES {
        if !robot.joints.iter().any(|j| j.name == name) {
            return Err(model_err(format!("joint `{name}` is missing")));
        }
    }
    if !links.contains_key(HAND_LINK) {
        return Err(model_err(format!("link `{HAND_LINK}` is missing")));
    }
    let mut chain_joints: Vec<&urdf_rs::Joint> = Vec::new();
    let mut current: &'r str = HAND_LINK;
    while let Some(joint) = joint_of_child.get(current) {
        chain_joints.push(joint);
        current = joint.parent.link.as_str();
        if chain_joints.len() > robot.joints.len() {
            return Err(model_err("the joints form a cycle".into()));
        }
    }
    chain_joints.reverse();
    let root_name = current;
    let mut chain_links = vec![root_name];
    chain_links.extend(chain_joints.iter().map(|j| j.child.link.as_str()));

    let actuated: Vec<&str> = chain_joints
        .iter()
        .filter(|j| !matches!(j.joint_type, urdf_rs::JointType::Fixed))
        .map(|j| j.name.as_str())
        .collect();
    if actuated != JOINT_NAMES {
        return Err(model_err(format!(
            "the chain from `{root_name}` to `{HAND_LINK}` must move exactly the joints {JOINT_NAMES:?} in order, found {actuated:?}"
        )));
    }
    Ok((chain_joints, chain_links))
}

/// A rigid body per link of the chain with its URDF inertia (the root fixed at the base
/// position), and their handles, root first.
fn link_bodies(
    links: &HashMap<&str, &urdf_rs::Link>,
    chain_links: &[&str],
    model_err: &dyn Fn(String) -> SimError,
) -> Result<(RigidBodySet, Vec<RigidBodyHandle>)> {
    let mut bodies = RigidBodySet::new();
    let colliders = ColliderSet::new();
    let mut handles: Vec<RigidBodyHandle> = Vec::new();
    let base = Pose::from_translation(Vector::from_array(BASE_POSITION));
    for (i, name) in chain_links.iter().enumerate() {
        let link = links
            .get(name)
            .ok_or_else(|| model_err(format!("link `{name}` is referenced but not defined")))?;
        let inertial = &link.inertial;
        let com = urdf_pose(&inertial.origin).translation;
        let mass = (inertial.mass.value).max(1e-3);
        let inertia = Vector::new(
            (inertial.inertia.ixx).max(1e-6),
            (inertial.inertia.iyy).max(1e-6),
            (inertial.inertia.izz).max(1e-6),
        );
        let mprops = MassProperties::new(com, mass, inertia);
        let builder = if i == 0 {
            RigidBodyBuilder::fixed().pose(base)
        } else {
            RigidBodyBuilder::dynamic()
        };
        let handle = bodies.insert(builder.additional_mass_properties(mprops).build());
        bodies[handle].recompute_mass_properties_from_colliders(&colliders);
        handles.push(handle);
    }
    Ok((bodies, handles))
}

/// The multibody of the chain's joints between the link bodies `handles`: its joint set, the
/// last joint's handle and the revolute joints' limits. An error names a joint with a zero
/// axis, bad limits or an unsupported type.
fn chain_multibody(
    chain_joints: &[&urdf_rs::Joint],
    handles: &[RigidBodyHandle],
    model_err: &dyn Fn(String) -> SimError,
) -> Result<(MultibodyJointSet, MultibodyJointHandle, JointLimits)> {
    let mut lower = [0.0f64; NUM_JOINTS];
    let mut upper = [0.0f64; NUM_JOINTS];
    let mut multibody_joints = MultibodyJointSet::new();
    let mut last_handle = None;
    let mut actuated_index = 0;
    for (i, joint) in chain_joints.iter().enumerate() {
        let origin = urdf_pose(&joint.origin);
        let data = match joint.joint_type {
            urdf_rs::JointType::Fixed => GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES)
                .local_frame1(origin)
                .build(),
            urdf_rs::JointType::Revolute => {
                let [ax, ay, az] = joint.axis.xyz.0;
                let axis = Vector::new(ax, ay, az);
                if axis.length().is_nan() || axis.length() <= 0.5 {
                    return Err(model_err(format!("joint `{}` has a zero axis", joint.name)));
                }
                let lo = joint.limit.lower;
                let hi = joint.limit.upper;
                if lo.is_nan() || hi.is_nan() || lo >= hi {
                    return Err(model_err(format!(
                        "joint `{}` has limits lower={lo} >= upper={hi}",
                        joint.name
                    )));
                }
                lower[actuated_index] = lo;
                upper[actuated_index] = hi;
                actuated_index += 1;
                // rapier's revolute multibody joint turns about the joint frame's x axis:
                // align that x axis with the URDF axis on both sides.
                let align = Rot3::from_rotation_arc(Vector::X, axis.normalize());
                GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(origin * Pose::from_rotation(align))
                    .local_frame2(Pose::from_rotation(align))
                    .limits(JointAxis::AngX, [lo, hi])
                    .build()
            }
            _ => {
                return Err(model_err(format!(
                    "joint `{}` has type {:?}; only revolute and fixed joints are supported",
                    joint.name, joint.joint_type
                )));
            }
        };
        last_handle = multibody_joints.insert(handles[i], handles[i + 1], data, false);
        if last_handle.is_none() {
            return Err(model_err(format!(
                "joint `{}` could not be added to the multibody",
                joint.name
            )));
        }
    }
    let last_handle = last_handle.ok_or_else(|| model_err("the chain has no joint".into()))?;
    Ok((multibody_joints, last_handle, JointLimits { lower, upper }))
}

/// The collision primitives of the chain's links, in link order (meshes are an error).
fn collision_shapes(
    links: &HashMap<&str, &urdf_rs::Link>,
    chain_links: &[&str],
    model_err: &dyn Fn(String) -> SimError,
) -> Result<Vec<LinkShape>> {
    let mut shapes = Vec::new();
    for (i, name) in chain_links.iter().enumerate() {
        for (k, col) in links[name].collision.iter().enumerate() {
            let shape = link_shape(&col.geometry).ok_or_else(|| {
                model_err(format!(
                    "link `{name}` collision {k}: meshes are not supported, use primitives"
                ))
            })?;
            shapes.push(LinkShape {
                link: i,
                name: col.name.clone().unwrap_or_else(|| name.to_string()),
                shape,
                local_pose: urdf_pose(&col.origin),
            });
        }
    }
    Ok(shapes)
}

impl PandaModel {
    /// Builds the model from the project's built-in Panda URDF.
    pub fn new() -> Result<Self> {
        Self::from_urdf_str(PANDA_URDF, "built-in panda.urdf")
    }

    /// Builds the model from a URDF file on disk.
    pub fn from_urdf_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// Builds the model from URDF text; `source_name` names it in errors: the serial chain from
    /// the root to the hand, a rigid body per link, the multibody of its joints, the links'
    /// collision primitives and the reachability bound.
    pub fn from_urdf_str(text: &str, source_name: &str) -> Result<Self> {
        let model_err = |message: String| SimError::UrdfModel {
            source_name: source_name.to_string(),
            message,
        };
        let robot = urdf_rs::read_from_string(text).map_err(|e| SimError::UrdfParse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        let links: HashMap<&str, &urdf_rs::Link> =
            robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let (chain_joints, chain_links) = serial_chain(&robot, &links, &model_err)?;
        let (bodies, handles) = link_bodies(&links, &chain_links, &model_err)?;
        let (multibody_joints, last_handle, limits) =
            chain_multibody(&chain_joints, &handles, &model_err)?;
        let (multibody, hand_id) = multibody_joints
            .get(last_handle)
            .ok_or_else(|| model_err("multibody not found after construction".into()))?;
        let mut multibody = multibody.clone();
        multibody.forward_kinematics(&bodies, true);
        let hand_branch = multibody.kinematic_branch(hand_id);

        let link_ids: Vec<usize> = handles
            .iter()
            .map(|h| {
                multibody_joints
                    .rigid_body_link(*h)
                    .map(|l| l.id)
                    .ok_or_else(|| model_err("a link is not part of the multibody".into()))
            })
            .collect::<Result<_>>()?;
        let shapes = collision_shapes(&links, &chain_links, &model_err)?;

        let eef_local = urdf_pose(&links[HAND_LINK].inertial.origin).translation;
        let mut model = PandaModel {
            bodies,
            multibody,
            hand_branch,
            link_ids,
            link_names: chain_links.iter().map(|s| s.to_string()).collect(),
            limits,
            shapes,
            eef_local,
            reach: ReachBound {
                shoulder: Vector::ZERO,
                radius: f64::INFINITY,
                link7_in_hand: Vector::ZERO,
            },
        };
        model.reach = model.reach_bound(&model_err)?;
        Ok(model)
    }

    /// The reachability bound of the arm at its zero configuration: the shoulder (link 2), the
    /// sum of the upper-arm, forearm and wrist lengths, and link 7 in the hand frame.
    fn reach_bound(&self, model_err: &dyn Fn(String) -> SimError) -> Result<ReachBound> {
        let index = |name: &str| {
            self.link_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| model_err(format!("link `{name}` is missing")))
        };
        let (l2, l4, l5, l6, l7) = (
            index("panda_link2")?,
            index("panda_link4")?,
            index("panda_link5")?,
            index("panda_link6")?,
            index("panda_link7")?,
        );
        let zero = self.link_poses(&[0.0; NUM_JOINTS]);
        let p = |i: usize| zero[i].translation;
        let hand = self.hand_pose(&[0.0; NUM_JOINTS]);
        Ok(ReachBound {
            shoulder: p(l2),
            radius: (p(l4) - p(l2)).length() + (p(l5) - p(l4)).length() + (p(l7) - p(l6)).length(),
            link7_in_hand: hand.quaternion.inverse() * (p(l7) - hand.frame_origin),
        })
    }

    /// The reachability bound of this arm.
    pub fn reach(&self) -> &ReachBound {
        &self.reach
    }

    /// Joint position limits read from the URDF.
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// Names of the chain's links, root first.
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// Collision primitives of the arm's links.
    pub fn shapes(&self) -> &[LinkShape] {
        &self.shapes
    }

    /// End-effector point in the hand frame.
    pub fn eef_local(&self) -> Vector {
        self.eef_local
    }

    fn hand_pose_from(&self, frame: Pose) -> HandPose {
        HandPose {
            rotation: Mat3::from_quat(frame.rotation),
            quaternion: frame.rotation,
            frame_origin: frame.translation,
            eef: frame.transform_point(self.eef_local),
        }
    }

    /// Forward kinematics of the hand at joint configuration `q`.
    pub fn hand_pose(&self, q: &JointVector) -> HandPose {
        let frame = self.multibody.forward_kinematics_single_branch(
            &self.bodies,
            &self.hand_branch,
            Some(q),
            None,
        );
        self.hand_pose_from(frame)
    }

    /// Forward kinematics of the hand and the 6 x 7 world-frame Jacobian of the end-effector
    /// point (rows: linear velocity of the point, then angular velocity of the hand).
    pub fn hand_pose_and_jacobian(
        &self,
        q: &JointVector,
        jacobian: &mut Jacobian<f64>,
    ) -> HandPose {
        let frame = self.multibody.forward_kinematics_single_branch(
            &self.bodies,
            &self.hand_branch,
            Some(q),
            Some(jacobian),
        );
        self.hand_pose_from(frame)
    }

    /// World poses of every link of the chain (root first) at configuration `q`.
    pub fn link_poses(&self, q: &JointVector) -> Vec<Pose> {
        let mut mb = self.multibody.clone();
        mb.apply_displacements(q);
        mb.forward_kinematics(&self.bodies, false);
        self.link_ids
            .iter()
            .map(|id| {
                mb.link(*id)
                    .map(|l| *l.local_to_world())
                    .unwrap_or(Pose::IDENTITY)
            })
            .collect()
    }
}
