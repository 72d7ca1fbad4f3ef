//! The humanoid on rapier3d **multibody** (reduced-coordinate) joints, which carry MuJoCo's joint
//! concepts one to one: per-degree-of-freedom armature, damping and springs, all implicit, and
//! joint limits in joint coordinates. A body with several hinges becomes a chain of massless
//! spacer links, one hinge each (as rapier3d-mjcf does), so the hinges turn in MJCF order.

use super::model::{ACTUATORS, Geom3, V3, bodies};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

const ROBOT: Group = Group::GROUP_1;
const GROUND: Group = Group::GROUP_2;

/// One MJCF body, for the com-based observations (`cinert`, `cvel`, `cfrc_ext`).
#[derive(Debug, Clone)]
struct ObsBody {
    /// The rapier body it is part of.
    body: RigidBodyHandle,
    mass: f32,
    /// Centre of mass and inertia (about it), in the rapier body's frame.
    com: Vector,
    inertia: Matrix,
    colliders: Vec<ColliderHandle>,
}

/// One hinge of the robot, as simulated.
#[derive(Debug, Clone)]
struct HingeLink {
    name: &'static str,
    /// The rapier body turned by this hinge, and the one it turns against.
    child: RigidBodyHandle,
    parent: RigidBodyHandle,
    /// Hinge axis in the child's (and, at rest, the parent's) local frame.
    axis: Vector,
    /// Rotation of the child relative to the parent at rest (identity for spacers).
    rest: Rotation,
}

pub struct HumanoidSim {
    world: PhysicsWorld,
    /// The rapier body of each MJCF body (feet merged into the shins).
    bodies: Vec<RigidBodyHandle>,
    hinges: Vec<HingeLink>,
    /// Index into `hinges` of each actuator, and its gear.
    actuators: Vec<(usize, f32)>,
    /// The multibody's degree-of-freedom index of each hinge.
    hinge_dofs: Vec<usize>,
    /// A joint of the (single) multibody, to reach it.
    any_joint: Option<MultibodyJointHandle>,
    timestep: f32,
    frame_skip: usize,
    /// The torso's centre of mass in its own frame.
    torso_com: Vector,
    /// The 13 MJCF bodies, in MJCF order.
    obs_bodies: Vec<ObsBody>,
    /// Each MJCF body's contact wrench at the last step: torque about the robot's centre of mass
    /// and force, world frame (MuJoCo's `cfrc_ext`).
    contact_wrench: Vec<[f32; 6]>,
}

#[derive(Serialize)]
struct StateRef<'a> {
    world: &'a PhysicsWorld,
    contact_wrench: &'a [[f32; 6]],
}

#[derive(Deserialize)]
struct State {
    world: PhysicsWorld,
    contact_wrench: Vec<[f32; 6]>,
}

fn v(a: V3) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

fn quat(q: [f32; 4]) -> Rotation {
    Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
}

/// MuJoCo's `inertiafromgeom` for a set of geoms: uniform solids of density 1000.
fn mass_props<'a>(geoms: impl IntoIterator<Item = &'a Geom3>) -> MassProperties {
    geoms
        .into_iter()
        .map(|g| match *g {
            Geom3::Capsule { a, b, radius } => {
                MassProperties::from_capsule(1000.0, v(a), v(b), radius)
            }
            Geom3::Sphere { c, radius } => MassProperties::from_ball(1000.0, radius)
                .transform_by(&Pose::from_translation(v(c))),
        })
        .fold(MassProperties::default(), |acc, m| acc + m)
}

impl HumanoidSim {
    /// MuJoCo's `timestep` of humanoidstandup.xml, and Gymnasium's `frame_skip`.
    pub const TIMESTEP: f32 = 0.003;
    pub const FRAME_SKIP: usize = 5;

    pub fn new() -> Self {
        let mut sim = Self {
            world: PhysicsWorld::new(),
            bodies: Vec::new(),
            hinges: Vec::new(),
            actuators: Vec::new(),
            hinge_dofs: Vec::new(),
            any_joint: None,
            timestep: Self::TIMESTEP * Self::FRAME_SKIP as f32,
            frame_skip: 1,
            torso_com: Vector::ZERO,
            obs_bodies: Vec::new(),
            contact_wrench: Vec::new(),
        };
        sim.rebuild();
        sim
    }

    /// Rebuild the world at rest (lying on the floor, as humanoidstandup.xml places it).
    fn rebuild(&mut self) {
        let model = bodies();
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = self.timestep;
        world.integration_parameters.friction_in_bias_pass = true;
        // One rapier step per env step (0.015 s) with 5 solver substeps of 0.003 s, MuJoCo's
        // timestep: the substeps integrate the multibody like 5 physics steps, and contacts are
        // detected once per env step. 2.4x faster than 5 full steps (see docs/envs.md).
        world.integration_parameters.num_solver_iterations = Self::FRAME_SKIP;
        let ground = ColliderBuilder::cuboid(1.0e3, 1.0e3, 1.0)
            .translation(Vector::new(0.0, 0.0, -1.0))
            .friction(1.0)
            .friction_combine_rule(CoefficientCombineRule::Max)
            .collision_groups(InteractionGroups::new(
                GROUND,
                ROBOT,
                InteractionTestMode::And,
            ));
        world.insert_collider(ground, None);

        let mut world_pose: Vec<Pose> = Vec::new();
        let mut handles = Vec::new();
        let mut hinges = Vec::new();
        let mut obs_bodies = Vec::new();
        for (i, b) in model.iter().enumerate() {
            let local = Pose::from_parts(v(b.pos), quat(b.quat));
            let pose = match b.parent {
                Some(p) => world_pose[p] * local,
                None => local,
            };
            world_pose.push(pose);
            let welded = b.welded.as_ref().map(|(_, g)| g);
            let mp = mass_props(b.geoms.iter().chain(welded));
            if i == 0 {
                self.torso_com = mp.local_com;
            }
            let body = RigidBodyBuilder::dynamic()
                .pose(pose)
                .additional_mass_properties(mp)
                .can_sleep(false);
            let h = world.insert_body(body);
            let mut collider = |g: &Geom3| {
                let c = match *g {
                    Geom3::Capsule { a, b, radius } => {
                        ColliderBuilder::capsule_from_endpoints(v(a), v(b), radius)
                    }
                    Geom3::Sphere { c, radius } => ColliderBuilder::ball(radius).translation(v(c)),
                };
                world.insert_collider(
                    c.density(0.0)
                        .friction(1.0)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .collision_groups(InteractionGroups::new(
                            ROBOT,
                            GROUND,
                            InteractionTestMode::And,
                        )),
                    Some(h),
                )
            };
            let own: Vec<ColliderHandle> = b.geoms.iter().map(&mut collider).collect();
            let part = |geoms: &[&Geom3], colliders: Vec<ColliderHandle>| {
                let mp = mass_props(geoms.iter().copied());
                ObsBody {
                    body: h,
                    mass: mp.mass(),
                    com: mp.local_com,
                    inertia: mp.reconstruct_inertia_matrix(),
                    colliders,
                }
            };
            obs_bodies.push(part(&b.geoms.iter().collect::<Vec<_>>(), own));
            if let Some(g) = welded {
                let c = collider(g);
                obs_bodies.push(part(&[g], vec![c]));
            }
            // Mass properties now, not at the first step: set_state needs the centre of mass.
            let colliders = &world.colliders;
            world.bodies[h].recompute_mass_properties_from_colliders(colliders);
            handles.push(h);
            let Some(parent) = b.parent else { continue };
            // One rapier link per hinge: spacers for all but the last hinge of the body.
            let mut prev = handles[parent];
            let mut prev_pose = world_pose[parent];
            for (k, hinge) in b.hinges.iter().enumerate() {
                let last = k + 1 == b.hinges.len();
                let link = if last {
                    h
                } else {
                    world.insert_body(RigidBodyBuilder::dynamic().pose(pose).can_sleep(false))
                };
                let axis = v(hinge.axis).normalize();
                let anchor_world = pose * v(hinge.pos);
                let joint = RevoluteJointBuilder::new(axis)
                    .local_anchor1(prev_pose.inverse() * anchor_world)
                    .local_anchor2(v(hinge.pos))
                    .limits([
                        hinge.range_deg[0].to_radians(),
                        hinge.range_deg[1].to_radians(),
                    ])
                    .contacts_enabled(false);
                // The joint's frame in the parent: rotate the parent's frame to the child's rest
                // orientation (only lwaist and pelvis have a rest rotation, 0.004 rad).
                let rest = prev_pose.rotation.inverse() * pose.rotation;
                let mut joint: GenericJoint = joint.into();
                joint.local_frame1.rotation = rest * joint.local_frame2.rotation;
                let jh = world
                    .multibody_joints
                    .insert(prev, link, joint, true)
                    .expect("the humanoid's links form a tree");
                if let Some((mb, id)) = world.multibody_joints.get_mut(jh) {
                    let dof = mb.link(id).map(|l| l.assembly_id()).unwrap_or(0);
                    mb.damping_mut()[dof] = hinge.damping;
                    mb.armature_mut()[dof] = hinge.armature;
                    if let Some(l) = mb.link_mut(id) {
                        l.joint.set_spring(3, hinge.stiffness, 0.0);
                    }
                }
                hinges.push((
                    HingeLink {
                        name: hinge.name,
                        child: link,
                        parent: prev,
                        axis,
                        rest: Rotation::IDENTITY,
                    },
                    jh,
                ));
                if k == 0 {
                    hinges.last_mut().unwrap().0.rest = rest;
                }
                prev = link;
                prev_pose = pose;
            }
        }
        // Degree-of-freedom indices, read after the whole tree is built.
        self.hinge_dofs = hinges
            .iter()
            .map(|(_, jh)| {
                let (mb, id) = world.multibody_joints.get(*jh).expect("inserted above");
                mb.link(id).map(|l| l.assembly_id()).unwrap_or(0)
            })
            .collect();
        self.any_joint = hinges.first().map(|(_, jh)| *jh);
        self.hinges = hinges.into_iter().map(|(h, _)| h).collect();
        self.actuators = ACTUATORS
            .iter()
            .map(|(name, gear)| {
                let i = self
                    .hinges
                    .iter()
                    .position(|h| h.name == *name)
                    .expect("actuated hinge exists");
                (i, *gear)
            })
            .collect();
        self.world = world;
        self.bodies = handles;
        self.contact_wrench = vec![[0.0; 6]; obs_bodies.len()];
        self.obs_bodies = obs_bodies;
    }

    pub fn num_hinges(&self) -> usize {
        self.hinges.len()
    }

    /// A hinge's angle: the child's rotation relative to the parent, about the hinge axis.
    fn hinge_angle(&self, h: &HingeLink) -> f64 {
        let rp = *self.world.bodies[h.parent].rotation();
        let rc = *self.world.bodies[h.child].rotation();
        let rel = h.rest.inverse() * rp.inverse() * rc;
        let s = rel.x * h.axis.x + rel.y * h.axis.y + rel.z * h.axis.z;
        (2.0 * (s as f64).atan2(rel.w as f64) + std::f64::consts::PI)
            .rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI
    }

    fn hinge_velocity(&self, h: &HingeLink) -> f64 {
        let c = &self.world.bodies[h.child];
        let p = &self.world.bodies[h.parent];
        let axis = *c.rotation() * h.axis;
        (c.angvel() - p.angvel()).dot(axis) as f64
    }

    /// MuJoCo's qpos: torso position (3), orientation quaternion (w, x, y, z), 17 hinge angles.
    pub fn qpos(&self) -> Vec<f64> {
        let t = &self.world.bodies[self.bodies[0]];
        let p = t.translation();
        let q = t.rotation();
        let mut out = vec![
            p.x as f64, p.y as f64, p.z as f64, q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        ];
        out.extend(self.hinges.iter().map(|h| self.hinge_angle(h)));
        out
    }

    /// MuJoCo's qvel: torso origin velocity (world frame), torso angular velocity (torso frame),
    /// 17 hinge velocities.
    pub fn qvel(&self) -> Vec<f64> {
        let t = &self.world.bodies[self.bodies[0]];
        let lin = t.velocity_at_point(t.translation());
        let ang = t.rotation().inverse() * t.angvel();
        let mut out = vec![
            lin.x as f64,
            lin.y as f64,
            lin.z as f64,
            ang.x as f64,
            ang.y as f64,
            ang.z as f64,
        ];
        out.extend(self.hinges.iter().map(|h| self.hinge_velocity(h)));
        out
    }

    /// Rest state, then `qpos` (torso pose and hinge angles) and `qvel` (see [`Self::qvel`]).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        let n = self.hinges.len();
        assert_eq!(qpos.len(), 7 + n, "qpos length");
        assert_eq!(qvel.len(), 6 + n, "qvel length");
        self.rebuild();
        let rot = Rotation::from_xyzw(
            qpos[4] as f32,
            qpos[5] as f32,
            qpos[6] as f32,
            qpos[3] as f32,
        )
        .normalize();
        let pose = Pose::from_parts(
            Vector::new(qpos[0] as f32, qpos[1] as f32, qpos[2] as f32),
            rot,
        );
        let torso = self.bodies[0];
        self.world.bodies[torso].set_position(pose, true);
        let jh = self.any_joint.expect("the humanoid has joints");
        let ang_world = rot * Vector::new(qvel[3] as f32, qvel[4] as f32, qvel[5] as f32);
        let lin_origin = Vector::new(qvel[0] as f32, qvel[1] as f32, qvel[2] as f32);
        let lin_com = lin_origin + ang_world.cross(rot * self.torso_com);
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(jh)
            .expect("built above");
        let mut disp = vec![0.0; mb.ndofs()];
        for (k, &dof) in self.hinge_dofs.iter().enumerate() {
            disp[dof] = qpos[7 + k] as f32;
        }
        mb.apply_displacements(&disp);
        mb.forward_kinematics(&self.world.bodies, true);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(jh)
            .expect("built above");
        let mut vel = mb.generalized_velocity_mut();
        vel.fill(0.0);
        for i in 0..3 {
            vel[i] = lin_com[i];
            vel[3 + i] = ang_world[i];
        }
        for (k, &dof) in self.hinge_dofs.iter().enumerate() {
            vel[dof] = qvel[6 + k] as f32;
        }
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
        // rapier copies multibody velocities to the bodies only while stepping: do it now, through
        // each link's body Jacobian, so that the state reads back at once.
        let gvel = mb.generalized_velocity().clone_owned();
        let link_vels: Vec<(RigidBodyHandle, Vector, Vector)> = mb
            .links()
            .map(|l| {
                let v6 = mb.body_jacobian(l.link_id()) * &gvel;
                (
                    l.rigid_body_handle(),
                    Vector::new(v6[0], v6[1], v6[2]),
                    Vector::new(v6[3], v6[4], v6[5]),
                )
            })
            .collect();
        for (h, lin, ang) in link_vels {
            let b = &mut self.world.bodies[h];
            b.set_linvel(lin, true);
            b.set_angvel(ang, true);
        }
    }

    /// One env step: hold `ctrl` (already clipped to [-0.4, 0.4]) for `frame_skip` physics steps.
    pub fn step(&mut self, ctrl: &[f64]) {
        assert_eq!(ctrl.len(), self.actuators.len(), "ctrl length");
        for _ in 0..self.frame_skip {
            for &h in self
                .bodies
                .iter()
                .chain(self.hinges.iter().map(|h| &h.child))
            {
                let b = &mut self.world.bodies[h];
                b.reset_forces(false);
                b.reset_torques(false);
            }
            for (&(hi, gear), &u) in self.actuators.iter().zip(ctrl) {
                let h = &self.hinges[hi];
                let axis = *self.world.bodies[h.child].rotation() * h.axis;
                let tau = axis * (gear * u as f32);
                self.world.bodies[h.child].add_torque(tau, true);
                self.world.bodies[h.parent].add_torque(-tau, true);
            }
            self.world.step();
        }
        self.contact_wrench = self.contact_wrenches();
    }

    /// The robot's centre of mass (MuJoCo's `subtree_com` of the torso: the c-frame origin).
    pub fn com(&self) -> Vector {
        let (mut m, mut mx) = (0.0, Vector::ZERO);
        for b in &self.obs_bodies {
            let pose = self.world.bodies[b.body].position();
            m += b.mass;
            mx += (*pose * b.com) * b.mass;
        }
        mx / m
    }

    /// Contact wrench of every MJCF body from the last step's contact impulses: normal forces
    /// at the contact points, torque about the robot's centre of mass.
    fn contact_wrenches(&self) -> Vec<[f32; 6]> {
        let dt = self.timestep;
        let c = self.com();
        let mut out = vec![[0.0f32; 6]; self.obs_bodies.len()];
        for pair in self.world.narrow_phase.contact_pairs() {
            for m in pair.manifolds() {
                let n = m.data.normal;
                for pt in &m.points {
                    let lambda = pt.data.impulse / dt;
                    if lambda == 0.0 {
                        continue;
                    }
                    let p = *self.world.colliders[pair.collider1].position() * pt.local_p1;
                    // The impulse pushes collider 2 along the normal and collider 1 against it.
                    for (col, f) in [(pair.collider1, -n * lambda), (pair.collider2, n * lambda)] {
                        if let Some(i) = self
                            .obs_bodies
                            .iter()
                            .position(|b| b.colliders.contains(&col))
                        {
                            let t = (p - c).cross(f);
                            for k in 0..3 {
                                out[i][k] += t[k];
                                out[i][3 + k] += f[k];
                            }
                        }
                    }
                }
            }
        }
        out
    }

    /// MuJoCo's com-based observations of the 13 bodies, in the c-frame (origin at the robot's
    /// centre of mass, world axes): `cinert` (10 each: inertia xx yy zz xy xz yz about the
    /// origin, mass x offset, mass), `cvel` (6 each: angular, then linear velocity of the origin
    /// moving with the body) and `cfrc_ext` (6 each: torque, force).
    pub fn com_based(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let c = self.com();
        let (mut cinert, mut cvel, mut cfrc) = (Vec::new(), Vec::new(), Vec::new());
        for (b, w) in self.obs_bodies.iter().zip(&self.contact_wrench) {
            let rb = &self.world.bodies[b.body];
            let pose = rb.position();
            let r = Matrix::from_quat(pose.rotation);
            let i = r * b.inertia * r.transpose();
            let d = *pose * b.com - c;
            let m = b.mass;
            cinert.extend(
                [
                    i.x_axis.x + m * (d.y * d.y + d.z * d.z),
                    i.y_axis.y + m * (d.x * d.x + d.z * d.z),
                    i.z_axis.z + m * (d.x * d.x + d.y * d.y),
                    i.y_axis.x - m * d.x * d.y,
                    i.z_axis.x - m * d.x * d.z,
                    i.z_axis.y - m * d.y * d.z,
                    m * d.x,
                    m * d.y,
                    m * d.z,
                    m,
                ]
                .map(f64::from),
            );
            let w_ang = rb.angvel();
            let v_c = rb.velocity_at_point(c);
            cvel.extend([w_ang.x, w_ang.y, w_ang.z, v_c.x, v_c.y, v_c.z].map(f64::from));
            cfrc.extend(w.map(f64::from));
        }
        (cinert, cvel, cfrc)
    }

    /// `np.square(cfrc_ext).sum()`: the impact cost before its weight.
    pub fn contact_sq(&self) -> f64 {
        self.contact_wrench
            .iter()
            .flat_map(|w| w.iter())
            .map(|&x| (x as f64) * (x as f64))
            .sum()
    }

    /// The hinge names in qpos order.
    pub fn hinge_names(&self) -> Vec<&'static str> {
        self.hinges.iter().map(|h| h.name).collect()
    }

    /// Largest linear or angular speed of any body.
    pub fn max_speed(&self) -> f64 {
        self.bodies
            .iter()
            .map(|&h| {
                let b = &self.world.bodies[h];
                b.linvel().length().max(b.angvel().length()) as f64
            })
            .fold(0.0, f64::max)
    }

    pub fn save(&self) -> Result<serde_json::Value, String> {
        let bytes = bincode::serialize(&StateRef {
            world: &self.world,
            contact_wrench: &self.contact_wrench,
        })
        .map_err(|e| format!("cannot serialise the rapier world: {e}"))?;
        Ok(serde_json::json!({ "rapier_bincode_hex": crate::hex::encode(&bytes) }))
    }

    pub fn load(&mut self, state: &serde_json::Value) -> Result<(), String> {
        let hex = state
            .get("rapier_bincode_hex")
            .and_then(|v| v.as_str())
            .ok_or("no `rapier_bincode_hex` string in the saved simulation")?;
        let bytes = crate::hex::decode(hex)?;
        let s: State = bincode::deserialize(&bytes)
            .map_err(|e| format!("the saved rapier world is corrupt: {e}"))?;
        if s.world.bodies.len() != self.world.bodies.len() {
            return Err("the saved world is not this humanoid's".into());
        }
        if s.contact_wrench.len() != self.obs_bodies.len() {
            return Err("the saved contact forces are not this humanoid's".into());
        }
        self.world = s.world;
        self.contact_wrench = s.contact_wrench;
        Ok(())
    }
}

impl Default for HumanoidSim {
    fn default() -> Self {
        Self::new()
    }
}
