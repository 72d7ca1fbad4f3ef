//! Gymnasium's humanoidstandup.xml, written out: 13 MJCF bodies, 17 hinges, 17 motors.
//!
//! Each MJCF body is a [`Body3`] in its parent's frame, with its geoms and its hinges (several
//! hinges of one body turn it in sequence about the same or nearby points, as in MuJoCo).
//! The feet have no joint: they are welded to the shins.

/// A 3-D vector.
pub type V3 = [f32; 3];

#[derive(Debug, Clone)]
pub enum Geom3 {
    /// Capsule between two points of the body frame (MJCF `fromto`).
    Capsule {
        a: V3,
        b: V3,
        radius: f32,
    },
    Sphere {
        c: V3,
        radius: f32,
    },
}

#[derive(Debug, Clone)]
pub struct Hinge3 {
    pub name: &'static str,
    /// Axis in the body frame (normalised when built).
    pub axis: V3,
    /// Joint position in the body frame.
    pub pos: V3,
    /// Range in degrees.
    pub range_deg: [f32; 2],
    pub stiffness: f32,
    pub damping: f32,
    pub armature: f32,
}

#[derive(Debug, Clone)]
pub struct Body3 {
    pub name: &'static str,
    pub parent: Option<usize>,
    /// Position and orientation (w, x, y, z) in the parent's frame.
    pub pos: V3,
    pub quat: [f32; 4],
    pub geoms: Vec<Geom3>,
    pub hinges: Vec<Hinge3>,
    /// A child MJCF body without joints, welded to this one (the feet): its name and geom, in
    /// this body's frame. It moves with this rapier body, but observations list it separately.
    pub welded: Option<(&'static str, Geom3)>,
}

const ID: [f32; 4] = [1.0, 0.0, 0.0, 0.0];
/// `quat="1.000 0 -0.002 0"` of lwaist and pelvis (normalised when built).
const TILT: [f32; 4] = [1.0, 0.0, -0.002, 0.0];

fn cap(a: V3, b: V3, radius: f32) -> Geom3 {
    Geom3::Capsule { a, b, radius }
}

#[allow(clippy::too_many_arguments)]
fn hinge(
    name: &'static str,
    axis: V3,
    pos: V3,
    range_deg: [f32; 2],
    stiffness: f32,
    damping: f32,
    armature: f32,
) -> Hinge3 {
    Hinge3 {
        name,
        axis,
        pos,
        range_deg,
        stiffness,
        damping,
        armature,
    }
}

/// The bodies, in MJCF order (so the hinges come out in qpos order).
pub fn bodies() -> Vec<Body3> {
    let d = 1.0; // default joint damping
    let z = [0.0; 3];
    vec![
        Body3 {
            name: "torso",
            parent: None,
            pos: [0.0, 0.0, 0.105],
            quat: ID,
            geoms: vec![
                cap([0.0, -0.07, 0.0], [0.0, 0.07, 0.0], 0.07),
                Geom3::Sphere {
                    c: [-0.15, 0.0, 0.0],
                    radius: 0.09,
                },
                cap([0.11, -0.06, 0.0], [0.11, 0.06, 0.0], 0.06),
            ],
            hinges: vec![],
            welded: None,
        },
        Body3 {
            name: "lwaist",
            parent: Some(0),
            pos: [0.21, 0.0, 0.0],
            quat: TILT,
            geoms: vec![cap([0.0, -0.06, 0.0], [0.0, 0.06, 0.0], 0.06)],
            hinges: vec![
                hinge(
                    "abdomen_z",
                    [0.0, 0.0, 1.0],
                    [0.0, 0.0, 0.065],
                    [-45.0, 45.0],
                    20.0,
                    5.0,
                    0.02,
                ),
                hinge(
                    "abdomen_y",
                    [0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.065],
                    [-75.0, 30.0],
                    10.0,
                    5.0,
                    0.02,
                ),
            ],
            welded: None,
        },
        Body3 {
            name: "pelvis",
            parent: Some(1),
            pos: [0.165, 0.0, 0.0],
            quat: TILT,
            geoms: vec![cap([-0.02, -0.07, 0.0], [-0.02, 0.07, 0.0], 0.09)],
            hinges: vec![hinge(
                "abdomen_x",
                [1.0, 0.0, 0.0],
                [0.0, 0.0, 0.1],
                [-35.0, 35.0],
                10.0,
                5.0,
                0.02,
            )],
            welded: None,
        },
        Body3 {
            name: "right_thigh",
            parent: Some(2),
            pos: [0.0, -0.1, 0.0],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.34, 0.01, 0.0], 0.06)],
            hinges: vec![
                hinge(
                    "right_hip_x",
                    [1.0, 0.0, 0.0],
                    z,
                    [-25.0, 5.0],
                    10.0,
                    5.0,
                    0.01,
                ),
                hinge(
                    "right_hip_z",
                    [0.0, 0.0, 1.0],
                    z,
                    [-60.0, 35.0],
                    10.0,
                    5.0,
                    0.01,
                ),
                hinge(
                    "right_hip_y",
                    [0.0, 1.0, 0.0],
                    z,
                    [-110.0, 20.0],
                    20.0,
                    5.0,
                    0.008,
                ),
            ],
            welded: None,
        },
        Body3 {
            name: "right_shin",
            parent: Some(3),
            pos: [0.403, 0.01, 0.0],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], 0.049)],
            hinges: vec![hinge(
                "right_knee",
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 0.02],
                [-160.0, -2.0],
                0.0,
                d,
                0.006,
            )],
            // right_foot: body at (0.35, 0, -0.1), its sphere at +0.1 z of that.
            welded: Some((
                "right_foot",
                Geom3::Sphere {
                    c: [0.35, 0.0, 0.0],
                    radius: 0.075,
                },
            )),
        },
        Body3 {
            name: "left_thigh",
            parent: Some(2),
            pos: [0.0, 0.1, 0.0],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.34, -0.01, 0.0], 0.06)],
            hinges: vec![
                hinge(
                    "left_hip_x",
                    [-1.0, 0.0, 0.0],
                    z,
                    [-25.0, 5.0],
                    10.0,
                    5.0,
                    0.01,
                ),
                hinge(
                    "left_hip_z",
                    [0.0, 0.0, -1.0],
                    z,
                    [-60.0, 35.0],
                    10.0,
                    5.0,
                    0.01,
                ),
                hinge(
                    "left_hip_y",
                    [0.0, 1.0, 0.0],
                    z,
                    [-120.0, 20.0],
                    20.0,
                    5.0,
                    0.01,
                ),
            ],
            welded: None,
        },
        Body3 {
            name: "left_shin",
            parent: Some(5),
            pos: [0.403, -0.01, 0.0],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], 0.049)],
            hinges: vec![hinge(
                "left_knee",
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 0.02],
                [-160.0, -2.0],
                1.0,
                d,
                0.006,
            )],
            welded: Some((
                "left_foot",
                Geom3::Sphere {
                    c: [0.35, 0.0, 0.0],
                    radius: 0.075,
                },
            )),
        },
        Body3 {
            name: "right_upper_arm",
            parent: Some(0),
            pos: [0.0, -0.17, 0.06],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.16, -0.16, -0.16], 0.04)],
            hinges: vec![
                hinge(
                    "right_shoulder1",
                    [2.0, 1.0, 1.0],
                    z,
                    [-85.0, 60.0],
                    1.0,
                    d,
                    0.0068,
                ),
                hinge(
                    "right_shoulder2",
                    [0.0, -1.0, 1.0],
                    z,
                    [-85.0, 60.0],
                    1.0,
                    d,
                    0.0051,
                ),
            ],
            welded: None,
        },
        Body3 {
            name: "right_lower_arm",
            parent: Some(7),
            pos: [0.18, -0.18, -0.18],
            quat: ID,
            geoms: vec![
                cap([0.01, 0.01, 0.01], [0.17, 0.17, 0.17], 0.031),
                Geom3::Sphere {
                    c: [0.18, 0.18, 0.18],
                    radius: 0.04,
                },
            ],
            hinges: vec![hinge(
                "right_elbow",
                [0.0, -1.0, 1.0],
                z,
                [-90.0, 50.0],
                0.0,
                d,
                0.0028,
            )],
            welded: None,
        },
        Body3 {
            name: "left_upper_arm",
            parent: Some(0),
            pos: [0.0, 0.17, 0.06],
            quat: ID,
            geoms: vec![cap([0.0, 0.0, 0.0], [0.16, 0.16, -0.16], 0.04)],
            hinges: vec![
                hinge(
                    "left_shoulder1",
                    [2.0, -1.0, 1.0],
                    z,
                    [-60.0, 85.0],
                    1.0,
                    d,
                    0.0068,
                ),
                hinge(
                    "left_shoulder2",
                    [0.0, 1.0, 1.0],
                    z,
                    [-60.0, 85.0],
                    1.0,
                    d,
                    0.0051,
                ),
            ],
            welded: None,
        },
        Body3 {
            name: "left_lower_arm",
            parent: Some(9),
            pos: [0.18, 0.18, -0.18],
            quat: ID,
            geoms: vec![
                cap([0.01, -0.01, 0.01], [0.17, -0.17, 0.17], 0.031),
                Geom3::Sphere {
                    c: [0.18, -0.18, 0.18],
                    radius: 0.04,
                },
            ],
            hinges: vec![hinge(
                "left_elbow",
                [0.0, -1.0, -1.0],
                z,
                [-90.0, 50.0],
                0.0,
                d,
                0.0028,
            )],
            welded: None,
        },
    ]
}

/// The motors, in MJCF `<actuator>` order: (hinge name, gear).
pub const ACTUATORS: [(&str, f32); 17] = [
    ("abdomen_y", 100.0),
    ("abdomen_z", 100.0),
    ("abdomen_x", 100.0),
    ("right_hip_x", 100.0),
    ("right_hip_z", 100.0),
    ("right_hip_y", 300.0),
    ("right_knee", 200.0),
    ("left_hip_x", 100.0),
    ("left_hip_z", 100.0),
    ("left_hip_y", 300.0),
    ("left_knee", 200.0),
    ("right_shoulder1", 25.0),
    ("right_shoulder2", 25.0),
    ("right_elbow", 25.0),
    ("left_shoulder1", 25.0),
    ("left_shoulder2", 25.0),
    ("left_elbow", 25.0),
];
