//! Scene-file text: see `voxcast_fuzz::scene_file`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| voxcast_fuzz::scene_file(data));
