//! The description of a planar robot, in MuJoCo's terms, and its mass properties.
//!
//! A model is written in the world frame of its rest configuration (every joint at 0, root at
//! its reference position), in 2-D coordinates: `(x, z)` of the MJCF for robots that move in
//! the vertical x-z plane (HalfCheetah, Hopper, Walker2d), `(x, y)` for the ones seen from above
//! (Swimmer, Reacher). Masses and inertias follow MuJoCo's `inertiafromgeom`: each geom is a
//! solid of uniform density, its inertia taken about the axis normal to the plane.

use std::f64::consts::PI;

/// A 2-D point or vector.
pub type P2 = [f64; 2];

/// A collision and mass primitive.
#[derive(Debug, Clone)]
pub enum Shape {
    /// A capsule between two end points (the `fromto` of the MJCF, or `pos` +- half length).
    Capsule { a: P2, b: P2 },
    /// A sphere around a centre.
    Sphere { c: P2 },
}

/// One geom: its shape, radius, density (kg/m^3) and friction.
#[derive(Debug, Clone)]
pub struct Geom {
    pub shape: Shape,
    pub radius: f64,
    pub density: f64,
    pub friction: f64,
    /// Whether it touches the ground (MJCF contype/conaffinity with the floor).
    pub collides: bool,
}

/// A hinge between a link and its parent (or the world).
#[derive(Debug, Clone)]
pub struct Hinge {
    /// The joint position in the world frame of the rest configuration.
    pub anchor: P2,
    /// MuJoCo's joint angle = `sign` x the counter-clockwise angle of the child relative to the
    /// parent in our 2-D frame (-1 for an MJCF axis `0 1 0` seen in the x-z plane, +1 for `0 -1 0`
    /// and for `0 0 1` seen from above).
    pub sign: f64,
    /// Joint range in MuJoCo's angle (radians), if limited.
    pub range: Option<[f64; 2]>,
    pub stiffness: f64,
    pub damping: f64,
    pub armature: f64,
}

/// A rigid link of the robot.
#[derive(Debug, Clone)]
pub struct Link {
    pub name: &'static str,
    /// Index of the parent link; `None` for the root (free, or hinged to the world).
    pub parent: Option<usize>,
    /// The link frame's origin in the rest configuration (the MJCF body position).
    pub origin: P2,
    pub geoms: Vec<Geom>,
    /// The joint to the parent; `None` only for a free root.
    pub hinge: Option<Hinge>,
}

/// An MJCF `<motor>`: torque = gear x ctrl on a link's hinge.
#[derive(Debug, Clone)]
pub struct Actuator {
    pub link: usize,
    pub gear: f64,
}

/// MuJoCo's inertia-box fluid model (`<option density viscosity>`).
#[derive(Debug, Clone, Copy)]
pub struct Fluid {
    pub density: f64,
    pub viscosity: f64,
}

/// A whole planar robot and its world.
#[derive(Debug, Clone)]
pub struct PlanarModel {
    pub links: Vec<Link>,
    pub actuators: Vec<Actuator>,
    /// MJCF `settotalmass`: scales every geom's mass and inertia to this total.
    pub total_mass: Option<f64>,
    /// In-plane gravity (m/s^2, downwards along the second coordinate); 0 for top views.
    pub gravity: f64,
    /// Friction of the ground; `None` for worlds without a floor.
    pub ground_friction: Option<f64>,
    /// MuJoCo's `timestep`.
    pub timestep: f64,
    /// Physics steps per env step.
    pub frame_skip: usize,
    /// The free root's height coordinate in qpos is its height minus this (an MJCF slide joint
    /// without `ref` reports the displacement from the body's rest position).
    pub root_z_ref: f64,
    /// MuJoCo's root angle = `root_sign` x our counter-clockwise angle (-1 for `rooty` about
    /// `0 1 0` in the x-z plane, +1 for a hinge about `0 0 1` seen from above).
    pub root_sign: f64,
    pub fluid: Option<Fluid>,
    /// Armature of a free root's three joints (its two slides, equal, and its hinge). For the
    /// root these are exact as body properties: the slides' armature is a point mass at the
    /// root's origin, the hinge's is extra rotational inertia of the root link.
    pub root_armature: [f64; 2],
}

/// Mass, centre of mass and inertia (about the normal axis, at the centre of mass) of a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProps {
    pub mass: f64,
    pub com: P2,
    pub inertia: f64,
}

/// Per geom: mass, centre, inertia about the normal axis at the centre, and the inertia about
/// the geom's own long axis (for the fluid model's equivalent box).
fn geom_mass(g: &Geom) -> (f64, P2, f64, f64) {
    let r = g.radius;
    match g.shape {
        Shape::Capsule { a, b } => {
            let h = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let m_cyl = g.density * PI * r * r * h;
            let m_sph = g.density * 4.0 / 3.0 * PI * r.powi(3);
            // MuJoCo's capsule: a cylinder plus two hemispheres at its ends.
            let i_perp = m_cyl * (3.0 * r * r + h * h) / 12.0
                + m_sph * (2.0 * r * r / 5.0 + h * h / 4.0 + 3.0 * h * r / 8.0);
            let i_axial = m_cyl * r * r / 2.0 + m_sph * 2.0 * r * r / 5.0;
            let c = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            (m_cyl + m_sph, c, i_perp, i_axial)
        }
        Shape::Sphere { c } => {
            let m = g.density * 4.0 / 3.0 * PI * r.powi(3);
            let i = 2.0 / 5.0 * m * r * r;
            (m, c, i, i)
        }
    }
}

impl PlanarModel {
    /// The scale `settotalmass` applies to every geom's density.
    fn mass_scale(&self) -> f64 {
        match self.total_mass {
            None => 1.0,
            Some(total) => {
                let raw: f64 = self
                    .links
                    .iter()
                    .flat_map(|l| &l.geoms)
                    .map(|g| geom_mass(g).0)
                    .sum();
                total / raw
            }
        }
    }

    /// Mass properties of every link, in the world frame of the rest pose: its geoms, and for a
    /// free root its armature (see [`PlanarModel::root_armature`]); hinge armature is not here.
    pub fn mass_props(&self) -> Vec<MassProps> {
        let scale = self.mass_scale();
        self.links
            .iter()
            .map(|l| {
                let mut parts: Vec<_> = l.geoms.iter().map(geom_mass).collect();
                if l.hinge.is_none() {
                    let [slide, hinge] = self.root_armature;
                    // (mass, centre, inertia, axial inertia), unscaled by settotalmass below.
                    parts.push((slide / scale, l.origin, hinge / scale, 0.0));
                }
                let mass: f64 = parts.iter().map(|p| p.0 * scale).sum();
                let mut com = [0.0; 2];
                for (m, c, _, _) in &parts {
                    com[0] += m * scale * c[0] / mass;
                    com[1] += m * scale * c[1] / mass;
                }
                let inertia = parts
                    .iter()
                    .map(|(m, c, i, _)| {
                        let d2 = (c[0] - com[0]).powi(2) + (c[1] - com[1]).powi(2);
                        scale * (i + m * d2)
                    })
                    .sum();
                MassProps { mass, com, inertia }
            })
            .collect()
    }

    /// The fluid model's equivalent inertia box of each link: full side lengths along the
    /// link's long axis, across it in the plane, and normal to the plane; and that long axis.
    /// Only single-geom links are supported (the swimmer's).
    pub fn fluid_boxes(&self) -> Vec<([f64; 3], P2)> {
        let scale = self.mass_scale();
        self.links
            .iter()
            .map(|l| {
                let g = &l.geoms[0];
                let (m, _, i_perp, i_axial) = geom_mass(g);
                let (m, i_perp, i_axial) = (m * scale, i_perp * scale, i_axial * scale);
                // Principal inertias: axial (u), perpendicular in-plane (v) and normal (w).
                let (iu, iv, iw) = (i_axial, i_perp, i_perp);
                let side = |a: f64, b: f64, c: f64| (((a + b - c) / m * 6.0).max(1e-15)).sqrt();
                let box_ = [side(iv, iw, iu), side(iu, iw, iv), side(iu, iv, iw)];
                let axis = match g.shape {
                    Shape::Capsule { a, b } => {
                        let d = [b[0] - a[0], b[1] - a[1]];
                        let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
                        [d[0] / n, d[1] / n]
                    }
                    Shape::Sphere { .. } => [1.0, 0.0],
                };
                (box_, axis)
            })
            .collect()
    }

    /// Number of qpos entries: 3 for a free root (x, z, angle) plus one per hinge.
    pub fn nq(&self) -> usize {
        self.links
            .iter()
            .map(|l| if l.hinge.is_some() { 1 } else { 3 })
            .sum()
    }
}

/// Density, friction and ground contact shared by a robot's geoms.
#[derive(Debug, Clone, Copy)]
pub struct Material {
    pub density: f64,
    pub friction: f64,
    pub collides: bool,
}

impl Material {
    pub fn friction(self, friction: f64) -> Self {
        Self { friction, ..self }
    }
}

/// A capsule between two points (MJCF `fromto`, already in world coordinates).
pub fn capsule(a: P2, b: P2, radius: f64, mat: Material) -> Geom {
    Geom {
        shape: Shape::Capsule { a, b },
        radius,
        density: mat.density,
        friction: mat.friction,
        collides: mat.collides,
    }
}

/// An MJCF capsule in the x-z plane given by its centre, its half length and a rotation about
/// the y axis (`axisangle="0 1 0 angle"`; a capsule's own axis is z, so angle 0 is upright).
pub fn capsule_xz(centre: P2, angle_y: f64, half: f64, radius: f64, mat: Material) -> Geom {
    let d = [angle_y.sin() * half, angle_y.cos() * half];
    capsule(
        [centre[0] - d[0], centre[1] - d[1]],
        [centre[0] + d[0], centre[1] + d[1]],
        radius,
        mat,
    )
}

/// A sphere (world coordinates).
pub fn sphere(c: P2, radius: f64, mat: Material) -> Geom {
    Geom {
        shape: Shape::Sphere { c },
        radius,
        density: mat.density,
        friction: mat.friction,
        collides: mat.collides,
    }
}

/// `a + b`.
pub fn add(a: P2, b: P2) -> P2 {
    [a[0] + b[0], a[1] + b[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capsule_mass_matches_mujoco_formula() {
        // A swimmer segment: radius 0.1, length 1, density 1000: pi r^2 h rho + 4/3 pi r^3 rho = 35.60 kg.
        let g = Geom {
            shape: Shape::Capsule {
                a: [0.0, 0.0],
                b: [1.0, 0.0],
            },
            radius: 0.1,
            density: 1000.0,
            friction: 1.0,
            collides: false,
        };
        let (m, c, _, _) = geom_mass(&g);
        assert!((m - 35.6047).abs() < 1e-3, "{m}");
        assert_eq!(c, [0.5, 0.0]);
    }
}
