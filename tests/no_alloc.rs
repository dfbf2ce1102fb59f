//! Evaluating the dynamics allocates nothing after setup (counting global allocator).

mod common;
use passive_impedance::model::dynamics::*;
use passive_impedance::{Data, RobotModel};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static A: Counting = Counting;

/// Allocations made on this thread while `f` runs.
fn allocations(f: impl FnOnce()) -> usize {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    COUNT.with(|c| c.get())
}

#[test]
fn counter_sees_allocations() {
    // The instrument works: a Vec allocates.
    assert!(allocations(|| drop(std::hint::black_box(vec![1.0f64; 8]))) >= 1);
}

#[test]
fn dynamics_allocate_nothing_after_setup() {
    for model in [RobotModel::planar_4r(), common::panda()] {
        let mut data = Data::new(&model);
        let n = model.nq();
        let q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64 - 0.5).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.2 - 0.1 * i as f64).collect();
        let tau = vec![0.5; n];
        let count = allocations(|| {
            for _ in 0..10 {
                std::hint::black_box(mass_matrix(&model, &mut data, &q));
                std::hint::black_box(coriolis_matrix(&model, &mut data, &q, &qd));
                std::hint::black_box(gravity_torque(&model, &mut data, &q));
                std::hint::black_box(jacobian(&model, &mut data, &q));
                std::hint::black_box(jacobian_time_derivative(&model, &mut data, &q, &qd));
                std::hint::black_box(nonlinear_effects(&model, &mut data, &q, &qd));
                std::hint::black_box(inverse_dynamics(&model, &mut data, &q, &qd, &tau));
                let _ = std::hint::black_box(forward_dynamics(&model, &mut data, &q, &qd, &tau));
                std::hint::black_box(kinetic_energy(&model, &mut data, &q, &qd));
                compute_all_terms(&model, &mut data, &q, &qd);
            }
        });
        assert_eq!(count, 0, "{}: {count} allocations in 10 evaluations", model.name());
    }
}
