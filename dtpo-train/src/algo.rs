//! The learners: DTPO / DTPO-c ([`dtpo`], with the surrogate of [`surrogate`] and the leaf
//! [`polish`]), the reward-driven [`refine`]ment of a fixed structure, [`distill`]ation of a
//! teacher (DAgger / VIPER), and the neural baselines
//! ([`baselines`]: CleanRL's RPO and PPO).

pub mod baselines;
pub mod distill;
pub mod dtpo;
pub mod polish;
pub mod refine;
pub mod surrogate;
