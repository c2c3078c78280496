//! `ReuseAlloc` as this test binary's global allocator: freed large blocks are kept and handed
//! out again only while keeping is switched on, within the limit, with their contents and
//! zeroing as the system allocator's; switched off, nothing is kept.
#![allow(unsafe_code, clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout};
use std::sync::Mutex;

use ug_train::alloc::{self, ReuseAlloc};

#[global_allocator]
static GLOBAL: ReuseAlloc = ReuseAlloc;

/// The switch is process-wide: the tests take turns.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

const KEEPS: bool = cfg!(all(target_os = "linux", target_env = "gnu"));

#[test]
fn a_freed_block_is_handed_out_again_only_while_keeping_is_on() {
    let _s = serial();
    alloc::release_kept();
    let layout = Layout::from_size_align(3 << 20, 8).unwrap();
    // Off: nothing is kept.
    let a = unsafe { GLOBAL.alloc(layout) };
    assert!(!a.is_null());
    unsafe { GLOBAL.dealloc(a, layout) };
    assert_eq!(alloc::kept_bytes(), 0);

    alloc::keep_freed(alloc::DEFAULT_LIMIT);
    let a = unsafe { GLOBAL.alloc(layout) };
    unsafe { a.write_bytes(0xAB, layout.size()) };
    unsafe { GLOBAL.dealloc(a, layout) };
    if KEEPS {
        assert!(alloc::kept_bytes() >= layout.size(), "kept {}", alloc::kept_bytes());
    }
    // A request of the same class gets it back; zeroed when asked for zeroes.
    let b = unsafe { GLOBAL.alloc_zeroed(Layout::from_size_align(layout.size() - 1000, 4).unwrap()) };
    if KEEPS {
        assert_eq!(b, a, "the kept block is reused");
        assert_eq!(alloc::kept_bytes(), 0);
    }
    let zeroed = unsafe { std::slice::from_raw_parts(b, layout.size() - 1000) };
    assert!(zeroed.iter().all(|&x| x == 0));
    unsafe { GLOBAL.dealloc(b, Layout::from_size_align(layout.size() - 1000, 4).unwrap()) };
    alloc::release_kept();
    assert_eq!(alloc::kept_bytes(), 0);
    // Off again: a freed block is not kept.
    let c = unsafe { GLOBAL.alloc(layout) };
    unsafe { GLOBAL.dealloc(c, layout) };
    assert_eq!(alloc::kept_bytes(), 0);
}

#[test]
fn small_and_over_aligned_blocks_are_never_kept_and_the_limit_holds() {
    let _s = serial();
    alloc::release_kept();
    alloc::keep_freed(8 << 20);
    for layout in [Layout::from_size_align(100_000, 8).unwrap(), Layout::from_size_align(4 << 20, 64).unwrap()] {
        let p = unsafe { GLOBAL.alloc(layout) };
        assert_eq!(p as usize % layout.align(), 0);
        unsafe { GLOBAL.dealloc(p, layout) };
        assert_eq!(alloc::kept_bytes(), 0, "{layout:?}");
    }
    // Five 3 MiB blocks freed with an 8 MiB limit: at most two are kept.
    let layout = Layout::from_size_align(3 << 20, 16).unwrap();
    let blocks: Vec<_> = (0..5).map(|_| unsafe { GLOBAL.alloc(layout) }).collect();
    for &p in &blocks {
        unsafe { GLOBAL.dealloc(p, layout) };
        assert!(alloc::kept_bytes() <= 8 << 20);
    }
    if KEEPS {
        assert!(alloc::kept_bytes() >= 2 * (3 << 20), "kept {}", alloc::kept_bytes());
    }
    alloc::release_kept();
    assert_eq!(alloc::kept_bytes(), 0);
}

#[test]
fn a_block_from_before_the_switch_serves_only_requests_it_holds() {
    let _s = serial();
    alloc::release_kept();
    // Allocated off: its exact size, not rounded to a class.
    let odd = Layout::from_size_align(300_001, 1).unwrap();
    let p = unsafe { GLOBAL.alloc(odd) };
    alloc::keep_freed(alloc::DEFAULT_LIMIT);
    unsafe { GLOBAL.dealloc(p, odd) };
    // Every request served afterwards must fit in what the system allocator says it holds.
    for size in [262_144, 290_000, 300_001, 310_000, 330_000] {
        let layout = Layout::from_size_align(size, 16).unwrap();
        let q = unsafe { GLOBAL.alloc(layout) };
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        assert!(unsafe { libc::malloc_usable_size(q.cast()) } >= size, "{size}");
        unsafe { q.write_bytes(1, size) };
        unsafe { GLOBAL.dealloc(q, layout) };
    }
    alloc::release_kept();
}

#[test]
fn vectors_grow_shrink_and_cross_threads_with_their_contents() {
    let _s = serial();
    // The same churn with the store off, on, and off again.
    churn();
    let keep = alloc::KeepFreed::new();
    churn();
    assert!(alloc::kept_bytes() <= alloc::DEFAULT_LIMIT);
    // A vector made while the store is on, grown by glibc's realloc with it off, freed with it
    // on again (kept by its usable size) and its block handed out for a request it holds.
    let mut v: Vec<u32> = (0..300_000).collect();
    drop(keep);
    assert_eq!(alloc::kept_bytes(), 0);
    v.extend(300_000..1_000_000);
    assert!(v.iter().enumerate().all(|(i, &x)| x == i as u32));
    let keep = alloc::KeepFreed::new();
    drop(v);
    let w = vec![7u32; 1_000_000];
    assert!(w.iter().all(|&x| x == 7));
    drop(w);
    drop(keep);
    churn();
}

/// Four threads allocating, growing, shrinking and freeing vectors (some on other threads),
/// checking their contents throughout.
fn churn() {
    let threads: Vec<_> = (0..4u32)
        .map(|t| {
            std::thread::spawn(move || {
                let mut x = 0x9E37_79B9u32.wrapping_mul(t + 1);
                let mut held: Vec<Vec<u32>> = Vec::new();
                for round in 0..200u32 {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    let len = 60_000 + (x as usize % 1_500_000);
                    let mut v: Vec<u32> = (0..len as u32).map(|i| i ^ round).collect();
                    // Growth and shrinking go through realloc.
                    v.extend(std::iter::repeat_n(round, len / 3));
                    v.truncate(len);
                    v.shrink_to_fit();
                    assert!(v.iter().enumerate().all(|(i, &y)| y == i as u32 ^ round));
                    let z = vec![0u32; len];
                    assert!(z.iter().all(|&y| y == 0));
                    held.push(v);
                    if held.len() > 3 {
                        let old = held.remove(0);
                        // Freed on another thread than the one that allocated it.
                        std::thread::spawn(move || drop(old)).join().unwrap();
                    }
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
}
