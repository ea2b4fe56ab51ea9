#![no_main]
//! Fuzz target `mcap_replay`: see `d3fields_fuzz::mcap_replay`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::mcap_replay(data);
});
