//! The integration tests, one binary: each file is a module (the tests of
//! `corrections.rs` are `corrections::...`, `cargo test --test integration
//! corrections::` runs them), `common` is their shared harness. One binary
//! links the library and its dependencies once instead of once per file: on
//! two cores, rebuilding the tests after a library change takes 22 s instead
//! of 50. A file in this folder is compiled only once it is declared below.

mod common;

mod adaptive;
mod anisotropic;
mod bad_input;
mod bricks;
mod cli;
mod corrections;
mod cutaway;
mod depth;
mod examples;
mod extremes;
mod fuzz_corpus;
mod gpu_matches_cpu;
mod gradient_opacity;
mod nrrd;
mod orbit;
mod preintegration;
mod projections;
mod properties;
mod python;
mod quads;
#[cfg(feature = "mpi")]
mod ranks;
mod speed;
mod streaming;
mod variants;
