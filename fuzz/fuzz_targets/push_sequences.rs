#![no_main]
//! Fuzz target `push_sequences`: see `d3fields_fuzz::push_sequences`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::push_sequences(data);
});
