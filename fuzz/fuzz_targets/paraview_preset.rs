//! ParaView preset JSON: see `voxcast_fuzz::paraview_preset`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| voxcast_fuzz::paraview_preset(data));
