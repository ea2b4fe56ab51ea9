#![no_main]
//! Fuzz target `field`: see `d3fields_fuzz::field`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::field(data);
});
