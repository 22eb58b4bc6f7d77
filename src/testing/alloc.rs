//! [`CountingAlloc`]: the system allocator, counting. A fuzzing binary installs it as its global
//! allocator; a single allocation over its limit is reported on stderr and refused (the process
//! then aborts with Rust's allocation-failure message, which fails the run), and the peak of
//! the memory in use is kept for [`crate::testing::fuzz`] to check after each case.
//!
//! ```no_run
//! use dcirnet::testing::CountingAlloc;
//! #[global_allocator]
//! static ALLOC: CountingAlloc = CountingAlloc::new();
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

/// The system allocator with counters; see the module docs.
pub struct CountingAlloc {
    current: AtomicUsize,
    peak: AtomicUsize,
    largest: AtomicUsize,
    limit: AtomicUsize,
}

impl CountingAlloc {
    /// Counters at zero, no limit.
    pub const fn new() -> Self {
        CountingAlloc {
            current: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
            largest: AtomicUsize::new(0),
            limit: AtomicUsize::new(usize::MAX),
        }
    }

    /// Refuses single allocations over `bytes` from now on.
    pub fn set_limit(&self, bytes: usize) {
        self.limit.store(bytes, Relaxed);
    }

    /// Starts a new measurement: the peak becomes what is in use now and the largest
    /// allocation 0. Returns the bytes in use.
    pub fn reset(&self) -> usize {
        let now = self.current.load(Relaxed);
        self.peak.store(now, Relaxed);
        self.largest.store(0, Relaxed);
        now
    }

    /// Bytes in use now.
    pub fn current(&self) -> usize {
        self.current.load(Relaxed)
    }

    /// The most bytes in use since the last [`CountingAlloc::reset`].
    pub fn peak(&self) -> usize {
        self.peak.load(Relaxed)
    }

    /// The largest single allocation since the last [`CountingAlloc::reset`].
    pub fn largest(&self) -> usize {
        self.largest.load(Relaxed)
    }

    fn admit(&self, size: usize) -> bool {
        if size > self.limit.load(Relaxed) {
            report_refusal(size, self.limit.load(Relaxed));
            return false;
        }
        true
    }

    fn added(&self, size: usize) {
        let now = self.current.fetch_add(size, Relaxed) + size;
        self.peak.fetch_max(now, Relaxed);
        self.largest.fetch_max(size, Relaxed);
    }
}

impl Default for CountingAlloc {
    fn default() -> Self {
        Self::new()
    }
}

/// Writes "allocation of N bytes over the fuzzing limit of L" on stderr without allocating.
fn report_refusal(size: usize, limit: usize) {
    use std::io::Write;
    let mut buf = [0u8; 128];
    let mut cursor = std::io::Cursor::new(&mut buf[..]);
    let _ = writeln!(
        cursor,
        "fuzz: an allocation of {size} bytes, over the limit of {limit}"
    );
    let n = cursor.position() as usize;
    let _ = std::io::stderr().write_all(&buf[..n]);
}

// SAFETY: every method forwards to `System` with the caller's layout and only adds counting.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !self.admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as is.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            self.added(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !self.admit(layout.size()) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as is.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            self.added(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(ptr, layout) };
        self.current.fetch_sub(layout.size(), Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if !self.admit(new_size) {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded as is.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            self.current.fetch_sub(layout.size(), Relaxed);
            self.added(new_size);
        }
        p
    }
}
