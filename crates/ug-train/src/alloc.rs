//! A global allocator that can keep freed large blocks for reuse while a training loop runs.
//!
//! A training step frees and allocates buffers of the same few sizes at every operation of its
//! forward and backward passes. glibc serves blocks above its mmap threshold with fresh
//! mappings and trims freed heap tops back to the kernel, so each such buffer comes back as new
//! zeroed pages with a page fault at every first touch. [`ReuseAlloc`] wraps the system
//! allocator and, only while [`keep_freed`] has switched it on, keeps freed blocks of 256 KiB and
//! more in size classes (eight per doubling) for the next request of their class, up to a byte
//! limit. Switched off (the default, and after [`release_kept`]), every call goes straight to
//! the system allocator, so commands that hold long inputs in bounded memory (segmented
//! generation, evaluation in parts) keep glibc's behaviour exactly; an allocator such as
//! mimalloc, which keeps or returns freed memory for the whole process, cannot make that
//! distinction.
//!
//! A kept block's capacity is read back with `malloc_usable_size`, so a block allocated before
//! the switch (of its exact size) is only handed out for requests it can hold. On targets other
//! than glibc Linux the switch does nothing.
//!
//! The binary installs it with `#[global_allocator] static A: ReuseAlloc = ReuseAlloc;`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The system allocator, with freed large blocks kept for reuse while [`keep_freed`] is on.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReuseAlloc;

/// The smallest block kept: below it glibc's arenas already reuse freed memory.
const MIN_LOG: u32 = 18;
/// Blocks of 2^`MAX_LOG` bytes and more are never kept.
const MAX_LOG: u32 = 31;
/// Size classes per doubling: a request is rounded up by at most 1/8.
const STEPS: usize = 8;
const CLASSES: usize = (MAX_LOG - MIN_LOG) as usize * STEPS;
/// Blocks kept per class.
const SLOTS: usize = 512;
/// The alignment every kept block has (glibc's `malloc` guarantee on 64-bit targets).
const ALIGN: usize = 16;

struct Bin {
    blocks: [usize; SLOTS],
    len: usize,
}

static ON: AtomicBool = AtomicBool::new(false);
static LIMIT: AtomicUsize = AtomicUsize::new(0);
static KEPT: AtomicUsize = AtomicUsize::new(0);
static BINS: [Mutex<Bin>; CLASSES] = [const { Mutex::new(Bin { blocks: [0; SLOTS], len: 0 }) }; CLASSES];

/// The byte size of class `c`.
fn class_size(c: usize) -> usize {
    let base = 1usize << (MIN_LOG as usize + c / STEPS);
    base + (c % STEPS) * (base / STEPS)
}

/// The smallest class that holds `size` bytes, if blocks of that size are kept.
fn class_for_request(size: usize) -> Option<usize> {
    if !(1 << MIN_LOG..1 << MAX_LOG).contains(&size) {
        return None;
    }
    let log = usize::BITS - 1 - size.leading_zeros();
    let base = 1usize << log;
    let step = base / STEPS;
    let c = (log - MIN_LOG) as usize * STEPS + (size - base).div_ceil(step);
    (c < CLASSES).then_some(c)
}

/// The largest class a block of `capacity` usable bytes can serve.
fn class_for_capacity(capacity: usize) -> Option<usize> {
    if capacity < 1 << MIN_LOG {
        return None;
    }
    let capacity = capacity.min((1 << MAX_LOG) - 1);
    let log = usize::BITS - 1 - capacity.leading_zeros();
    let base = 1usize << log;
    Some((log - MIN_LOG) as usize * STEPS + (capacity - base) / (base / STEPS))
}

fn lock(c: usize) -> std::sync::MutexGuard<'static, Bin> {
    BINS[c].lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Whether a request of this layout may be served from, or returned to, the kept blocks.
fn eligible(layout: Layout) -> bool {
    cfg!(all(target_os = "linux", target_env = "gnu")) && layout.align() <= ALIGN && layout.size() >= 1 << MIN_LOG
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn usable_size(ptr: *mut u8) -> usize {
    // SAFETY: `ptr` is a live block from glibc's malloc (the system allocator serves every
    // layout `eligible` admits with `malloc`).
    unsafe { libc::malloc_usable_size(ptr.cast()) }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn usable_size(_ptr: *mut u8) -> usize {
    0
}

impl ReuseAlloc {
    /// A kept block of class `c`, if one is kept.
    fn take(c: usize) -> Option<*mut u8> {
        let mut bin = lock(c);
        if bin.len == 0 {
            return None;
        }
        bin.len -= 1;
        let ptr = bin.blocks[bin.len] as *mut u8;
        drop(bin);
        KEPT.fetch_sub(class_size(c), Ordering::Relaxed);
        Some(ptr)
    }

    /// `alloc` or, with `zeroed`, `alloc_zeroed`: switched on, an eligible request is served by a
    /// kept block of its class or a new block of the class's size; anything else (and every
    /// request while switched off, not rounded) goes to the system allocator as it is.
    ///
    /// # Safety
    /// As `GlobalAlloc::alloc`: `layout` has a nonzero size.
    unsafe fn allocate(layout: Layout, zeroed: bool) -> *mut u8 {
        let class =
            if eligible(layout) && ON.load(Ordering::Relaxed) { class_for_request(layout.size()) } else { None };
        // SAFETY: a kept block holds at least its class's size, which holds the request; a
        // class's size is nonzero with a valid alignment; otherwise the caller's layout.
        unsafe {
            let layout = match class {
                Some(c) => {
                    if let Some(ptr) = Self::take(c) {
                        if zeroed {
                            ptr.write_bytes(0, layout.size());
                        }
                        return ptr;
                    }
                    Layout::from_size_align_unchecked(class_size(c), ALIGN)
                }
                None => layout,
            };
            if zeroed { System.alloc_zeroed(layout) } else { System.alloc(layout) }
        }
    }

    /// Keeps a freed block if the switch is on and there is room; whether it was kept.
    fn keep(ptr: *mut u8) -> bool {
        let Some(c) = class_for_capacity(usable_size(ptr)) else { return false };
        let size = class_size(c);
        let mut bin = lock(c);
        // Checked under the bin's lock: `release_kept` turns the switch off before it empties
        // each bin under the same lock, so no block is kept after it has passed.
        if !ON.load(Ordering::SeqCst) || bin.len == SLOTS {
            return false;
        }
        if KEPT.fetch_add(size, Ordering::Relaxed) + size > LIMIT.load(Ordering::Relaxed) {
            KEPT.fetch_sub(size, Ordering::Relaxed);
            return false;
        }
        let len = bin.len;
        bin.blocks[len] = ptr as usize;
        bin.len += 1;
        true
    }
}

// SAFETY: every block handed out comes from `System` with at least the requested size and
// alignment (kept blocks: their usable size is at least their class's, which is at least the
// request's, and their alignment is `ALIGN`); every block freed goes back to `System` or to a
// bin, from which it is handed out once.
unsafe impl GlobalAlloc for ReuseAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's layout, as `GlobalAlloc::alloc` requires.
        unsafe { Self::allocate(layout, false) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's layout.
        unsafe { Self::allocate(layout, true) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if eligible(layout) && ON.load(Ordering::Relaxed) && Self::keep(ptr) {
            return;
        }
        // SAFETY: `ptr` came from `System` (directly or through a bin) for a layout of this
        // alignment; glibc's `free` needs no size.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller guarantees a valid alignment and a nonzero size that does not
        // overflow when rounded up to it.
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        // Switched off, glibc's own realloc (which may move a large block by remapping it); a
        // block it returns is read back by its usable size when freed later.
        if !ON.load(Ordering::Relaxed) || !(eligible(layout) || eligible(new_layout)) {
            // SAFETY: the caller's block and sizes, from `System` directly or through a bin.
            return unsafe { System.realloc(ptr, layout, new_size) };
        }
        // SAFETY: as for `alloc`; then both blocks are live and hold the bytes copied.
        unsafe {
            let new = self.alloc(new_layout);
            if !new.is_null() {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
            new
        }
    }
}

/// Switches keeping freed blocks on, for up to `limit` bytes (the training commands pass
/// [`DEFAULT_LIMIT`]). Takes effect only where [`ReuseAlloc`] is the global allocator.
pub fn keep_freed(limit: usize) {
    LIMIT.store(limit, Ordering::Relaxed);
    ON.store(true, Ordering::SeqCst);
}

/// The limit the training commands use: 2 GiB, about twice the working set of the paper-size
/// diffusion step at batch 64.
pub const DEFAULT_LIMIT: usize = 2 << 30;

/// Switches keeping off and hands every kept block back to the system allocator.
pub fn release_kept() {
    ON.store(false, Ordering::SeqCst);
    for c in 0..CLASSES {
        let mut bin = lock(c);
        while bin.len > 0 {
            bin.len -= 1;
            let ptr = bin.blocks[bin.len] as *mut u8;
            KEPT.fetch_sub(class_size(c), Ordering::Relaxed);
            // SAFETY: a block from `System` of at least this class's size, kept once.
            unsafe { System.dealloc(ptr, Layout::from_size_align_unchecked(class_size(c), ALIGN)) };
        }
    }
}

/// The bytes of freed blocks now kept.
pub fn kept_bytes() -> usize {
    KEPT.load(Ordering::Relaxed)
}

static GUARDS: Mutex<usize> = Mutex::new(0);

/// Keeps freed blocks while it lives: [`keep_freed`] when the first guard is made,
/// [`release_kept`] when the last is dropped (the training loops of this crate hold one, so
/// nested loops keep the switch on until the outermost ends).
#[derive(Debug)]
pub struct KeepFreed(());

impl KeepFreed {
    /// Switches keeping on with [`DEFAULT_LIMIT`] until the last guard is dropped.
    pub fn new() -> KeepFreed {
        let mut n = GUARDS.lock().unwrap_or_else(|p| p.into_inner());
        if *n == 0 {
            keep_freed(DEFAULT_LIMIT);
        }
        *n += 1;
        KeepFreed(())
    }
}

impl Default for KeepFreed {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for KeepFreed {
    fn drop(&mut self) {
        let mut n = GUARDS.lock().unwrap_or_else(|p| p.into_inner());
        *n -= 1;
        if *n == 0 {
            release_kept();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_round_up_by_at_most_an_eighth_and_capacities_round_down() {
        for size in [1 << 18, (1 << 18) + 1, 300_000, 1 << 20, 9_437_184, 9_437_185, (1 << 30) + 12345] {
            let c = class_for_request(size).expect("kept size");
            assert!(class_size(c) >= size, "{size}");
            assert!(class_size(c) as f64 <= size as f64 * 1.125 + 1.0, "{size}");
            assert!(c == 0 || class_size(c - 1) < size, "{size}: not the smallest class");
            let f = class_for_capacity(size).expect("kept capacity");
            assert!(class_size(f) <= size && (f + 1 == CLASSES || class_size(f + 1) > size), "{size}");
        }
        assert_eq!(class_for_request((1 << 18) - 1), None);
        assert_eq!(class_for_request(1 << 31), None);
        assert_eq!(class_for_capacity((1 << 18) - 1), None);
        for c in 0..CLASSES {
            assert_eq!(class_for_request(class_size(c)), Some(c));
            assert_eq!(class_for_capacity(class_size(c)), Some(c));
        }
    }
}
