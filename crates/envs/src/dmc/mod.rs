//! Foundations of a DeepMind Control Suite (`dm_control`) port.
//!
//! dm_control seeds a task with `task_kwargs={'random': seed}`, which becomes
//! `numpy.random.RandomState(seed)`; every initial state and every noise term it draws comes from
//! that generator. [`rng::RandomState`] reproduces it bit for bit, so that a port can start from
//! exactly the states dm_control starts from. [`rewards::Tolerance`] is dm_control's
//! `rewards.tolerance`, from which every suite reward is built.

pub mod rewards;
pub mod rng;
