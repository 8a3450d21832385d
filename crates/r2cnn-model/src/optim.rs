//! The element-wise arithmetic of an optimiser step, for the training crate's SGD update:
//! [`scale_add`] (`a·y + b·x (+ c·z)` in `y`'s buffer on flex, bit for bit the composed
//! arithmetic; Burn's arithmetic elsewhere), served by the compute seam ([`crate::ops`]).

pub use crate::ops::scale_add;
