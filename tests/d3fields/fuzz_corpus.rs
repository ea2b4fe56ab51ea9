//! The fuzz corpora in the stable test command: every file of every corpus
//! (`fuzz/corpus/<target>/`) and every kept crash
//! (`fuzz/artifacts-kept/<target>/`) goes through the same function as the
//! fuzz target (`fuzz/src/lib.rs`, included here), so CI keeps the fuzzers'
//! guarantee (no panic, abort, hang or allocation above 1 GiB on these
//! inputs) without a nightly toolchain. A kept crash must now be refused (`Err`)
//! unless it is a valid file that crashed past the reader ([`VALID_KEPT`]),
//! and each corpus must hold inputs the reader accepts (so the target
//! reaches past the parser).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};

/// What the fuzz runs pass to libFuzzer as `-malloc_limit_mb`: no single
/// allocation on these inputs may be larger.
const MALLOC_LIMIT_BYTES: usize = 1 << 30;

thread_local! {
    /// The largest single allocation (or reallocation) this thread made
    /// since it was last reset.
    static LARGEST_ALLOC: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, noting each thread's largest request: with it the
/// stable test sees "allocates gigabytes because a header says so", which a
/// machine with overcommitted memory would otherwise let pass.
struct Tracking;

fn note(size: usize) {
    let _ = LARGEST_ALLOC.try_with(|c| c.set(c.get().max(size)));
}

// SAFETY: every call goes to `System` with the caller's arguments unchanged.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as the caller promised for `layout`.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as the caller promised for `layout`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: `ptr` was allocated by `System` (through this allocator) with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` (through this allocator) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Tracking = Tracking;

#[allow(dead_code)]
#[path = "../../fuzz/src/lib.rs"]
mod harness;

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_file()).collect(),
        Err(_) => Vec::new(),
    };
    out.sort();
    out
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

/// Runs `f` on `file`, naming the file when it panics or makes an
/// allocation above [`MALLOC_LIMIT_BYTES`] (on this thread: the readers
/// parse on the calling thread).
fn run(target: &str, f: fn(&[u8]) -> bool, file: &Path) -> bool {
    let bytes = std::fs::read(file).unwrap();
    LARGEST_ALLOC.with(|c| c.set(0));
    let accepted = match std::panic::catch_unwind(|| f(&bytes)) {
        Ok(accepted) => accepted,
        Err(_) => panic!("target `{target}` panicked on {}", file.display()),
    };
    let largest = LARGEST_ALLOC.with(Cell::get);
    assert!(largest <= MALLOC_LIMIT_BYTES, "target `{target}` allocated {largest} bytes at once on {}", file.display());
    accepted
}

#[test]
fn every_corpus_file_runs_without_panicking() {
    for &(target, f) in harness::TARGETS {
        let corpus = files(&root().join("corpus").join(target));
        assert!(!corpus.is_empty(), "fuzz/corpus/{target} is empty");
        let accepted = corpus.iter().filter(|file| run(target, f, file)).count();
        assert!(accepted > 0, "no file of fuzz/corpus/{target} is accepted by its reader");
    }
}

/// Kept crashes that are valid files: the crash was past the reader (in
/// what the target does with what it read), so the reader accepts them.
const VALID_KEPT: &[(&str, &str)] = &[(
    "crash-742b041473fe2dfd012efdd2edd99937d8144faf",
    "a checkpoint whose weights blow the pushed keypoints up to ±inf: the graph's spatial hash overflowed on the cells",
)];

#[test]
fn kept_crashes_are_refused() {
    let mut kept = 0;
    for &(target, f) in harness::TARGETS {
        for file in files(&root().join("artifacts-kept").join(target)) {
            let accepted = run(target, f, &file);
            let name = file.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let valid = VALID_KEPT.iter().any(|&(n, _)| n == name);
            assert_eq!(accepted, valid, "kept crash {} of `{target}`: accepted = {accepted}", file.display());
            kept += 1;
        }
    }
    assert!(kept > 0, "no kept crash inputs under fuzz/artifacts-kept");
}

/// The packing of multi-file inputs round-trips (what the seed generator
/// and the `reference_layout` target agree on).
#[test]
fn pack_then_unpack() {
    let parts: [&[u8]; 4] = [b"png", b"", b"npy\x00", b"rest"];
    assert_eq!(harness::unpack(&harness::pack(&parts), 4), parts);
    assert_eq!(harness::unpack(b"\xff\xff\xff\xffab", 3), [&b"ab"[..], b"", b""]);
}
