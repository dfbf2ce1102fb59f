//! One ECS tick (pushes, read state, control, apply torques, one rapier step, ledger) for the
//! 4R arm (scenes/push.ron) and the Panda (scenes/panda_push.ron), next to the bare rapier step
//! on the same world, the scene's first second through the ECS against the same run through the
//! engine without the ECS (`RapierSim`), and the simulated seconds per wall-clock second of a
//! whole run.

use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use passive_impedance::Scene;
use passive_impedance::{RapierWorld, scene_world};
use std::path::Path;

/// The scene's first variant in an ECS world; `observer`: keep the scene's momentum observer
/// (push.ron has one since the observer was added; without it the tick is the workload the
/// 1.15× budget against the bare rapier step was set for).
/// The periods of the whole-run comparison.
const PERIODS: usize = 1000;

fn world_for(scene: &str, observer: bool) -> (World, Schedule, f64) {
    let loaded = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene)).unwrap();
    let mut params = loaded.variants[0].params.clone();
    if !observer {
        params.observer_gain = None;
    }
    let (world, schedule, _) = scene_world(&loaded, &params, &[], false).unwrap();
    (world, schedule, loaded.scene.dt)
}

fn ecs(c: &mut Criterion) {
    for (label, scene, observer) in [
        ("planar_4r", "push.ron", false),
        ("planar_4r with observer", "push.ron", true),
        ("panda", "panda_push.ron", false),
    ] {
        let (mut world, mut schedule, dt) = world_for(scene, observer);
        for _ in 0..1000 {
            schedule.run(&mut world); // into the pushes
        }
        // The two are timed in the same loop, one ECS tick then one bare rapier step on the same
        // world, so both see the same states. The bare step first re-applies the forces the tick
        // left on every body (the joint torques and pushes: rapier keeps them), as the tick does,
        // so that it does the physics' whole job: a body whose forces changed is updated in the
        // step. Timed apart, the bare step would run on whatever state the ticks left. The cost:
        // the world advances two physics steps per tick (the tick's forces held over the second),
        // so the states are those of a run at half the control rate, not of the scene's run. (A
        // twin world stepped with the tick's copied forces does not follow the ticked one: it
        // drifts by 0.3 m within 50 periods, so it cannot give the scene's states either.)
        for (name, time_tick) in [("ECS tick (control + physics)", true), ("rapier world step alone", false)] {
            c.bench_function(&format!("{label}/{name}"), |b| {
                b.iter_custom(|iters| {
                    let mut spent = std::time::Duration::ZERO;
                    for _ in 0..iters {
                        let t0 = std::time::Instant::now();
                        let physics = &mut world.resource_mut::<RapierWorld>().0;
                        for (_, body) in physics.bodies.iter_mut() {
                            let (f, t) = (body.user_force(), body.user_torque());
                            body.reset_forces(false);
                            body.add_force(f, true);
                            body.add_torque(t, true);
                        }
                        physics.step();
                        let t1 = std::time::Instant::now();
                        schedule.run(&mut world);
                        spent += if time_tick { t1.elapsed() } else { t1 - t0 };
                    }
                    spent
                })
            });
        }
        // The same run through the engine without the ECS (RapierSim: read state, control,
        // apply, physics, ledger): periods 2 to PERIODS of the scene from its start, each
        // iteration on a fresh world (built, and the first period run, outside the timing: the
        // ECS builds the arm in its first tick). The plugin's systems equal the
        // plain driver period for period (tests/rapier_ecs.rs; asserted below on the end
        // state), so both run through the same states, each alone in the caches. What the ECS
        // layer adds is the tick over this; what control adds to physics is this over the bare
        // step above.
        let loaded = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene)).unwrap();
        let mut params = loaded.variants[0].params.clone();
        if !observer {
            params.observer_gain = None;
        }
        let fresh_sim = || passive_impedance::rapier_sim(&loaded, &params).unwrap();
        let (mut world, mut schedule, _) = world_for(scene, observer);
        let mut sim = fresh_sim();
        for _ in 0..PERIODS {
            sim.step();
            schedule.run(&mut world);
        }
        let mut q = world.query::<&passive_impedance::JointState>();
        let js = q.single(&world).unwrap();
        assert_eq!(
            js.q,
            sim.arms()[0].sample().q,
            "{label}: the ECS world left the driver's trajectory"
        );
        let mut g = c.benchmark_group(format!("{label}/{} periods from the start", PERIODS - 1));
        g.sample_size(20).measurement_time(std::time::Duration::from_secs(6));
        g.bench_function("ECS ticks", |b| {
            b.iter_batched(
                || {
                    let (mut world, mut schedule, _) = world_for(scene, observer);
                    schedule.run(&mut world); // the first tick builds the arm in the world
                    (world, schedule)
                },
                |(mut world, mut schedule)| {
                    for _ in 1..PERIODS {
                        schedule.run(&mut world);
                    }
                    world
                },
                BatchSize::PerIteration,
            )
        });
        g.bench_function("RapierSim periods (no ECS)", |b| {
            b.iter_batched(
                || {
                    let mut sim = fresh_sim();
                    sim.step();
                    sim
                },
                |mut sim| {
                    for _ in 1..PERIODS {
                        sim.step();
                    }
                    sim
                },
                BatchSize::PerIteration,
            )
        });
        g.finish();
        // A whole run from the start, for simulated seconds per wall second.
        let (mut world, mut schedule, _) = world_for(scene, observer);
        let ticks = 4000;
        let t0 = std::time::Instant::now();
        for _ in 0..ticks {
            schedule.run(&mut world);
        }
        let wall = t0.elapsed().as_secs_f64();
        println!(
            "{label}: {ticks} ticks of {dt} s in {wall:.3} s wall: {:.0} simulated seconds per wall second",
            ticks as f64 * dt / wall
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = ecs
}
criterion_main!(benches);
