//! A latency harness for a 1 kHz loop: 10⁶ controller steps of the Panda (scenes/panda_push.ron's
//! controller, tank on, position task and joint posture), each timed alone, on a plant that only
//! integrates the controller's own model (semi-implicit Euler, `q̈ = M⁻¹(τ − C q̇ − g)` from the
//! factorised M the step already has), so that the loop measures the step and little else.
//! Prints p50, p99, p99.9, p99.99 and the maximum, and how many steps missed a 1 ms deadline.
//!
//!     cargo run --release --example latency [-- STEPS]
//!
//! The step allocates nothing (tests/no_alloc.rs) and runs in bounded time: no iteration, no
//! branch on the data beyond the tank's and the split's. What this harness does not give, and a
//! real-time deployment adds: a thread pinned to an isolated core (`isolcpus`, `taskset`,
//! `sched_setaffinity`), a real-time scheduling class (`SCHED_FIFO` via `chrt`), memory locked
//! and pre-faulted (`mlockall(MCL_CURRENT | MCL_FUTURE)` after a warm-up like the one below), no
//! frequency scaling or SMT sibling on that core, and the robot's I/O in the same period. On a
//! shared, unpinned machine the tail (p99.99, max) is the operating system's: preemptions and
//! interrupts, not the controller.

use passive_impedance::prelude::*;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(1_000_000);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_push.ron");
    let scene = Scene::load(&path)?;
    let params = scene.variants[0].params.clone();
    let mut controller = Controller::new(scene.model.clone(), params, &scene.q0)?;
    let n = scene.model.nq();
    let (mut q, mut qd) = (DVector::from_column_slice(&scene.q0), DVector::from_column_slice(&scene.qd0));
    let mut qdd = DVector::zeros(n);
    let dt = scene.scene.dt;
    // Everything the loop touches exists before it starts.
    let mut ns = vec![0u32; steps];
    let mut step = |k: usize, q: &mut DVector<f64>, qd: &mut DVector<f64>| -> Result<u32, ControlError> {
        let t = k as f64 * dt;
        let start = Instant::now();
        controller.step(t, q.as_slice(), qd.as_slice(), dt)?;
        let took = start.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32;
        controller.plant_acceleration(None, &mut qdd)?;
        qd.axpy(dt, &qdd, 1.0);
        q.axpy(dt, qd, 1.0);
        Ok(took)
    };
    for k in 0..10_000 {
        step(k, &mut q, &mut qd)?; // warm-up: caches, branch predictors, pages
    }
    let wall = Instant::now();
    for (k, slot) in ns.iter_mut().enumerate() {
        *slot = step(10_000 + k, &mut q, &mut qd)?;
    }
    let wall = wall.elapsed().as_secs_f64();
    ns.sort_unstable();
    let at = |p: f64| ns[((p * steps as f64).ceil() as usize).clamp(1, steps) - 1];
    println!("{steps} controller steps of the Panda ({n} joints) in {wall:.2} s wall (with the plant's integration)");
    println!(
        "per step: p50 {} ns, p99 {} ns, p99.9 {} ns, p99.99 {} ns, max {} ns",
        at(0.5),
        at(0.99),
        at(0.999),
        at(0.9999),
        ns[steps - 1]
    );
    let missed = ns.iter().filter(|&&x| x > 1_000_000).count();
    println!(
        "steps over the 1 ms period: {missed}; final primary error {:.2e} m",
        controller.diagnostics().primary_error
    );
    Ok(())
}
