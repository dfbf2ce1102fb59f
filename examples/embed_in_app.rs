//! Embedding the controller in a `bevy_app` App, the way a user's app does: add the plugin,
//! spawn a Panda from its URDF with a passive impedance controller, put a box in its way, push
//! it by hand, and read the energy ledger while the app runs.
//!
//!     cargo run --release --example embed_in_app

use passive_impedance::RobotModel;
use passive_impedance::control::*;
use passive_impedance::ecs::*;
use passive_impedance::plant::{ArmOptions, Obstacle, ObstacleShape};
use passive_impedance::push::{Push, PushProfile};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda_arm.urdf");
    let model = Arc::new(RobotModel::from_urdf_file(urdf, "panda_hand_tcp")?);
    let deg = std::f64::consts::PI / 180.0;
    let q0: Vec<f64> = [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].iter().map(|d| d * deg).collect();

    // One control period (1 ms) per App::update; the physics world has the model's gravity.
    let mut app = bevy_app::App::new();
    app.add_plugins(PassiveImpedancePlugin {
        gravity: model.gravity(),
        timing: ControlTiming { dt: 1e-3, substeps: 1 },
        solver_iterations: 4,
    });

    // A box below the hand, its top at z = 0.42 m: the hold target is 2 cm inside it, so the
    // hand (a capsule of 3 cm radius) presses on it.
    add_obstacle(
        app.world_mut(),
        &Obstacle {
            shape: ObstacleShape::Cuboid {
                half_extents: [0.15, 0.15, 0.1],
            },
            position: [0.4, 0.0, 0.32],
            rpy: [0.0; 3],
            friction: 0.0,
        },
    );

    let params = ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y, Coordinate::Z],
            target: vec![0.385, 0.0, 0.40],
            stiffness: Stiffness::varying(
                400.0,
                Profile::Sinusoid {
                    amplitude: 100.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(40.0),
        },
        null_space: NullSpaceTask {
            target: q0.clone(),
            stiffness: Stiffness::constant(10.0),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
        },
        tank: TankParams {
            initial: 5.0,
            ..Default::default()
        },
        singularity: Default::default(),
    };
    // A hand pushes the elbow sideways at t = 1 s: 40 N at the peak, 0.4 s long.
    let push = Push {
        link: "panda_link4".into(),
        point: [0.0; 3],
        direction: [0.0, 1.0, 0.0],
        peak: 40.0,
        onset: 1.0,
        duration: 0.4,
        profile: PushProfile::MinimumJerk,
    };
    let pushes = vec![push.resolve(&model).map_err(|(field, why)| format!("push.{field}: {why}"))?];
    let arm = spawn_arm(
        app.world_mut(),
        ArmSpawn {
            model: model.clone(),
            params,
            q0: q0.clone(),
            qd0: vec![0.0; 7],
            options: ArmOptions::default(),
            pushes,
            log: false,
        },
    )?;

    println!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>11} {:>10} {:>10}",
        "t [s]", "S_o [J]", "tank [J]", "W_push", "W_contact", "residual", "|F_c| [N]", "e1 [mm]"
    );
    for tick in 0..3000 {
        app.update();
        if tick % 250 == 249 {
            let world = app.world();
            let ledger = world.get::<EnergyLedger>(arm).expect("the arm has a ledger");
            let row = ledger.last.as_ref().expect("one period ran");
            let controller = &world.get::<ImpedanceController>(arm).expect("the arm has a controller").0;
            println!(
                "{:>6.2} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>11.2e} {:>10.2} {:>10.2}",
                row.t,
                row.total_energy,
                row.tank_energy,
                row.external_work_push,
                row.external_work_contact,
                row.energy_residual,
                row.contact_force.norm(),
                1e3 * controller.diagnostics().primary_error
            );
        }
    }
    let state = app.world().get::<JointState>(arm).expect("joint state");
    println!("final q [deg] = {:.2?}", state.q.iter().map(|x| x / deg).collect::<Vec<_>>());
    Ok(())
}
