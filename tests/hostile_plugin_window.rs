//! The plugin against an app that copies the plugin's components between entities, resizes
//! what it keeps, edits its resources after they are made, and changes things between the
//! plugin's own sets (the fifth adversarial round). Each is reported and mended, and nothing
//! panics or turns an arm NaN.

use bevy_app::{App, Update};
use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use bevy_time::{Fixed, Time, TimePlugin, TimeUpdateStrategy};
use nalgebra::{DVector, Isometry3, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{AcceptedInputs, ArmFault};
use std::sync::Arc;
use std::time::Duration;

#[allow(dead_code)]
const DT: f64 = 1e-3;

#[path = "common/api_fixtures.rs"]
mod api_fixtures;
use api_fixtures::*;
mod common;

struct H {
    app: App,
    msgs: Vec<PassiveImpedanceError>,
}

impl H {
    fn new(config: PassiveImpedanceParams) -> Self {
        let mut app = App::new();
        app.insert_resource(config);
        app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
        app.init_resource::<Poke>();
        app.add_systems(
            Update,
            poke.after(PassiveImpedanceSet::Control).before(PassiveImpedanceSet::ApplyTorques),
        );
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
    fn plant_q(&self, e: Entity) -> Vec<f64> {
        let w = self.app.world();
        let arm = w.get::<RapierMultibody>(e).expect("a built arm");
        let rw = w.resource::<RapierWorld>();
        let (mut q, mut qd) = (vec![0.0; 4], vec![0.0; 4]);
        arm.0.read_state(&rw.0, &mut q, &mut qd).expect("the arm is in the world");
        q
    }
    fn colliders(&self) -> usize {
        self.app.world().resource::<RapierWorld>().0.colliders.len()
    }
}

/// What the app's system between the control and apply sets does to every arm's torque.
#[derive(Resource, Default, Clone, Copy, PartialEq)]
enum Poke {
    #[default]
    Nothing,
    NanTorque,
    HugeTorque,
    ShortTorque,
    NewWorld,
}

fn poke(mode: Res<Poke>, mut torques: Query<&mut JointTorques>, mut commands: Commands) {
    match *mode {
        Poke::Nothing => {}
        Poke::NanTorque => torques.iter_mut().for_each(|mut t| t.0[0] = f64::NAN),
        Poke::HugeTorque => torques.iter_mut().for_each(|mut t| t.0[0] = 1e200),
        Poke::ShortTorque => torques.iter_mut().for_each(|mut t| t.0 = DVector::zeros(1)),
        Poke::NewWorld => {
            let w = passive_impedance::new_rapier_world(Vector3::new(0.0, -9.81, 0.0), 1e-3, 4).unwrap();
            commands.insert_resource(RapierWorld(w));
        }
    }
}

/// An `ArmSample` whose vectors were resized (τ_ext, the record's law torque) is rebuilt and
/// reported (the ledger panicked in nalgebra's shape assertion), and the arm then goes on under
/// its fault reaction.
#[test]
fn a_resized_sample_or_scratch_is_rebuilt() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(5);
    {
        let w = h.w();
        let mut s = w.get_mut::<ArmSample>(e).unwrap();
        s.0.tau_ext = DVector::zeros(0);
        s.0.control.law_torque = DVector::zeros(3);
    }
    h.run(3);
    assert!(
        h.about(Some(e)).iter().any(|m| m.starts_with("ArmSample")),
        "{:?}",
        h.about(Some(e))
    );
    assert_eq!(h.app.world().get::<ArmSample>(e).unwrap().0.tau_ext.len(), 4);
    let fault = ArmFault {
        t: 0.0,
        error: ControlError::NonFinite { quantity: "test" },
    };
    h.w().entity_mut(e).insert(ArmFaulted(fault));
    h.run(20);
    assert!(h.plant_q(e).iter().all(|x| x.is_finite()));
}

/// `AcceptedInputs` copied from another arm is replaced by the arm's own (it drove the arm with
/// the other's hand forces; with another model's, it panicked), and reported.
#[test]
fn accepted_inputs_of_another_arm_are_replaced() {
    let mut h = H::new(plugin_config());
    let a = h.spawn_arm([0.0; 3]);
    let b = h.spawn_arm([5.0, 0.0, 0.0]);
    h.run(3);
    let hand = passive_impedance::HandForce {
        body: 3,
        point: Vector3::zeros(),
        force: Vector3::new(5.0, 0.0, 0.0),
    };
    h.w().entity_mut(a).insert(HandForces(vec![hand]));
    h.run(3);
    let copied = h.app.world().get::<AcceptedInputs>(a).unwrap().clone();
    h.w().entity_mut(b).insert(copied);
    h.run(3);
    assert!(
        h.about(Some(b)).iter().any(|m| m.starts_with("AcceptedInputs: was another arm's")),
        "{:?}",
        h.about(Some(b))
    );
    let force = |h: &H, e: Entity| h.app.world().get::<ArmWrench>(e).unwrap().0.push_force().norm();
    assert_eq!(force(&h, b), 0.0, "b holds no hand force of its own");
    assert!((force(&h, a) - 5.0).abs() < 1e-12);
}

/// A controller made for another model with as many joints (a 4-joint chain for the planar
/// arm) is replaced by the arm's own, reported (only another number of joints was seen).
#[test]
fn a_controller_of_another_model_is_replaced() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let chain = Arc::new(common::chain(4));
    let mut p = params4();
    p.primary.target = vec![0.3, 0.1];
    let theirs = Controller::new(chain, p, &[0.1, 0.1, 0.1, 0.1]).expect("a controller of the chain");
    h.w().entity_mut(e).insert(ArmController(theirs));
    h.run(3);
    assert!(
        h.about(Some(e)).iter().any(|m| m.contains("another robot model")),
        "{:?}",
        h.about(Some(e))
    );
    let w = h.app.world();
    let own = w.get::<RapierMultibody>(e).unwrap().0.model().clone();
    assert!(Arc::ptr_eq(w.get::<ArmController>(e).unwrap().0.model(), &own) || **w.get::<ArmController>(e).unwrap().0.model() == *own);
}

/// Refused pushes stay reported once while the hand forces are absent (a removed one counts as
/// changed every period: the refusal was reported, and a message allocated, every period).
#[test]
fn refused_inputs_are_reported_once() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let bad = passive_impedance::ResolvedPush {
        body: 3,
        point: Vector3::zeros(),
        direction: Vector3::x(),
        peak: -1.0,
        onset: 0.01,
        duration: 0.1,
        profile: PushProfile::MinimumJerk,
    };
    h.w().entity_mut(e).insert(Pushes(vec![bad]));
    h.w().entity_mut(e).remove::<HandForces>();
    h.run(50);
    let n = h.about(Some(e)).iter().filter(|m| m.starts_with("Pushes")).count();
    assert_eq!(n, 1, "{:?}", h.about(Some(e)));
}

/// A push shorter than two control periods is refused by the plugin as by a scene (it would be
/// lost between two samples).
#[test]
fn a_push_shorter_than_two_periods_is_refused_by_the_plugin() {
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(3);
    let push = |duration: f64| passive_impedance::ResolvedPush {
        body: 3,
        point: Vector3::zeros(),
        direction: Vector3::x(),
        peak: 10.0,
        onset: 0.02,
        duration,
        profile: PushProfile::MinimumJerk,
    };
    h.w().entity_mut(e).insert(Pushes(vec![push(5e-4)]));
    h.run(2);
    assert!(
        h.about(Some(e)).iter().any(|m| m.contains("shorter than two control periods")),
        "{:?}",
        h.about(Some(e))
    );
    h.msgs.clear();
    h.w().entity_mut(e).insert(Pushes(vec![push(2e-3)]));
    h.run(2);
    assert!(h.about(Some(e)).is_empty(), "{:?}", h.about(Some(e)));
}

/// An app's system between the control and apply sets: a NaN torque is refused and the
/// controller's applied instead (it went into rapier: the arm turned NaN for good), a torque of
/// the wrong length likewise (it panicked), and a world replaced there is survived (it
/// panicked) and the arm built again in it.
#[test]
fn changes_between_the_sets_are_refused_or_survived() {
    for mode in [Poke::NanTorque, Poke::HugeTorque, Poke::ShortTorque] {
        let mut h = H::new(plugin_config());
        let e = h.spawn_arm([0.0; 3]);
        h.run(5);
        *h.w().resource_mut::<Poke>() = mode;
        h.run(20);
        assert!(h.plant_q(e).iter().all(|x| x.is_finite()));
        assert!(
            h.about(Some(e)).iter().any(|m| m.starts_with("JointTorques")),
            "{:?}",
            h.about(Some(e))
        );
        assert!(h.app.world().get::<ArmFaulted>(e).is_none(), "the controller went on");
        let ledger = h.app.world().get::<ArmSample>(e).unwrap().0.ledger.clone();
        assert!(ledger.energy_residual.is_finite(), "{ledger:?}");
    }
    let mut h = H::new(plugin_config());
    let e = h.spawn_arm([0.0; 3]);
    h.run(5);
    *h.w().resource_mut::<Poke>() = Poke::NewWorld;
    h.run(1);
    *h.w().resource_mut::<Poke>() = Poke::Nothing;
    h.run(5);
    assert!(
        h.about(Some(e)).iter().any(|m| m.starts_with("RapierWorld")),
        "{:?}",
        h.about(Some(e))
    );
    assert!(h.plant_q(e).iter().all(|x| x.is_finite()));
}

/// The plugin's resources edited after they were made: the rapier world's gravity and solver
/// iterations are held to the configuration (only an inserted world was), and `SimClock` is
/// the plugin's count of periods (an edit is reported and undone).
#[test]
fn edited_resources_are_held_to_the_plugin() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    h.run(5);
    h.w().resource_mut::<RapierWorld>().0.integration_parameters.num_solver_iterations = 0;
    h.w().resource_mut::<RapierWorld>().0.gravity.y = 0.0;
    h.run(1);
    let w = &h.app.world().resource::<RapierWorld>().0;
    assert_eq!(w.integration_parameters.num_solver_iterations, plugin_config().solver_iterations);
    assert_eq!(w.gravity.y, -9.81);
    assert!(h.about(None).iter().any(|m| m.starts_with("RapierWorld")), "{:?}", h.about(None));
    let before = *h.app.world().resource::<SimClock>();
    *h.w().resource_mut::<SimClock>() = SimClock { t: 0.0, ticks: 0 };
    h.run(1);
    let after = *h.app.world().resource::<SimClock>();
    assert_eq!(after.ticks, before.ticks + 1);
    assert!((after.t - (before.ticks + 1) as f64 * 1e-3).abs() < 1e-15);
    assert!(h.about(None).iter().any(|m| m.starts_with("SimClock")), "{:?}", h.about(None));
    h.msgs.clear();
    h.w().remove_resource::<SimClock>();
    h.run(1);
    assert_eq!(h.app.world().resource::<SimClock>().ticks, after.ticks + 1);
}

/// `Time<Fixed>`'s timestep changed by the app once the world runs is reported and set back to
/// the control period (simulated time ran at another pace than the app's clock).
#[test]
fn the_fixed_timestep_is_held_to_the_control_period() {
    let mut app = App::new();
    app.insert_resource(plugin_config());
    app.add_plugins((TimePlugin, PassiveImpedancePlugin::default()))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(10)));
    app.finish();
    app.cleanup();
    let mut h = H { app, msgs: Vec::new() };
    h.spawn_arm([0.0; 3]);
    h.run(5);
    h.w().resource_mut::<Time<Fixed>>().set_timestep_hz(64.0);
    h.run(3);
    assert_eq!(h.app.world().resource::<Time<Fixed>>().timestep(), Duration::from_secs_f64(1e-3));
    assert!(h.about(None).iter().any(|m| m.starts_with("Time<Fixed>")), "{:?}", h.about(None));
    let t = h.app.world().resource::<SimClock>().t;
    h.run(10);
    let ran = h.app.world().resource::<SimClock>().t - t;
    assert!((ran - 0.1).abs() < 1.5e-3, "0.1 s of app time ran {ran} s");
}

/// An obstacle's `ObstacleBody` removed, replaced by another obstacle's, or given a NaN pose is
/// the plugin's own again (a removed one was rebuilt at its script's start; a copy made one
/// collider invisible for good and removed the other's; a NaN pose drove the obstacle).
#[test]
fn an_obstacles_body_is_the_plugins() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    let a = h
        .w()
        .spawn((
            ObstacleCollider(ball(0.05, [3.0, 3.0, 0.0])),
            ObstaclePose(Isometry3::translation(3.0, 3.0, 0.0)),
        ))
        .id();
    let b = h.w().spawn(ObstacleCollider(ball(0.05, [4.0, 3.0, 0.0]))).id();
    h.run(3);
    let count = h.colliders();
    let own_a = *h.app.world().get::<ObstacleBody>(a).unwrap();
    h.w().entity_mut(a).insert(ObstaclePose(Isometry3::translation(3.0, 3.5, 0.0)));
    h.run(3);
    h.w().entity_mut(a).remove::<ObstacleBody>();
    h.run(2);
    let back = *h.app.world().get::<ObstacleBody>(a).expect("put back");
    assert_eq!(back.handle, own_a.handle);
    assert!((back.pose.translation.vector.y - 3.5).abs() < 1e-12, "{:?}", back.pose);
    assert!(
        h.about(Some(a)).iter().any(|m| m.starts_with("ObstacleBody: was removed")),
        "{:?}",
        h.about(Some(a))
    );
    let copy = *h.app.world().get::<ObstacleBody>(a).unwrap();
    h.w().entity_mut(b).insert(copy);
    h.run(2);
    assert_ne!(h.app.world().get::<ObstacleBody>(b).unwrap().handle, copy.handle);
    assert!(
        h.about(Some(b)).iter().any(|m| m.starts_with("ObstacleBody: was changed")),
        "{:?}",
        h.about(Some(b))
    );
    h.w().get_mut::<ObstacleBody>(a).unwrap().pose.translation.vector.x = f64::NAN;
    h.run(3);
    let p = h.app.world().get::<ObstacleBody>(a).unwrap().pose;
    assert!(p.translation.vector.iter().all(|x| x.is_finite()), "{p:?}");
    assert_eq!(h.colliders(), count, "no collider lost or left behind");
    let stray = h.w().spawn(copy).id();
    h.run(2);
    assert!(h.app.world().get::<ObstacleBody>(stray).is_none());
    assert!(
        h.about(Some(stray)).iter().any(|m| m.contains("another obstacle's")),
        "{:?}",
        h.about(Some(stray))
    );
}

/// A kinematic obstacle moves at a target's speed at most: an `ObstaclePose` farther than that
/// from where it is in one period is refused (it stays), as a script segment that fast is (an
/// obstacle had been moved 10 m in one period).
#[test]
fn obstacle_moves_are_held_to_the_target_speed() {
    let mut h = H::new(plugin_config());
    h.spawn_arm([0.0; 3]);
    let o = h
        .w()
        .spawn((
            ObstacleCollider(ball(0.05, [3.0, 3.0, 0.0])),
            ObstaclePose(Isometry3::translation(3.0, 3.0, 0.0)),
        ))
        .id();
    h.run(3);
    h.w().entity_mut(o).insert(ObstaclePose(Isometry3::translation(13.0, 3.0, 0.0)));
    h.run(2);
    assert!(
        h.about(Some(o)).iter().any(|m| m.contains("would move at")),
        "{:?}",
        h.about(Some(o))
    );
    let at = h.app.world().get::<ObstacleBody>(o).unwrap().pose.translation.vector;
    assert!((at.x - 3.0).abs() < 1e-12, "{at:?}");
    h.w().entity_mut(o).insert(ObstaclePose(Isometry3::translation(3.5, 3.0, 0.0)));
    h.run(2);
    assert!(h.app.world().get::<ObstacleFailed>(o).is_none());
    let mut fast = ball(0.05, [3.0, 3.0, 0.0]);
    fast.script = vec![
        PoseWaypoint {
            t: 0.0,
            position: [3.0, 3.0, 0.0],
            rpy: [0.0; 3],
        },
        PoseWaypoint {
            t: 1e-3,
            position: [13.0, 3.0, 0.0],
            rpy: [0.0; 3],
        },
    ];
    assert!(fast.validate().unwrap_err().reason.contains("would move at"));
    fast.script[1].position = [3.5, 3.0, 0.0];
    fast.script[1].rpy = [0.0, 0.0, 3.0];
    assert!(fast.validate().unwrap_err().reason.contains("rotation"));
    // Roll, pitch and yaw move in a straight line: 0 to 2π of yaw in 1 ms spins at 6.3e3
    // rad/s, though the two ends are the same rotation.
    fast.script[1].rpy = [0.0, 0.0, std::f64::consts::TAU];
    assert!(fast.validate().unwrap_err().reason.contains("rotation"));
    fast.script[1].rpy = [0.0; 3];
    fast.validate().expect("500 m/s");
}

/// A clock the app set before the first period is the plugin's count from there (it was reset
/// to 0 and reported as an edit).
#[test]
fn an_apps_clock_before_the_first_period_is_kept() {
    let mut app = App::new();
    app.insert_resource(plugin_config());
    app.insert_resource(SimClock { t: 0.5, ticks: 500 });
    app.add_plugins(PassiveImpedancePlugin::default().in_schedule(Update));
    app.finish();
    app.cleanup();
    let mut h = H { app, msgs: Vec::new() };
    h.spawn_arm([0.0; 3]);
    h.run(3);
    assert_eq!(h.app.world().resource::<SimClock>().ticks, 503);
    assert!(h.about(None).is_empty(), "{:?}", h.about(None));
}
