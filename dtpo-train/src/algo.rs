//! The learners: DTPO / DTPO-c ([`dtpo`], with the surrogate of [`surrogate`] and the leaf
//! [`polish`]) and the neural baselines ([`rpo`]: CleanRL's RPO and PPO).

pub mod dtpo;
pub mod polish;
pub mod rpo;
pub mod surrogate;
