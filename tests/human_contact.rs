//! Contact with people (issue 18): the effective mass against an independent computation, the
//! budget on the hand scene (kept with it, exceeded without), passivity unchanged, the log away
//! from people unchanged, and hostile people refused.

mod common;
use common::{load_fixture, mat, panda};
use passive_impedance::prelude::*;
use std::path::Path;

fn scenes() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

fn hand_scene() -> LoadedScene {
    Scene::load(scenes().join("panda_human_hand.ron")).unwrap()
}

fn hand() -> (BodyRegion, ObstacleShape) {
    (
        BodyRegion {
            mass: 0.6,
            stiffness: 75_000.0,
            max_force: 280.0,
            max_energy: None,
        },
        ObstacleShape::Ball { radius: 0.05 },
    )
}

/// The point `point` (world) attached to frame `frame`, at `q`.
fn point_at(model: &RobotModel, frame: usize, local: &Vector3<f64>, q: &[f64]) -> Vector3<f64> {
    let mut data = Data::new(model);
    dynamics::forward_kinematics(model, &mut data, q, None).unwrap();
    (data.frame_placement(model, frame).unwrap() * nalgebra::Point3::from(*local)).coords
}

/// `m_R = (uᵀ J_p M⁻¹ J_pᵀ u)⁻¹` with Pinocchio's M (the fixture) and J_p from central
/// differences of the point's position (Richardson-extrapolated): nothing of the crate's
/// Jacobians or Cholesky factor.
fn reference_effective_mass(model: &RobotModel, m: &DMatrix<f64>, link: usize, point: &Vector3<f64>, u: &Vector3<f64>, q: &[f64]) -> f64 {
    let frame = model.frames().iter().position(|f| f.body == Some(link)).unwrap();
    let mut data = Data::new(model);
    dynamics::forward_kinematics(model, &mut data, q, None).unwrap();
    let local = data.frame_placement(model, frame).unwrap().inverse() * nalgebra::Point3::from(*point);
    let local = local.coords;
    let n = model.nq();
    let mut j = nalgebra::Matrix3xX::<f64>::zeros(n);
    for k in 0..n {
        let d = |h: f64| {
            let (mut a, mut b) = (q.to_vec(), q.to_vec());
            a[k] += h;
            b[k] -= h;
            (point_at(model, frame, &local, &a) - point_at(model, frame, &local, &b)) / (2.0 * h)
        };
        let h = 1e-4;
        j.set_column(k, &((4.0 * d(h / 2.0) - d(h)) / 3.0));
    }
    let minv = m.clone().try_inverse().unwrap();
    let w = j.transpose() * u;
    1.0 / (w.transpose() * minv * w)[(0, 0)]
}

#[test]
fn effective_mass_matches_an_independent_computation() {
    let fixture = load_fixture("panda_arm");
    let model = Arc::new(panda());
    let params = hand_scene().variants[0].params.clone();
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for s in fixture.samples.iter().take(12) {
        let mut data = Data::new(&model);
        dynamics::forward_kinematics(&model, &mut data, &s.q, None).unwrap();
        for link in [2usize, 4, 6] {
            let frame = model.frames().iter().position(|f| f.body == Some(link)).unwrap();
            let origin = data.frame_placement(&model, frame).unwrap().translation.vector;
            let mut c = Controller::new(model.clone(), params.clone(), &s.q).unwrap();
            c.watch_people(0.03, &[hand()]).unwrap();
            let at = Isometry3::translation(origin.x + 0.1, origin.y - 0.07, origin.z + 0.05);
            c.set_person_motion(0, &at, &Vector3::zeros()).unwrap();
            c.step(0.0, &s.q, &s.qd, 1e-3).unwrap();
            let r = c.people()[0];
            assert!(r.effective_mass.is_finite() && r.effective_mass > 0.0);
            let want = reference_effective_mass(&model, &mat(&s.M), r.link, &r.point, &r.normal, &s.q);
            let rel = (r.effective_mass - want).abs() / want;
            worst = worst.max(rel);
            checked += 1;
            // μ and the predicted energy follow from m_R, m_H and the approach speed.
            let mu = 0.6 * r.effective_mass / (0.6 + r.effective_mass);
            assert!((r.reduced_mass - mu).abs() <= 1e-12 * mu);
            let v = r.approach_speed.max(0.0);
            assert!((r.energy_predicted - 0.5 * mu * v * v).abs() <= 1e-12 * (1.0 + r.energy_predicted));
        }
    }
    eprintln!("effective mass: worst relative error {worst:.2e} over {checked} points");
    assert!(worst <= 1e-9, "effective mass off by {worst:e} relative");
}

#[test]
fn the_budget_keeps_the_hand_within_its_limits_and_its_absence_does_not() {
    let run = simulate(&hand_scene()).unwrap();
    let limit = 280.0f64.powi(2) / (2.0 * 75_000.0);
    let budget = &run.variant("budget").unwrap().summary;
    let none = &run.variant("no_budget").unwrap().summary;
    assert!(
        !budget.human_contacts.is_empty(),
        "the hand is never touched: the scene shows nothing"
    );
    for c in &budget.human_contacts {
        assert!((c.max_energy - limit).abs() < 1e-12);
        assert!(c.energy_onset <= limit && c.energy_transferred <= limit, "budget: {c:?}");
    }
    let worst = none
        .human_contacts
        .iter()
        .map(|c| c.energy_transferred.max(c.energy_onset))
        .fold(0.0, f64::max);
    assert!(
        worst > limit,
        "without the budget the hand gets at most {worst} J: the scene is too gentle"
    );
    // Passivity is not weakened: the controller's part stays round-off in the tank-on variants.
    for s in [budget, none] {
        assert!(
            s.max_controller_residual_window <= 1e-9,
            "{}: {}",
            s.variant,
            s.max_controller_residual_window
        );
        assert_eq!(s.unpaid_energy, 0.0, "{}", s.variant);
    }
    // The damper acted, and only where it may: within the band, while closing in.
    let log = run.variant("budget").unwrap();
    let damped: Vec<_> = log.samples.iter().filter(|s| s.people[0].control.damping > 0.0).collect();
    assert!(!damped.is_empty());
    for s in damped {
        let p = &s.people[0].control;
        assert!(p.distance <= 0.3 && p.robot_speed > p.allowed_speed, "{p:?}");
        assert!(
            p.damping <= p.effective_mass / 1e-3 * (1.0 + 1e-12),
            "above the deadbeat gain: {p:?}"
        );
    }
}

/// The arm's log with a person far away is the log without people, and the real scene's is
/// until the person first comes within the band.
#[test]
fn the_log_away_from_people_is_the_log_without_them() {
    let loaded = hand_scene();
    let mut without = loaded.scene.clone();
    let mut far = loaded.scene.clone();
    if let Engine::Rapier(r) = &mut without.engine {
        r.humans.clear();
    }
    if let Engine::Rapier(r) = &mut far.engine {
        for w in &mut r.humans[0].path {
            w.position = [3.0, 3.0, 0.5];
        }
    }
    let path = scenes().join("panda_human_hand.ron");
    let runs = [loaded.clone(), without.check(&path).unwrap(), far.check(&path).unwrap()].map(|s| simulate(&s).unwrap());
    let [with, without, far] = &runs;
    let same = |a: &Sample, b: &Sample| {
        let d = (&a.q - &b.q)
            .amax()
            .max((&a.qd - &b.qd).amax())
            .max((&a.control.torque - &b.control.torque).amax());
        d.max((a.control.total_energy - b.control.total_energy).abs())
    };
    for v in ["budget", "no_budget", "tank_off"] {
        let (a, b, c) = (
            &with.variant(v).unwrap().samples,
            &without.variant(v).unwrap().samples,
            &far.variant(v).unwrap().samples,
        );
        let far_worst = b.iter().zip(c).map(|(x, y)| same(x, y)).fold(0.0, f64::max);
        assert!(far_worst <= 1e-12, "{v}: a person 3 m away changes the log by {far_worst:e}");
        assert!(
            c.iter()
                .all(|s| s.people[0].control.distance > 0.3 && s.people[0].control.damping == 0.0)
        );
        let until = a.iter().position(|s| s.people[0].control.distance <= 0.3).unwrap();
        let near_worst = a[..until].iter().zip(b).map(|(x, y)| same(x, y)).fold(0.0, f64::max);
        assert!(
            until > 100 && near_worst <= 1e-12,
            "{v}: before the band ({until} periods) the log differs by {near_worst:e}"
        );
    }
}

#[test]
fn hostile_people_are_refused() {
    let model = Arc::new(panda());
    let loaded = hand_scene();
    let params = loaded.variants[0].params.clone();
    let mut c = Controller::new(model.clone(), params.clone(), &loaded.q0).unwrap();
    let (region, ball) = hand();
    let bad_regions = [
        BodyRegion {
            mass: f64::NAN,
            ..region.clone()
        },
        BodyRegion {
            mass: 0.0,
            ..region.clone()
        },
        BodyRegion {
            stiffness: -1.0,
            ..region.clone()
        },
        BodyRegion {
            max_force: f64::INFINITY,
            ..region.clone()
        },
        BodyRegion {
            max_energy: Some(-1.0),
            ..region.clone()
        },
    ];
    for r in bad_regions {
        assert!(c.watch_people(0.03, &[(r.clone(), ball.clone())]).is_err(), "{r:?}");
    }
    assert!(
        c.watch_people(0.03, &[(region.clone(), ObstacleShape::HalfSpace { normal: [0.0, 0.0, 1.0] })])
            .is_err()
    );
    assert!(c.watch_people(f64::NAN, &[hand()]).is_err());
    assert!(c.watch_people(0.03, &vec![hand(); 17]).is_err());
    assert!(c.people().is_empty(), "a refused list changed the people watched");
    assert!(c.set_person_motion(0, &Isometry3::identity(), &Vector3::zeros()).is_err());
    c.watch_people(0.03, &[hand()]).unwrap();
    for (pose, v) in [
        (Isometry3::translation(f64::NAN, 0.0, 0.0), Vector3::zeros()),
        (Isometry3::translation(1e9, 0.0, 0.0), Vector3::zeros()),
        (Isometry3::identity(), Vector3::new(0.0, f64::INFINITY, 0.0)),
    ] {
        assert!(c.set_person_motion(0, &pose, &v).is_err());
    }
    assert!(c.set_person_motion(1, &Isometry3::identity(), &Vector3::zeros()).is_err());
    let mut bad = params.clone();
    bad.safety = Some(SafetyParams {
        margin: 2.0,
        ..Default::default()
    });
    assert!(Controller::new(model.clone(), bad.clone(), &loaded.q0).is_err());
    bad.safety = Some(SafetyParams {
        band: 0.01,
        contact_distance: 0.02,
        ..Default::default()
    });
    assert!(Controller::new(model.clone(), bad, &loaded.q0).is_err());
    // The world refuses them too, and a refused person changes nothing.
    let mut sim = passive_impedance::rapier_sim(&loaded, &params).unwrap();
    let Engine::Rapier(world) = &loaded.scene.engine else { panic!() };
    let good = world.humans[0].clone();
    for h in [
        Human {
            path: vec![],
            ..good.clone()
        },
        Human {
            name: "a b".into(),
            ..good.clone()
        },
        Human {
            shape: ObstacleShape::Ball { radius: -1.0 },
            ..good.clone()
        },
        Human {
            tether: Tether {
                stiffness: f64::NAN,
                damping: None,
            },
            ..good.clone()
        },
        Human {
            path: vec![
                PoseWaypoint {
                    t: 1.0,
                    position: [0.8, 0.0, 0.5],
                    rpy: [0.0; 3],
                },
                PoseWaypoint {
                    t: 0.5,
                    position: [0.8, 0.0, 0.5],
                    rpy: [0.0; 3],
                },
            ],
            ..good.clone()
        },
    ] {
        assert!(sim.add_human(h).is_err());
    }
    // Too stiff a tether for the physics step, waypoints closer than the gap, and a person
    // where the arm is.
    assert!(
        sim.add_human(Human {
            tether: Tether {
                stiffness: 1e9,
                damping: None
            },
            ..good.clone()
        })
        .is_err()
    );
    let mut close = good.clone();
    close.path[1].t = close.path[0].t + 1e-9;
    assert!(sim.add_human(close).is_err());
    let mut inside = good.clone();
    for w in &mut inside.path {
        w.position = [0.385, 0.0, 0.55];
    }
    assert!(sim.add_human(inside).is_err());
    assert_eq!(sim.humans().len(), 1);
    // In a file: one line naming the field.
    let src = std::fs::read_to_string(scenes().join("panda_human_hand.ron")).unwrap();
    for (from, to, field) in [
        ("mass: 0.6", "mass: -0.6", "engine.humans[0].region.mass"),
        ("Ball(radius: 0.04)", "HalfSpace(normal: (0.0, 0.0, 1.0))", "engine.humans[0].shape"),
        (
            "(t: 1.0, position: (0.45",
            "(t: -1.0, position: (0.45",
            "engine.humans[0].path[1].t",
        ),
        (
            "(t: 1.0, position: (0.45, 0.0, 0.48))",
            "(t: 1.0, position: (0.45, 0.0, 0.48)), (t: 1.0, position: (0.0, 0.0, 0.3))",
            "engine.humans[0].path[2].t",
        ),
        ("margin: 0.8", "margin: 1.5", "controller.safety.margin"),
    ] {
        assert!(src.contains(from), "{from}");
        let e = Scene::load_str(&src.replace(from, to), &scenes().join("x.ron")).unwrap_err();
        assert!(e.to_string().contains(field), "{field}: {e}");
    }
    for (from, to, field) in [
        ("tether: (stiffness: 500.0)", "tether: (stiffness: 1e9)", "engine.humans[0].tether"),
        ("substeps: 2,", "substeps: 2, arm: (armature: 0.1),", "engine.arm.armature"),
    ] {
        assert!(src.contains(from), "{from}");
        let e = Scene::load_str(&src.replace(from, to), &scenes().join("x.ron")).unwrap_err();
        assert!(e.to_string().contains(field), "{field}: {e}");
    }
    // A person starting inside the arm is refused like an obstacle.
    let inside = src.replace("(t: 0.0, position: (0.8, 0.0, 0.48))", "(t: 0.0, position: (0.385, 0.0, 0.55))");
    let e = Scene::load_str(&inside, &scenes().join("x.ron")).unwrap_err();
    assert!(e.to_string().contains("engine.humans[0]"), "{e}");
}

/// The outputs of a run with people: the columns, one record per contact in `summary.json`, and
/// the people in the replay's frames.
#[test]
fn the_outputs_carry_the_people() {
    let dir = tempfile::tempdir().unwrap();
    let (folder, summaries) = run_scene_to_folder(&hand_scene(), dir.path(), false).unwrap();
    let csv = std::fs::read_to_string(folder.join("budget.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for c in [
        "human_distance",
        "human_approach_speed",
        "human_reduced_mass",
        "human_energy_predicted",
        "human_energy_limit",
        "human_contact_force",
        "human_energy_transferred",
        "safety_damping",
    ] {
        assert!(header.contains(&c), "no column {c}");
    }
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(folder.join("summary.json")).unwrap()).unwrap();
    let contacts = summary["variants"][0]["human_contacts"].as_array().unwrap();
    assert_eq!(contacts.len(), summaries[0].human_contacts.len());
    assert_eq!(contacts[0]["person"], "right_hand");
    for key in [
        "onset",
        "link",
        "energy_onset",
        "energy_transferred",
        "peak_force",
        "max_energy",
        "max_force",
    ] {
        assert!(contacts[0].get(key).is_some(), "no {key} in a contact record");
    }
    let replay = std::fs::read_to_string(folder.join("replay.html")).unwrap();
    assert!(replay.contains("\"people\":[["), "the replay has no people");
}

/// A part of the campaign (every 25th case, 20 cases) through the program: with the budget no
/// case exceeds the hand's limits on energy, without it some do; the controller makes nothing
/// in either. The whole campaign: `sweep sweeps/human_contact_campaign.ron` (docs/human_contact.md).
#[cfg(feature = "cli")]
#[test]
fn a_part_of_the_campaign_holds_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/human_contact_campaign.ron");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .args(["sweep", sweep.to_str().unwrap(), "--shard", "0/25", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cases = std::fs::read_to_string(dir.path().join("human_contact_campaign/cases.csv")).unwrap();
    let mut lines = cases.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap_or_else(|| panic!("no column {name}"));
    let (variant, onset, transferred, limit, made) = (
        col("variant"),
        col("human_energy_onset_max"),
        col("human_energy_transferred_max"),
        col("human_energy_limit"),
        col("made_controller"),
    );
    let _ = (col("human_force_max"), col("human_force_limit"), col("human_contacts"));
    let (mut rows, mut over_without) = (0, 0);
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let x = |i: usize| f[i].parse::<f64>().unwrap();
        rows += 1;
        assert!(x(made) <= 1e-9, "{line}");
        let worst = x(onset).max(x(transferred));
        match f[variant] {
            "budget" => assert!(worst <= x(limit), "the budget is exceeded: {line}"),
            _ => over_without += (worst > x(limit)) as usize,
        }
    }
    assert_eq!(rows, 40);
    assert!(
        over_without > 0,
        "no case exceeds the limit without the budget: the part is too gentle"
    );
}

/// A person watched but not yet placed acts on nothing; live parameter changes keep the people;
/// a capsule person (GJK closest points, no penetration depth) gets the budget too, also while
/// it intersects a link, without allocating anything new.
#[test]
fn people_survive_set_params_and_capsules_are_watched() {
    let model = Arc::new(panda());
    let loaded = hand_scene();
    let params = loaded.variants[0].params.clone();
    let q = loaded.q0.clone();
    let qd = vec![0.3; 7];
    let mut c = Controller::new(model.clone(), params.clone(), &q).unwrap();
    let forearm = ObstacleShape::Capsule {
        half_height: 0.1,
        radius: 0.04,
    };
    c.watch_people(0.03, &[(hand().0, forearm)]).unwrap();
    c.step(0.0, &q, &qd, 1e-3).unwrap();
    let r = c.people()[0];
    assert!(r.distance > 1e3 && r.damping == 0.0, "an unplaced person acts: {r:?}");
    c.set_params(params.clone()).unwrap();
    assert_eq!(c.people().len(), 1, "set_params dropped the people");
    // Placed across the TCP's capsule: intersecting, so at distance 0 and held.
    let mut data = Data::new(&model);
    dynamics::forward_kinematics(&model, &mut data, &q, None).unwrap();
    let tip = data.frame_placement(&model, model.tip_index()).unwrap().translation.vector;
    let free = c.step(1e-3, &q, &qd, 1e-3).unwrap().torque.clone();
    c.set_person_motion(0, &Isometry3::translation(tip.x, tip.y, tip.z + 0.05), &Vector3::zeros())
        .unwrap();
    let held = c.step(2e-3, &q, &qd, 1e-3).unwrap().torque.clone();
    let r = c.people()[0];
    assert_eq!(r.distance, 0.0, "{r:?}");
    assert!((r.normal.norm() - 1.0).abs() < 1e-12 && r.effective_mass.is_finite());
    assert!(r.damping > 0.0 || r.yield_force > 0.0 || r.robot_speed <= 0.0, "{r:?}");
    assert!((&held - &free).norm() > 0.0 || r.robot_speed <= 0.0);
}
