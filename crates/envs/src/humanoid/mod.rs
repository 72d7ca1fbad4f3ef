//! `rapier/HumanoidStandup-v0`: Gymnasium's `HumanoidStandup-v5` on rapier3d multibody joints.

pub mod model;
pub mod sim;
pub mod standup;

pub use sim::HumanoidSim;
pub use standup::HumanoidStandup;
