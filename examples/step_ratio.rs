//! The controller step against the crate's own dynamics pass (`compute_all_terms`), timed in
//! the same run and interleaved: blocks of 64 dynamics passes and blocks of 64 controller steps
//! alternate, so that both see the same interference from the rest of the machine. Prints, for
//! the Panda (position only, full pose, and with torque limits and the momentum observer) and
//! the 4R arm, the per-call time of the fastest block of each (the least disturbed
//! one), of the 10th percentile and of the median, and their ratios.
//!
//!     cargo run --release --example step_ratio [-- ROUNDS [LABEL]]
//!
//! (LABEL: one case only, by the label it prints.)
//!
//! The states are those of `benches/controller.rs`: each scene's state after 0.5 s of its
//! refill variant, the tank restored to mid-range before every block of steps (64 steps at a
//! frozen state stay on the normal path). On a shared machine criterion's medians of the two
//! benchmarks, measured minutes apart, can put the ratio anywhere between 1.6 and 2.9 for the
//! same binary; the interleaved minimum varies by about 1 % between runs.

use passive_impedance::Data;
use passive_impedance::dynamics::compute_all_terms;
use passive_impedance::prelude::*;
use std::hint::black_box;
use std::time::Instant;

/// Calls per timed block.
const BLOCK: u32 = 64;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rounds: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(2000);
    let cases: [Case; 4] = [
        ("panda", "panda_variable_stiffness.ron", |_| {}),
        ("panda_full_pose", "panda_pose_push.ron", |_| {}),
        ("panda_limits_observer", "panda_variable_stiffness.ron", with_limits_and_observer),
        ("planar_4r", "paper_experiment_2.ron", |_| {}),
    ];
    let only = std::env::args().nth(2);
    if let Some(o) = &only
        && !cases.iter().any(|c| c.0 == o)
    {
        let labels: Vec<&str> = cases.iter().map(|c| c.0).collect();
        return Err(format!("no case `{o}`: the cases are {}", labels.join(", ")).into());
    }
    for (label, scene, change) in cases.into_iter().filter(|c| only.as_deref().is_none_or(|o| o == c.0)) {
        let (dynamics, step) = interleaved(scene, change, rounds.max(1))?;
        println!("{label} ({scene}), {rounds} rounds of {BLOCK} calls each:");
        for (name, at) in [("fastest block", 0.0), ("10th percentile", 0.1), ("median", 0.5)] {
            let (d, s) = (quantile(&dynamics, at), quantile(&step, at));
            println!(
                "  {name:16} compute_all_terms {:6.3} µs, controller step {:6.3} µs, ratio {:.2}",
                d * 1e6,
                s * 1e6,
                s / d
            );
        }
    }
    Ok(())
}

/// A label, its scene and the change to the scene's parameters.
type Case = (&'static str, &'static str, fn(&mut ControllerParams));

/// Per-call seconds of each block of dynamics passes and of controller steps, sorted.
fn interleaved(scene: &str, change: fn(&mut ControllerParams), rounds: usize) -> Result<(Vec<f64>, Vec<f64>), Box<dyn std::error::Error>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene);
    let loaded = Scene::load(&path)?;
    let variant = loaded.variants.iter().find(|v| v.params.tank.kappa[0] > 0.0);
    let mut params = variant.unwrap_or(&loaded.variants[0]).params.clone();
    change(&mut params);
    let controller = Controller::new(loaded.model.clone(), params.clone(), &loaded.q0)?;
    let mut sim = ReferenceSimulator::new(controller, &loaded.q0, &loaded.qd0)?;
    for _ in 0..500 {
        sim.step(1e-3)?;
    }
    let (q, qd, t) = (sim.q().as_slice().to_vec(), sim.qd().as_slice().to_vec(), sim.t());
    let mut ctrl = sim.controller().clone();
    let mut saved = ctrl.state().clone();
    saved.tank.energy = [0.5 * (params.tank.s_min + params.tank.s_max); 2];
    let mut data = Data::new(&loaded.model);
    let (mut dynamics, mut step) = (Vec::with_capacity(rounds), Vec::with_capacity(rounds));
    for _ in 0..rounds {
        let start = Instant::now();
        for _ in 0..BLOCK {
            compute_all_terms(&loaded.model, &mut data, &q, &qd)?;
            black_box(data.jacobian()[(0, 0)]);
        }
        dynamics.push(start.elapsed().as_secs_f64() / f64::from(BLOCK));
        ctrl.set_state(&saved)?;
        let start = Instant::now();
        for _ in 0..BLOCK {
            black_box(ctrl.step(t, &q, &qd, 1e-3)?.torque[0]);
        }
        step.push(start.elapsed().as_secs_f64() / f64::from(BLOCK));
    }
    dynamics.sort_by(f64::total_cmp);
    step.sort_by(f64::total_cmp);
    Ok((dynamics, step))
}

/// The Panda's URDF effort limits, a 1000 N m/s rate limit and the momentum observer, as in
/// `benches/controller.rs`.
fn with_limits_and_observer(p: &mut ControllerParams) {
    p.limits = TorqueLimits {
        effort: Some(EffortLimits::Urdf),
        rate: Some(JointValues::Uniform(1000.0)),
        settle: true,
    };
    p.observer_gain = Some(200.0);
}

/// The `at` quantile of sorted values (0: the smallest).
fn quantile(sorted: &[f64], at: f64) -> f64 {
    sorted[((at * sorted.len() as f64) as usize).min(sorted.len() - 1)]
}
