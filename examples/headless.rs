//! The plugin's systems without an app or a window, as tests and batch runs use them: a bare
//! bevy `World` and `Schedule` built from a rapier scene, one run of the schedule per control
//! period, the ledger read from the arm's components at the end.
//!
//!     cargo run --release --example headless [-- SCENE.ron]

use passive_impedance::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/push.ron").into());
    let loaded = Scene::load(&path)?;
    for v in &loaded.variants {
        let (mut world, mut schedule, arms) = scene_world(&loaded, &v.params, &[], false)?;
        for _ in 0..loaded.steps {
            schedule.run(&mut world);
        }
        let s = &world.get::<ArmSample>(arms[0]).ok_or("the arm was not built")?.0;
        let fault = world.get::<ArmFaulted>(arms[0]).map(|f| f.0.to_string());
        println!(
            "{} / {}: t = {:.3} s, S_o = {:.4} J, tank {:.4} J, W_push {:.4} J, W_contact {:.4} J, residual {:.3e} J{}",
            loaded.scene.name,
            v.name,
            s.t(),
            s.control.total_energy,
            s.control.tank_energy,
            s.ledger.external_work_push,
            s.ledger.external_work_contact,
            s.ledger.energy_residual,
            fault.map_or(String::new(), |f| format!(", fault {f}"))
        );
    }
    Ok(())
}
