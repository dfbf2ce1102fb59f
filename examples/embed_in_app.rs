//! Embedding the controller in a bevy app, the way a game or a simulator does: the plugin runs
//! in `FixedUpdate` at the control period, the arm and the obstacles are spawned with
//! `Commands`, a system of the app moves a kinematic box into the arm's hand, another pushes
//! the elbow like a mouse drag, and one prints the energy ledger while the app runs.
//!
//!     cargo run --release --example embed_in_app
//!
//! Without a window the app's clock is stepped by hand (`TimeUpdateStrategy::ManualDuration`,
//! 60 frames per second); in a windowed app the clock is real time, and each frame runs as many
//! 1 ms control periods as the frame took.

use bevy_app::{App, FixedUpdate, Startup, Update};
use bevy_ecs::prelude::*;
use bevy_time::{TimePlugin, TimeUpdateStrategy};
use bevy_transform::TransformPlugin;
use nalgebra::{Isometry3, Vector3};
use passive_impedance::prelude::*;
use std::sync::Arc;
use std::time::Duration;

/// The Panda the app spawns.
#[derive(Resource)]
struct PandaModel(Arc<RobotModel>);

/// The kinematic box the app moves.
#[derive(Component)]
struct MovingBox;

fn setup(mut commands: Commands, panda: Res<PandaModel>) {
    let deg = std::f64::consts::PI / 180.0;
    let q0: Vec<f64> = [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].iter().map(|d| d * deg).collect();
    let params = ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y, Coordinate::Z],
            target: vec![0.385, 0.0, 0.52],
            stiffness: Stiffness::varying(
                400.0,
                Profile::Sinusoid {
                    amplitude: 100.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(40.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: q0.clone(),
            stiffness: Stiffness::constant(10.0),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial: 5.0,
            ..Default::default()
        },
        singularity: Default::default(),
        ..Default::default()
    };
    commands.spawn((
        Arm::new(panda.0.clone()),
        ArmControllerParams(params),
        InitialJointState::at_rest(q0),
        HandForces::default(),
    ));
    // A box below the hand, moved up into it by `lift_box`.
    let start = Isometry3::translation(0.385, 0.0, 0.30);
    commands.spawn((
        MovingBox,
        ObstacleCollider(Obstacle::fixed(
            ObstacleShape::Cuboid {
                half_extents: [0.1, 0.1, 0.1],
            },
            [0.0; 3],
        )),
        ObstaclePose(start),
    ));
}

/// Raises the box by 12 cm over a second, from t = 1 s: its top (at 0.40 m) meets the hand
/// (at 0.52 m, a capsule of 3 cm radius) and pushes it up by 3 cm.
fn lift_box(clock: Res<SimClock>, mut boxes: Query<&mut ObstaclePose, With<MovingBox>>) {
    let rise = 0.12 * ((clock.t - 1.0).clamp(0.0, 1.0));
    for mut pose in &mut boxes {
        pose.0 = Isometry3::translation(0.385, 0.0, 0.30 + rise);
    }
}

/// A "mouse drag" on the elbow (panda_link4) between 2 and 2.4 s.
fn drag_elbow(clock: Res<SimClock>, panda: Res<PandaModel>, mut arms: Query<&mut HandForces>) {
    let body = panda.0.frames()[panda.0.frame_index("panda_link4").expect("the Panda has link 4")]
        .body
        .expect("a moving link");
    for mut hands in &mut arms {
        hands.0.clear();
        if (2.0..2.4).contains(&clock.t) {
            hands.0.push(HandForce {
                body,
                point: Vector3::zeros(),
                force: Vector3::new(0.0, 25.0, 0.0),
            });
        }
    }
}

/// Prints the ledger every 0.25 s of simulated time.
fn print_ledger(clock: Res<SimClock>, arms: Query<(&ArmSample, Option<&ArmFaulted>)>, mut next: Local<f64>) {
    if clock.t < *next {
        return;
    }
    *next += 0.25;
    for (sample, fault) in &arms {
        let (d, l) = (&sample.0.control, &sample.0.ledger);
        println!(
            "{:>6.2} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>11.2e} {:>10.2} {:>8.2}{}",
            d.t,
            d.total_energy,
            d.tank_energy,
            l.external_work_push,
            l.external_work_contact,
            l.energy_residual,
            l.contact_force.norm(),
            1e3 * d.primary_error,
            fault.map_or(String::new(), |f| format!("  FAULT: {}", f.0))
        );
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda_arm.urdf");
    let panda = Arc::new(RobotModel::from_urdf_file(urdf, "panda_hand_tcp")?);
    let mut app = App::new();
    app.add_plugins((TimePlugin, TransformPlugin, PassiveImpedancePlugin::default()))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
        .insert_resource(PandaModel(panda))
        .add_systems(Startup, setup)
        .add_systems(FixedUpdate, (lift_box, drag_elbow).before(PassiveImpedanceSet::SyncBackend))
        .add_systems(Update, print_ledger);
    app.finish();
    app.cleanup();
    println!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>11} {:>10} {:>8}",
        "t [s]", "S_o [J]", "tank [J]", "W_push", "W_contact", "residual", "|F_c| [N]", "e1 [mm]"
    );
    for _ in 0..(60 * 3) {
        app.update();
    }
    let clock = *app.world().resource::<SimClock>();
    println!(
        "{} control periods of 1 ms in 180 frames of 1/60 s (the first frame only starts the clock)",
        clock.ticks
    );
    Ok(())
}
