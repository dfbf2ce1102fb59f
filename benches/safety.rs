//! The safety layer's cost per period (issue 18): the Panda's controller step without people,
//! with a hand watched far away (the distance queries and the effective mass only), and with the
//! hand within the band (every near link's query, effective mass, damper and yield).

use criterion::{Criterion, criterion_group, criterion_main};
use passive_impedance::prelude::*;
use std::hint::black_box;
use std::path::Path;

fn bench_safety(c: &mut Criterion) {
    let loaded = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_human_hand.ron")).unwrap();
    let params = loaded.variants[0].params.clone();
    let mut sim = passive_impedance::rapier_sim(&loaded, &params).unwrap();
    // Run to the first period with the hand within the band and the damper on.
    while sim.arms()[0].sample().people[0].control.damping == 0.0 {
        sim.step();
        assert!(sim.t() < loaded.scene.duration, "the hand never comes near");
    }
    let s = sim.arms()[0].sample().clone();
    let (q, qd, t) = (s.q.as_slice().to_vec(), s.qd.as_slice().to_vec(), s.t());
    let (p, v) = sim.humans()[0].motion(sim.world());
    let region = loaded.scene.engine.world().unwrap().humans[0].region.clone();
    let shape = loaded.scene.engine.world().unwrap().humans[0].shape.clone();
    let state = sim.arms()[0].controller().state().clone();
    let mut g = c.benchmark_group("panda safety layer");
    let mut step = |label: &str, person: Option<Vector3<f64>>| {
        let mut ctrl = sim.arms()[0].controller().clone();
        ctrl.watch_people(0.03, &[]).unwrap();
        if let Some(at) = person {
            ctrl.watch_people(0.03, &[(region.clone(), shape.clone())]).unwrap();
            ctrl.set_person_motion(0, &Isometry3::translation(at.x, at.y, at.z), &v).unwrap();
        }
        g.bench_function(label, |b| {
            b.iter(|| {
                ctrl.set_state(&state).unwrap();
                black_box(ctrl.step(t, &q, &qd, 1e-3).unwrap().torque[0]);
            })
        });
    };
    step("controller step, no people", None);
    step("controller step, hand 3 m away", Some(Vector3::new(3.0, 3.0, 0.5)));
    step("controller step, hand within the band", Some(p));
    g.finish();
}

criterion_group!(benches, bench_safety);
criterion_main!(benches);
