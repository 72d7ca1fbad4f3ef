//! A [`PlanarModel`] simulated with rapier2d: impulse joints, torques applied to the bodies,
//! passive joint springs and dampers as implicit force-based joint motors, MuJoCo-style
//! generalised coordinates (`qpos`, `qvel`) read from and written to the bodies.

use super::model::{MassProps, P2, PlanarModel};
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

const ROBOT: Group = Group::GROUP_1;
const GROUND: Group = Group::GROUP_2;

/// A running simulation of one planar robot.
pub struct PlanarSim {
    model: PlanarModel,
    mass: Vec<MassProps>,
    /// Equivalent fluid boxes, when the model has a fluid.
    boxes: Vec<([f64; 3], P2)>,
    world: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    /// Each link's joint to its parent, if any.
    joints: Vec<Option<ImpulseJointHandle>>,
    /// Each link's absolute angle, unwrapped (rapier reports angles in [-pi, pi]; MuJoCo's hinge
    /// and root angles are continuous).
    angles: Vec<f64>,
    /// Seconds simulated since the last reset.
    time: f64,
}

/// What is saved to resume a simulation exactly: the whole rapier world (bodies, joints,
/// contact caches used for warm-starting), the unwrapped angles and the clock.
#[derive(Serialize)]
struct SimStateRef<'a> {
    world: &'a PhysicsWorld,
    angles: &'a [f64],
    time: f64,
}

#[derive(Deserialize)]
struct SimState {
    world: PhysicsWorld,
    angles: Vec<f64>,
    time: f64,
}

fn v(p: P2) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

/// Rotate a vector counter-clockwise by `th`.
fn rot(p: P2, th: f64) -> P2 {
    let (s, c) = th.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// Velocity of a point at offset `r` from a point moving at `vel` on a body spinning at `w`.
fn carry(vel: P2, w: f64, r: P2) -> P2 {
    [vel[0] - w * r[1], vel[1] + w * r[0]]
}

impl PlanarSim {
    /// Build the world in the model's rest configuration.
    pub fn new(model: PlanarModel) -> Self {
        let mass = model.mass_props();
        let boxes = if model.fluid.is_some() {
            model.fluid_boxes()
        } else {
            Vec::new()
        };
        let mut sim = Self {
            model,
            mass,
            boxes,
            world: PhysicsWorld::new(),
            bodies: Vec::new(),
            joints: Vec::new(),
            angles: Vec::new(),
            time: 0.0,
        };
        sim.rebuild();
        sim
    }

    pub fn model(&self) -> &PlanarModel {
        &self.model
    }

    /// A fresh rapier world with every body at rest in the rest configuration. Rebuilding (not
    /// teleporting) on reset drops all contact and warm-start caches, so that an episode
    /// depends only on its initial state.
    fn rebuild(&mut self) {
        let m = &self.model;
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, -m.gravity as f32);
        world.integration_parameters.dt = m.timestep as f32;
        // Friction also in the solver's bias pass: without it a robot at rest on the floor
        // creeps (the zero-action cheetah slid about 1 m in 1000 steps, jittering on its springs).
        world.integration_parameters.friction_in_bias_pass = true;
        if let Some(friction) = m.ground_friction {
            let ground = ColliderBuilder::cuboid(1.0e5, 1.0)
                .translation(Vector::new(0.0, -1.0))
                .friction(friction as f32)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(InteractionGroups::new(
                    GROUND,
                    ROBOT,
                    InteractionTestMode::And,
                ));
            world.insert_collider(ground, None);
        }
        let anchor_body = world.insert_body(RigidBodyBuilder::fixed());
        let mut bodies: Vec<RigidBodyHandle> = Vec::with_capacity(m.links.len());
        let mut joints = Vec::with_capacity(m.links.len());
        for (link, mp) in m.links.iter().zip(&self.mass) {
            // A hinge to the world turns its link by exactly the joint angle, so there MuJoCo's
            // armature is plain extra inertia of the link; elsewhere it acts on the joint only
            // (see `set_joint_motors`).
            let world_armature = match (&link.hinge, link.parent) {
                (Some(h), None) => h.armature,
                _ => 0.0,
            };
            let props = MassProperties::new(
                v(sub(mp.com, link.origin)),
                mp.mass as f32,
                (mp.inertia + world_armature) as f32,
            );
            let body = RigidBodyBuilder::dynamic()
                .translation(v(link.origin))
                .additional_mass_properties(props)
                .can_sleep(false);
            let h = world.insert_body(body);
            for g in &link.geoms {
                let builder = match g.shape {
                    super::model::Shape::Capsule { a, b } => {
                        ColliderBuilder::capsule_from_endpoints(
                            v(sub(a, link.origin)),
                            v(sub(b, link.origin)),
                            g.radius as f32,
                        )
                    }
                    super::model::Shape::Sphere { c } => {
                        ColliderBuilder::ball(g.radius as f32).translation(v(sub(c, link.origin)))
                    }
                };
                let groups = if g.collides {
                    InteractionGroups::new(ROBOT, GROUND, InteractionTestMode::And)
                } else {
                    InteractionGroups::none()
                };
                let c = builder
                    .density(0.0)
                    .friction(g.friction as f32)
                    .friction_combine_rule(CoefficientCombineRule::Max)
                    .collision_groups(groups);
                world.insert_collider(c, Some(h));
            }
            if let Some(hinge) = &link.hinge {
                let (parent, parent_origin) = match link.parent {
                    Some(p) => (bodies[p], m.links[p].origin),
                    None => (anchor_body, [0.0, 0.0]),
                };
                let mut joint = RevoluteJointBuilder::new()
                    .local_anchor1(v(sub(hinge.anchor, parent_origin)))
                    .local_anchor2(v(sub(hinge.anchor, link.origin)))
                    .contacts_enabled(false)
                    .motor_model(MotorModel::ForceBased);
                if let Some([lo, hi]) = hinge.range {
                    let (a, b) = (lo * hinge.sign, hi * hinge.sign);
                    joint = joint.limits([a.min(b) as f32, a.max(b) as f32]);
                }
                if hinge.stiffness > 0.0 || hinge.damping > 0.0 {
                    // Passive spring to 0 and damper, solved implicitly like MuJoCo's damping.
                    joint = joint.motor_position(0.0, hinge.stiffness as f32, hinge.damping as f32);
                }
                joints.push(Some(world.insert_impulse_joint(parent, h, joint)));
            } else {
                joints.push(None);
            }
            bodies.push(h);
        }
        self.joints = joints;
        self.world = world;
        self.angles = vec![0.0; bodies.len()];
        self.bodies = bodies;
        self.time = 0.0;
    }

    /// Body `i`'s pose: origin and (unwrapped) counter-clockwise angle.
    fn pose(&self, i: usize) -> (P2, f64) {
        let t = self.world.bodies[self.bodies[i]].translation();
        ([t.x as f64, t.y as f64], self.angles[i])
    }

    /// Follow each body's angle across the +-pi seam of rapier's rotations.
    fn unwrap_angles(&mut self) {
        for (a, &h) in self.angles.iter_mut().zip(&self.bodies) {
            let raw = self.world.bodies[h].rotation().angle() as f64;
            *a += wrap(raw - *a);
        }
    }

    /// Velocity of body `i`'s origin, and its angular velocity.
    fn velocity(&self, i: usize) -> (P2, f64) {
        let b = &self.world.bodies[self.bodies[i]];
        let w = b.angvel() as f64;
        let lv = b.linvel();
        // rapier's linvel is the centre of mass's; its cached world centre of mass is stale
        // right after a teleport, so rotate the local one ourselves.
        let th = b.rotation().angle() as f64;
        let com_off = rot(sub(self.mass[i].com, self.model.links[i].origin), th);
        (
            carry([lv.x as f64, lv.y as f64], w, [-com_off[0], -com_off[1]]),
            w,
        )
    }

    /// World position of a point given in link `i`'s rest-frame coordinates (world frame of the
    /// rest configuration).
    pub fn point(&self, i: usize, rest_point: P2) -> P2 {
        let (o, th) = self.pose(i);
        let r = rot(sub(rest_point, self.model.links[i].origin), th);
        [o[0] + r[0], o[1] + r[1]]
    }

    /// World position of link `i`'s centre of mass.
    pub fn com(&self, i: usize) -> P2 {
        self.point(i, self.mass[i].com)
    }

    /// Link `i`'s origin and angle.
    pub fn link_pose(&self, i: usize) -> (P2, f64) {
        self.pose(i)
    }

    /// MuJoCo's qpos: for a free root `[x, z - root_z_ref, sign x angle]`, then every hinge angle.
    pub fn qpos(&self) -> Vec<f64> {
        let mut q = Vec::with_capacity(self.model.nq());
        for (i, link) in self.model.links.iter().enumerate() {
            let (o, th) = self.pose(i);
            match (&link.hinge, link.parent) {
                (None, _) => {
                    q.extend([
                        o[0],
                        o[1] - self.model.root_z_ref,
                        self.model.root_sign * th,
                    ]);
                }
                (Some(h), parent) => {
                    let parent_th = parent.map_or(0.0, |p| self.angles[p]);
                    q.push(h.sign * (th - parent_th));
                }
            }
        }
        q
    }

    /// MuJoCo's qvel, in the order of [`Self::qpos`].
    pub fn qvel(&self) -> Vec<f64> {
        let mut qd = Vec::with_capacity(self.model.nq());
        for (i, link) in self.model.links.iter().enumerate() {
            let (vel, w) = self.velocity(i);
            match (&link.hinge, link.parent) {
                (None, _) => qd.extend([vel[0], vel[1], self.model.root_sign * w]),
                (Some(h), parent) => {
                    let parent_w = parent.map_or(0.0, |p| self.velocity(p).1);
                    qd.push(h.sign * (w - parent_w));
                }
            }
        }
        qd
    }

    /// Reset to the rest configuration, then place the robot at `qpos` moving with `qvel`
    /// (forward kinematics through the link tree).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        assert_eq!(qpos.len(), self.model.nq(), "qpos length");
        assert_eq!(qvel.len(), self.model.nq(), "qvel length");
        self.rebuild();
        let n = self.model.links.len();
        // Per link: origin, angle, origin velocity, angular velocity.
        let mut pose: Vec<(P2, f64, P2, f64)> = Vec::with_capacity(n);
        let mut k = 0;
        for link in &self.model.links {
            let state = match (&link.hinge, link.parent) {
                (None, _) => {
                    let o = [qpos[k], qpos[k + 1] + self.model.root_z_ref];
                    let sign = self.model.root_sign;
                    let s = (
                        o,
                        sign * qpos[k + 2],
                        [qvel[k], qvel[k + 1]],
                        sign * qvel[k + 2],
                    );
                    k += 3;
                    s
                }
                (Some(h), parent) => {
                    let (po, pth, pv, pw) = match parent {
                        Some(p) => pose[p],
                        None => ([0.0, 0.0], 0.0, [0.0, 0.0], 0.0),
                    };
                    let parent_origin = parent.map_or([0.0, 0.0], |p| self.model.links[p].origin);
                    let th = pth + h.sign * qpos[k];
                    let w = pw + h.sign * qvel[k];
                    k += 1;
                    // The anchor moves with the parent; the child turns about it.
                    let anchor_off = rot(sub(h.anchor, parent_origin), pth);
                    let anchor = [po[0] + anchor_off[0], po[1] + anchor_off[1]];
                    let anchor_v = carry(pv, pw, anchor_off);
                    let child_off = rot(sub(link.origin, h.anchor), th);
                    let o = [anchor[0] + child_off[0], anchor[1] + child_off[1]];
                    (o, th, carry(anchor_v, w, child_off), w)
                }
            };
            pose.push(state);
        }
        for (i, (o, th, vel, w)) in pose.into_iter().enumerate() {
            self.angles[i] = th;
            let com_off = rot(sub(self.mass[i].com, self.model.links[i].origin), th);
            let b = &mut self.world.bodies[self.bodies[i]];
            b.set_position(Pose::new(v(o), th as f32), true);
            b.set_linvel(v(carry(vel, w, com_off)), true);
            b.set_angvel(w as f32, true);
        }
    }

    /// One env step: hold `ctrl` (already clipped to the control range) for `frame_skip`
    /// physics steps.
    pub fn step(&mut self, ctrl: &[f64]) {
        assert_eq!(ctrl.len(), self.model.actuators.len(), "ctrl length");
        for _ in 0..self.model.frame_skip {
            for &h in &self.bodies {
                let b = &mut self.world.bodies[h];
                b.reset_forces(false);
                b.reset_torques(false);
            }
            for (act, &u) in self.model.actuators.iter().zip(ctrl) {
                let link = &self.model.links[act.link];
                let Some(hinge) = &link.hinge else { continue };
                // MuJoCo's torque acts on the joint angle; in our frame it is sign x tau on the
                // child and the reaction on the parent.
                let tau = (hinge.sign * act.gear * u) as f32;
                self.world.bodies[self.bodies[act.link]].add_torque(tau, true);
                if let Some(p) = link.parent {
                    self.world.bodies[self.bodies[p]].add_torque(-tau, true);
                }
            }
            if let Some(fluid) = self.model.fluid {
                self.apply_fluid(fluid.density, fluid.viscosity);
            }
            self.set_joint_motors();
            self.world.step();
            self.unwrap_angles();
            self.time += self.model.timestep;
        }
    }

    /// The joint motors carry MuJoCo's passive joint terms, implicitly: the spring
    /// `-stiffness q`, the damper `-damping qdot`, and the armature `-armature qddot`. The last
    /// one is a damper of strength `armature / dt` pulling the joint velocity towards its value at
    /// the start of the step: its impulse over the step is `-armature (qdot' - qdot)`, the
    /// momentum of a rotor of inertia `armature` turning with the joint (MuJoCo's reflected rotor
    /// inertia, acting on the joint coordinate only). All three combine into one force-based
    /// motor `stiffness (0 - q) + c (v* - qdot')` with `c = damping + armature / dt` and
    /// `v* = (armature / dt) qdot / c`.
    fn set_joint_motors(&mut self) {
        let dt = self.model.timestep;
        for (i, link) in self.model.links.iter().enumerate() {
            let (Some(hinge), Some(jh)) = (&link.hinge, self.joints[i]) else {
                continue;
            };
            if hinge.armature <= 0.0 || link.parent.is_none() {
                continue;
            }
            let w_child = self.world.bodies[self.bodies[i]].angvel() as f64;
            let w_parent = link
                .parent
                .map_or(0.0, |p| self.world.bodies[self.bodies[p]].angvel() as f64);
            let qdot = w_child - w_parent;
            let inertial = hinge.armature / dt;
            let c = hinge.damping + inertial;
            let target = inertial * qdot / c;
            if let Some(j) = self.world.impulse_joints.get_mut(jh, false) {
                j.data.set_motor(
                    JointAxis::AngX,
                    0.0,
                    target as f32,
                    hinge.stiffness as f32,
                    c as f32,
                );
            }
        }
    }

    /// MuJoCo's inertia-box fluid forces (`mj_inertiaBoxFluidModel`): viscous (Stokes) force and
    /// torque of the equivalent sphere, and quadratic drag of the equivalent box, per axis of the
    /// box, at the centre of mass.
    fn apply_fluid(&mut self, density: f64, viscosity: f64) {
        for (i, &h) in self.bodies.iter().enumerate() {
            let (side, axis) = self.boxes[i];
            let b = &mut self.world.bodies[h];
            let th = b.rotation().angle() as f64;
            let u = rot(axis, th);
            let n = [-u[1], u[0]];
            let lv = b.linvel();
            let lv = [lv.x as f64, lv.y as f64];
            let w = b.angvel() as f64;
            // Velocity in the box frame: along the long axis, across it, and (planar) no normal.
            let (vu, vn) = (lv[0] * u[0] + lv[1] * u[1], lv[0] * n[0] + lv[1] * n[1]);
            let diam = (side[0] + side[1] + side[2]) / 3.0;
            let mut fu = -3.0 * std::f64::consts::PI * viscosity * diam * vu;
            let mut fn_ = -3.0 * std::f64::consts::PI * viscosity * diam * vn;
            let mut tw = -std::f64::consts::PI * viscosity * diam.powi(3) * w;
            fu -= 0.5 * density * side[1] * side[2] * vu.abs() * vu;
            fn_ -= 0.5 * density * side[0] * side[2] * vn.abs() * vn;
            tw -= density * side[2] * (side[0].powi(4) + side[1].powi(4)) * w.abs() * w / 64.0;
            let f = [fu * u[0] + fn_ * n[0], fu * u[1] + fn_ * n[1]];
            b.add_force(v(f), true);
            b.add_torque(tw as f32, true);
        }
    }

    /// Seconds since the last reset.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Largest linear or angular speed of any body (for sanity checks).
    pub fn max_speed(&self) -> f64 {
        self.bodies
            .iter()
            .map(|&h| {
                let b = &self.world.bodies[h];
                (b.linvel().length() as f64).max((b.angvel() as f64).abs())
            })
            .fold(0.0, f64::max)
    }

    /// The exact state, as JSON: the rapier world in bincode (exact f32 bits, infinities
    /// included, which JSON numbers cannot hold), hex-encoded, next to the angles and the clock.
    pub fn save(&self) -> Result<serde_json::Value, String> {
        let bytes = bincode::serialize(&SimStateRef {
            world: &self.world,
            angles: &self.angles,
            time: self.time,
        })
        .map_err(|e| format!("cannot serialise the rapier world: {e}"))?;
        Ok(serde_json::json!({ "rapier_bincode_hex": crate::hex::encode(&bytes) }))
    }

    /// Restore a state written by [`Self::save`] for the same model.
    pub fn load(&mut self, state: &serde_json::Value) -> Result<(), String> {
        let hex = state
            .get("rapier_bincode_hex")
            .and_then(|v| v.as_str())
            .ok_or("no `rapier_bincode_hex` string in the saved simulation")?;
        let bytes = crate::hex::decode(hex)?;
        let state: SimState = bincode::deserialize(&bytes)
            .map_err(|e| format!("the saved rapier world is corrupt: {e}"))?;
        if state.world.bodies.len() != self.world.bodies.len()
            || state.angles.len() != self.angles.len()
        {
            return Err(format!(
                "the saved world has {} bodies, this robot has {}",
                state.world.bodies.len(),
                self.world.bodies.len()
            ));
        }
        self.world = state.world;
        self.angles = state.angles;
        self.time = state.time;
        Ok(())
    }
}

/// Wrap an angle difference into `(-pi, pi]`.
fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r - two_pi
    } else {
        r
    }
}
