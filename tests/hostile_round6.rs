//! Values from code that the crate took and then carried into a run (the sixth adversarial
//! round): a held torque beyond the bound of a restored state, a person touching a planar arm
//! across its plane (rounding noise as a direction), plant states beyond the bounds the
//! controller accepts, NaN booked into the energy ledger, and a robot without masses built in
//! code. Each is now refused where it enters, with nothing changed, or (the person) handled as
//! the direction the arm cannot move along that it is.

use passive_impedance::prelude::*;
use passive_impedance::{ArmError, EnergyLedger, Inertia, PeriodWork, RapierArm, SpawnError, StateError};
use std::sync::Arc;

fn model4() -> Arc<RobotModel> {
    Arc::new(RobotModel::planar_4r())
}

fn params4() -> ControllerParams {
    ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y],
            target: vec![0.6, 0.7],
            stiffness: Stiffness::constant(100.0),
            damping: Gain::Isotropic(5.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![90f64.to_radians(), 0.0, 0.0, 0.0],
            stiffness: Stiffness::constant(20.0),
            damping: Gain::Isotropic(1.0),
            ..Default::default()
        },
        tank: TankParams {
            initial: 20.0,
            ..Default::default()
        },
        ..Default::default()
    }
}

fn q0() -> Vec<f64> {
    [135.0f64, -90.0, -45.0, -45.0].map(f64::to_radians).to_vec()
}

/// ISO/TS 15066's hand: 0.6 kg, 75 N/mm, 280 N.
fn hand() -> BodyRegion {
    BodyRegion {
        mass: 0.6,
        stiffness: 75_000.0,
        max_force: 280.0,
        max_energy: None,
    }
}

fn spec(qd0: Vec<f64>) -> ArmSpec {
    ArmSpec {
        model: model4(),
        params: params4(),
        q0: q0(),
        qd0,
        options: ArmParams::default(),
        pushes: vec![],
        reaction: FaultReaction::default(),
    }
}

/// `resume` holds `held` to the bound `set_state` holds a restored applied torque to (1e300 was
/// taken, and the next step's rate limit ramped from it: 1e300 N m inside `Ok`).
#[test]
fn resume_refuses_a_held_torque_beyond_the_state_bound() {
    let mut params = params4();
    params.limits = TorqueLimits {
        effort: None,
        rate: Some(JointValues::Uniform(1000.0)),
        settle: true,
    };
    let mut c = Controller::new(model4(), params, &q0()).unwrap();
    c.step(0.0, &q0(), &[0.0; 4], 1e-3).unwrap();
    let before = c.state().clone();
    for held in [1e300, -2e9, f64::INFINITY, f64::NAN] {
        let e = c.resume(&q0(), &[0.0; 4], &[0.0, held, 0.0, 0.0]).unwrap_err();
        assert!(
            matches!(&e, ControlError::State { reason } if reason.starts_with("held[1] = ")),
            "{held}: {e}"
        );
        assert_eq!(c.state(), &before, "{held}: the refused resume changed the state");
    }
    // At the bound it is taken, the state stays one `set_state` restores, and the step that
    // follows ramps from it at the rate limit (1000 N m/s over 1 ms: 1 N m).
    c.resume(&q0(), &[0.0; 4], &[0.0, 1e9, 0.0, 0.0]).unwrap();
    c.set_state(&c.state().clone()).unwrap();
    let tau = c.step(1e-3, &q0(), &[0.0; 4], 1e-3).unwrap().torque.clone();
    assert!((tau[1] - (1e9 - 1.0)).abs() <= 1e-6, "tau[1] = {}", tau[1]);
}

/// A person touching the planar arm from above: the contact normal is −z up to rounding, so
/// `J_pᵀu` is rounding noise. The point cannot move along u: m_R = ∞, no damper and no yield,
/// the torque is the one without the person (it had differed by up to 111 N m, along a
/// direction set by the noise).
#[test]
fn a_person_across_a_planar_arms_plane_leaves_the_torque_alone() {
    let mut params = params4();
    params.safety = Some(SafetyParams::default());
    let hand = hand();
    let mut data = Data::new(&model4());
    passive_impedance::dynamics::forward_kinematics(&model4(), &mut data, &q0(), None).unwrap();
    for body in 0..4 {
        for qd in [[1.0; 4], [-1.0; 4], [0.3, -0.7, 1.1, -0.2]] {
            let (mut with, mut without) = (
                Controller::new(model4(), params.clone(), &q0()).unwrap(),
                Controller::new(model4(), params.clone(), &q0()).unwrap(),
            );
            with.watch_people(0.03, &[(hand.clone(), ObstacleShape::Ball { radius: 0.05 })])
                .unwrap();
            let at = data.body_placement(body).unwrap().translation.vector + Vector3::new(0.0, 0.0, 0.06);
            with.set_person_motion(0, &Isometry3::translation(at.x, at.y, at.z), &Vector3::zeros())
                .unwrap();
            let a = with.step(0.0, &q0(), &qd, 1e-3).unwrap().torque.clone();
            let b = without.step(0.0, &q0(), &qd, 1e-3).unwrap().torque.clone();
            let r = with.people()[0];
            assert!(r.distance < 0.05, "body {body}: the person is {} m away, not touching", r.distance);
            assert!(
                r.normal.x.abs().max(r.normal.y.abs()) <= 1e-12,
                "body {body}: normal {:?}",
                r.normal
            );
            assert_eq!(r.effective_mass, f64::INFINITY, "body {body}, qd {qd:?}");
            assert_eq!((r.damping, r.yield_force), (0.0, 0.0), "body {body}, qd {qd:?}");
            let moved = (&a - &b).amax();
            assert!(moved <= 1e-12, "body {body}, qd {qd:?}: torque moved by {moved:e} N m");
        }
    }
}

/// The same person moved a micrometre within the plane tilts the normal by about 1e-5: a real
/// direction, however stiff, which keeps a finite effective mass, equal to an independent
/// `1/(wᵀM⁻¹w)` from the model's M and a finite-difference point Jacobian.
#[test]
fn a_slightly_tilted_contact_keeps_a_finite_effective_mass() {
    let mut params = params4();
    params.safety = Some(SafetyParams::default());
    let hand = hand();
    let model = model4();
    let mut data = Data::new(&model);
    passive_impedance::dynamics::forward_kinematics(&model, &mut data, &q0(), None).unwrap();
    let (a, b) = (
        data.body_placement(1).unwrap().translation.vector,
        data.body_placement(2).unwrap().translation.vector,
    );
    // Above the middle of link 2, moved 1 µm in the plane across the link.
    let along = (b - a).normalize();
    let across = Vector3::new(-along.y, along.x, 0.0);
    let at = 0.5 * (a + b) + across * 1e-6 + Vector3::new(0.0, 0.0, 0.06);
    let mut c = Controller::new(model.clone(), params, &q0()).unwrap();
    c.watch_people(0.03, &[(hand, ObstacleShape::Ball { radius: 0.05 })]).unwrap();
    c.set_person_motion(0, &Isometry3::translation(at.x, at.y, at.z), &Vector3::zeros())
        .unwrap();
    c.step(0.0, &q0(), &[0.3, -0.7, 1.1, -0.2], 1e-3).unwrap();
    let r = c.people()[0];
    let tilt = r.normal.x.hypot(r.normal.y);
    assert!((1e-6..1e-4).contains(&tilt), "tilt {tilt:e}");
    assert!(r.effective_mass.is_finite(), "m_R = {}", r.effective_mass);
    // Independently: w = J_pᵀu by central differences of the point fixed in its link.
    let link_pose = |q: &[f64]| {
        let mut d = Data::new(&model);
        passive_impedance::dynamics::forward_kinematics(&model, &mut d, q, None).unwrap();
        d.body_placement(r.link).unwrap()
    };
    let local = link_pose(&q0()).inverse() * nalgebra::Point3::from(r.point);
    let mut w = DVector::zeros(4);
    for k in 0..4 {
        let (mut up, mut down) = (q0(), q0());
        up[k] += 1e-6;
        down[k] -= 1e-6;
        let v = ((link_pose(&up) * local) - (link_pose(&down) * local)) / 2e-6;
        w[k] = v.dot(&r.normal);
    }
    let mut m = Data::new(&model);
    let mass = passive_impedance::dynamics::mass_matrix(&model, &mut m, &q0()).unwrap().clone();
    let want = 1.0 / (w.transpose() * mass.try_inverse().unwrap() * &w)[(0, 0)];
    let rel = (r.effective_mass - want).abs() / want;
    assert!(
        rel < 1e-3,
        "m_R = {:e}, independently {want:e} ({rel:e} relative)",
        r.effective_mass
    );
}

/// `RapierSim::add_arm` holds `qd0` to the controller's speed bound (5e3 rad/s was taken; the
/// first period faulted and q reached 1e218 in 20 periods), as the plugin's `InitialJointState`
/// check does; nothing is added.
#[test]
fn add_arm_refuses_an_initial_speed_the_controller_would_refuse() {
    let mut sim = RapierSim::new(Vector3::new(0.0, -9.81, 0.0), Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
    for qd in [5e3, -1e300] {
        let e = sim.add_arm(spec(vec![qd, 0.0, 0.0, 0.0])).unwrap_err();
        match &e {
            SpawnError::Arm(ArmError::State {
                field: "qd0",
                source: StateError::OutOfRange { index: 0, .. },
            }) => {}
            other => panic!("{qd}: {other}"),
        }
        assert!(sim.arms().is_empty(), "{qd}: an arm was added");
    }
    sim.add_arm(spec(vec![1e3, 0.0, 0.0, 0.0])).unwrap();
}

/// `RapierArm::spawn` and `set_state` take only a plant's states: positions within ±1e6 and
/// speeds within ±1e3 (1e300 was taken, and in the plugin the arm then faulted for good); a
/// refused `set_state` leaves the plant. Past its joints' limits the plant may go (the
/// controller reports that as a fault: `tests/bevy_plugin.rs`).
#[test]
fn the_rapier_plant_refuses_states_no_arm_can_be_in() {
    let mut world = passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap();
    let opts = ArmParams::default();
    let far = {
        let mut q = q0();
        q[2] = 2e6;
        q
    };
    let e = RapierArm::spawn(&mut world, model4(), &opts, &far, &[0.0; 4]).unwrap_err();
    assert!(matches!(e, ArmError::State { field: "q0", .. }), "{e}");
    let e = RapierArm::spawn(&mut world, model4(), &opts, &q0(), &[0.0, 0.0, 0.0, 1e300]).unwrap_err();
    assert!(matches!(e, ArmError::State { field: "qd0", .. }), "{e}");
    let arm = RapierArm::spawn(&mut world, model4(), &opts, &q0(), &[0.0; 4]).unwrap();
    let mut before = (vec![0.0; 4], vec![0.0; 4]);
    arm.read_state(&world, &mut before.0, &mut before.1).unwrap();
    for (q, qd, field) in [
        (vec![1e300; 4], vec![0.0; 4], "q"),
        (q0(), vec![1e300; 4], "qd"),
        (q0(), vec![0.0, -1001.0, 0.0, 0.0], "qd"),
    ] {
        let e = arm.set_state(&mut world, &q, &qd).unwrap_err();
        assert!(matches!(e, ArmError::State { field: f, .. } if f == field), "{e}");
        let mut now = (vec![0.0; 4], vec![0.0; 4]);
        arm.read_state(&world, &mut now.0, &mut now.1).unwrap();
        assert_eq!(now, before, "a refused set_state moved the plant");
    }
    let mut past_limit = q0();
    past_limit[3] = model4().joints()[3].limits.upper + 1.5;
    arm.set_state(&mut world, &past_limit, &[0.0, 1e3, 0.0, 0.0]).unwrap();
}

/// One call of `EnergyLedger::book` (record, q, held, gravity, period) and the field it names.
type Booking<'a> = (
    &'a Diagnostics,
    &'a [f64],
    &'a DVector<f64>,
    &'a DVector<f64>,
    &'a PeriodWork,
    &'a str,
);

/// `EnergyLedger::book` refuses a number that is not finite, with the books unchanged (a NaN q
/// and an infinite held torque were booked, and the engine residual stayed NaN for good).
#[test]
fn the_ledger_refuses_numbers_that_are_not_finite() {
    let d = Diagnostics::zeros(4);
    let (q, held, g) = (q0(), DVector::from_element(4, 0.5), DVector::zeros(4));
    let work = PeriodWork::default();
    let (mut ledger, mut reference) = (EnergyLedger::new(4), EnergyLedger::new(4));
    ledger.book(&d, &q, &held, &g, &work).unwrap();
    reference.book(&d, &q, &held, &g, &work).unwrap();
    let mut nan_d = Diagnostics::zeros(4);
    nan_d.kinetic_energy = f64::NAN;
    let nan_work = PeriodWork {
        contact: f64::INFINITY,
        ..Default::default()
    };
    let bad_q = [f64::NAN; 4];
    let bad_held = DVector::from_element(4, f64::INFINITY);
    let cases: [Booking; 5] = [
        (&d, &bad_q, &held, &g, &work, "q[0]"),
        (&d, &q, &bad_held, &g, &work, "held[0]"),
        (&d, &q, &held, &bad_held, &work, "gravity[0]"),
        (&nan_d, &q, &held, &g, &work, "d.kinetic_energy"),
        (&d, &q, &held, &g, &nan_work, "period.contact"),
    ];
    for (d, q, held, g, work, field) in cases {
        let e = ledger.book(d, q, held, g, work).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    }
    let mut moved = q.clone();
    moved[1] += 0.01;
    let a = ledger.book(&d, &moved, &held, &g, &work).unwrap();
    let b = reference.book(&d, &moved, &held, &g, &work).unwrap();
    assert_eq!(a, b, "a refused booking changed the books");
    assert!(a.engine_residual.is_finite());
}

/// A robot without masses built in code is refused when its controller is built, under the
/// field `robot`, as a scene file's is at load (it had been taken by `Controller::new`,
/// `ReferenceSimulator::new` and `RapierSim::add_arm`, and failed at the first step); the model
/// itself stays valid (it can be printed or inspected).
#[test]
fn a_robot_without_masses_is_refused_when_its_controller_is_built() {
    let m = RobotModel::planar_4r();
    let tip = m.tip().name.clone();
    for mass in [0.0, 1e-300] {
        let bodies = vec![Inertia::point_mass(mass, Vector3::new(0.1, 0.0, 0.0)); 4];
        let model = Arc::new(RobotModel::new("massless", m.joints().to_vec(), bodies, m.frames().to_vec(), &tip, m.gravity()).unwrap());
        let e = Controller::new(model.clone(), params4(), &q0()).unwrap_err();
        assert_eq!(e.field, "robot", "{mass}: {e}");
        assert!(e.reason.contains("cannot run at the state it starts from"), "{mass}: {e}");
        let mut sim = RapierSim::new(model.gravity(), Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
        let mut s = spec(vec![0.0; 4]);
        s.model = model.clone();
        assert!(sim.add_arm(s).is_err(), "{mass}: add_arm took it");
        assert!(sim.arms().is_empty());
    }
}

/// A lowered stiffness is applied at once even while a raise commanded with it waits for the
/// tank (one λ for the net change had frozen every lowering: the primary stayed at 100 N/m, 10
/// commanded, with the tank empty). The raise takes what the lowering releases and nothing more:
/// the controller makes no energy (S_c + S_t does not rise over the transition).
#[test]
fn a_lowering_is_applied_at_once_while_a_raise_waits_for_the_tank() {
    let mut p = params4();
    p.tank.initial = p.tank.s_min;
    let (q, qd) = (q0(), vec![0.0; 4]);
    let mut c = Controller::new(model4(), p, &q).unwrap();
    for k in 0..3 {
        c.step(k as f64 * 1e-3, &q, &qd, 1e-3).unwrap();
    }
    let before = c.diagnostics().total_energy;
    c.set_stiffness(2, StiffnessCommand::Joint(vec![200.0; 4])).unwrap();
    c.set_stiffness(1, StiffnessCommand::Translational(vec![10.0; 2])).unwrap();
    let mut storage = Vec::new();
    for k in 3..10 {
        let d = c.step(k as f64 * 1e-3, &q, &qd, 1e-3).unwrap();
        storage.push(d.total_energy);
    }
    let d = c.diagnostics();
    assert_eq!(d.primary_stiffness, 10.0, "the lowering waited: {}", d.primary_stiffness);
    assert!(
        d.null_stiffness > 20.0 && d.null_stiffness < 200.0,
        "the raise: {} (the lowering's release pays part of it, the empty tank nothing)",
        d.null_stiffness
    );
    for s in storage {
        assert!(s <= before + 1e-9, "S_o rose: {s} > {before}");
    }
    // One command lowering one axis and raising the other: the same.
    let mut p = params4();
    p.tank.initial = p.tank.s_min;
    let mut c = Controller::new(model4(), p, &q).unwrap();
    c.step(0.0, &q, &qd, 1e-3).unwrap();
    c.set_stiffness(1, StiffnessCommand::Translational(vec![10.0, 900.0])).unwrap();
    c.step(1e-3, &q, &qd, 1e-3).unwrap();
    let x = c.diagnostics().primary_stiffness;
    assert_eq!(x, 10.0, "primary_stiffness logs the first row: {x}");
}

/// `set_params` holds a streamed target's gain > 0, as `set_primary_target` does (a gain of 0
/// was taken and the stream was never reached), and refuses a new target there, which the
/// stream replaces (it had been taken and ignored).
#[test]
fn set_params_keeps_a_held_stream_reachable() {
    let (q, qd) = (q0(), vec![0.0; 4]);
    let mut c = Controller::new(model4(), params4(), &q).unwrap();
    c.step(0.0, &q, &qd, 1e-3).unwrap();
    let cmd = PoseCommand::at_rest(Vector3::new(0.5, 0.8, 0.0), UnitQuaternion::identity());
    c.set_primary_target(cmd).unwrap();
    let mut p = c.params().clone();
    p.primary.target_gain = 0.0;
    let e = c.set_params(p).unwrap_err().to_string();
    assert!(e.contains("primary.target_gain") && e.contains("streamed"), "{e}");
    let mut p = c.params().clone();
    p.primary.target = vec![0.3, 0.9];
    let e = c.set_params(p).unwrap_err().to_string();
    assert!(e.contains("primary.target") && e.contains("stream the new target"), "{e}");
    c.set_null_target(&[1.5, 0.1, 0.0, 0.0], &[0.0; 4]).unwrap();
    let mut p = c.params().clone();
    p.null_space.target_gain = 0.0;
    let e = c.set_params(p).unwrap_err().to_string();
    assert!(e.contains("null_space.target_gain"), "{e}");
    // Other edits still pass.
    let mut p = c.params().clone();
    p.primary.damping = Gain::Isotropic(6.0);
    c.set_params(p).unwrap();
}

/// `OutputWriter::new` refuses a run whose joint names do not fit its replay's model (a
/// 4-name run with the Panda's replay panicked in the replay's kinematics at the first row),
/// with nothing created.
#[test]
fn an_output_writer_refuses_joint_names_its_replay_cannot_draw() {
    let s = Scene::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/panda_three_levels.ron")).unwrap();
    let mut info = passive_impedance::run_info(&s);
    assert!(info.replay.is_some());
    info.joint_names.truncate(4);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let e = match passive_impedance::OutputWriter::new(info, &out) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("taken"),
    };
    assert!(e.contains("4 joint names") && e.contains("7 joints"), "{e}");
    assert!(!out.exists(), "the refused writer created {}", out.display());
}

/// A middle level's rows count one by one too: lowering one row of a translational level while
/// its other row and the joint posture are raised with the tank empty applies the lowering at
/// once (the level had been one term, frozen by its own raise).
#[test]
fn a_middle_levels_lowered_row_is_applied_at_once() {
    let s = Scene::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/panda_three_levels.ron")).unwrap();
    let (model, q0) = (s.model.clone(), s.q0.clone());
    let mut data = Data::new(&model);
    passive_impedance::dynamics::forward_kinematics(&model, &mut data, &q0, None).unwrap();
    let frame = model.frames().iter().position(|f| f.name == "panda_link4").unwrap();
    let at = data.frame_placement(&model, frame).unwrap().translation.vector;
    let mut p = s.variants[0].params.clone();
    p.levels = vec![TaskLevel {
        frame: Some("panda_link4".to_string()),
        coordinates: vec![Coordinate::X, Coordinate::Z],
        // 5 cm off, so that both rows' springs are stretched.
        target: vec![at.x + 0.05, at.z - 0.05],
        stiffness: Some(Stiffness::constant(200.0)),
        damping: Some(Gain::Isotropic(5.0)),
        orientation: None,
        rotational_stiffness: None,
        rotational_damping: None,
        drift_gain: 0.0,
    }];
    p.tank.initial = p.tank.s_min;
    let qd = vec![0.0; 7];
    let mut c = Controller::new(model.clone(), p, &q0).unwrap();
    c.step(0.0, &q0, &qd, 1e-3).unwrap();
    c.set_stiffness(2, StiffnessCommand::Translational(vec![10.0, 900.0])).unwrap();
    c.set_stiffness(3, StiffnessCommand::Joint(vec![200.0; 7])).unwrap();
    let before = c.diagnostics().total_energy;
    for k in 1..6 {
        let d = c.step(k as f64 * 1e-3, &q0, &qd, 1e-3).unwrap();
        assert!(d.total_energy <= before + 1e-9, "S_o rose: {} > {before}", d.total_energy);
    }
    let level = &c.diagnostics().levels[1]; // [0] is the primary task, level 1
    assert_eq!(level.stiffness, 10.0, "the lowered row waited: {}", level.stiffness);
}
