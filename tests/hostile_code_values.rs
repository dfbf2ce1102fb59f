//! Values from code that each pass a field's own check but together ask for the impossible, or
//! that a check let through (the fourth adversarial round): waypoint segments faster than a
//! streamed target may be, waypoint times 1 ms apart in decimal, a contact torque over a step
//! that is not one, and a body region whose derived energy limit is beyond the bound a given one
//! is held to.

use passive_impedance::prelude::*;
use passive_impedance::{EngineKind, Interpolation, JointTrajectory, JointWaypoint, RunError, Trajectory, Waypoint};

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

fn two_points(how: Interpolation, gap: f64, from: [f64; 2], to: [f64; 2]) -> Trajectory {
    Trajectory::Waypoints {
        interpolation: how,
        points: vec![
            Waypoint {
                t: 0.01,
                position: from.to_vec(),
                rpy: None,
            },
            Waypoint {
                t: 0.01 + gap,
                position: to.to_vec(),
                rpy: None,
            },
        ],
    }
}

fn with_trajectory(t: Trajectory) -> Result<Controller, FieldError> {
    let mut p = params4();
    p.primary.trajectory = Some(t);
    Controller::new(Arc::new(RobotModel::planar_4r()), p, &q0())
}

/// A segment's peak speed is its distance over its duration times the profile's largest
/// `ds/dτ` (1 for a line, 1.875 for minimum jerk), and it is held to `MAX_TARGET_SPEED` as a
/// streamed target is: 2000 m in 1 ms (2.8e6 m/s, which made the tank-on reference engine's
/// S_o rise by 0.44 J in one step) is refused, and so are the segments just beyond the bound.
#[test]
fn waypoint_segments_are_held_to_the_streamed_target_speed() {
    let max = passive_impedance::limits::MAX_TARGET_SPEED;
    let err = with_trajectory(two_points(Interpolation::Linear, 1e-3, [-1000.0, -1000.0], [1000.0, 1000.0])).unwrap_err();
    assert!(err.to_string().contains("points[1].position"), "{err}");
    // Just inside and just outside, for both profiles (along x only, so the distance is exact).
    for (how, peak) in [(Interpolation::Linear, 1.0), (Interpolation::MinimumJerk, 1.875)] {
        let edge = max * 1e-2 / peak; // the distance that reaches the bound over 10 ms
        let inside = with_trajectory(two_points(how, 1e-2, [0.6, 0.7], [0.6 + 0.999 * edge, 0.7]));
        assert!(inside.is_ok(), "{how:?}: {:?}", inside.err());
        let outside = with_trajectory(two_points(how, 1e-2, [0.6, 0.7], [0.6 + 1.001 * edge, 0.7]));
        assert!(outside.is_err(), "{how:?}: a segment beyond the bound was accepted");
    }
    // The streamed target at the same speed is refused too: one bound for both.
    let mut c = with_trajectory(two_points(Interpolation::Linear, 1e-2, [0.6, 0.7], [0.7, 0.7])).unwrap();
    let mut cmd = c.primary_command(0.0);
    cmd.velocity.x = 1.001 * max;
    assert!(c.set_primary_target(cmd).is_err());
}

/// A full-pose waypoint that turns 3 rad in 1 ms (5.6e3 rad/s with minimum jerk) is refused, as
/// a streamed angular velocity beyond 1e3 rad/s is; joint waypoints are held to the joint speed
/// bound.
#[test]
fn waypoint_turns_and_joint_segments_are_bounded() {
    let panda =
        Arc::new(RobotModel::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda_arm.urdf"), "panda_hand_tcp").unwrap());
    let pq0: Vec<f64> = [0.0f64, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].map(f64::to_radians).to_vec();
    let mut data = passive_impedance::Data::new(&panda);
    passive_impedance::dynamics::forward_kinematics(&panda, &mut data, &pq0, None).unwrap();
    let tip = data.tip_placement().translation.vector;
    let pose = |rpy: [f64; 3], t: f64| Waypoint {
        t,
        position: vec![tip.x, tip.y, tip.z],
        rpy: Some(rpy),
    };
    let mut p = ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![
                Coordinate::X,
                Coordinate::Y,
                Coordinate::Z,
                Coordinate::RX,
                Coordinate::RY,
                Coordinate::RZ,
            ],
            target: vec![tip.x, tip.y, tip.z],
            orientation: Some([std::f64::consts::PI, 0.0, 0.0]),
            stiffness: Stiffness::constant(500.0),
            damping: Gain::Isotropic(30.0),
            rotational_stiffness: Some(Stiffness::constant(20.0)),
            rotational_damping: Some(Gain::Isotropic(2.0)),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: pq0.clone(),
            stiffness: Stiffness::constant(10.0),
            damping: Gain::Isotropic(1.0),
            ..Default::default()
        },
        ..Default::default()
    };
    let turn = |yaw: f64| Trajectory::Waypoints {
        interpolation: Interpolation::MinimumJerk,
        points: vec![
            pose([std::f64::consts::PI, 0.0, 0.0], 0.0),
            pose([std::f64::consts::PI, 0.0, yaw], 1e-3),
        ],
    };
    p.primary.trajectory = Some(turn(3.0));
    let Err(err) = Controller::new(panda.clone(), p.clone(), &pq0) else {
        panic!("a 3 rad turn in 1 ms was accepted")
    };
    assert!(err.to_string().contains("points[1].rpy"), "{err}");
    p.primary.trajectory = Some(turn(0.5)); // 0.5 rad in 1 ms: 937 rad/s at the peak
    Controller::new(panda, p, &pq0).expect("a turn within the bound");

    let joints = |dq: f64| JointTrajectory::Waypoints {
        interpolation: Interpolation::Linear,
        points: vec![
            JointWaypoint { t: 0.0, q: q0_4() },
            JointWaypoint {
                t: 1e-3,
                q: q0_4().iter().map(|q| q + dq).collect(),
            },
        ],
    };
    let mut p = params4();
    p.null_space.trajectory = Some(joints(2.0)); // 2000 rad/s
    let Err(err) = Controller::new(Arc::new(RobotModel::planar_4r()), p.clone(), &q0()) else {
        panic!("2000 rad/s accepted")
    };
    assert!(err.to_string().contains("points[1].q"), "{err}");
    p.null_space.trajectory = Some(joints(0.5));
    Controller::new(Arc::new(RobotModel::planar_4r()), p, &q0()).expect("500 rad/s is within the bound");
}

fn q0_4() -> Vec<f64> {
    q0()
}

/// `0.013 − 0.012` rounds to 0.000999…9 s: decimal times 1 ms apart are 1 ms apart.
#[test]
fn decimal_waypoint_times_one_millisecond_apart_pass() {
    let t = Trajectory::Waypoints {
        interpolation: Interpolation::MinimumJerk,
        points: [0.012, 0.013, 0.014]
            .iter()
            .map(|&t| Waypoint {
                t,
                position: vec![0.6, 0.7],
                rpy: None,
            })
            .collect(),
    };
    with_trajectory(t).expect("1 ms apart");
    let close = two_points(Interpolation::Linear, 0.9e-3, [0.6, 0.7], [0.6, 0.7]);
    assert!(with_trajectory(close).is_err(), "0.9 ms apart was accepted");
}

/// The contact torque's step length is a physics step's, and the accumulator must be finite:
/// NaN, a subnormal and an infinite `dt` gave `Ok` with NaN or infinite torques.
#[test]
fn contact_torque_refuses_a_step_that_is_not_one() {
    let model = Arc::new(RobotModel::planar_4r());
    let mut sim = RapierSim::new(model.gravity(), Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
    sim.add_arm(ArmSpec {
        model: model.clone(),
        params: params4(),
        q0: q0(),
        qd0: vec![0.0; 4],
        options: ArmParams::default(),
        pushes: vec![],
        reaction: FaultReaction::default(),
    })
    .unwrap();
    sim.step();
    let arm = sim.arms()[0].plant();
    let mut data = passive_impedance::Data::new(&model);
    passive_impedance::dynamics::forward_kinematics(&model, &mut data, &q0(), None).unwrap();
    let mut jp = nalgebra::Matrix3xX::zeros(4);
    for dt in [f64::NAN, 5e-324, f64::INFINITY, -0.0, 0.0, 2.0] {
        let mut tau = [0.0; 4];
        let r = arm.add_contact_torque(sim.world(), &data, dt, &mut tau, &mut jp);
        assert!(r.is_err(), "dt {dt} accepted");
        assert!(r.unwrap_err().to_string().contains("dt"));
    }
    let mut tau = [0.0; 4];
    arm.add_contact_torque(sim.world(), &data, 1e-3, &mut tau, &mut jp)
        .expect("a 1 ms step");
    arm.add_contact_torque(sim.world(), &data, 1e-8, &mut tau, &mut jp)
        .expect("1 µs over 100 substeps");
    let mut tau = [f64::NAN, 0.0, 0.0, 0.0];
    assert!(
        arm.add_contact_torque(sim.world(), &data, 1e-3, &mut tau, &mut jp).is_err(),
        "a NaN accumulator accepted"
    );
}

/// A body region without `max_energy` has the limit `F_max²/(2k)`; it is held to the bound a
/// given limit is held to (5e9 J was accepted when derived and refused when given).
#[test]
fn a_derived_energy_limit_is_held_to_the_given_limits_bound() {
    let given = BodyRegion {
        mass: 1.0,
        stiffness: 1.0,
        max_force: 1e5,
        max_energy: Some(5e9),
    };
    assert!(given.validate().is_err());
    let derived = BodyRegion { max_energy: None, ..given };
    assert_eq!(derived.energy_limit(), 5e9);
    let err = derived.validate().unwrap_err();
    assert!(err.to_string().contains("max_force"), "{err}");
    let hand = BodyRegion {
        mass: 0.6,
        stiffness: 75_000.0,
        max_force: 280.0,
        max_energy: None,
    };
    hand.validate().expect("ISO/TS 15066's hand");
}

fn scene(name: &str) -> LoadedScene {
    Scene::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/").to_string() + name).unwrap()
}

fn refused_field(s: &LoadedScene) -> String {
    match simulate(s) {
        Err(RunError::Scene { source, .. }) => source.field,
        other => panic!("not refused as a scene: {:?}", other.map(|_| ())),
    }
}

/// A scene changed in code after its check is held to the file's checks by the runners (they
/// had run it): stiffness commands out of order or at NaN, pushes and commands on the reference
/// engine (dropped silently), dt outside its range, a bad initial velocity (reported as a fault
/// at t = 0, with a PARTIAL folder), a label beyond the text bound.
#[test]
fn a_scene_changed_in_code_is_held_to_the_files_checks() {
    use passive_impedance::{ScheduledStiffness, StiffnessCommand};
    let push = scene("push.ron");
    let mut s = push.clone();
    let k = |t: f64| ScheduledStiffness {
        t,
        level: 1,
        command: StiffnessCommand::Translational(vec![300.0, 300.0]),
    };
    s.stiffness_commands = vec![k(f64::NAN)];
    assert!(refused_field(&s).contains("t"));
    s.stiffness_commands = vec![k(0.03), k(0.0)];
    assert!(refused_field(&s).contains("commands[1].t"));
    let reference = scene("paper_experiment_2.ron");
    let mut s = reference.clone();
    s.pushes = push.pushes.clone();
    assert_eq!(refused_field(&s), "pushes");
    let mut s = reference.clone();
    s.stiffness_commands = vec![k(0.0)];
    assert_eq!(refused_field(&s), "stiffness_commands");
    for dt in [f64::NAN, 5e-324, 1e-9, 2.0] {
        let mut s = reference.clone();
        s.scene.dt = dt;
        assert_eq!(refused_field(&s), "dt", "dt {dt}");
    }
    let mut s = reference.clone();
    s.qd0[0] = f64::NAN;
    assert_eq!(refused_field(&s), "initial.qd");
    s.qd0 = vec![0.0; 2];
    assert_eq!(refused_field(&s), "initial.qd");
    let mut s = reference.clone();
    s.variants[0].label = "L".repeat(5000);
    assert_eq!(refused_field(&s), "variants[0].label");
}

/// A scene's name leaves room for the suffixes its outputs get (`<scene>_rapier`,
/// `<scene>_compare`), so a name a file may have runs on every engine: 64 characters loaded and
/// then failed on rapier, after the run, as an unsafe output name.
#[test]
fn a_scene_name_has_room_for_its_outputs_suffixes() {
    let max = passive_impedance::limits::MAX_SCENE_NAME_CHARS;
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/paper_experiment_2.ron")).unwrap();
    let old = text.split("name: \"").nth(1).unwrap().split('"').next().unwrap().to_string();
    let named = |n: usize| text.replacen(&format!("name: \"{old}\""), &format!("name: \"{}\"", "s".repeat(n)), 1);
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/named.ron"));
    assert!(Scene::load_str(&named(max + 1), path).is_err(), "a name beyond {max} characters");
    let s = Scene::load_str(&named(max), path).unwrap();
    let mut on = s.on_engine(EngineKind::Rapier).unwrap();
    assert!(format!("{}_compare", on.scene.name).len() <= passive_impedance::limits::MAX_NAME_CHARS);
    on.steps = 5;
    simulate(&on).expect("the renamed scene runs");
}
