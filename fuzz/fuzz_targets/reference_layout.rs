#![no_main]
//! Fuzz target `reference_layout`: see `d3fields_fuzz::reference_layout`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::reference_layout(data);
});
