//! The process's own memory, from /proc (Linux): the peak resident set
//! (VmHWM) that `summary.json` and `mps-fem bench` report. Elsewhere
//! (no /proc) the figures are None.

/// The peak resident set of this process so far (bytes): VmHWM of
/// /proc/self/status; None where /proc is missing.
pub fn peak_resident_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Blocks of 4 MiB and more get their own mapping, given back to the
/// system when freed (glibc's malloc). By default glibc raises that
/// threshold (from 128 KiB up to 32 MiB) each time such a block is freed,
/// after which a step's large buffers come from the heap and what they
/// free stays resident: the resident peak of the 3D scene of 1e6
/// particles grew by 28-45 MB a step over the live heap. Smaller blocks
/// stay in the heap, reused without page faults (a fixed 128 KiB made
/// the 2D scene of 1e5 particles 10 % slower). A no-op off glibc.
pub fn return_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; it is called
    // before the worker threads start.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, LARGE_BLOCK as i32);
    }
}

/// Bytes from which a block gets its own mapping ([`return_large_blocks`]):
/// freeing one lowers the resident set, and taking it again costs page
/// faults; smaller blocks are reused from the heap.
pub const LARGE_BLOCK: usize = 4 << 20;

/// Frees `v` if it is a large block (see [`LARGE_BLOCK`]): between uses it
/// then costs no resident memory. Smaller vectors keep their capacity.
pub fn release_large<T>(v: &mut Vec<T>) {
    if v.capacity() * std::mem::size_of::<T>() >= LARGE_BLOCK {
        *v = Vec::new();
    }
}

/// Resets the peak resident set to the current one (clear_refs 5), so
/// that a later [`peak_resident_bytes`] measures from here; a no-op where
/// /proc is missing or read-only.
pub fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_peak_is_at_least_what_this_process_holds() {
        if let Some(before) = super::peak_resident_bytes() {
            // 64 MiB, every page touched: resident.
            let mut v = vec![0u8; 64 << 20];
            for i in (0..v.len()).step_by(4096) {
                v[i] = 1;
            }
            std::hint::black_box(&v);
            let after = super::peak_resident_bytes().unwrap();
            assert!(after >= before && after >= 64 << 20, "{after}");
        }
    }
}
