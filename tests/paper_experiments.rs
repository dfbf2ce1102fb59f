//! The paper's two experiments (scenes/paper_experiment_*.ron) on the RK4 reference simulator:
//! passivity to integration precision and every claim of Figs. 3 and 4.

use passive_impedance::Scene;
use passive_impedance::SceneRun;
use passive_impedance::simulate;
use passive_impedance::{ENERGY_STEP_TOLERANCE, paper_claims};
use std::path::Path;

fn run(name: &str) -> (SceneRun, passive_impedance::TankParams) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
    let loaded = Scene::load(&path).unwrap();
    let tank = loaded.variants[0].params.tank.clone();
    (simulate(&loaded).unwrap(), tank)
}

#[test]
fn paper_experiments_reproduce_the_claims() {
    let (exp1, tank) = run("paper_experiment_1.ron");
    let (exp2, _) = run("paper_experiment_2.ron");
    // Passivity, straight from the logs: in every tank-on case S_o never increases from one
    // step to the next by more than 1e-8 J, and the tank stays in [S_min, S_max].
    for log in exp1.logs.iter().chain(&exp2.logs) {
        assert_eq!(log.samples.len(), 3001);
        if !log.summary.tank_enabled {
            continue;
        }
        for w in log.samples.windows(2) {
            let inc = w[1].control.total_energy - w[0].control.total_energy;
            assert!(
                inc <= ENERGY_STEP_TOLERANCE,
                "{}: S_o rose by {inc:.3e} J at t = {}",
                log.name,
                w[1].t()
            );
        }
        for r in &log.samples {
            let e = r.control.tank_energy;
            assert!(e >= tank.s_min && e <= tank.s_max, "{}: tank {e} at t = {}", log.name, r.t());
        }
    }
    // Case 1a is not passive: S_o climbs back up by more than 0.5 J.
    let a = exp1.variant("1a").unwrap();
    let mut lo = f64::INFINITY;
    let rise = a.samples.iter().map(|r| {
        lo = lo.min(r.control.total_energy);
        r.control.total_energy - lo
    });
    assert!(rise.fold(0.0, f64::max) > 0.5);
    let claims = paper_claims(&exp1, &exp2, tank.s_min, tank.s_max).unwrap();
    for c in &claims {
        eprintln!("[{}] {}: {}", if c.holds { "holds" } else { "FAILS" }, c.id, c.measured);
    }
    for c in &claims {
        assert!(c.holds, "claim {} does not hold: {} — measured {}", c.id, c.statement, c.measured);
    }
    assert_eq!(claims.len(), 7);
}

#[test]
fn running_twice_gives_bit_identical_logs() {
    let (a, _) = run("paper_experiment_2.ron");
    let (b, _) = run("paper_experiment_2.ron");
    for (x, y) in a.logs.iter().zip(&b.logs) {
        assert_eq!(a.csv(x).unwrap(), b.csv(y).unwrap());
    }
}
