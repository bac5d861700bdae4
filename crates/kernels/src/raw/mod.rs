//! The only module of the workspace with `unsafe`: safe fronts for the `gemm` crate's
//! raw-pointer matrix multiply, for output buffers cleared piece by piece, and for the C
//! library's allocator settings. Every block states why it is sound.

#![allow(unsafe_code)]

mod filled;
pub(crate) mod gemm;
mod malloc;

pub(crate) use filled::filled;
pub use malloc::keep_freed_memory;
