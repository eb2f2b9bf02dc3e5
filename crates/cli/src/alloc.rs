//! The one setting of the C allocator that a planner's memory depends on.
//!
//! glibc serves a block of 128 KiB or more by `mmap` and gives it back on
//! `free`, but each such `free` raises that threshold to the freed size (up
//! to 32 MiB). After the first tree is dropped, the next tree's vectors grow
//! inside the heap instead, and what they leave behind as they double stays
//! resident. Measured on `gpomcp bench --problem rocksample-11-11 --knowledge
//! legal --sims 131072 --episodes 3 --jobs 1`: peak RSS 187 MiB with the
//! moving threshold, 160 MiB with it fixed, for the same 133 MiB of trees
//! (one episode alone peaks at 162 MiB either way). Fixing it keeps a long
//! `experiment` or `bench` at the memory of its largest tree.

/// Fixes glibc's `mmap` threshold at its default, 128 KiB, so that it no
/// longer moves. Call before any thread starts. Elsewhere: nothing to do.
pub fn fix_mmap_threshold() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::ffi::c_int;
        const M_MMAP_THRESHOLD: c_int = -3;
        unsafe extern "C" {
            fn mallopt(param: c_int, value: c_int) -> c_int;
        }
        // SAFETY: `mallopt` only sets an allocator parameter; it is called
        // from `main` before any other thread exists.
        unsafe {
            mallopt(M_MMAP_THRESHOLD, 128 * 1024);
        }
    }
}
