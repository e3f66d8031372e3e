//! The integration tests, one binary: each file is a module (the tests of
//! `corrections.rs` are `corrections::...`, `cargo test --test integration
//! corrections::` runs them), `common` is their shared harness. One binary
//! links the library and its dependencies once instead of once per file,
//! a real share of CI's time on two cores.

mod common;

mod anisotropic;
mod bad_input;
mod cli;
mod corrections;
mod examples;
mod extremes;
mod fuzz_corpus;
mod gpu_matches_cpu;
mod nrrd;
mod properties;
mod speed;
mod variants;
