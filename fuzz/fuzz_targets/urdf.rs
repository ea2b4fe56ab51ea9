#![no_main]
//! Fuzz target `urdf`: see `d3fields_fuzz::urdf`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::urdf(data);
});
