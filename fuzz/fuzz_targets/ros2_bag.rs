#![no_main]
//! Fuzz target `ros2_bag`: see `d3fields_fuzz::ros2_bag`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::ros2_bag(data);
});
