//! One ECS tick against the bare rapier step on the same world, timed in the same loop as
//! `benches/ecs.rs` does (the bare step re-applies the forces the tick left, then steps; then one
//! tick), for the Panda (`scenes/panda_push.ron`) and the 4R arm with its momentum observer
//! (`scenes/push.ron`). Prints the fastest, the 10th-percentile and the median time of each
//! (sorted apart, so the fastest tick and the fastest bare step may come from different pairs)
//! and their ratios. On a shared machine criterion's medians of the two move by tens of per cent
//! between runs; the low quantiles of the interleaved pairs move by a few.
//!
//! As in the benchmark, the world takes two physics steps per pair (the tick's forces held over
//! the bare one), so the states are those of a run at half the control rate; after the first
//! second (run untimed) the pairs go on past the scene's pushes, so most are of an arm holding
//! its posture.
//!
//!     cargo run --release --example tick_ratio [-- PAIRS]

use passive_impedance::{RapierWorld, Scene, scene_world};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let pairs: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(20_000);
    for (label, scene) in [("panda", "panda_push.ron"), ("planar_4r with observer", "push.ron")] {
        let (mut bare, mut tick) = interleaved(scene, pairs.max(1))?;
        bare.sort_by(f64::total_cmp);
        tick.sort_by(f64::total_cmp);
        println!("{label} ({scene}), {pairs} pairs:");
        for (name, at) in [("fastest", 0.0), ("10th percentile", 0.1), ("median", 0.5)] {
            let (b, t) = (quantile(&bare, at), quantile(&tick, at));
            println!(
                "  {name:16} rapier step {:7.2} µs, ECS tick {:7.2} µs, ratio {:.3}",
                b * 1e6,
                t * 1e6,
                t / b
            );
        }
    }
    Ok(())
}

/// Seconds of each bare rapier step and of each ECS tick, in pairs on the same world.
fn interleaved(scene: &str, pairs: usize) -> Result<(Vec<f64>, Vec<f64>), Box<dyn std::error::Error>> {
    let loaded = Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene))?;
    let params = loaded.variants[0].params.clone();
    let (mut world, mut schedule, _) = scene_world(&loaded, &params, &[], false)?;
    for _ in 0..1000 {
        schedule.run(&mut world); // into the pushes
    }
    let (mut bare, mut tick) = (Vec::with_capacity(pairs), Vec::with_capacity(pairs));
    for _ in 0..pairs {
        let t0 = Instant::now();
        let physics = &mut world.resource_mut::<RapierWorld>().0;
        for (_, body) in physics.bodies.iter_mut() {
            let (f, t) = (body.user_force(), body.user_torque());
            body.reset_forces(false);
            body.add_force(f, true);
            body.add_torque(t, true);
        }
        physics.step();
        let t1 = Instant::now();
        schedule.run(&mut world);
        let t2 = Instant::now();
        bare.push((t1 - t0).as_secs_f64());
        tick.push((t2 - t1).as_secs_f64());
    }
    Ok((bare, tick))
}

/// The `at` quantile of sorted samples.
fn quantile(sorted: &[f64], at: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * at).round() as usize]
}
