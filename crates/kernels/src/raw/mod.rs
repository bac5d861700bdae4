//! The only module of the workspace with `unsafe`: safe fronts for the `gemm` crate's
//! raw-pointer matrix multiply and for the C library's allocator settings. Every block states
//! why it is sound.

#![allow(unsafe_code)]

pub(crate) mod gemm;
mod malloc;

pub use malloc::keep_freed_memory;
