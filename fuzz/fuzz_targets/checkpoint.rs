#![no_main]
//! Fuzz target `checkpoint`: see `d3fields_fuzz::checkpoint`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::checkpoint(data);
});
