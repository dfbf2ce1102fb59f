//! A run's memory does not depend on its duration: the peak of the live heap while push.ron is
//! run and written to disk (CSV streamed, summaries online, figure from envelopes) is the same
//! for 2 s and for 8 s of simulated time. Counted by a per-thread allocator.

use passive_impedance::Scene;
use passive_impedance::run_scene_to_folder;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = LIVE.try_with(|c| {
            c.set(c.get() + l.size() as isize);
            let _ = PEAK.try_with(|p| p.set(p.get().max(c.get())));
        });
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        let _ = LIVE.try_with(|c| c.set(c.get() - l.size() as isize));
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = LIVE.try_with(|c| {
            c.set(c.get() + n as isize - l.size() as isize);
            let _ = PEAK.try_with(|p| p.set(p.get().max(c.get())));
        });
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static A: Counting = Counting;

/// The peak live heap above the start while push.ron runs for `duration` seconds.
fn peak_of_run(duration: f64) -> isize {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("duration: 6.0,", &format!("duration: {duration:.1},"));
    let scene = Scene::load_str(&text, &path).unwrap();
    let out = tempfile::tempdir().unwrap();
    let base = LIVE.with(|c| c.get());
    PEAK.with(|p| p.set(base));
    run_scene_to_folder(&scene, out.path(), false).unwrap();
    PEAK.with(|p| p.get()) - base
}

#[test]
fn the_live_heap_of_a_streamed_run_does_not_grow_with_its_duration() {
    let short = peak_of_run(2.0);
    let long = peak_of_run(8.0);
    eprintln!(
        "peak live heap of push.ron: {} KiB over 2 s, {} KiB over 8 s",
        short / 1024,
        long / 1024
    );
    assert!(
        long <= short + 64 * 1024,
        "the heap grew with the run: {short} B over 2 s, {long} B over 8 s"
    );
}
