//! Allocation and cache hints for the Q-table's large arrays: huge pages, fallible allocation,
//! prefetch.

/// Hints the CPU to fetch the cache line holding `x`.
#[inline(always)]
pub(super) fn prefetch_line<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and changes nothing but the caches.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>((x as *const T).cast())
    };
    let _ = x;
}

/// A zeroed vector whose pages the kernel may back with 2 MiB huge pages: the sweep touches
/// ~1100 distinct 4 KiB pages per update, and TLB misses were a large part of its cost.
pub(super) fn huge_zeroed(n: usize) -> Result<Vec<f32>, String> {
    if n == 0 {
        return Ok(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f32>(n).map_err(|e| format!("Q-table of {n} values: {e}"))?;
    // Zeroed by the allocator (for large sizes: untouched zero pages, faulted in on first use),
    // and fallible: a null pointer is an error, not an abort.
    // SAFETY: the layout has a non-zero size (n > 0).
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<f32>();
    if ptr.is_null() {
        return Err(format!("Q-table: cannot allocate {:.1} MiB", layout.size() as f64 / (1024.0 * 1024.0)));
    }
    // SAFETY: allocated by the global allocator with the layout of n f32 (Vec's own layout for
    // capacity n); all-zero bytes are the valid f32 0.0.
    let v = unsafe { Vec::from_raw_parts(ptr, n, n) };
    advise_huge(v.as_ptr() as usize, n * 4);
    Ok(v)
}

/// Asks the kernel to back the whole 2 MiB pages of an allocation with huge pages (before its
/// pages are first touched, or it only applies later).
fn advise_huge(start: usize, bytes: usize) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let (lo, hi) = (start.next_multiple_of(HUGE), (start + bytes) & !(HUGE - 1));
        if hi > lo {
            // SAFETY: the range lies inside the allocation; MADV_HUGEPAGE only changes paging.
            unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
        }
    }
    let _ = (start, bytes);
}

/// A vector of `n` copies of `x`, allocated fallibly, on huge pages where the kernel has them:
/// a row rescan reads 35 block trackers 150 KB apart, each on its own 4 KiB page otherwise.
pub(super) fn filled_vec<T: Clone>(x: T, n: usize) -> Result<Vec<T>, String> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|e| {
        format!(
            "Q-table: cannot allocate {:.1} MiB: {e}",
            (n * std::mem::size_of::<T>()) as f64 / (1024.0 * 1024.0)
        )
    })?;
    advise_huge(v.as_ptr() as usize, n * std::mem::size_of::<T>());
    v.resize(n, x);
    Ok(v)
}
