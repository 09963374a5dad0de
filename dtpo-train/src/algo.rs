//! The learners: DTPO / DTPO-c ([`dtpo`], with the surrogate of [`surrogate`] and the leaf
//! [`polish`]) and the neural baselines ([`baselines`]: CleanRL's RPO and PPO).

pub mod baselines;
pub mod dtpo;
pub mod polish;
pub mod surrogate;
