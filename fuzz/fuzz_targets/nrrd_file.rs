//! A whole NRRD file in memory: see `voxcast_fuzz::nrrd_file`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| voxcast_fuzz::nrrd_file(data));
