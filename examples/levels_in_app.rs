//! Three priority levels in a bevy app, with the impedance commanded while it runs: the Panda
//! holds its hand's position (level 1) above its orientation (level 2) above its posture
//! (level 3); a kinematic box moves into the hand and tilts it, and a system of the app raises
//! level 2's rotational stiffness while the box presses (the tilt shrinks) and lowers it again,
//! through the arm's `StiffnessCommands` component. The raise is paid by the tank (the spring
//! energy it adds to the tilted spring: the tank drops at t = 2 s); the table shows the applied
//! against the commanded stiffness, level 2's error, the tank, the contact force, and the books
//! S_o − S_o(0) − W_ext with the controller's part of them (the residual less the engine's),
//! which never rises; what rises while the box leaves is the engine's contact residual.
//!
//!     cargo run --release --example levels_in_app

use bevy_app::{App, FixedUpdate, Startup, Update};
use bevy_ecs::prelude::*;
use bevy_time::{TimePlugin, TimeUpdateStrategy};
use bevy_transform::TransformPlugin;
use nalgebra::{Isometry3, Matrix3};
use passive_impedance::prelude::*;
use std::sync::Arc;
use std::time::Duration;

#[derive(Resource)]
struct PandaModel(Arc<RobotModel>);

#[derive(Component)]
struct PressingBox;

fn setup(mut commands: Commands, panda: Res<PandaModel>) {
    let deg = std::f64::consts::PI / 180.0;
    let q0: Vec<f64> = [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].iter().map(|d| d * deg).collect();
    let params = ControllerParams {
        primary: PrimaryTask {
            target: vec![0.385447, 0.0, 0.520014],
            stiffness: Stiffness::constant(500.0),
            damping: Gain::Isotropic(40.0),
            ..Default::default()
        },
        levels: vec![TaskLevel {
            frame: None,
            coordinates: vec![Coordinate::RX, Coordinate::RY, Coordinate::RZ],
            target: vec![],
            orientation: Some([std::f64::consts::PI, 0.0, 0.0]),
            stiffness: None,
            damping: None,
            rotational_stiffness: Some(Stiffness::constant(10.0)),
            rotational_damping: Some(Gain::Isotropic(0.8)),
            drift_gain: 5.0,
        }],
        null_space: NullSpaceTask {
            target: q0.clone(),
            stiffness: Stiffness::constant(5.0),
            damping: Gain::Isotropic(0.5),
            ..Default::default()
        },
        tank: TankParams {
            initial: 5.0,
            kappa: [0.8, 0.8],
            ..Default::default()
        },
        ..Default::default()
    };
    commands.spawn((
        Arm::new(panda.0.clone()),
        ArmControllerParams(params),
        InitialJointState::at_rest(q0),
        StiffnessCommands::default(),
    ));
    // A box beside the hand, moved into it by `press_box`: it tilts the hand.
    commands.spawn((
        PressingBox,
        ObstacleCollider(Obstacle::fixed(
            ObstacleShape::Cuboid {
                half_extents: [0.05, 0.05, 0.05],
            },
            [0.0; 3],
        )),
        ObstaclePose(Isometry3::translation(0.385, 0.20, 0.60)),
    ));
}

/// From t = 0.5 s the box moves 18 cm sideways into the hand over a second, presses on it,
/// and leaves again from t = 3.5 s.
fn press_box(clock: Res<SimClock>, mut boxes: Query<&mut ObstaclePose, With<PressingBox>>) {
    let travel = 0.18 * ((clock.t - 0.5).clamp(0.0, 1.0) - (clock.t - 3.5).clamp(0.0, 1.0));
    for mut pose in &mut boxes {
        pose.0 = Isometry3::translation(0.385, 0.20 - travel, 0.64);
    }
}

/// The app's impedance schedule: level 2 soft (10 N m/rad) until the box has tilted the hand,
/// stiff (60 N m/rad) from t = 2 s, soft again from t = 3 s; commanded once per change.
fn command_stiffness(clock: Res<SimClock>, mut arms: Query<&mut StiffnessCommands>, mut phase: Local<u8>) {
    let want = match clock.t {
        t if t < 2.0 => 0,
        t if t < 3.0 => 1,
        _ => 2,
    };
    if want == *phase {
        return;
    }
    *phase = want;
    let k = if want == 1 { 60.0 } else { 10.0 };
    for mut cmd in &mut arms {
        cmd.0 = vec![(2, StiffnessCommand::Rotational(Matrix3::identity() * k))];
    }
}

fn print_levels(clock: Res<SimClock>, arms: Query<&ArmSample>, mut next: Local<f64>, mut errors: MessageReader<PassiveImpedanceError>) {
    for e in errors.read() {
        println!("refused: {e:?}");
    }
    if clock.t < *next {
        return;
    }
    *next += 0.25;
    for s in &arms {
        let (d, l) = (&s.0.control, &s.0.ledger);
        let Some(level2) = d.levels.get(1) else { continue };
        println!(
            "{:>5.2} {:>9.2} {:>9.2} {:>9.4} {:>8.3} {:>9.3} {:>10.2e} {:>10.2e}",
            d.t,
            level2.stiffness,
            level2.stiffness_desired,
            level2.error,
            d.tank_energy,
            l.contact_force.norm(),
            l.energy_residual,
            l.energy_residual - l.engine_residual,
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
        .add_systems(FixedUpdate, (press_box, command_stiffness).before(PassiveImpedanceSet::SyncBackend))
        .add_systems(Update, print_levels);
    app.finish();
    app.cleanup();
    println!(
        "{:>5} {:>9} {:>9} {:>9} {:>8} {:>9} {:>10} {:>10}",
        "t [s]", "K2 [Nm]", "K2 cmd", "e2 [rad]", "tank [J]", "|F_c| [N]", "residual", "controller"
    );
    for _ in 0..(60 * 5) {
        app.update();
    }
    Ok(())
}
