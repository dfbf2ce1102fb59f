//! The plugin's own state against an app that removes, replaces or adds what the plugin keeps
//! (the fourth adversarial round): runtime components and `AcceptedParams` taken away or
//! replaced are put back and reported, a period set before the world exists reaches
//! `Time<Fixed>`, an arm built again gets its held commands again, a fixed obstacle given a pose
//! moves, a refused collider stays refused, an app's rapier world is held to the configuration,
//! the configuration's fault reaction reaches running arms, and edits of spawn-only or missing
//! descriptions are reported.

use bevy_app::{App, Startup, Update};
use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use bevy_time::{Fixed, Time, TimePlugin, TimeUpdateStrategy};
use nalgebra::{Isometry3, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{AcceptedInputs, AcceptedParams, ArmFault};
use std::time::Duration;

#[allow(dead_code)]
const DT: f64 = 1e-3;

#[path = "common/api_fixtures.rs"]
mod api_fixtures;
use api_fixtures::*;

struct H {
    app: App,
    msgs: Vec<PassiveImpedanceError>,
}

impl H {
    fn new(config: PassiveImpedanceParams) -> Self {
        let mut app = App::new();
        app.insert_resource(config);
        app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
        Self::finish(app)
    }
    fn fixed(config: Option<PassiveImpedanceParams>, ms: u64, startup: Option<fn(ResMut<PassiveImpedanceParams>)>) -> Self {
        let mut app = App::new();
        if let Some(c) = config {
            app.insert_resource(c);
        }
        app.add_plugins((TimePlugin, PassiveImpedancePlugin::default()))
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(ms)));
        if let Some(s) = startup {
            app.add_systems(Startup, s);
        }
        Self::finish(app)
    }
    fn finish(mut app: App) -> Self {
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
    fn about(&self, e: Option<Entity>) -> Vec<String> {
        self.msgs.iter().filter(|m| m.entity == e).map(|m| m.error.to_string()).collect()
    }
    fn clock(&self) -> SimClock {
        *self.app.world().resource::<SimClock>()
    }
    fn torque(&self, e: Entity) -> Vec<f64> {
        self.app.world().get::<JointTorques>(e).unwrap().0.iter().copied().collect()
    }
    fn plant_state(&self, e: Entity) -> Option<(Vec<f64>, Vec<f64>)> {
        let w = self.app.world();
        let arm = w.get::<RapierMultibody>(e)?;
        let rw = w.get_resource::<RapierWorld>()?;
        let n = arm.0.model().nq();
        let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
        arm.0.read_state(&rw.0, &mut q, &mut qd).ok()?;
        Some((q, qd))
    }
}

/// Each runtime component removed from a running arm is put back and reported, and the arm
/// goes on as if nothing had been removed (bit for bit but for the controller, rebuilt from its
/// parameters at the present state; 1e-2 rad after 0.2 s).
#[test]
fn removed_runtime_components_are_put_back_and_reported() {
    fn run(remove: impl Fn(&mut EntityWorldMut)) -> (Vec<f64>, Vec<String>, bool) {
        let mut h = H::new(plugin_config());
        let e = h.spawn_arm([0.0; 3]);
        h.run(10);
        remove(&mut h.w().entity_mut(e));
        h.run(200);
        let q = h.plant_state(e).expect("the arm is in the world").0;
        let down = h.app.world().get::<ArmSpawnFailed>(e).is_some() || h.app.world().get::<ArmFaulted>(e).is_some();
        (q, h.about(Some(e)), down)
    }
    let (baseline, msgs, _) = run(|_| {});
    assert!(msgs.is_empty(), "{msgs:?}");
    macro_rules! case {
        ($t:ty, $name:literal, $tol:expr) => {{
            let (q, msgs, down) = run(|e| {
                e.remove::<$t>();
            });
            assert!(msgs.iter().any(|m| m.starts_with($name)), "{}: {msgs:?}", $name);
            assert!(!down, "{}: the arm was taken down", $name);
            let off = q.iter().zip(&baseline).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(off <= $tol, "{}: q off the baseline by {off}", $name);
        }};
    }
    case!(JointState, "JointState", 1e-12);
    case!(JointTorques, "JointTorques", 1e-12);
    case!(ArmWrench, "ArmWrench", 1e-12);
    case!(ArmLedger, "ArmLedger", 1e-12);
    case!(ArmSample, "ArmSample", 1e-12);
    case!(AcceptedInputs, "AcceptedInputs", 1e-12);
    case!(RapierMultibody, "RapierMultibody", 1e-12);
    case!(ArmController, "ArmController", 1e-2);
}

/// `AcceptedParams` removed, or replaced by a default one, comes back as the parameters the
/// plugin accepted (it had come back as the defaults: the clock ran at 1 ms periods, and a
/// change of the running world's period was then accepted).
#[test]
fn accepted_params_removed_or_replaced_are_put_back() {
    let mut cfg = plugin_config();
    cfg.control_period = 2e-3;
    cfg.substeps = 2;
    let mut h = H::new(cfg.clone());
    h.spawn_arm([0.0; 3]);
    h.run(10);
    h.w().remove_resource::<AcceptedParams>();
    h.run(10);
    assert_eq!(h.app.world().resource::<AcceptedParams>().get(), cfg);
    assert!((h.clock().t - 0.04).abs() < 1e-12, "t = {}", h.clock().t);
    assert!(
        h.about(None).iter().any(|m| m.starts_with("AcceptedParams: was removed")),
        "{:?}",
        h.about(None)
    );
    h.w().resource_mut::<PassiveImpedanceParams>().control_period = 7e-3;
    h.run(3);
    assert_eq!(h.app.world().resource::<AcceptedParams>().get().control_period, 2e-3);
    h.w().insert_resource(AcceptedParams::default());
    h.run(5);
    assert_eq!(h.app.world().resource::<AcceptedParams>().get().control_period, 2e-3);
    assert!(
        h.about(None).iter().any(|m| m.starts_with("AcceptedParams: was replaced")),
        "{:?}",
        h.about(None)
    );
}

/// In the fixed schedule a period set in `Startup`, or mended after an invalid one, is
/// `Time<Fixed>`'s timestep (it stayed 1 ms, or bevy's 1/64 s): simulated time follows the app's.
#[test]
fn a_period_set_before_the_world_exists_sets_the_fixed_timestep() {
    fn edit(mut p: ResMut<PassiveImpedanceParams>) {
        p.control_period = 2e-3;
    }
    let mut h = H::fixed(Some(plugin_config()), 10, Some(edit));
    h.spawn_arm([0.0; 3]);
    h.run(31);
    let app_t = h.app.world().resource::<Time>().elapsed_secs_f64();
    assert_eq!(h.app.world().resource::<Time<Fixed>>().timestep(), Duration::from_millis(2));
    assert!((h.clock().t - app_t).abs() <= 0.02 * app_t, "sim {} s in {app_t} s", h.clock().t);
    let mut cfg = plugin_config();
    cfg.control_period = f64::NAN;
    let mut h = H::fixed(Some(cfg), 10, None);
    h.spawn_arm([0.0; 3]);
    h.run(3);
    h.w().resource_mut::<PassiveImpedanceParams>().control_period = 1e-3;
    h.run(30);
    assert_eq!(h.app.world().resource::<Time<Fixed>>().timestep(), Duration::from_millis(1));
    assert!(h.clock().t > 0.28, "sim {} s in 0.33 s", h.clock().t);
}

/// An arm built again in a replaced world gets its held target and stiffness commands again.
#[test]
fn an_arm_built_again_gets_its_held_commands() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let target = Vector3::new(0.5, 0.8, 0.0);
    h.w().entity_mut(e).insert((
        TargetCommand {
            primary: Some(PoseCommand::at_rest(target, UnitQuaternion::identity())),
            null: None,
        },
        StiffnessCommands(vec![(2, StiffnessCommand::Joint(vec![15.0; 4]))]),
    ));
    h.run(5);
    let k2c = |h: &H| {
        h.app
            .world()
            .get::<ArmController>(e)
            .unwrap()
            .0
            .params()
            .null_space
            .stiffness
            .constant
            .clone()
    };
    let before = k2c(&h);
    h.w().insert_resource(RapierWorld(
        passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap(),
    ));
    h.run(10);
    let c = &h.app.world().get::<ArmController>(e).unwrap().0;
    assert!((c.primary_command(h.clock().t).position - target).norm() < 1e-12);
    assert_eq!(k2c(&h), before, "the commanded joint stiffness");
}

/// A fixed obstacle given an `ObstaclePose` moves there (it was left where it was while its
/// `ObstacleBody` said it had moved).
#[test]
fn a_fixed_obstacle_given_a_pose_moves() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    let o = h.w().spawn(ObstacleCollider(ball(0.05, [3.0, 3.0, 0.0]))).id();
    h.run(3);
    h.w().entity_mut(o).insert(ObstaclePose(Isometry3::translation(3.0, 4.0, 0.0)));
    h.run(5);
    let body = *h.app.world().get::<ObstacleBody>(o).unwrap();
    let at = h
        .app
        .world()
        .resource::<RapierWorld>()
        .0
        .colliders
        .get(body.handle.collider)
        .unwrap()
        .position()
        .translation;
    assert!(
        (at.y - 4.0).abs() < 1e-12 && (body.pose.translation.vector.y - 4.0).abs() < 1e-12,
        "collider at {at:?}"
    );
}

/// A refused collider edit stays refused through a valid pose (the refused NaN script then
/// drove the obstacle: `ObstacleBody.pose` became NaN).
#[test]
fn a_refused_collider_stays_refused_through_a_valid_pose() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    let mut good = ball(0.05, [3.0, 3.0, 0.0]);
    good.script = vec![
        PoseWaypoint {
            t: 0.0,
            position: [3.0, 3.0, 0.0],
            rpy: [0.0; 3],
        },
        PoseWaypoint {
            t: 10.0,
            position: [3.5, 3.0, 0.0],
            rpy: [0.0; 3],
        },
    ];
    let o = h.w().spawn(ObstacleCollider(good.clone())).id();
    h.run(3);
    let mut bad = good;
    bad.script[1].position = [f64::NAN, f64::NAN, 0.0];
    h.w().entity_mut(o).insert(ObstacleCollider(bad));
    h.run(2);
    h.w().entity_mut(o).insert(ObstaclePose(Isometry3::translation(3.0, 3.0, 0.0)));
    h.run(2);
    assert!(
        h.app.world().get::<ObstacleFailed>(o).is_some(),
        "a valid pose cleared a refused collider"
    );
    h.w().entity_mut(o).remove::<ObstaclePose>();
    h.run(5);
    let b = *h.app.world().get::<ObstacleBody>(o).unwrap();
    assert!(b.pose.translation.vector.iter().all(|x| x.is_finite()), "{:?}", b.pose);
}

/// An app's rapier world is held to the configuration: zero solver iterations (the arm froze)
/// and another gravity are reported and set to the configuration's.
#[test]
fn an_apps_rapier_world_is_held_to_the_configuration() {
    let mut w = passive_impedance::new_rapier_world(Vector3::new(0.0, 0.0, -9.81), 1e-3, 4).unwrap();
    w.integration_parameters.num_solver_iterations = 0;
    let mut app = App::new();
    app.insert_resource(plugin_config());
    app.insert_resource(RapierWorld(w));
    app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
    let mut h = H::finish(app);
    let e = h.spawn_arm([0.0; 3]);
    h.run(20);
    assert!(
        h.about(None).iter().any(|m| m.starts_with("RapierWorld: has gravity")),
        "{:?}",
        h.about(None)
    );
    let rw = &h.app.world().resource::<RapierWorld>().0;
    assert_eq!(rw.integration_parameters.num_solver_iterations, plugin_config().solver_iterations);
    assert!(h.app.world().get::<ArmSpawnFailed>(e).is_none());
    let q = h.plant_state(e).unwrap().0;
    assert!(q.iter().zip(&q0()).any(|(a, b)| (a - b).abs() > 1e-6), "the arm did not move");
}

/// A change of the configuration's fault reaction reaches the running arms that follow it.
#[test]
fn the_configurations_fault_reaction_reaches_running_arms() {
    let run = |edit: bool| {
        let mut cfg = plugin_config();
        cfg.fault_reaction = FaultReaction::Float;
        let mut h = H::new(cfg);
        let e = h.spawn_arm([0.0; 3]);
        h.run(5);
        if edit {
            h.w().resource_mut::<PassiveImpedanceParams>().fault_reaction = FaultReaction::Brake { damping: 5.0 };
        }
        h.run(5);
        let t = h.clock().t;
        h.w().entity_mut(e).insert(ArmFaulted(ArmFault {
            t,
            error: ControlError::NonFinite { quantity: "forced" },
        }));
        h.run(5);
        (h.torque(e), h.app.world().get::<ArmFaultReaction>(e).copied())
    };
    let ((edited, shown), (unedited, _)) = (run(true), run(false));
    assert_ne!(edited, unedited, "the arm kept the old reaction");
    assert_eq!(shown, None, "an arm without its own reaction gets no component");
}

/// A replaced `Arm` is reported (spawn-only, as `ArmParamsComponent`), an arm without
/// parameters is reported when spawned, and parameters removed and added again are applied.
#[test]
fn descriptions_edited_missing_or_added_again_are_handled() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(5);
    h.w().entity_mut(e).insert(Arm::new(model4()));
    h.run(2);
    assert!(
        h.about(Some(e)).iter().any(|m| m.starts_with("Arm: is read when the arm is built")),
        "{:?}",
        h.about(Some(e))
    );
    let orphan = h.w().spawn((Arm::new(model4()), InitialJointState::at_rest(q0()))).id();
    h.run(3);
    assert_eq!(h.about(Some(orphan)).len(), 1, "{:?}", h.about(Some(orphan)));
    let mut p = params4();
    p.primary.damping = Gain::Isotropic(9.0);
    h.w().entity_mut(e).remove::<ArmControllerParams>();
    h.run(2);
    h.w().entity_mut(e).insert(ArmControllerParams(p.clone()));
    h.run(2);
    assert_eq!(
        h.app.world().get::<ArmController>(e).unwrap().0.params().primary.damping,
        p.primary.damping
    );
    h.w().entity_mut(orphan).insert(ArmControllerParams(params4()));
    h.run(2);
    assert!(
        h.app.world().get::<RapierMultibody>(orphan).is_some(),
        "built once its parameters came"
    );
}

/// A kinematic obstacle whose pose is taken away stays where it is (it jumped 6 m in one period
/// back to where it was spawned), and a moving obstacle's `Transform` follows it.
#[test]
fn a_kinematic_obstacle_without_its_pose_stays_and_its_transform_follows() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    let o = h
        .w()
        .spawn((
            ObstacleCollider(ball(0.05, [3.0, 3.0, 0.0])),
            ObstaclePose(Isometry3::translation(-3.0, 3.0, 0.0)),
        ))
        .id();
    h.run(3);
    h.w().get_mut::<ObstaclePose>(o).unwrap().0 = Isometry3::translation(-3.0, 3.5, 0.0);
    h.run(2);
    let t = h.app.world().get::<bevy_transform::components::Transform>(o).unwrap().translation;
    assert!((t.y - 3.5).abs() < 1e-6, "Transform at {t:?}");
    h.w().entity_mut(o).remove::<ObstaclePose>();
    h.run(3);
    let at = h.app.world().get::<ObstacleBody>(o).unwrap().pose.translation.vector;
    assert!((at - Vector3::new(-3.0, 3.5, 0.0)).norm() < 1e-12, "the obstacle moved to {at:?}");
}

/// An arm whose `ArmFaultReaction` is taken away goes back to the configuration's reaction (a
/// removed input is no input, as for pushes and hand forces).
#[test]
fn a_removed_fault_reaction_is_the_configurations_again() {
    let run = |remove: bool| {
        let mut cfg = plugin_config();
        cfg.fault_reaction = FaultReaction::Float;
        let mut h = H::new(cfg);
        let e = h.spawn_arm([0.0; 3]);
        h.w().entity_mut(e).insert(ArmFaultReaction(FaultReaction::Brake { damping: 5.0 }));
        h.run(5);
        if remove {
            h.w().entity_mut(e).remove::<ArmFaultReaction>();
        }
        h.run(2);
        let t = h.clock().t;
        h.w().entity_mut(e).insert(ArmFaulted(ArmFault {
            t,
            error: ControlError::NonFinite { quantity: "forced" },
        }));
        h.run(5);
        h.torque(e)
    };
    let float = {
        let mut cfg = plugin_config();
        cfg.fault_reaction = FaultReaction::Float;
        let mut h = H::new(cfg);
        let e = h.spawn_arm([0.0; 3]);
        h.run(7);
        let t = h.clock().t;
        h.w().entity_mut(e).insert(ArmFaulted(ArmFault {
            t,
            error: ControlError::NonFinite { quantity: "forced" },
        }));
        h.run(5);
        h.torque(e)
    };
    assert_ne!(run(false), float, "Brake and Float gave the same torques");
    assert_eq!(run(true), float, "the removed reaction was kept");
}

fn new_world() -> RapierWorld {
    RapierWorld(passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap())
}

fn links_of(h: &mut H, e: Entity) -> usize {
    let mut q = h.w().query::<(&ArmLink, &ChildOf)>();
    q.iter(h.app.world()).filter(|(_, c)| c.parent() == e).count()
}

/// A runtime component removed in the frame the app replaces the world: the arm is built again
/// in the new world (this panicked: the put-back read the old plant in the new world), with one
/// link entity per body (a rebuild had added a second set).
#[test]
fn removed_components_and_a_replaced_world_in_one_frame() {
    for remove in [
        |e: &mut EntityWorldMut| {
            e.remove::<JointState>();
        },
        |e: &mut EntityWorldMut| {
            e.remove::<ArmController>();
        },
        |e: &mut EntityWorldMut| {
            e.remove::<(JointTorques, ArmWrench)>();
        },
    ] {
        let mut h = H::new(plugin_config());
        let e = h.spawn_arm([0.0; 3]);
        h.run(10);
        remove(&mut h.w().entity_mut(e));
        h.w().insert_resource(new_world());
        h.run(10);
        assert!(
            h.about(Some(e)).iter().any(|m| m.starts_with("RapierWorld")),
            "{:?}",
            h.about(Some(e))
        );
        assert!(h.plant_state(e).is_some_and(|(q, _)| q.iter().all(|x| x.is_finite())));
        assert_eq!(links_of(&mut h, e), 4);
    }
}

/// An obstacle of a replaced world is not removed through its stale handle from the new world,
/// where the same handle names a collider of the app's own (it was deleted).
#[test]
fn an_obstacles_stale_handle_leaves_the_apps_collider() {
    use passive_impedance::rapier3d_f64::prelude::*;
    type Edit = fn(&mut World, Entity);
    let edits: [Edit; 3] = [
        |w, o| {
            w.despawn(o);
        },
        |w, o| {
            w.entity_mut(o).insert(ObstaclePose(Isometry3::translation(5.0, 6.0, 0.0)));
        },
        |w, o| {
            w.entity_mut(o).insert(ObstacleCollider(ball(0.2, [5.0, 5.0, 0.0])));
        },
    ];
    for edit in edits {
        let mut h = H::new(plugin_config());
        let o = h.w().spawn(ObstacleCollider(ball(0.1, [5.0, 5.0, 0.0]))).id();
        h.run(3);
        let mut w = new_world();
        let ground = w.0.insert_collider(
            ColliderBuilder::cuboid(10.0, 0.1, 10.0)
                .translation(Vector::new(0.0, -5.0, 0.0))
                .build(),
            None,
        );
        assert_eq!(
            ground,
            h.app.world().get::<ObstacleBody>(o).unwrap().handle.collider,
            "the test needs the same handle"
        );
        h.w().insert_resource(w);
        edit(h.w(), o);
        h.run(3);
        assert!(
            h.app.world().resource::<RapierWorld>().0.colliders.get(ground).is_some(),
            "the app's collider was removed"
        );
    }
}

/// A link whose `Transform` the app removed keeps its `LinkPose` up to date (it froze).
#[test]
fn a_link_without_its_transform_keeps_its_pose() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(5);
    let mut q = h.w().query::<(Entity, &ArmLink, &ChildOf)>();
    let link = q.iter(h.app.world()).find(|(_, l, c)| c.parent() == e && l.body == 3).unwrap().0;
    h.w().entity_mut(link).remove::<bevy_transform::components::Transform>();
    let before = h.app.world().get::<LinkPose>(link).unwrap().0;
    h.run(100);
    let after = h.app.world().get::<LinkPose>(link).unwrap().0;
    assert!(
        (after.translation.vector - before.translation.vector).norm() > 1e-3,
        "the link pose froze"
    );
}

/// An arm whose `Arm` is removed loses its links but not the app's own children, and an `Arm`
/// added again is a new arm: built, with one set of links, and no spawn-only report.
#[test]
fn an_arm_removed_and_added_again_is_a_new_arm() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let mine = h.w().spawn(ChildOf(e)).id();
    h.w().entity_mut(e).remove::<Arm>();
    h.run(2);
    assert_eq!(links_of(&mut h, e), 0);
    assert!(h.app.world().get_entity(mine).is_ok(), "the app's child was despawned");
    h.msgs.clear();
    h.w().entity_mut(e).insert(Arm::new(model4()));
    h.run(2);
    assert_eq!(links_of(&mut h, e), 4);
    assert!(h.about(Some(e)).is_empty(), "{:?}", h.about(Some(e)));
}

/// An entity given a copy of another arm's plant is not driven through it (both would have
/// driven one multibody): the copy is reported and removed, and the arm is built from its own
/// description.
#[test]
fn a_copied_plant_is_not_driven_twice() {
    let mut h = H::new(plugin_config());
    let a = h.spawn_arm([0.0; 3]);
    h.run(3);
    let plant = h.app.world().get::<RapierMultibody>(a).unwrap().clone();
    let b = h.w().spawn((arm_bundle([2.0, 0.0, 0.0]), plant)).id();
    h.run(3);
    assert!(
        h.about(Some(b))
            .iter()
            .any(|m| m.starts_with("RapierMultibody: is another arm's plant")),
        "{:?}",
        h.about(Some(b))
    );
    let multibodies = h.app.world().resource::<RapierWorld>().0.multibody_joints.multibodies().count();
    assert_eq!(multibodies, 2, "the copy's arm has a multibody of its own");
    assert_eq!(links_of(&mut h, b), 4);
}
