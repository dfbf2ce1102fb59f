//! Where one ECS tick's time goes, set by set: marker systems between the plugin's ordered sets
//! time each set over 20 000 ticks of a scene (default `scenes/panda_push.ron`).
//!
//! ```text
//! cargo run --release --features bevy --example tick_breakdown [-- scenes/push.ron]
//! ```

use bevy_ecs::prelude::*;
use passive_impedance::{PassiveImpedanceSet as S, Scene, scene_world};
use std::time::{Duration, Instant};

/// The time of the last marker and the time spent in each set.
#[derive(Resource, Default)]
struct Spans {
    last: Option<Instant>,
    spent: [Duration; 9],
}

fn mark<const K: usize>(mut s: ResMut<Spans>) {
    let now = Instant::now();
    if let Some(last) = s.last {
        s.spent[K] += now - last;
    }
    s.last = Some(now);
}

const SETS: [S; 8] = [
    S::SyncBackend,
    S::ExternalForces,
    S::ReadState,
    S::Control,
    S::ApplyTorques,
    S::StepSimulation,
    S::Ledger,
    S::Writeback,
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = std::env::args().nth(1).unwrap_or_else(|| "scenes/panda_push.ron".into());
    let loaded = Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(&file))?;
    let params = loaded.variants[0].params.clone();
    let (mut world, mut schedule, _) = scene_world(&loaded, &params, &[], false)?;
    world.insert_resource(Spans::default());
    schedule.add_systems(mark::<0>.before(S::SyncBackend));
    schedule.add_systems(mark::<1>.after(S::SyncBackend).before(S::ExternalForces));
    schedule.add_systems(mark::<2>.after(S::ExternalForces).before(S::ReadState));
    schedule.add_systems(mark::<3>.after(S::ReadState).before(S::Control));
    schedule.add_systems(mark::<4>.after(S::Control).before(S::ApplyTorques));
    schedule.add_systems(mark::<5>.after(S::ApplyTorques).before(S::StepSimulation));
    schedule.add_systems(mark::<6>.after(S::StepSimulation).before(S::Ledger));
    schedule.add_systems(mark::<7>.after(S::Ledger).before(S::Writeback));
    schedule.add_systems(mark::<8>.after(S::Writeback));
    for _ in 0..1000 {
        schedule.run(&mut world);
    }
    world.resource_mut::<Spans>().spent = Default::default();
    let ticks = 20_000;
    let t0 = Instant::now();
    for _ in 0..ticks {
        world.resource_mut::<Spans>().last = None;
        schedule.run(&mut world);
    }
    let tick = t0.elapsed();
    let us = |d: Duration| d.as_secs_f64() / ticks as f64 * 1e6;
    println!("{file}: ECS tick {:.2} µs (with the markers)", us(tick));
    let spans = &world.resource::<Spans>().spent;
    for (k, set) in SETS.iter().enumerate() {
        println!("  {:<16} {:6.2} µs", format!("{set:?}"), us(spans[k + 1]));
    }
    Ok(())
}
