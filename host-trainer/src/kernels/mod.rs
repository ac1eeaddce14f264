//! The machine layer: matrix products, element-wise SIMD builds, fast maths, scratch buffers,
//! the floating-point environment, the heap and signal policy of the process, the helper
//! threads of the parallel phases and the measured FMA peak.
//!
//! Everything above this folder computes on plain `&[f32]` slices through safe functions; the
//! `unsafe` blocks, `target_feature` builds and intrinsics that make them fast are here and
//! nowhere else. The element-wise loops of the layers above (Adam, the tanh-Gaussian terms,
//! the soft updates, the world model's clamp and loss) stay next to the maths they implement
//! and are compiled twice through [`crate::wide_fn!`] ([`simd`]), whose expansion holds the
//! only `target_feature` and `unsafe` they need.

pub mod dense;
pub mod fastmath;
pub mod fpenv;
pub mod heap;
pub mod parallel;
pub mod peak;
pub mod scratch;
pub mod signals;
pub mod simd;
