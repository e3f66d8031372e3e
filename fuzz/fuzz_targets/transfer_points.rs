//! Transfer-function points text: see `voxcast_fuzz::transfer_points`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| voxcast_fuzz::transfer_points(data));
