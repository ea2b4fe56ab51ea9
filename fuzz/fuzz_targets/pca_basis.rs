#![no_main]
//! Fuzz target `pca_basis`: see `d3fields_fuzz::pca_basis`.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = d3fields_fuzz::pca_basis(data);
});
