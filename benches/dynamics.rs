//! Dynamics kernels (M, C, g, J and all four) for the 4R arm, the Panda, a UR5-sized arm and a
//! 12-joint chain, the same set that
//! `../shared/bench/pinocchio-bench` times for Pinocchio: 64 random states cycled, as there.

use criterion::{Criterion, criterion_group, criterion_main};
use passive_impedance::dynamics::*;
use passive_impedance::{Data, RobotModel};
use std::hint::black_box;

fn states(n: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    // A small deterministic LCG: uniform in [-1, 1] like Pinocchio's randomConfiguration(-1, 1).
    let mut s = 0x2545F4914F6CDD1Du64;
    let mut r = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..64)
        .map(|_| ((0..n).map(|_| r()).collect(), (0..n).map(|_| r()).collect()))
        .collect()
}

fn bench_robot(c: &mut Criterion, label: &str, model: &RobotModel) {
    let mut data = Data::new(model);
    let xs = states(model.nq());
    let mut g = c.benchmark_group(label);
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & 63;
        i
    };
    g.bench_function("M (crba)", |b| {
        b.iter(|| black_box(mass_matrix(model, &mut data, &xs[next()].0).unwrap()[(0, 0)]))
    });
    g.bench_function("C (coriolis matrix)", |b| {
        b.iter(|| {
            let k = next();
            black_box(coriolis_matrix(model, &mut data, &xs[k].0, &xs[k].1).unwrap()[(0, 0)])
        })
    });
    g.bench_function("C qd + g (rnea)", |b| {
        b.iter(|| {
            let k = next();
            black_box(nonlinear_effects(model, &mut data, &xs[k].0, &xs[k].1).unwrap()[0])
        })
    });
    g.bench_function("g (gravity)", |b| {
        b.iter(|| black_box(gravity_torque(model, &mut data, &xs[next()].0).unwrap()[0]))
    });
    g.bench_function("J (tip jacobian)", |b| {
        b.iter(|| black_box(jacobian(model, &mut data, &xs[next()].0).unwrap()[(0, 0)]))
    });
    g.bench_function("M + C + g + J (separate calls)", |b| {
        b.iter(|| {
            let k = next();
            let (q, qd) = (&xs[k].0, &xs[k].1);
            black_box(mass_matrix(model, &mut data, q).unwrap()[(0, 0)]);
            black_box(coriolis_matrix(model, &mut data, q, qd).unwrap()[(0, 0)]);
            black_box(gravity_torque(model, &mut data, q).unwrap()[0]);
            black_box(jacobian(model, &mut data, q).unwrap()[(0, 0)]);
        })
    });
    g.bench_function("M + C + g + J (compute_all_terms)", |b| {
        b.iter(|| {
            let k = next();
            compute_all_terms(model, &mut data, &xs[k].0, &xs[k].1).unwrap();
            black_box(data.jacobian()[(0, 0)]);
        })
    });
    g.finish();
}

fn dynamics(c: &mut Criterion) {
    bench_robot(c, "planar_4r", &RobotModel::planar_4r());
    let robot = |file: &str, tip: &str| RobotModel::from_urdf_file(format!("{}/robots/{file}", env!("CARGO_MANIFEST_DIR")), tip).unwrap();
    bench_robot(c, "panda", &robot("panda_arm.urdf", "panda_hand_tcp"));
    // The sizes of issue 20: a UR5-sized arm and a 12-joint chain (with an oblique axis), against
    // `pinocchio-bench robots/ur5_sized.urdf tool0` and `pinocchio-bench robots/chain_12.urdf tip`.
    bench_robot(c, "ur5_sized", &robot("ur5_sized.urdf", "tool0"));
    bench_robot(c, "chain_12", &robot("chain_12.urdf", "tip"));
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = dynamics
}
criterion_main!(benches);
