//! One [`MjTask`] per Gymnasium v5 class (defaults of `gymnasium/envs/mujoco/*_v5.py`).

use super::{Data, MjTask, TaskOutcome};
use mujoco_rs::prelude::*;
use sa_core::rng::{Rng, standard_normal, uniform};
use serde::{Deserialize, Serialize};

fn sum_sq(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum()
}

/// Uniform noise of +-`scale` on qpos and qvel.
fn uniform_noise(qpos: &[f64], qvel: &[f64], scale: f64, rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let p = qpos
        .iter()
        .map(|q| q + uniform(rng, -scale, scale))
        .collect();
    let v = qvel
        .iter()
        .map(|q| q + uniform(rng, -scale, scale))
        .collect();
    (p, v)
}

fn concat(parts: &[&[f64]]) -> Vec<f64> {
    parts.iter().flat_map(|p| p.iter().copied()).collect()
}

fn clipped(v: &[f64], b: f64) -> Vec<f64> {
    v.iter().map(|x| x.clamp(-b, b)).collect()
}

/// Forward reward and control cost of the runners: `(x' - x) / dt - w |a|^2`.
fn run_forward(before: &[f64], d: &Data, dt: f64, action: &[f64], ctrl_w: f64) -> (f64, f64, f64) {
    let x = d.qpos()[0];
    let v = (x - before[0]) / dt;
    (x, v, ctrl_w * sum_sq(action))
}

#[derive(Default, Serialize, Deserialize)]
pub struct HalfCheetah;

impl MjTask for HalfCheetah {
    const ID: &'static str = "HalfCheetah-v5";
    const XML: &'static str = "half_cheetah.xml";
    const FRAME_SKIP: usize = 5;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        17
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        let p = qpos.iter().map(|q| q + uniform(rng, -0.1, 0.1)).collect();
        let v = qvel
            .iter()
            .map(|q| q + 0.1 * standard_normal(rng))
            .collect();
        (p, v)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[&d.qpos()[1..], d.qvel()])
    }
    fn outcome(&self, before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        let (x, v, ctrl) = run_forward(before, d, dt, action, 0.1);
        TaskOutcome {
            reward: v - ctrl,
            terminated: false,
            info: vec![
                ("x_position", x),
                ("x_velocity", v),
                ("reward_forward", v),
                ("reward_ctrl", -ctrl),
            ],
        }
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct Swimmer;

impl MjTask for Swimmer {
    const ID: &'static str = "Swimmer-v5";
    const XML: &'static str = "swimmer.xml";
    const FRAME_SKIP: usize = 4;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        8
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 0.1, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[&d.qpos()[2..], d.qvel()])
    }
    fn outcome(&self, before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        let q = d.qpos();
        let (vx, vy) = ((q[0] - before[0]) / dt, (q[1] - before[1]) / dt);
        let ctrl = 1e-4 * sum_sq(action);
        TaskOutcome {
            reward: vx - ctrl,
            terminated: false,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("distance_from_origin", (q[0] * q[0] + q[1] * q[1]).sqrt()),
                ("x_velocity", vx),
                ("y_velocity", vy),
                ("reward_forward", vx),
                ("reward_ctrl", -ctrl),
            ],
        }
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct Reacher;

impl Reacher {
    fn tip_minus_target(d: &Data) -> [f64; 3] {
        let m = d.model();
        let tip = m
            .name_to_id(MjtObjBase::mjOBJ_BODY, "fingertip")
            .expect("reacher.xml has a fingertip");
        let target = m
            .name_to_id(MjtObjBase::mjOBJ_BODY, "target")
            .expect("reacher.xml has a target");
        let (a, b) = (d.xipos()[tip], d.xipos()[target]);
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
}

impl MjTask for Reacher {
    const ID: &'static str = "Reacher-v5";
    const XML: &'static str = "reacher.xml";
    const FRAME_SKIP: usize = 2;
    const MAX_EPISODE_STEPS: usize = 50;
    fn obs_dim() -> usize {
        10
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        let mut p: Vec<f64> = qpos.iter().map(|q| q + uniform(rng, -0.1, 0.1)).collect();
        let goal = loop {
            let g = [uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2)];
            if (g[0] * g[0] + g[1] * g[1]).sqrt() < 0.2 {
                break g;
            }
        };
        let n = p.len();
        p[n - 2..].copy_from_slice(&goal);
        let mut v: Vec<f64> = qvel
            .iter()
            .map(|q| q + uniform(rng, -0.005, 0.005))
            .collect();
        let m = v.len();
        v[m - 2..].copy_from_slice(&[0.0, 0.0]);
        (p, v)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let q = d.qpos();
        let v = Self::tip_minus_target(d);
        concat(&[
            &[q[0].cos(), q[1].cos(), q[0].sin(), q[1].sin()],
            &q[2..],
            &d.qvel()[..2],
            &v[..2],
        ])
    }
    fn outcome(&self, _before: &[f64], d: &Data, _dt: f64, action: &[f64]) -> TaskOutcome {
        let v = Self::tip_minus_target(d);
        let dist = -(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let ctrl = -sum_sq(action);
        TaskOutcome {
            reward: dist + ctrl,
            terminated: false,
            info: vec![("reward_dist", dist), ("reward_ctrl", ctrl)],
        }
    }
}

/// Forward + healthy - control of Hopper and Walker2d.
fn legged(before: &[f64], d: &Data, dt: f64, action: &[f64], healthy: bool) -> TaskOutcome {
    let (x, v, ctrl) = run_forward(before, d, dt, action, 1e-3);
    let survive = if healthy { 1.0 } else { 0.0 };
    TaskOutcome {
        reward: v + survive - ctrl,
        terminated: !healthy,
        info: vec![
            ("x_position", x),
            ("z_distance_from_origin", d.qpos()[1] - 1.25),
            ("x_velocity", v),
            ("reward_forward", v),
            ("reward_ctrl", -ctrl),
            ("reward_survive", survive),
        ],
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct Hopper;

impl MjTask for Hopper {
    const ID: &'static str = "Hopper-v5";
    const XML: &'static str = "hopper.xml";
    const FRAME_SKIP: usize = 4;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        11
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 5e-3, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[&d.qpos()[1..], &clipped(d.qvel(), 10.0)])
    }
    fn outcome(&self, before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        let q = d.qpos();
        let state_ok = q[2..]
            .iter()
            .chain(d.qvel())
            .all(|&s| -100.0 < s && s < 100.0);
        let healthy = state_ok && q[1] > 0.7 && -0.2 < q[2] && q[2] < 0.2;
        legged(before, d, dt, action, healthy)
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct Walker2d;

impl MjTask for Walker2d {
    const ID: &'static str = "Walker2d-v5";
    const XML: &'static str = "walker2d_v5.xml";
    const FRAME_SKIP: usize = 4;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        17
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 5e-3, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[&d.qpos()[1..], &clipped(d.qvel(), 10.0)])
    }
    fn outcome(&self, before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        let q = d.qpos();
        let healthy = 0.8 < q[1] && q[1] < 2.0 && -1.0 < q[2] && q[2] < 1.0;
        legged(before, d, dt, action, healthy)
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct InvertedPendulum;

impl MjTask for InvertedPendulum {
    const ID: &'static str = "InvertedPendulum-v5";
    const XML: &'static str = "inverted_pendulum.xml";
    const FRAME_SKIP: usize = 2;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        4
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 0.01, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[d.qpos(), d.qvel()])
    }
    fn outcome(&self, _before: &[f64], d: &Data, _dt: f64, _action: &[f64]) -> TaskOutcome {
        let obs = self.observe(d);
        let terminated = !obs.iter().all(|x| x.is_finite()) || obs[1].abs() > 0.2;
        let r = if terminated { 0.0 } else { 1.0 };
        TaskOutcome {
            reward: r,
            terminated,
            info: vec![("reward_survive", r)],
        }
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct InvertedDoublePendulum;

impl MjTask for InvertedDoublePendulum {
    const ID: &'static str = "InvertedDoublePendulum-v5";
    const XML: &'static str = "inverted_double_pendulum.xml";
    const FRAME_SKIP: usize = 5;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        9
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        // Gymnasium draws all of qpos's noise, then qvel's (normal, x 0.1).
        let p = qpos.iter().map(|q| q + uniform(rng, -0.1, 0.1)).collect();
        let v = qvel
            .iter()
            .map(|q| q + 0.1 * standard_normal(rng))
            .collect();
        (p, v)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        let q = d.qpos();
        let sin: Vec<f64> = q[1..].iter().map(|x| x.sin()).collect();
        let cos: Vec<f64> = q[1..].iter().map(|x| x.cos()).collect();
        concat(&[
            &q[..1],
            &sin,
            &cos,
            &clipped(d.qvel(), 10.0),
            &clipped(&d.qfrc_constraint()[..1], 10.0),
        ])
    }
    fn outcome(&self, _before: &[f64], d: &Data, _dt: f64, _action: &[f64]) -> TaskOutcome {
        let site = d.site_xpos()[0];
        let (x, y) = (site[0], site[2]);
        let terminated = y <= 1.0;
        let v = d.qvel();
        let dist = 0.01 * x * x + (y - 2.0) * (y - 2.0);
        let vel = 0.001 * v[1] * v[1] + 0.005 * v[2] * v[2];
        let alive = if terminated { 0.0 } else { 10.0 };
        TaskOutcome {
            reward: alive - dist - vel,
            terminated,
            info: vec![
                ("reward_survive", alive),
                ("distance_penalty", -dist),
                ("velocity_penalty", -vel),
            ],
        }
    }
}

/// `cfrc_ext` (or any per-body 6-vector) without the world body, flattened.
fn per_body<const N: usize>(rows: &[[f64; N]]) -> Vec<f64> {
    rows[1..].iter().flat_map(|r| r.iter().copied()).collect()
}

/// The humanoids' observation: qpos[2:], qvel, cinert[1:], cvel[1:], qfrc_actuator[6:],
/// cfrc_ext[1:].
fn humanoid_obs(d: &Data) -> Vec<f64> {
    concat(&[
        &d.qpos()[2..],
        d.qvel(),
        &per_body(d.cinert()),
        &per_body(d.cvel()),
        &d.qfrc_actuator()[6..],
        &per_body(d.cfrc_ext()),
    ])
}

fn sum_sq_rows<const N: usize>(rows: &[[f64; N]]) -> f64 {
    rows.iter().flat_map(|r| r.iter()).map(|x| x * x).sum()
}

#[derive(Default, Serialize, Deserialize)]
pub struct Ant {
    /// The torso frame's (x, y) before the step. Gymnasium reads `xpos`, which lags `qpos` by
    /// one physics step after `mj_step`, so it is not `qpos[0:2]`.
    xy_before: [f64; 2],
}

impl Ant {
    fn contact_forces(d: &Data) -> Vec<[f64; 6]> {
        d.cfrc_ext()
            .iter()
            .map(|r| r.map(|x| x.clamp(-1.0, 1.0)))
            .collect()
    }
}

impl MjTask for Ant {
    const ID: &'static str = "Ant-v5";
    const READS_CONTACT_FORCES: bool = true;
    const XML: &'static str = "ant.xml";
    const FRAME_SKIP: usize = 5;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        105
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        let p = qpos.iter().map(|q| q + uniform(rng, -0.1, 0.1)).collect();
        let v = qvel
            .iter()
            .map(|q| q + 0.1 * standard_normal(rng))
            .collect();
        (p, v)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        concat(&[
            &d.qpos()[2..],
            d.qvel(),
            &per_body(&Self::contact_forces(d)),
        ])
    }
    fn after_physics(&mut self, d: &Data) {
        let p = d.xpos()[1];
        self.xy_before = [p[0], p[1]];
    }
    fn outcome(&self, _before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        // Gymnasium measures the main body's (body 1, the torso) frame position `xpos`.
        let xy = d.xpos()[1];
        let (vx, vy) = (
            (xy[0] - self.xy_before[0]) / dt,
            (xy[1] - self.xy_before[1]) / dt,
        );
        let q = d.qpos();
        let finite = q.iter().chain(d.qvel()).all(|x| x.is_finite());
        let healthy = finite && 0.2 <= q[2] && q[2] <= 1.0;
        let survive = if healthy { 1.0 } else { 0.0 };
        let ctrl = 0.5 * sum_sq(action);
        let contact = 5e-4 * sum_sq_rows(&Self::contact_forces(d));
        TaskOutcome {
            reward: vx + survive - ctrl - contact,
            terminated: !healthy,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("distance_from_origin", (q[0] * q[0] + q[1] * q[1]).sqrt()),
                ("x_velocity", vx),
                ("y_velocity", vy),
                ("reward_forward", vx),
                ("reward_ctrl", -ctrl),
                ("reward_contact", -contact),
                ("reward_survive", survive),
            ],
        }
    }
}

/// Gymnasium's `mass_center`: the mass-weighted body centres of mass, (x, y).
fn mass_center(d: &Data) -> [f64; 2] {
    let m = d.model().body_mass();
    let total: f64 = m.iter().sum();
    let (mut x, mut y) = (0.0, 0.0);
    for (mi, p) in m.iter().zip(d.xipos()) {
        x += mi * p[0];
        y += mi * p[1];
    }
    [x / total, y / total]
}

#[derive(Default, Serialize, Deserialize)]
pub struct Humanoid {
    /// The centre of mass before the step (Gymnasium measures it, not qpos).
    com_before: [f64; 2],
}

impl MjTask for Humanoid {
    const ID: &'static str = "Humanoid-v5";
    const READS_CONTACT_FORCES: bool = true;
    const XML: &'static str = "humanoid.xml";
    const FRAME_SKIP: usize = 5;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        348
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 1e-2, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        humanoid_obs(d)
    }
    fn after_physics(&mut self, d: &Data) {
        self.com_before = mass_center(d);
    }
    fn outcome(&self, _before: &[f64], d: &Data, dt: f64, action: &[f64]) -> TaskOutcome {
        let c = mass_center(d);
        let (vx, vy) = (
            (c[0] - self.com_before[0]) / dt,
            (c[1] - self.com_before[1]) / dt,
        );
        let q = d.qpos();
        let healthy = 1.0 < q[2] && q[2] < 2.0;
        let survive = if healthy { 5.0 } else { 0.0 };
        let forward = 1.25 * vx;
        let ctrl = 0.1 * sum_sq(action);
        let contact = (5e-7 * sum_sq_rows(d.cfrc_ext())).min(10.0);
        TaskOutcome {
            reward: forward + survive - ctrl - contact,
            terminated: !healthy,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("distance_from_origin", (q[0] * q[0] + q[1] * q[1]).sqrt()),
                ("x_velocity", vx),
                ("y_velocity", vy),
                ("reward_survive", survive),
                ("reward_forward", forward),
                ("reward_ctrl", -ctrl),
                ("reward_contact", -contact),
            ],
        }
    }
}

#[derive(Default, Serialize, Deserialize)]
pub struct HumanoidStandup;

impl MjTask for HumanoidStandup {
    const ID: &'static str = "HumanoidStandup-v5";
    const READS_CONTACT_FORCES: bool = true;
    const XML: &'static str = "humanoidstandup.xml";
    const FRAME_SKIP: usize = 5;
    const MAX_EPISODE_STEPS: usize = 1000;
    fn obs_dim() -> usize {
        348
    }
    fn initial_state(&mut self, qpos: &[f64], qvel: &[f64], rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
        uniform_noise(qpos, qvel, 1e-2, rng)
    }
    fn observe(&self, d: &Data) -> Vec<f64> {
        humanoid_obs(d)
    }
    fn outcome(&self, _before: &[f64], d: &Data, _dt: f64, action: &[f64]) -> TaskOutcome {
        let q = d.qpos();
        let uph = q[2] / d.model().opt().timestep;
        let ctrl = 0.1 * sum_sq(action);
        let impact = (0.5e-6 * sum_sq_rows(d.cfrc_ext())).min(10.0);
        TaskOutcome {
            reward: uph - ctrl - impact + 1.0,
            terminated: false,
            info: vec![
                ("x_position", q[0]),
                ("y_position", q[1]),
                ("z_distance_from_origin", q[2] - 0.105),
                ("reward_linup", uph),
                ("reward_quadctrl", -ctrl),
                ("reward_impact", -impact),
            ],
        }
    }
}
