//! Hostile values through the public engine pieces and the plugin's components, each with the
//! contract it must keep: no panic, a refusal that names the field, nothing silently ignored.
//! (Found by an adversarial review; see also tests/hostile_api.rs and tests/probe_adversarial.rs.)
#![cfg(feature = "bevy")]

use bevy_app::{App, Update};
use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use nalgebra::{DVector, Isometry3, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{EnergyLedger, PeriodWork, PushTrain, RapierArm, RunFeatures};

const DT: f64 = 1e-3;

#[path = "common/api_fixtures.rs"]
mod api_fixtures;
use api_fixtures::*;

struct Harness {
    app: App,
    msgs: Vec<PassiveImpedanceError>,
}

impl Harness {
    fn new() -> Self {
        let mut app = App::new();
        app.insert_resource(plugin_config());
        app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
        app.add_message::<PassiveImpedanceError>();
        app.finish();
        app.cleanup();
        Self { app, msgs: Vec::new() }
    }
    fn run(&mut self, n: usize) {
        for _ in 0..n {
            self.app.update();
            if let Some(mut m) = self.app.world_mut().get_resource_mut::<Messages<PassiveImpedanceError>>() {
                self.msgs.extend(m.drain());
            }
        }
    }
    fn w(&mut self) -> &mut World {
        self.app.world_mut()
    }
    fn spawn_arm(&mut self, base: [f64; 3]) -> Entity {
        self.w().spawn(arm_bundle(base)).id()
    }
    /// The messages about `e` that mention `field`.
    fn about(&self, e: Entity, field: &str) -> usize {
        self.msgs
            .iter()
            .filter(|m| m.entity == Some(e) && m.error.to_string().contains(field))
            .count()
    }
    fn finite(&mut self, e: Entity) -> bool {
        let s = self.w().get::<JointState>(e).unwrap();
        s.q.iter().chain(s.qd.iter()).all(|x| x.is_finite())
    }
}

fn links_of(w: &mut World, arm: Entity) -> Vec<Entity> {
    let mut q = w.query::<(Entity, &ArmLink, &ChildOf)>();
    q.iter(w).filter(|(_, _, p)| p.parent() == arm).map(|(e, _, _)| e).collect()
}

#[test]
fn a_link_index_past_the_arm_is_reported_once_and_skipped() {
    let mut h = Harness::new();
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let links = links_of(h.w(), e);
    h.w().entity_mut(links[0]).insert(ArmLink { body: 99 });
    let extra = h
        .w()
        .spawn((
            ArmLink { body: 4 },
            LinkPose(Isometry3::identity()),
            bevy_transform::components::Transform::default(),
            ChildOf(e),
        ))
        .id();
    h.run(5);
    assert_eq!(h.about(links[0], "ArmLink.body"), 1, "{:?}", h.msgs);
    assert_eq!(h.about(extra, "ArmLink.body"), 1, "{:?}", h.msgs);
    assert!(h.finite(e));
    // The other links keep being written.
    h.run(50);
    assert!(
        h.w()
            .get::<LinkPose>(links[1])
            .unwrap()
            .0
            .translation
            .vector
            .iter()
            .all(|x| x.is_finite())
    );
}

#[test]
fn a_swapped_plant_is_reported_and_put_back() {
    let mut h = Harness::new();
    let a = h.spawn_arm([0.0, 0.0, 0.0]);
    let b = h.spawn_arm([0.0, 0.0, 1.0]);
    h.run(3);
    let ma = h.w().get::<RapierMultibody>(a).unwrap().clone();
    let mb = h.w().get::<RapierMultibody>(b).unwrap().clone();
    h.w().entity_mut(a).insert(mb.clone());
    h.w().entity_mut(b).insert(ma.clone());
    h.run(10);
    assert_eq!(h.about(a, "RapierMultibody"), 1, "{:?}", h.msgs);
    assert_eq!(h.about(b, "RapierMultibody"), 1, "{:?}", h.msgs);
    assert_eq!(h.w().get::<RapierMultibody>(a).unwrap().0.root(), ma.0.root());
    assert_eq!(h.w().get::<RapierMultibody>(b).unwrap().0.root(), mb.0.root());
    assert!(h.finite(a) && h.finite(b));
}

fn k2(k: f64) -> StiffnessCommand {
    StiffnessCommand::Joint(vec![k; 4])
}

#[test]
fn a_schedule_out_of_range_or_out_of_order_is_refused_and_reported() {
    for (times, bad) in [([f64::NAN, 0.0], 0), ([10.0, 0.0], 1), ([0.0, -1.0], 1), ([0.0, 1e300], 1)] {
        let mut h = Harness::new();
        let e = h.spawn_arm([0.0; 3]);
        h.w().entity_mut(e).insert(StiffnessSchedule {
            commands: times
                .iter()
                .map(|&t| ScheduledStiffness {
                    t,
                    level: 2,
                    command: k2(5.0),
                })
                .collect(),
            next: 0,
        });
        h.run(30);
        let field = format!("StiffnessSchedule.commands[{bad}].t");
        assert_eq!(h.about(e, &field), 1, "{times:?}: {:?}", h.msgs);
        let k = h.w().get::<ArmSample>(e).unwrap().0.control.null_stiffness;
        assert_ne!(k, 5.0, "{times:?}: a refused schedule was applied");
        // A valid schedule put in its place runs.
        h.w().entity_mut(e).insert(StiffnessSchedule {
            commands: vec![ScheduledStiffness {
                t: 0.0,
                level: 2,
                command: k2(5.0),
            }],
            next: 0,
        });
        h.run(30);
        assert_eq!(h.w().get::<StiffnessSchedule>(e).unwrap().next, 1);
        assert_eq!(h.about(e, "StiffnessSchedule"), 1, "{:?}", h.msgs);
    }
}

#[test]
fn spawn_only_components_changed_later_are_reported() {
    let mut h = Harness::new();
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    assert_eq!(h.about(e, "ArmParamsComponent") + h.about(e, "InitialJointState"), 0);
    h.w().entity_mut(e).insert(ArmParamsComponent(ArmParams {
        base: [f64::NAN, 0.0, 0.0],
        link_radius: 0.0,
        armature: -1.0,
    }));
    h.w().entity_mut(e).insert(InitialJointState {
        q: vec![f64::NAN; 3],
        qd: vec![],
    });
    h.run(5);
    assert_eq!(h.about(e, "ArmParamsComponent"), 1, "{:?}", h.msgs);
    assert_eq!(h.about(e, "InitialJointState"), 1, "{:?}", h.msgs);
    assert!(h.finite(e));
}

fn arm_in_world() -> (rapier3d_f64::prelude::PhysicsWorld, RapierArm, Data) {
    let mut world = passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap();
    let arm = RapierArm::spawn(&mut world, model4(), &ArmParams::default(), &q0(), &[0.0; 4]).unwrap();
    let model = model4();
    let mut data = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut data, &q0(), None).unwrap();
    (world, arm, data)
}

#[test]
fn joint_torques_that_are_not_finite_or_too_large_are_refused() {
    for (tau, field) in [
        ([f64::NAN, 0.0, 0.0, 0.0], "tau[0]"),
        ([0.0, f64::INFINITY, 0.0, 0.0], "tau[1]"),
        ([0.0, 0.0, 1e308, 0.0], "tau[2]"),
        ([0.0, 0.0, 0.0, -2.0 * passive_impedance::limits::MAX_JOINT_TORQUE], "tau[3]"),
    ] {
        let (mut world, arm, data) = arm_in_world();
        let e = arm.add_joint_torques(&mut world, &data, &tau).unwrap_err();
        assert!(e.to_string().starts_with(field), "{e}");
        world.step();
        let (mut q, mut qd) = (vec![0.0; 4], vec![0.0; 4]);
        arm.read_state(&world, &mut q, &mut qd).unwrap();
        assert!(q.iter().chain(&qd).all(|x| x.is_finite()));
    }
    let (mut world, arm, data) = arm_in_world();
    arm.add_joint_torques(&mut world, &data, &[1.0; 4]).unwrap();
}

#[test]
fn books_and_rows_of_another_size_are_refused() {
    let mut l = EnergyLedger::new(4);
    let d = Diagnostics::zeros(4);
    let work = PeriodWork::default();
    let four = DVector::zeros(4);
    l.book(&d, &[0.0; 4], &four, &four, &work).unwrap();
    for (q, held, g, field) in [
        (vec![0.0; 7], four.clone(), four.clone(), "q"),
        (vec![0.0; 4], DVector::zeros(2), four.clone(), "held"),
        (vec![0.0; 4], four.clone(), DVector::zeros(0), "gravity"),
    ] {
        let e = l.book(&d, &q, &held, &g, &work).unwrap_err();
        assert_eq!(e.field, field);
    }
    let e = l.book(&Diagnostics::zeros(7), &[0.0; 4], &four, &four, &work).unwrap_err();
    assert_eq!(e.field, "d.external_torque_estimate");
    let features = RunFeatures::default();
    let names: Vec<String> = (0..4).map(|i| format!("j{i}")).collect();
    let mut w = passive_impedance::CsvWriter::new(Vec::new(), &features, &names).unwrap();
    w.write(&Sample::zeros(4)).unwrap();
    let rows = w.get_ref().len();
    let e = w.write(&Sample::zeros(2)).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
    assert!(e.to_string().contains("sample.q"), "{e}");
    assert_eq!(w.get_ref().len(), rows, "nothing of the refused row is written");
    let e = passive_impedance::csv_row_values(&features, 7, &Sample::zeros(4)).unwrap_err();
    assert_eq!(e.field, "sample.q");
    assert_eq!(
        passive_impedance::csv_row_values(&features, 4, &Sample::zeros(4)).unwrap().len(),
        passive_impedance::csv_row_values(&features, 4, &Sample::zeros(4)).unwrap().len()
    );
}

#[test]
fn a_push_train_that_would_end_after_the_largest_time_is_refused() {
    let mut train = PushTrain {
        seed: 1,
        count: 20,
        links: vec!["link4".into()],
        reach: 0.1,
        plane: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        start: 0.0,
        gap: (1e7, 1e7),
        peak: (10.0, 10.0),
        duration: (1e7, 1e7),
    };
    assert_eq!(train.validate().unwrap_err().field, "count");
    // One that fits: every push it generates resolves.
    (train.gap, train.duration, train.count) = ((0.1, 0.5), (0.05, 0.2), 100);
    train.validate().unwrap();
    let model = RobotModel::planar_4r();
    assert!(train.pushes().unwrap().iter().all(|p| p.resolve(&model).is_ok()));
}

#[test]
fn huge_times_are_not_echoed_digit_by_digit() {
    let mut c = controller();
    let e = c.step(-1e300, &q0(), &[0.0; 4], DT).unwrap_err().to_string();
    assert!(e.len() < 120 && e.contains("-1e300"), "{e}");
    let e = c.step(0.0, &q0(), &[0.0; 4], 1e300).unwrap_err().to_string();
    assert!(e.len() < 120 && e.contains("1e300"), "{e}");
}

/// `scene` from the shipped scenes, shortened to `duration`.
fn short(scene: &str, duration: f64) -> LoadedScene {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let loaded = Scene::load(root.join("scenes").join(scene)).unwrap();
    let mut s = loaded.scene.clone();
    s.duration = duration;
    s.check(&loaded.path).unwrap()
}

fn refused_field(r: Result<impl std::fmt::Debug, passive_impedance::RunError>) -> String {
    match r.unwrap_err() {
        passive_impedance::RunError::Scene { source, .. } => source.field,
        e => panic!("not a scene refusal: {e}"),
    }
}

#[test]
fn a_scene_changed_in_code_is_checked_before_it_runs_and_writes_nothing() {
    let out = std::env::temp_dir().join(format!("pi_hostile_scene_{}", std::process::id()));
    let escaped = std::env::temp_dir().join(format!("pi_escaped_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let base = short("saturation.ron", 0.01);
    type Change<'a> = Box<dyn Fn(&mut LoadedScene) + 'a>;
    let cases: Vec<(Change, &str)> = vec![
        (
            Box::new(|l| l.variants[0].name = format!("../../{}", escaped.file_name().unwrap().to_str().unwrap())),
            "variants[0].name",
        ),
        (
            Box::new(|l| l.variants[0].name = escaped.join("evil").display().to_string()),
            "variants[0].name",
        ),
        (Box::new(|l| l.variants[1].name = l.variants[0].name.clone()), "variants[1].name"),
        (Box::new(|l| l.variants.clear()), "variants"),
        (Box::new(|l| l.steps = 0), "steps"),
        (Box::new(|l| l.steps = usize::MAX / 4), "steps"),
        (Box::new(|l| l.steps = usize::MAX), "steps"),
    ];
    for (change, field) in cases {
        let mut l = base.clone();
        change(&mut l);
        assert_eq!(refused_field(passive_impedance::run_scene_to_folder(&l, &out, false)), field);
        assert_eq!(refused_field(simulate(&l)), field);
    }
    assert!(
        !out.exists() || std::fs::read_dir(&out).unwrap().next().is_none(),
        "nothing is written"
    );
    assert!(!escaped.exists() && !escaped.with_extension("csv").exists());
    // A sink used directly refuses a path as a variant name too.
    use passive_impedance::{OutputWriter, RunSink, VariantInfo};
    let mut w = OutputWriter::new(passive_impedance::run_info(&base), &out).unwrap();
    let e = w
        .begin_variant(&VariantInfo {
            name: "../x".into(),
            label: String::new(),
        })
        .unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
    assert!(w.sample(&Sample::zeros(4)).is_err(), "a sample before begin_variant is an error");
    w.begin_variant(&VariantInfo {
        name: "ok".into(),
        label: String::new(),
    })
    .unwrap();
    assert!(w.sample(&Sample::zeros(7)).is_err(), "a sample of another size is an error");
    drop(w);
    let mut rec = passive_impedance::Recorder::new(passive_impedance::run_info(&base));
    assert!(rec.sample(&Sample::zeros(4)).is_err());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn contacts_that_would_start_in_penetration_are_refused_from_code() {
    let spec = || arm_spec([0.0; 3]);
    let sim = || passive_impedance::RapierSim::new(model4().gravity(), passive_impedance::Timing { dt: 1e-3, substeps: 1 }, 4).unwrap();
    // A ball on the arm's second link where it starts.
    let model = model4();
    let mut data = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut data, &q0(), None).unwrap();
    // The middle of the second link.
    let p = 0.5 * (data.body_position()[1] + data.body_position()[2]);
    let ball = || Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [p.x, p.y, p.z]);
    let mut s = sim();
    s.add_arm(spec()).unwrap();
    assert_eq!(s.add_obstacle(ball()).unwrap_err().field, "obstacle");
    assert!(s.obstacles().is_empty());
    let mut s = sim();
    s.add_obstacle(ball()).unwrap();
    let e = s.add_arm(spec()).unwrap_err().to_string();
    assert!(e.contains("intersects obstacle 0"), "{e}");
    assert!(s.arms().is_empty());
    let bodies = s.world().bodies.len();
    assert_eq!(bodies, 0, "the refused arm's bodies are gone");
    // Away from the arm, both are accepted.
    let mut s = sim();
    s.add_obstacle(Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [5.0, 5.0, 0.0]))
        .unwrap();
    s.add_arm(spec()).unwrap();
}

#[test]
fn a_world_is_checked_and_an_arm_only_removes_itself() {
    let g = model4().gravity();
    for (g, dt, iterations, field) in [
        (g, f64::NAN, 4, "dt"),
        (g, -1.0, 4, "dt"),
        (g, 1e-3, 0, "solver_iterations"),
        (Vector3::new(0.0, -1e300, 0.0), 1e-3, 4, "gravity"),
        (Vector3::new(f64::NAN, 0.0, 0.0), 1e-3, 4, "gravity"),
    ] {
        let Err(e) = passive_impedance::new_rapier_world(g, dt, iterations) else {
            panic!("{field}: accepted")
        };
        assert_eq!(e.field, field);
    }
    let mut w1 = passive_impedance::new_rapier_world(g, 1e-3, 4).unwrap();
    let mut w2 = passive_impedance::new_rapier_world(g, 1e-3, 4).unwrap();
    let a = RapierArm::spawn(&mut w1, model4(), &ArmParams::default(), &q0(), &[0.0; 4]).unwrap();
    let b = RapierArm::spawn(&mut w2, model4(), &ArmParams::default(), &q0(), &[0.0; 4]).unwrap();
    assert_eq!(a.root(), b.root(), "the same handles in two worlds");
    let bodies = w2.bodies.len();
    assert!(a.remove(&mut w2).is_err());
    assert_eq!(w2.bodies.len(), bodies, "b's bodies stay");
    let (mut q, mut qd) = (vec![0.0; 4], vec![0.0; 4]);
    assert!(a.read_state(&w2, &mut q, &mut qd).is_err());
    b.read_state(&w2, &mut q, &mut qd).unwrap();
    a.remove(&mut w1).unwrap();
    assert_eq!(w1.bodies.len(), 0);
}

#[test]
fn a_refused_schedule_mended_in_place_runs_from_its_first_command() {
    let mut h = Harness::new();
    let e = h.spawn_arm([0.0; 3]);
    let command = |t| ScheduledStiffness {
        t,
        level: 2,
        command: k2(5.0),
    };
    h.w().entity_mut(e).insert(StiffnessSchedule {
        commands: vec![command(10.0), command(0.0)],
        next: 0,
    });
    h.run(5);
    assert_eq!(h.about(e, "StiffnessSchedule.commands[1].t"), 1, "{:?}", h.msgs);
    h.w().get_mut::<StiffnessSchedule>(e).unwrap().commands[0].t = 0.0;
    h.run(5);
    assert_eq!(h.w().get::<StiffnessSchedule>(e).unwrap().next, 2);
    assert_eq!(h.about(e, "StiffnessSchedule"), 1, "{:?}", h.msgs);
}

#[test]
fn the_plugin_refuses_a_new_obstacle_in_an_arm_and_keeps_one_built_again() {
    let mut h = Harness::new();
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let model = model4();
    let mut data = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut data, &q0(), None).unwrap();
    let p = 0.5 * (data.body_position()[1] + data.body_position()[2]);
    let ball = |at: [f64; 3]| ObstacleCollider(Obstacle::fixed(ObstacleShape::Ball { radius: 0.05 }, at));
    let inside = h.w().spawn(ball([p.x, p.y, p.z])).id();
    h.run(2);
    assert!(h.w().get::<ObstacleFailed>(inside).is_some());
    assert_eq!(h.about(inside, "ObstacleCollider"), 1, "{:?}", h.msgs);
    // Built away from the arm, moved onto it by the app, then edited: built again, kept.
    let away = Isometry3::translation(0.0, 3.0, 0.0);
    let b = h.w().spawn((ball([0.0, 3.0, 0.0]), ObstaclePose(away))).id();
    h.run(2);
    assert!(h.w().get::<ObstacleBody>(b).is_some());
    h.w().get_mut::<ObstaclePose>(b).unwrap().0 = Isometry3::translation(p.x, p.y, p.z);
    h.run(3);
    h.w().get_mut::<ObstacleCollider>(b).unwrap().0.friction = 0.3;
    h.run(3);
    assert!(h.w().get::<ObstacleFailed>(b).is_none(), "{:?}", h.msgs);
    assert!(h.w().get::<ObstacleBody>(b).is_some());
    assert!(h.finite(e));
}
