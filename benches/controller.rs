//! One controller step (dynamics included) and one RK4 step of the reference simulator, for the
//! 4R arm and the Panda (position-only, full-pose, moving targets), next to the M + C + g + J time of the same robot in the same run.

use criterion::{Criterion, criterion_group, criterion_main};
use passive_impedance::Data;
use passive_impedance::ReferenceSimulator;
use passive_impedance::Scene;
use passive_impedance::dynamics::*;
use passive_impedance::{ControllerParams, EffortLimits, JointValues, TorqueLimits};
use std::hint::black_box;
use std::path::Path;

fn bench_scene(c: &mut Criterion, label: &str, scene: &str) {
    bench_scene_with(c, label, scene, |_| {});
}

fn bench_scene_with(c: &mut Criterion, label: &str, scene: &str, change: impl Fn(&mut ControllerParams)) {
    let loaded = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene)).unwrap();
    // A variant with refill, so that the tank-limited step below can be provoked.
    let mut params = loaded
        .variants
        .iter()
        .find(|v| v.params.tank.kappa[0] > 0.0)
        .unwrap()
        .params
        .clone();
    change(&mut params);
    let model = loaded.model.clone();
    let mut g = c.benchmark_group(label);
    // The state visited by the scene after 0.5 s (a generic, moving state).
    let controller = passive_impedance::Controller::new(model.clone(), params.clone(), &loaded.q0).unwrap();
    let mut sim = ReferenceSimulator::new(controller, &loaded.q0, &loaded.qd0).unwrap();
    for _ in 0..500 {
        sim.step(1e-3).unwrap();
    }
    let (q, qd) = (sim.q().as_slice().to_vec(), sim.qd().as_slice().to_vec());
    let mut data = Data::new(&model);
    g.bench_function("M + C + g + J (separate calls)", |b| {
        b.iter(|| {
            black_box(mass_matrix(&model, &mut data, &q).unwrap()[(0, 0)]);
            black_box(coriolis_matrix(&model, &mut data, &q, &qd).unwrap()[(0, 0)]);
            black_box(gravity_torque(&model, &mut data, &q).unwrap()[0]);
            black_box(jacobian(&model, &mut data, &q).unwrap()[(0, 0)]);
        })
    });
    g.bench_function("M + C + g + J (compute_all_terms)", |b| {
        b.iter(|| {
            compute_all_terms(&model, &mut data, &q, &qd).unwrap();
            black_box(data.jacobian()[(0, 0)]);
        })
    });
    // The controller step at the scene's state after 0.5 s. The state is restored every 64
    // steps (its checked restore is not part of a step): stepping again and again at a frozen
    // (q, q̇) would drain the tank, and every step would then take the limited path (two
    // evaluations), benchmarked separately below.
    let mut ctrl = sim.controller().clone();
    let mut saved = ctrl.state().clone();
    saved.tank.energy = [0.5 * (params.tank.s_min + params.tank.s_max); 2];
    let t = sim.t();
    g.bench_function("controller step", |b| {
        b.iter_custom(|iters| {
            let start = std::time::Instant::now();
            for i in 0..iters {
                if i % 64 == 0 {
                    ctrl.set_state(&saved).unwrap();
                }
                black_box(ctrl.step(t, &q, &qd, 1e-3).unwrap().torque[0]);
            }
            start.elapsed()
        })
    });
    // 64 steps from the restored state stay on the normal path (the tank far from its bounds).
    ctrl.set_state(&saved).unwrap();
    for _ in 0..64 {
        ctrl.step(t, &q, &qd, 1e-3).unwrap();
    }
    assert!(
        (ctrl.state().tank.energy[0] - saved.tank.energy[0]).abs() < 0.25 * (params.tank.s_max - params.tank.s_min),
        "64 steps at the frozen state should stay away from the tank's bounds"
    );
    // Worst case: a nearly full tank with refill, so the step must cap the refill at S_max and
    // evaluates twice.
    let mut limited = ctrl.clone();
    let mut low = saved.clone();
    low.tank.energy = [params.tank.s_max - 1e-9; 2];
    g.bench_function("controller step, tank-limited (worst case)", |b| {
        b.iter(|| {
            limited.set_state(&low).unwrap();
            black_box(limited.step(t, &q, &qd, 1e-3).unwrap().torque[0]);
        })
    });
    limited.set_state(&low).unwrap();
    limited.step(t, &q, &qd, 1e-3).unwrap();
    assert!(limited.state().tank.energy[0] <= params.tank.s_max);
    ctrl.set_state(&saved).unwrap();
    let before = ctrl.state().tank.energy[0];
    ctrl.step(t, &q, &qd, 1e-3).unwrap();
    assert!(
        (ctrl.state().tank.energy[0] - before).abs() < 1.0,
        "the normal step should not be near a bound"
    );
    g.bench_function("RK4 step (4 controller evaluations)", |b| {
        b.iter(|| black_box(sim.step(1e-3).unwrap().control.total_energy));
    });
    g.finish();
}

fn controller(c: &mut Criterion) {
    bench_scene(c, "planar_4r", "paper_experiment_2.ron");
    bench_scene(c, "panda", "panda_variable_stiffness.ron");
    // Full pose (six rows, a varying rotational stiffness) against the position-only Panda above
    // (issue 9: within 1.5x), and the 4R arm tracking a circle with a moving posture.
    bench_scene(c, "panda_full_pose", "panda_pose_push.ron");
    bench_scene(c, "planar_4r_moving_targets", "tracking_circle.ron");
    // Issue 17: three levels (tip position, tip orientation, posture; varying stiffness on every
    // level) against the full-pose two-level step above (within 1.5x).
    bench_scene(c, "panda_three_levels", "panda_three_levels.ron");
    // Issue 10: the position-only Panda above with its URDF effort limits, the 1000 N m/s rate
    // limit and the momentum observer (within 1.3x).
    bench_scene_with(c, "panda_limits_observer", "panda_variable_stiffness.ron", |p| {
        p.limits = TorqueLimits {
            effort: Some(EffortLimits::Urdf),
            rate: Some(JointValues::Uniform(1000.0)),
            settle: true,
        };
        p.observer_gain = Some(200.0);
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(4));
    targets = controller
}
criterion_main!(benches);
