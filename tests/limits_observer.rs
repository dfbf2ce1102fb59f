//! Issue 10: torque and torque-rate limits inside the tank's books, the momentum observer of the
//! external joint torque, and the ledger a real robot can keep from it.
//!
//! - saturation.ron (reference engine): with the limits' energy settled through the tank, S_o
//!   never rises over any interval (no unpaid energy); clipping alone makes energy; the tank's
//!   difference between the two is exactly the energy the limits moved; the limits hold.
//! - panda_limits_push.ron (rapier): the same on the sampled plant, against the engine's own
//!   residual.
//! - The observer against the true external torque passed through the same first-order filter
//!   (push.ron, contact_wall.ron), its step response on the reference engine, and the ledger
//!   kept from its estimate.
//! - A detected collision switches the arm to its braking reaction and the run goes on.

use passive_impedance::Sample;
use passive_impedance::max_rise;
use passive_impedance::simulate;
use passive_impedance::{CollisionDetection, FaultReaction};
use passive_impedance::{LoadedScene, Scene};
use std::path::Path;

fn shipped(name: &str) -> LoadedScene {
    Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

fn limited(s: &Sample) -> bool {
    s.control.torque != s.control.law_torque
}

/// The applied torque stays within the effort limits and moves by at most rate·dt per period.
fn assert_within_limits(samples: &[Sample], effort: &[f64], rate: &[f64], dt: f64, what: &str) {
    for w in samples.windows(2) {
        for i in 0..effort.len() {
            let (a, b) = (w[0].control.torque[i], w[1].control.torque[i]);
            assert!(
                b.abs() <= effort[i] + 1e-12,
                "{what}: |τ_a| = {b} > {} at t = {}",
                effort[i],
                w[1].t()
            );
            assert!(
                (b - a).abs() <= rate[i] * dt + 1e-9,
                "{what}: τ_a moved by {} in one period at t = {}",
                b - a,
                w[1].t()
            );
        }
    }
}

#[test]
fn saturation_settled_is_passive_and_clipping_alone_is_not() {
    let scene = shipped("saturation.ron");
    let run = simulate(&scene).unwrap();
    let settled = &run.variant("settled").unwrap().samples;
    let unsettled = &run.variant("unsettled").unwrap().samples;
    let active = settled.iter().filter(|s| limited(s)).count() as f64 / settled.len() as f64;
    let made = max_rise(settled.iter().map(|s| s.ledger.energy_residual));
    let made_clipping = max_rise(unsettled.iter().map(|s| s.ledger.energy_residual));
    let last = settled.last().unwrap();
    eprintln!(
        "saturation.ron: limits active in {:.0} % of the periods; settled makes {made:.2e} J (unpaid {:.1e} J), clipping alone {made_clipping:.1} J; the limits moved {:.1} J",
        100.0 * active,
        last.control.unpaid_energy,
        last.control.saturation_energy
    );
    assert!(active > 0.2, "the limits are active in only {:.0} % of the run", 100.0 * active);
    assert!(made <= 1e-9 && last.control.unpaid_energy == 0.0);
    assert!(made_clipping > 1.0);
    // The settlement changes only the books (the tank never runs low here): the same motion,
    // and the tanks differ by exactly the energy the limits moved.
    for (a, b) in settled.iter().zip(unsettled) {
        assert_eq!(a.q, b.q);
        let moved = a.control.saturation_energy;
        assert!((b.control.tank_energy - a.control.tank_energy - moved).abs() < 1e-9 * (1.0 + moved.abs()));
    }
    // ∫ q̇ᵀ(τ_a − τ_law) dt by the trapezoid over the samples, against the books (RK4 stages).
    let power = |s: &Sample| s.qd.dot(&(&s.control.torque - &s.control.law_torque));
    let trapezoid: f64 = settled
        .windows(2)
        .map(|w| 0.5 * scene.scene.dt * (power(&w[0]) + power(&w[1])))
        .sum();
    assert!((trapezoid - last.control.saturation_energy).abs() < 0.02 * last.control.saturation_energy.abs());
    let params = &scene.variant("settled").unwrap().params;
    let passive_impedance::EffortLimits::PerJoint(effort) = params.limits.effort.clone().unwrap() else {
        panic!()
    };
    assert_within_limits(settled, &effort, &[2000.0; 4], scene.scene.dt, "saturation");
}

#[test]
fn panda_limits_push_settles_on_the_sampled_plant() {
    let scene = shipped("panda_limits_push.ron");
    let run = simulate(&scene).unwrap();
    let settled = run.variant("settled").unwrap();
    let unsettled = run.variant("unsettled").unwrap();
    let (s, u) = (&settled.summary, &unsettled.summary);
    let periods = settled.samples.iter().filter(|s| limited(s)).count();
    eprintln!(
        "panda_limits_push.ron: limits active in {periods} periods; settled makes {:.1e} J (engine {:.1e} J, controller {:.1e} J), clipping alone {:.2} J (controller {:.2} J); the limits moved {:.2} J",
        s.max_residual_window,
        s.max_engine_residual_window,
        s.max_controller_residual_window,
        u.max_residual_window,
        u.max_controller_residual_window,
        settled.samples.last().unwrap().control.saturation_energy
    );
    assert!(periods > 20);
    assert!(s.max_residual_window <= s.max_engine_residual_window + s.unpaid_energy + 1e-9);
    assert!(s.max_controller_residual_window <= s.unpaid_energy + 1e-9);
    assert!(u.max_controller_residual_window > 0.5);
    let effort: Vec<f64> = scene.model.joints().iter().map(|j| j.limits.effort).collect();
    assert_eq!(effort, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    assert_within_limits(&settled.samples, &effort, &[1000.0; 7], scene.scene.dt, "panda_limits_push");
}

/// The true external torque of each period through the observer's own discrete filter:
/// `f_k (1 + K h/2) = f_{k−1} (1 − K h/2) + K h τ_ext,k−1` (the period k−1 → k).
fn filtered_truth(samples: &[Sample], k: f64, h: f64, joint: usize) -> Vec<f64> {
    let mut f = vec![0.0; samples.len()];
    for i in 1..samples.len() {
        f[i] = (f[i - 1] * (1.0 - 0.5 * k * h) + k * h * samples[i - 1].tau_ext[joint]) / (1.0 + 0.5 * k * h);
    }
    f
}

#[test]
fn the_observer_matches_the_filtered_truth_within_two_percent() {
    for name in ["push.ron", "contact_wall.ron"] {
        let scene = shipped(name);
        let run = simulate(&scene).unwrap();
        for v in &run.logs {
            let k = scene.variant(&v.name).unwrap().params.observer_gain.unwrap();
            let peak = v.samples.iter().flat_map(|s| s.tau_ext.iter().map(|x| x.abs())).fold(0.0, f64::max);
            let mut worst: f64 = 0.0;
            for j in 0..scene.model.nq() {
                let f = filtered_truth(&v.samples, k, scene.scene.dt, j);
                let sq: f64 = v
                    .samples
                    .iter()
                    .zip(&f)
                    .map(|(s, f)| (s.control.external_torque_estimate[j] - f).powi(2))
                    .sum();
                worst = worst.max((sq / v.samples.len() as f64).sqrt());
            }
            eprintln!(
                "{name}/{}: observer RMS error {worst:.4} N m (worst joint), peak external torque {peak:.1} N m: {:.3} %",
                v.name,
                100.0 * worst / peak
            );
            assert!(peak > 1.0 && worst <= 0.02 * peak, "{name}/{}", v.name);
        }
    }
}

#[test]
fn the_ledger_from_the_estimate_stays_within_the_engine_residual_plus_the_estimation_error() {
    for name in ["push.ron", "contact_wall.ron"] {
        let run = simulate(&shipped(name)).unwrap();
        for v in run.logs.iter().filter(|v| v.summary.tank_enabled) {
            let made = max_rise(v.samples.iter().map(|s| s.ledger.energy_residual_estimate));
            let engine = v.summary.max_engine_residual_window;
            let error = max_rise(
                v.samples
                    .iter()
                    .map(|s| s.ledger.external_work_push + s.ledger.external_work_contact - s.ledger.external_work_estimate),
            );
            eprintln!(
                "{name}/{}: from the estimate {made:.2e} J made over any interval; engine {engine:.2e} J; estimation error of the port work {error:.2e} J",
                v.name
            );
            assert!(made <= engine + error + v.summary.unpaid_energy + 1e-9);
            assert_eq!(v.summary.max_residual_estimate_window, Some(made));
        }
    }
}

/// Reference engine, a constant external torque from t = 0: the estimate is the Tustin filter of
/// the step, r_k = τ (1 − a^k), a = (1 − K h/2)/(1 + K h/2), while the arm moves under it.
#[test]
fn the_observer_step_response_is_the_first_order_filter() {
    let scene = shipped("paper_experiment_2.ron");
    let mut params = scene.variant("2c").unwrap().params.clone();
    let (k, h) = (20.0, 1e-3);
    params.observer_gain = Some(k);
    let controller = passive_impedance::Controller::new(scene.model.clone(), params, &scene.q0).unwrap();
    let mut sim = passive_impedance::ReferenceSimulator::new(controller, &scene.q0, &scene.qd0).unwrap();
    let tau = [1.5, -0.8, 0.6, 0.3];
    sim.tau_ext.copy_from_slice(&tau);
    let a = (1.0 - 0.5 * k * h) / (1.0 + 0.5 * k * h);
    let mut worst: f64 = 0.0;
    for step in 0..500 {
        let s = sim.step(h).unwrap();
        for (r, t) in s.control.external_torque_estimate.iter().zip(tau) {
            worst = worst.max((r - t * (1.0 - a.powi(step))).abs());
        }
    }
    eprintln!("observer step response: largest difference from the Tustin filter {worst:.2e} N m");
    assert!(worst < 2e-4 * 1.5, "{worst}");
}

#[test]
fn a_detected_collision_brakes_the_arm_and_the_run_goes_on() {
    let mut scene = shipped("push.ron");
    for v in &mut scene.variants {
        v.params.collision = Some(CollisionDetection {
            threshold: 5.0,
            reaction: Some(FaultReaction::Brake { damping: 0.5 }),
        });
    }
    let run = simulate(&scene).unwrap();
    let v = run.variant("refill").unwrap();
    let at = v.summary.collision_at.expect("the first push is detected");
    eprintln!("collision detected at t = {at} s (the first push starts at 1.0 s)");
    assert!((1.0..1.2).contains(&at), "{at}");
    let after: Vec<_> = v.samples.iter().filter(|s| s.t() > at + 0.01).collect();
    assert!(
        !after.is_empty() && after.iter().all(|s| s.fault),
        "the arm is under its reaction after the collision"
    );
    assert_eq!(v.samples.len(), scene.steps);
    // The braking reaction is passive on the kinetic energy: the ledger does not climb.
    assert!(v.summary.max_controller_residual_window <= 1e-9 + v.summary.unpaid_energy);
}

/// A brake of any damping stops the arm: the Panda's wrist is light, so with the damper held
/// over the period (`−D q̇`) 30 N m s/rad already diverged (h·D·λ_max(M⁻¹) > 2), and 1e5 in a
/// few periods. Discretised implicitly, every damping brakes the arm after the collision: the
/// run completes, the kinetic energy falls, and the stronger brake holds the arm stiller.
#[test]
fn a_brake_of_any_damping_stops_the_panda() {
    let mut rest = Vec::new();
    for damping in [0.5, 30.0, 1e3, 1e5, passive_impedance::limits::MAX_GAIN] {
        let mut scene = shipped("panda_limits_push.ron");
        scene.variants.truncate(1);
        scene.steps = 1800;
        for v in &mut scene.variants {
            v.params.collision = Some(CollisionDetection {
                threshold: 15.0,
                reaction: Some(FaultReaction::Brake { damping }),
            });
        }
        let run = simulate(&scene).unwrap_or_else(|e| panic!("D = {damping}: {e}"));
        let v = &run.logs[0];
        let at = v.summary.collision_at.expect("a push is detected");
        let after: Vec<&Sample> = v.samples.iter().filter(|s| s.t() > at + 0.05).collect();
        assert!(
            after.len() > 200 && after.iter().all(|s| s.fault),
            "D = {damping}: braking after {at} s"
        );
        let mut data = passive_impedance::Data::new(&scene.model);
        let ke: Vec<f64> = after
            .iter()
            .map(|s| passive_impedance::dynamics::kinetic_energy(&scene.model, &mut data, s.q.as_slice(), s.qd.as_slice()).unwrap())
            .collect();
        assert!(ke.iter().all(|k| k.is_finite()), "D = {damping}: kinetic energy not finite");
        let (first, last) = (ke[0], ke[ke.len() - 1]);
        eprintln!("D = {damping:e} N m s/rad: kinetic energy {first:.3e} J → {last:.3e} J after the brake");
        assert!(last < 0.5 * first.max(1e-6) + 1e-9, "D = {damping}: {first} → {last}");
        rest.push(last);
    }
    assert!(rest[3] <= rest[0], "the strong brake holds the arm less still: {rest:?}");
}

/// `Controller::resume` at a state the arm reached without the controller: refused with nothing
/// changed for a bad torque or state; accepted, the next step starts with both springs at rest
/// (the internal targets at the tip and at q) and the middle levels' springs as they were (their
/// internal states held), books no sampling debit for the gap, and its observer reads no
/// collision from the momentum the arm gained meanwhile. The 4R arm of push.ron and the Panda of
/// panda_three_levels.ron (a third level on its elbow).
#[test]
fn resume_starts_the_springs_at_rest_and_books_nothing_for_the_gap() {
    for (name, offset) in [("push.ron", 0.3), ("panda_three_levels.ron", 0.15)] {
        let scene = shipped(name);
        let mut params = scene.variants[0].params.clone();
        params.observer_gain = Some(50.0);
        let mut c = passive_impedance::Controller::new(scene.model.clone(), params, &scene.q0).unwrap();
        let (dt, n) = (scene.scene.dt, scene.q0.len());
        let (q0, qd0) = (scene.q0.clone(), vec![0.0; n]);
        for k in 0..10 {
            c.step(k as f64 * dt, &q0, &qd0, dt).unwrap();
        }
        let levels_before = c.diagnostics().level_spring_energy;
        let saved = c.state().clone();
        // The arm moved away and gained speed while the controller did not run.
        let q: Vec<f64> = q0.iter().map(|x| x + offset).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.5 - 0.15 * i as f64).collect();
        let mut far = q.clone();
        far[0] = 99.0;
        for (held, q, what) in [
            (vec![0.0; n - 1], q.clone(), "a torque of n − 1 entries"),
            (
                (0..n).map(|i| if i == 1 { f64::NAN } else { 0.0 }).collect(),
                q.clone(),
                "a NaN torque",
            ),
            (vec![0.0; n], far, "q beyond the joint limits"),
        ] {
            assert!(c.resume(&q, &qd, &held).is_err(), "{name}: {what} was accepted");
            assert_eq!(c.state().null_state, saved.null_state, "{name}: {what}: the state changed");
            assert_eq!(c.state().applied_torque, saved.applied_torque, "{name}: {what}: the state changed");
        }
        let held: Vec<f64> = (0..n).map(|i| 0.5 * i as f64 - 1.0).collect();
        c.resume(&q, &qd, &held).unwrap();
        assert_eq!(c.state().applied_torque.as_slice(), held.as_slice());
        let d = c.step(1.0, &q, &qd, dt).unwrap();
        eprintln!(
            "{name}: resumed {offset} rad away: spring energies {:.1e} J, {:.1e} J, levels {:.3e} J (before {:.3e} J), debit {:.1e} J, ‖r‖ {:.1e} N m",
            d.primary_spring_energy,
            d.null_spring_energy,
            d.level_spring_energy,
            levels_before,
            d.sampling_debit,
            d.external_torque_estimate.norm()
        );
        assert!(
            d.primary_spring_energy.abs() < 1e-12 && d.null_spring_energy.abs() < 1e-12,
            "{name}"
        );
        assert!(
            (d.level_spring_energy - levels_before).abs() <= 1e-9 * (1.0 + levels_before),
            "{name}: the middle levels' springs moved"
        );
        assert_eq!(d.sampling_debit, 0.0, "{name}");
        assert!(d.external_torque_estimate.norm() < 1e-9, "{name}: {}", d.external_torque_estimate);
        assert!(c.state().unpaid_energy <= saved.unpaid_energy, "{name}");
    }
}
