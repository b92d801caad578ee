//! The simulator's hot path allocates nothing: after warm-up, env steps (social force, laser,
//! observation, reward, n-step assembly) and even episode resets make no heap allocation, with
//! either crowd model.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use throng_actor::Env;
use throng_actor::tools::bench::SimLoop;
use throng_shared::Config;

struct Counting;

thread_local! {
    // Only the measuring thread counts: the test harness allocates on its own thread (the
    // "has been running for over 60 seconds" note on a loaded machine).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; only counts calls while enabled.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::SeqCst)
}

#[test]
fn env_steps_and_resets_allocate_nothing_after_warm_up() {
    for scenario in [
        "",
        "[scenario]\nname = \"circle_crossing\"\npedestrians = 5\n",
        "[crowd]\nmodel = \"orca\"\n",
        "[scenario]\nname = \"square_crossing\"\npedestrians = 10\n[crowd]\nmodel = \"orca\"\n",
    ] {
        let config = Config::from_toml(scenario, "test").unwrap();
        let mut env = Env::new(&config);
        let mut sim = SimLoop::new(&config, &mut env);
        // Warm-up: every buffer reaches its working size (several episodes, with resets).
        sim.run(&mut env, 5_000);
        let n = allocations_during(|| {
            std::hint::black_box(sim.run(&mut env, 5_000));
        });
        assert_eq!(n, 0, "{n} allocations in 5000 steps of {scenario:?}");
    }
}
