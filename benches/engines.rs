//! One control period of the same scene on the three engines, in one run: the reference RK4
//! step (the controller inside every stage), the rapier step and the MuJoCo step (each: read
//! state, control, apply, one physics step, ledger), for the planar 4R arm (scenes/push.ron) and
//! the Panda (scenes/panda_push.ron). Needs the `mujoco` feature:
//!
//!     bash scripts/install-mujoco.sh && cargo bench --features mujoco --bench engines

use criterion::{Criterion, criterion_group, criterion_main};
use passive_impedance::{Controller, EngineKind, LoadedScene, ReferenceSimulator, Scene, mujoco_sim, rapier_sim};
use std::path::Path;

fn scene(name: &str, kind: EngineKind) -> LoadedScene {
    let mut s = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap();
    // The reference engine has no world: the pushes stay on the sampled engines only.
    if kind == EngineKind::Reference
        && let Some(w) = s.scene.engine.world_mut()
    {
        w.pushes.clear();
        w.random_pushes = None;
        s.pushes.clear();
    }
    s.on_engine(kind).unwrap()
}

fn engines(c: &mut Criterion) {
    for (label, file) in [("planar_4r", "push.ron"), ("panda", "panda_push.ron")] {
        let r = scene(file, EngineKind::Reference);
        let params = r.variants[0].params.clone();
        let controller = Controller::new(r.model.clone(), params.clone(), &r.q0).unwrap();
        let mut reference = ReferenceSimulator::new(controller, &r.q0, &r.qd0).unwrap();
        let dt = r.scene.dt;
        c.bench_function(&format!("{label}/reference RK4 step"), |b| {
            b.iter(|| reference.step(dt).map(|_| ()).unwrap())
        });
        let s = scene(file, EngineKind::Rapier);
        let mut rapier = rapier_sim(&s, &params).unwrap();
        c.bench_function(&format!("{label}/rapier step"), |b| b.iter(|| rapier.step()));
        let s = scene(file, EngineKind::Mujoco);
        let mut mujoco = mujoco_sim(&s, &params).unwrap();
        c.bench_function(&format!("{label}/MuJoCo step"), |b| b.iter(|| mujoco.step()));
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = engines
}
criterion_main!(benches);
