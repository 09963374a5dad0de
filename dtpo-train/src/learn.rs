//! Plant-independent learning pieces: the sklearn-exact regression tree ([`cart`], and
//! [`convert`] into a dtpo-core tree), the MLP and its optimizers ([`mlp`]), and [`gae`].

pub mod cart;
pub mod convert;
pub mod gae;
pub mod mlp;
