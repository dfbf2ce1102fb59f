//! Values from code and files that passed the crate's checks and then panicked, went NaN inside
//! `Ok`, grew without bound or were dropped silently (the fifth adversarial round): records and
//! states copied across layouts, the reference engine's public `tau_ext`, long link names copied
//! into every push of a train, a world edited in code after its check, pushes shorter than the
//! period that samples them, massless links with rotational inertia, an effort limit of zero from
//! code, rotational stiffnesses beyond the gain bound and a circle on a task without position.

use passive_impedance::prelude::*;
use passive_impedance::{Interpolation, RunError, Trajectory};
use std::sync::Arc;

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

fn scene(name: &str) -> LoadedScene {
    Scene::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/").to_string() + name).unwrap()
}

fn refused(s: &LoadedScene) -> passive_impedance::FieldError {
    match simulate(s) {
        Err(RunError::Scene { source, .. }) => source,
        other => panic!("not refused as a scene: {:?}", other.map(|_| ())),
    }
}

/// The public `copy_from` of a record and of a controller state take the other's layout when it
/// differs (they panicked in nalgebra's shape assertion), and copy to the bit.
#[test]
fn records_and_states_copy_across_layouts() {
    let mut d = Diagnostics::zeros(4);
    let mut other = Diagnostics::zeros(7);
    other.torque[6] = 2.5;
    other.total_energy = 1.25;
    d.copy_from(&other);
    assert_eq!(d, other);
    let mut back = Diagnostics::zeros(7);
    back.copy_from(&Diagnostics::zeros(4));
    assert_eq!(back, Diagnostics::zeros(4));

    let mut c = Controller::new(Arc::new(RobotModel::planar_4r()), params4(), &q0()).unwrap();
    let mut s = c.state().clone();
    let mut wide = s.clone();
    wide.null_state = DVector::from_element(7, 0.5);
    wide.null_target = DVector::from_element(7, 0.25);
    wide.applied_torque = DVector::from_element(7, 1.0);
    s.copy_from(&wide);
    assert_eq!(s, wide);
    // The controller itself still refuses a state of another size, as before.
    assert!(c.set_state(&wide).is_err());
}

/// `ReferenceSimulator::observe` holds its public `tau_ext` to the bounds a step holds it to (a
/// wrong length panicked; NaN came back inside `Ok`).
#[test]
fn the_reference_engines_tau_ext_is_checked_by_observe() {
    let c = Controller::new(Arc::new(RobotModel::planar_4r()), params4(), &q0()).unwrap();
    let mut sim = ReferenceSimulator::new(c, &q0(), &[0.0; 4]).unwrap();
    sim.observe().expect("the benign state");
    sim.tau_ext = DVector::zeros(5);
    assert!(matches!(
        sim.observe(),
        Err(ControlError::Length {
            what: "tau_ext",
            got: 5,
            ..
        })
    ));
    for bad in [f64::NAN, f64::INFINITY, 1e300] {
        sim.tau_ext = DVector::zeros(4);
        sim.tau_ext[1] = bad;
        assert!(
            matches!(
                sim.observe(),
                Err(ControlError::OutOfRange {
                    what: "tau_ext",
                    index: 1,
                    ..
                })
            ),
            "tau_ext = {bad}"
        );
        assert!(sim.step(1e-3).is_err(), "step with tau_ext = {bad}");
    }
    sim.tau_ext = DVector::from_element(4, 0.5);
    assert!(sim.observe().unwrap().tau_ext.iter().all(|&x| x == 0.5));
}

/// A push train copies its link's name into each push it draws: a name longer than a frame's
/// may be is refused before anything is drawn (4 MB × 10 000 pushes had been drawn, 40 GB), and
/// a frame's name is held to the same bound in code and in URDF.
#[test]
fn long_link_names_are_refused_before_a_train_is_drawn() {
    let max = passive_impedance::limits::MAX_FRAME_NAME_CHARS;
    let mut s = scene("push_train.ron");
    let w = s.scene.engine.world_mut().unwrap();
    let train = w.random_pushes.as_mut().expect("push_train.ron draws its pushes");
    train.links = vec!["l".repeat(4_000_000)];
    let e = train.validate().unwrap_err();
    assert_eq!(e.field, "links[0]");
    train.links = vec!["l".repeat(max + 1)];
    assert!(train.validate().is_err());
    train.links = vec!["l".repeat(max)];
    train.validate().expect("a name of the largest length");
    // The runners check the world as the loader does: the train's name is not a link.
    assert!(refused(&s).field.starts_with("engine.random_pushes"));

    let long = "l".repeat(max + 1);
    let xml = format!(
        "<robot name=\"r\"><link name=\"base\"/><link name=\"{long}\"><inertial><mass value=\"1\"/>\
         <inertia ixx=\"0.01\" iyy=\"0.01\" izz=\"0.01\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\
         <joint name=\"j\" type=\"revolute\"><parent link=\"base\"/><child link=\"{long}\"/><axis xyz=\"0 0 1\"/>\
         <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>"
    );
    let e = RobotModel::from_urdf_str(&xml, &long, "long.urdf").unwrap_err().to_string();
    assert!(e.contains(&format!("1 to {max} characters")), "{e}");
}

/// A sampled plant's world changed in code after its check is held to the loader's checks by
/// the runners: substeps beyond the physics-step bound of the run, more obstacles than a scene
/// may have; `RapierSim::add_obstacle` counts too.
#[test]
fn a_world_changed_in_code_is_checked_as_a_files() {
    let base = scene("push.ron");
    let mut s = base.clone();
    s.steps = passive_impedance::limits::MAX_STEPS as usize;
    s.scene.engine.world_mut().unwrap().substeps = 100;
    assert_eq!(refused(&s).field, "engine.substeps");
    let mut s = base.clone();
    let far = Obstacle::fixed(ObstacleShape::Ball { radius: 0.01 }, [50.0, 50.0, 0.0]);
    s.scene.engine.world_mut().unwrap().obstacles = vec![far.clone(); passive_impedance::limits::MAX_OBSTACLES + 1];
    assert_eq!(refused(&s).field, "engine.obstacles");

    let timing = Timing { dt: 1e-3, substeps: 1 };
    let mut sim = RapierSim::new(Vector3::new(0.0, -9.81, 0.0), timing, 4).unwrap();
    for _ in 0..passive_impedance::limits::MAX_OBSTACLES {
        sim.add_obstacle(far.clone()).unwrap();
    }
    assert_eq!(sim.add_obstacle(far).unwrap_err().field, "obstacles");
}

/// The engines read a push's force once per control period: a push shorter than two periods is
/// refused where it meets the period (it was lost between two samples, silently), in a scene
/// file and in `RapierSim`; two periods pass.
#[test]
fn a_push_shorter_than_two_periods_is_refused() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/push.ron")).unwrap();
    let at = text.find("duration: 0.4").expect("push.ron's first push lasts 0.4 s");
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/short.ron"));
    let with = |d: &str| format!("{}duration: {d}{}", &text[..at], &text[at + "duration: 0.4".len()..]);
    let e = Scene::load_str(&with("0.0005"), path).unwrap_err().to_string();
    assert!(e.contains("shorter than two control periods"), "{e}");
    Scene::load_str(&with("0.002"), path).expect("two periods");

    let model = Arc::new(RobotModel::planar_4r());
    let timing = Timing { dt: 1e-3, substeps: 1 };
    let mut sim = RapierSim::new(Vector3::new(0.0, -9.81, 0.0), timing, 4).unwrap();
    let spec = ArmSpec {
        model,
        params: params4(),
        q0: q0(),
        qd0: vec![0.0; 4],
        options: ArmParams::default(),
        pushes: Vec::new(),
        reaction: FaultReaction::default(),
    };
    let arm = sim.add_arm(spec).unwrap();
    let push = |duration: f64| passive_impedance::ResolvedPush {
        body: 3,
        point: Vector3::zeros(),
        direction: Vector3::x(),
        peak: 10.0,
        onset: 0.01,
        duration,
        profile: PushProfile::MinimumJerk,
    };
    assert_eq!(sim.add_push(arm, push(5e-4)).unwrap_err().field, "push.duration");
    sim.add_push(arm, push(2e-3)).expect("two periods");
}

/// Massless links keep their rotational inertia (a rotor at the end of the chain): the URDF
/// loader dropped it when a body's links summed to no mass, and the model built in code kept it.
#[test]
fn a_massless_link_keeps_its_rotational_inertia() {
    let xml = "<robot name=\"r\"><link name=\"base\"/>\
        <link name=\"a\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" iyy=\"0.01\" izz=\"0.01\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\
        <link name=\"rotor\"><inertial><mass value=\"0\"/><inertia ixx=\"0.02\" iyy=\"0.02\" izz=\"0.03\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\
        <joint name=\"j1\" type=\"revolute\"><parent link=\"base\"/><child link=\"a\"/><axis xyz=\"0 0 1\"/><limit lower=\"-3\" upper=\"3\" effort=\"10\" velocity=\"1\"/></joint>\
        <joint name=\"j2\" type=\"revolute\"><parent link=\"a\"/><child link=\"rotor\"/><origin xyz=\"0.5 0 0\"/><axis xyz=\"0 0 1\"/><limit lower=\"-3\" upper=\"3\" effort=\"10\" velocity=\"1\"/></joint>\
        </robot>";
    let model = RobotModel::from_urdf_str(xml, "rotor", "rotor.urdf").unwrap();
    let mut data = Data::new(&model);
    passive_impedance::dynamics::mass_matrix(&model, &mut data, &[0.0, 0.0]).unwrap();
    // The rotor turns about z at the end of the first link: M₁₁ = izz of the rotor.
    let m11 = data.mass_matrix()[(1, 1)];
    assert!((m11 - 0.03).abs() < 1e-12, "M[1][1] = {m11}");
    let m00 = data.mass_matrix()[(0, 0)];
    assert!((m00 - (0.01 + 0.03)).abs() < 1e-12, "M[0][0] = {m00}");
}

/// A joint's velocity and effort limits are > 0 in code, as the explicit torque limits are (an
/// effort of 0 with `EffortLimits::Urdf` clamped every torque to zero; from a URDF, 0 means none).
#[test]
fn a_joint_limit_of_zero_is_refused_in_code() {
    let mut model = RobotModel::planar_4r();
    let mut joints = model.joints().to_vec();
    joints[2].limits.effort = 0.0;
    let tip = model.tip().name.clone();
    let e = RobotModel::new(
        "zero",
        joints,
        model.bodies().to_vec(),
        model.frames().to_vec(),
        &tip,
        model.gravity(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("must be > 0"), "{e}");
    model = RobotModel::planar_4r();
    assert!(model.joints().iter().all(|j| j.limits.effort > 0.0 && j.limits.velocity > 0.0));
}

/// A rotational stiffness is held to the gain bound on its largest eigenvalue, as a
/// translational one is on each axis (1e18 N m/rad had passed); its weights' message names the
/// bound.
#[test]
fn a_rotational_stiffness_beyond_the_gain_bound_is_refused() {
    let max = passive_impedance::limits::MAX_GAIN;
    let mut p = params4();
    p.primary.coordinates = vec![Coordinate::X, Coordinate::Y, Coordinate::RZ];
    p.primary.target = vec![0.6, 0.7];
    p.primary.orientation = Some([0.0, 0.0, 0.5]);
    p.primary.rotational_damping = Some(Gain::Isotropic(0.5));
    let with = |k: Stiffness| {
        let mut p = p.clone();
        p.primary.rotational_stiffness = Some(k);
        p.validate(4)
    };
    with(Stiffness::constant(5.0)).expect("a benign rotational stiffness");
    let huge = Stiffness {
        constant: Gain::Isotropic(max),
        variable: Profile::Sinusoid {
            amplitude: max,
            omega: 1.0,
            phase: 0.0,
        },
        weights: None,
    };
    let e = with(huge).unwrap_err();
    assert!(e.reason.contains("beyond the limit"), "{e}");
    let bad_weights = Stiffness {
        weights: Some(vec![2.0 * max; 3]),
        ..Stiffness::constant(1.0)
    };
    let e = with(bad_weights).unwrap_err();
    assert!(e.reason.contains("within ±"), "{e}");
}

/// A circle moves a position: on a task without position coordinates (rotations only) it is
/// refused, not ignored.
#[test]
fn a_circle_on_a_task_without_position_is_refused() {
    let circle = Trajectory::Circle {
        center: [0.5, 0.5, 0.0],
        radius: 0.1,
        normal: [0.0, 0.0, 1.0],
        period: 2.0,
        phase: 0.0,
        start: 0.0,
        ramp: 0.5,
    };
    assert_eq!(circle.validate(0, true).unwrap_err().field, "center");
    circle.validate(2, false).expect("a position task");
    let _ = Interpolation::Linear;
}

/// A streamed target with a target gain of 0 is refused (the internal target follows a streamed
/// one at that gain: it was accepted and never reached), and nothing changes; with a gain the
/// same commands are taken.
#[test]
fn streamed_targets_need_a_gain_that_moves_them() {
    let q = q0();
    let mut p = params4();
    p.primary.target_gain = 0.0;
    p.null_space.target_gain = 0.0;
    let mut c = Controller::new(Arc::new(RobotModel::planar_4r()), p, &q).unwrap();
    let command = PoseCommand {
        position: nalgebra::Vector3::new(0.5, 0.5, 0.0),
        velocity: nalgebra::Vector3::zeros(),
        orientation: nalgebra::UnitQuaternion::identity(),
        angular_velocity: nalgebra::Vector3::zeros(),
    };
    let before = c.primary_command(0.0);
    let e = c.set_primary_target(command).unwrap_err().to_string();
    assert!(e.contains("primary.target_gain"), "{e}");
    let e = c.set_null_target(&q, &[0.0; 4]).unwrap_err().to_string();
    assert!(e.contains("null_space.target_gain"), "{e}");
    let e = c.set_targets(Some(command), Some((&q, &[0.0; 4]))).unwrap_err().to_string();
    assert!(e.contains("primary.target_gain"), "{e}");
    assert_eq!(
        c.primary_command(0.0).position,
        before.position,
        "a refused command changed the target"
    );
    let mut c = Controller::new(Arc::new(RobotModel::planar_4r()), params4(), &q).unwrap();
    c.set_targets(Some(command), Some((&q, &[0.0; 4]))).expect("with a gain");
    assert_eq!(c.primary_command(0.0).position, command.position);
}

fn run_info(samples: usize) -> passive_impedance::RunInfo {
    passive_impedance::RunInfo {
        scene: "hostile".into(),
        figure: passive_impedance::FigureKind::Tracking,
        joint_names: (0..4).map(|i| format!("j{i}")).collect(),
        features: Default::default(),
        samples,
        replay: None,
    }
}

/// A variant's end takes its own summary only, and a run without a fault ends every variant it
/// began (summary.json listed a variant without a CSV and left out the one that had one); a
/// recorder told of `usize::MAX` samples reserves room for a bounded number (it asked for 10⁷
/// samples, about 10 GB, before the first).
#[test]
fn sinks_take_each_variants_own_summary() {
    use passive_impedance::{OutputWriter, Recorder, RunSink, SummaryBuilder, VariantInfo};
    let v = |name: &str| VariantInfo {
        name: name.into(),
        label: name.into(),
    };
    let summary = |name: &str| SummaryBuilder::new(name, name, false, 0.0).finish(1, 0.0, 0);
    let tmp = tempfile::tempdir().unwrap();
    let mut w = OutputWriter::new(run_info(10), tmp.path()).unwrap();
    w.begin_variant(&v("a")).unwrap();
    w.sample(&Sample::zeros(4)).unwrap();
    let e = w.end_variant(&summary("ghost")).unwrap_err();
    assert!(e.to_string().contains("'ghost' cannot end variant 'a'"), "{e}");
    let e = w.finish(None).unwrap_err();
    assert!(e.reason.contains("begun and not ended"), "{e}");

    let tmp = tempfile::tempdir().unwrap();
    let mut w = OutputWriter::new(run_info(10), tmp.path()).unwrap();
    w.begin_variant(&v("a")).unwrap();
    w.sample(&Sample::zeros(4)).unwrap();
    // A run cut short by a fault ends with its variant open: PARTIAL.
    let dir = w.finish(Some("diverged")).unwrap();
    assert!(dir.join("PARTIAL").exists());

    // A second variant begun while one is open is refused (the first's CSV was closed without
    // its summary, and the run then finished as complete).
    let tmp = tempfile::tempdir().unwrap();
    let mut w = OutputWriter::new(run_info(10), tmp.path()).unwrap();
    w.begin_variant(&v("a")).unwrap();
    assert!(w.begin_variant(&v("b")).unwrap_err().to_string().contains("'a' is still open"));
    w.end_variant(&summary("a")).unwrap();
    w.begin_variant(&v("b")).unwrap();
    w.end_variant(&summary("b")).unwrap();
    w.finish(None).expect("every variant ended");

    let mut r = Recorder::new(run_info(usize::MAX));
    r.begin_variant(&v("a")).unwrap();
    assert!(r.begin_variant(&v("b")).is_err());
    assert!(r.run.logs[0].samples.capacity() <= 1 << 16);
    r.sample(&Sample::zeros(4)).unwrap();
    assert!(r.end_variant(&summary("b")).is_err());
    r.end_variant(&summary("a")).unwrap();
}

/// A new fixed target given to `set_params` is reached through the tank (the paper's law had
/// used it at once: the spring's energy jumped unpaid, and with `debit_sampling` off was never
/// counted): the internal target starts where the old one was and moves at the target gain,
/// which must then be > 0; the stored energy does not jump.
#[test]
fn set_params_moves_a_new_target_through_the_tank() {
    let (q, qd) = (q0(), [0.0; 4]);
    let mut c = Controller::new(Arc::new(RobotModel::planar_4r()), params4(), &q).unwrap();
    for k in 0..5 {
        c.step(k as f64 * 1e-3, &q, &qd, 1e-3).unwrap();
    }
    let before = c.diagnostics().total_energy;
    let mut p = params4();
    p.primary.target[0] += 0.5;
    p.null_space.target[1] = 0.3;
    let mut frozen = p.clone();
    frozen.primary.target_gain = 0.0;
    let e = c.set_params(frozen).unwrap_err().to_string();
    assert!(e.contains("primary.target_gain"), "{e}");
    // A state set since holds other internal targets, which the paper's law ignored: the
    // general law starts from the fixed ones all the same.
    let mut set = c.state().clone();
    set.primary_target.x += 0.3;
    c.set_state(&set).unwrap();
    c.set_params(p).expect("a new target");
    assert_eq!(c.state().primary_target.x, 0.6);
    let d = c.step(5e-3, &q, &qd, 1e-3).unwrap().clone();
    // The spring's storage moves by the tank's payment only (one step of the internal target).
    assert!((d.total_energy - before).abs() < 1e-2, "S_o {before} → {}", d.total_energy);
    let x1 = c.state().primary_target;
    assert!(
        (x1.x - 0.6).abs() < 0.5 * 5.0 * 1e-3 + 1e-9 && x1.x > 0.6,
        "the internal target {x1:?}"
    );
    for k in 6..3000 {
        c.step(k as f64 * 1e-3, &q, &qd, 1e-3).unwrap();
    }
    assert!((c.state().primary_target.x - 1.1).abs() < 1e-3, "{:?}", c.state().primary_target);
}

/// A random train's shortest duration is held to two control periods before anything is drawn
/// (drawn pushes were refused or not by the luck of the seed).
#[test]
fn a_trains_shortest_push_is_held_to_two_periods() {
    let mut s = scene("push_train.ron");
    let w = s.scene.engine.world_mut().unwrap();
    let train = w.random_pushes.as_mut().unwrap();
    train.duration = (5e-4, 0.2);
    let e = refused(&s);
    assert_eq!(e.field, "engine.random_pushes.duration", "{e}");
    assert!(e.reason.contains("two control periods"), "{e}");
}
