//! MuJoCo 3.17 as a second plant (feature `mujoco`, after `bash scripts/install-mujoco.sh`):
//! the MJCF written from the crate's model is the same chain (MuJoCo's `mj_fullM` against the
//! crate's mass matrix), and the MuJoCo scenes keep the books.

mod common;
use passive_impedance::prelude::*;
use passive_impedance::{dynamics, mujoco_mass_matrix};

/// A reproducible uniform number in [lo, hi) (splitmix64).
fn uniform(state: &mut u64, lo: f64, hi: f64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
}

fn models() -> Vec<RobotModel> {
    let dir = common::fixtures_dir();
    vec![
        RobotModel::planar_4r(),
        RobotModel::from_urdf_file(dir.join("panda_arm.urdf"), "panda_link8").unwrap(),
        RobotModel::from_urdf_file(dir.join("planar_4r.urdf"), "tip").unwrap_or_else(|_| RobotModel::planar_4r()),
    ]
}

#[test]
fn mujoco_mass_matrix_is_the_crates_at_random_states() {
    let mut seed = 7u64;
    for model in models() {
        let mut data = Data::new(&model);
        let mut worst = 0.0f64;
        for _ in 0..50 {
            let q: Vec<f64> = (0..model.nq()).map(|_| uniform(&mut seed, -3.0, 3.0)).collect();
            let mine = dynamics::mass_matrix(&model, &mut data, &q).unwrap().clone();
            let theirs = mujoco_mass_matrix(&model, &q).unwrap();
            let theirs = DMatrix::from_row_slice(model.nq(), model.nq(), &theirs);
            worst = worst.max((&theirs - &mine).norm() / mine.norm());
        }
        println!("{}: worst relative difference of M {worst:.3e}", model.name());
        assert!(worst < 1e-12, "{}: M differs by {worst:e} relative", model.name());
    }
}

fn load(name: &str) -> LoadedScene {
    Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

/// Every tank-on variant of the MuJoCo scenes makes no energy beyond MuJoCo's own part of the
/// residual, the controller's part stays at round-off, and every tank-off variant makes energy.
#[test]
fn mujoco_scenes_are_passive_with_the_tank_and_not_without() {
    for name in [
        "paper_experiment_1_mujoco.ron",
        "paper_experiment_2_mujoco.ron",
        "push_mujoco.ron",
        "contact_wall_mujoco.ron",
    ] {
        let scene = load(name);
        assert!(matches!(scene.scene.engine, Engine::Mujoco(_)), "{name}");
        let run = simulate(&scene).unwrap();
        for log in &run.logs {
            let s = &log.summary;
            println!(
                "{name} {}: made {:.3e} J, engine part {:.3e} J, controller part {:.3e} J, contact work {:.4} J",
                log.name,
                s.max_residual_window,
                s.max_engine_residual_window,
                s.max_controller_residual_window,
                log.samples.last().unwrap().ledger.external_work_contact
            );
            if s.tank_enabled {
                assert!(s.max_residual_window <= s.max_engine_residual_window + 1e-9, "{name} {}", log.name);
                assert!(s.max_controller_residual_window <= 1e-9, "{name} {}", log.name);
            } else {
                assert!(
                    s.max_controller_residual_window > 0.05,
                    "{name} {}: tank off made only {:e} J",
                    log.name,
                    s.max_controller_residual_window
                );
            }
        }
    }
}

/// The paper's claims on MuJoCo (RK4, one physics step per 1 ms period).
#[test]
fn the_papers_claims_hold_on_mujoco() {
    let s1 = load("paper_experiment_1_mujoco.ron");
    let exp1 = simulate(&s1).unwrap();
    let exp2 = simulate(&load("paper_experiment_2_mujoco.ron")).unwrap();
    let tank = &s1.variants[0].params.tank;
    for c in passive_impedance::paper_claims(&exp1, &exp2, tank.s_min, tank.s_max).unwrap() {
        println!("{}: {} — {}", c.id, c.measured, if c.holds { "holds" } else { "FAILS" });
        assert!(c.holds, "{}: {}", c.id, c.measured);
    }
}

/// The first experiment's primary-error curve on MuJoCo stays within 5 mm of the reference
/// engine's at every logged time (rapier: within 1.9 mm).
#[test]
fn mujoco_primary_error_follows_the_reference_engine() {
    let reference = simulate(&load("paper_experiment_1.ron")).unwrap();
    let mujoco = simulate(&load("paper_experiment_1_mujoco.ron")).unwrap();
    for log in &mujoco.logs {
        let r = reference.variant(&log.name).unwrap();
        let mut worst = 0.0f64;
        for s in &log.samples {
            // The reference engine logs every period and the final state: the same times.
            let k = (s.t() / 0.001).round() as usize;
            let other = &r.samples[k];
            assert!((other.t() - s.t()).abs() < 1e-9);
            worst = worst.max((other.control.primary_error - s.control.primary_error).abs());
        }
        println!("{}: primary error within {worst:.3e} m of the reference engine's", log.name);
        assert!(worst < 5e-3, "{}: {worst} m", log.name);
    }
}

/// The logged kinetic energy is ½ q̇ᵀ M q̇ of the logged state (MuJoCo's state, the crate's M).
#[test]
fn logged_kinetic_energy_is_that_of_the_logged_state() {
    let scene = load("push_mujoco.ron");
    let run = simulate(&scene).unwrap();
    let mut data = Data::new(&scene.model);
    for log in &run.logs {
        let mut worst = 0.0f64;
        for s in log.samples.iter().step_by(7) {
            let m = dynamics::mass_matrix(&scene.model, &mut data, s.q.as_slice()).unwrap();
            let ke = 0.5 * s.qd.dot(&(m * &s.qd));
            worst = worst.max((ke - s.control.kinetic_energy).abs() / ke.max(1e-3));
        }
        assert!(worst < 1e-12, "{}: {worst:e}", log.name);
    }
}

/// The contact torque booked from MuJoCo's `qfrc_constraint` is the crate's `J_pᵀ f` of the
/// contact force MuJoCo reports at its point (a frictionless wall: every force along one normal,
/// so the force-weighted point is exact), on the link the wall touches.
#[test]
fn contact_torque_is_the_jacobian_transpose_of_the_contact_force() {
    let scene = load("contact_wall_mujoco.ron");
    let run = simulate(&scene).unwrap();
    let log = run.variant("tank_on").unwrap();
    let mut data = Data::new(&scene.model);
    let n = scene.model.nq();
    let mut jp = nalgebra::Matrix3xX::zeros(n);
    let (mut checked, mut worst) = (0, 0.0f64);
    for s in &log.samples {
        let f = s.ledger.contact_force;
        if f.norm() < 1.0 {
            continue;
        }
        // The wall's face x = 1.0 pushes along −x.
        assert!(f.x < 0.0 && f.y.abs() < 1e-9 * f.norm(), "t = {}: contact force {f:?}", s.t());
        dynamics::forward_kinematics(&scene.model, &mut data, s.q.as_slice(), None).unwrap();
        let best = (0..n)
            .map(|b| {
                data.point_jacobian(b, &s.ledger.contact_point, &mut jp).unwrap();
                (jp.transpose() * f - &s.tau_ext).norm() / s.tau_ext.norm()
            })
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(best);
        checked += 1;
    }
    println!("{checked} periods in contact: J_pᵀf within {worst:.2e} relative of qfrc_constraint");
    assert!(checked > 100, "only {checked} periods in contact");
    assert!(worst < 1e-9, "{worst}");
}

/// `--engine`: a rapier scene moved to MuJoCo is the MuJoCo scene (same world, MuJoCo's
/// defaults), and the reference engine refuses a world with pushes.
#[test]
fn a_scene_runs_on_another_engine() {
    let moved = load("push.ron").on_engine(EngineKind::Mujoco).unwrap();
    assert_eq!(moved.scene.name, "push_mujoco");
    let own = load("push_mujoco.ron");
    let (a, b) = (simulate(&moved).unwrap(), simulate(&own).unwrap());
    for (x, y) in a.logs.iter().zip(&b.logs) {
        assert_eq!(x.samples, y.samples, "{}", x.name);
    }
    let e = load("push.ron").on_engine(EngineKind::Reference).unwrap_err();
    assert!(e.to_string().contains("cannot model the scene's pushes"), "{e}");
    let r = load("paper_experiment_1_mujoco.ron").on_engine(EngineKind::Reference).unwrap();
    let reference = simulate(&r).unwrap();
    let own = simulate(&load("paper_experiment_1.ron")).unwrap();
    assert_eq!(reference.logs[0].samples, own.logs[0].samples);
}

/// `compare`: every variant on rapier and MuJoCo, the differences against rapier, the books'
/// split, and the three outputs written.
#[test]
fn compare_writes_the_table_and_the_overlay() {
    let scene = load("contact_wall.ron");
    let c = passive_impedance::compare_engines(&scene, &[EngineKind::Rapier, EngineKind::Mujoco]).unwrap();
    assert_eq!(c.rows.len(), 2 * scene.variants.len());
    for pair in c.rows.chunks(2) {
        let (r, m) = (&pair[0], &pair[1]);
        assert_eq!((r.engine, m.engine), (EngineKind::Rapier, EngineKind::Mujoco));
        assert_eq!(r.primary_difference, 0.0);
        // The same arm against the same wall: the errors agree to a centimetre, both engines
        // feel the wall, and the split adds up to what was made (within the split's own slack).
        assert!(m.primary_difference > 0.0 && m.primary_difference < 0.01, "{m:?}");
        assert!(r.peak_contact_force > 10.0 && m.peak_contact_force > 10.0);
        assert!(m.energy_made <= m.engine_part + m.controller_part + 1e-9);
    }
    assert!(passive_impedance::compare_engines(&scene, &[EngineKind::Rapier]).is_err());
    let e = passive_impedance::compare_engines(&scene, &[EngineKind::Rapier, EngineKind::Reference]).unwrap_err();
    assert!(e.to_string().contains("cannot model the scene's obstacles"), "{e}");
    let out = tempfile::tempdir().unwrap();
    let dir = c.write(&scene, out.path()).unwrap();
    for f in ["compare.csv", "compare.md", "compare.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + c.rows.len());
}

/// A campaign moved to MuJoCo by `engine: Some(Mujoco)`: its cases run on MuJoCo, passive
/// with the tank.
#[test]
fn the_push_campaign_runs_on_mujoco() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/push_campaign_mujoco.ron");
    let campaign = passive_impedance::Campaign::load(path).unwrap();
    assert!(matches!(campaign.scenes()[0].scene.engine, Engine::Mujoco(_)));
    for k in 0..3 {
        let case = campaign.case(k).unwrap();
        let result = campaign.run_case(&case);
        assert_eq!(result.scene, "push_train_mujoco");
        for row in &result.rows {
            assert!(row.fault.is_empty(), "{}", row.fault);
            if row.variant != "tank_off" {
                assert!(
                    row.made_controller.unwrap() <= 1e-9,
                    "case {k} {}: {:?}",
                    row.variant,
                    row.made_controller
                );
                assert!(row.made.unwrap() <= row.made_engine.unwrap() + 1e-9);
            }
        }
    }
}

/// The program runs the MuJoCo scenes with no environment variable set (the build script's
/// rpath finds the library) and writes every column the rapier scene writes.
#[test]
fn the_program_runs_mujoco_scenes_with_the_columns_of_rapier() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = tempfile::tempdir().unwrap();
    let header = |scene: &str, engine: Option<&str>, folder: &str, variant: &str| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_passive-impedance"));
        cmd.arg("run").arg(root.join("scenes").join(scene)).arg("--out").arg(out.path());
        if let Some(e) = engine {
            cmd.args(["--engine", e]);
        }
        let o = cmd.env_remove("LD_LIBRARY_PATH").output().unwrap();
        assert!(o.status.success(), "{scene}: {}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(out.path().join(folder).join(format!("{variant}.csv"))).unwrap();
        text.lines().next().unwrap().to_string()
    };
    for (scene, variant) in [("push", "refill"), ("contact_wall", "tank_on")] {
        let rapier = header(&format!("{scene}.ron"), None, scene, variant);
        let mujoco = header(&format!("{scene}_mujoco.ron"), None, &format!("{scene}_mujoco"), variant);
        let moved = header(&format!("{scene}.ron"), Some("mujoco"), &format!("{scene}_mujoco"), variant);
        assert_eq!(rapier, mujoco, "{scene}");
        assert_eq!(rapier, moved, "{scene}");
    }
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_passive-impedance"))
        .args(["run", "--engine", "reference"])
        .arg(root.join("scenes/contact_wall.ron"))
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.lines().count() == 1 && err.contains("reference engine cannot model"),
        "{err}"
    );
}

fn spec_of(scene: &LoadedScene) -> MujocoSpec {
    let Engine::Mujoco(m) = &scene.scene.engine else {
        panic!("not a MuJoCo scene")
    };
    MujocoSpec {
        arm: ArmSpec {
            model: scene.model.clone(),
            params: scene.variants[0].params.clone(),
            q0: scene.q0.clone(),
            qd0: scene.qd0.clone(),
            options: m.world.arm.clone(),
            pushes: scene.pushes.clone(),
            reaction: m.world.fault_reaction,
        },
        obstacles: m.world.obstacles.clone(),
        timing: Timing {
            dt: scene.scene.dt,
            substeps: 1,
        },
        integrator: m.integrator,
        solver_iterations: m.world.solver_iterations,
    }
}

/// Hostile values through the API are refused with a one-line error, never a panic or a NaN
/// arm; a refused hand force changes nothing.
#[test]
fn hostile_mujoco_specs_are_refused() {
    let scene = load("contact_wall_mujoco.ron");
    let base = spec_of(&scene);
    let nan = f64::NAN;
    type Change = Box<dyn Fn(&mut MujocoSpec)>;
    let cases: Vec<(&str, Change)> = vec![
        ("q0 too short", Box::new(|s| s.arm.q0.pop().map(|_| ()).unwrap())),
        ("q0 NaN", Box::new(move |s| s.arm.q0[0] = nan)),
        ("qd0 infinite", Box::new(|s| s.arm.qd0[1] = f64::INFINITY)),
        ("qd0 too long", Box::new(|s| s.arm.qd0.push(0.0))),
        ("dt NaN", Box::new(move |s| s.timing.dt = nan)),
        ("dt negative", Box::new(|s| s.timing.dt = -1e-3)),
        ("no substeps", Box::new(|s| s.timing.substeps = 0)),
        ("usize::MAX substeps", Box::new(|s| s.timing.substeps = usize::MAX)),
        ("no solver iterations", Box::new(|s| s.solver_iterations = 0)),
        ("a million solver iterations", Box::new(|s| s.solver_iterations = 1_000_000)),
        ("link radius NaN", Box::new(move |s| s.arm.options.link_radius = nan)),
        ("base infinite", Box::new(|s| s.arm.options.base[2] = f64::INFINITY)),
        ("armature negative", Box::new(|s| s.arm.options.armature = -1.0)),
        (
            "obstacle of radius NaN",
            Box::new(move |s| {
                s.obstacles
                    .push(Obstacle::fixed(ObstacleShape::Ball { radius: nan }, [3.0, 3.0, 0.0]))
            }),
        ),
        (
            "half-space of normal zero",
            Box::new(|s| {
                s.obstacles
                    .push(Obstacle::fixed(ObstacleShape::HalfSpace { normal: [0.0; 3] }, [0.0, -3.0, 0.0]))
            }),
        ),
        (
            "push on body 99",
            Box::new(|s| {
                s.arm.pushes.push(passive_impedance::ResolvedPush {
                    body: 99,
                    point: Vector3::zeros(),
                    direction: Vector3::x(),
                    peak: 1.0,
                    onset: 0.0,
                    duration: 0.1,
                    profile: passive_impedance::PushProfile::default(),
                })
            }),
        ),
    ];
    for (what, change) in &cases {
        let mut s = base.clone();
        change(&mut s);
        let e = MujocoSim::new(s).expect_err(what);
        println!("{what}: {e}");
        assert!(!e.to_string().is_empty() && !e.to_string().contains('\n'), "{what}");
    }
    // A valid world runs; a refused hand force changes nothing.
    let mut sim = MujocoSim::new(base.clone()).unwrap();
    for _ in 0..10 {
        sim.step();
    }
    let bad = HandForce {
        body: 0,
        point: Vector3::zeros(),
        force: Vector3::new(nan, 0.0, 0.0),
    };
    assert!(sim.set_hand_forces(vec![bad]).is_err());
    let mut twin = MujocoSim::new(base.clone()).unwrap();
    for _ in 0..10 {
        twin.step();
    }
    for _ in 0..50 {
        sim.step();
        twin.step();
        assert_eq!(sim.sample(), twin.sample());
    }
    // The MJCF of the world names the model.
    let xml = passive_impedance::arm_mjcf(
        &base.arm.model,
        &passive_impedance::MjcfWorld {
            arm: &base.arm.options,
            obstacles: &base.obstacles,
            timestep: 1e-3,
            integrator: MujocoIntegrator::Euler,
            iterations: 100,
        },
    )
    .unwrap();
    assert!(xml.starts_with("<mujoco model="));
}

/// A half-space on MuJoCo is the side opposite its normal, as on rapier: the wall of
/// contact_wall as a half-space gives the same contact as the box's face.
#[test]
fn a_half_space_is_the_side_opposite_its_normal() {
    let scene = load("contact_wall_mujoco.ron");
    let mut spec = spec_of(&scene);
    let run = |spec: MujocoSpec| {
        let mut sim = MujocoSim::new(spec).unwrap();
        let mut peak = 0.0f64;
        for _ in 0..3000 {
            sim.step();
            peak = peak.max(sim.sample().ledger.contact_force.norm());
        }
        (peak, sim.sample().control.primary_error)
    };
    let (peak_box, error_box) = run(spec.clone());
    // The box's face is the plane x = 1.0 with the wall behind it.
    spec.obstacles = vec![Obstacle::fixed(
        ObstacleShape::HalfSpace { normal: [-1.0, 0.0, 0.0] },
        [1.0, 0.5, 0.0],
    )];
    let (peak_plane, error_plane) = run(spec);
    println!("box: peak {peak_box:.2} N, error {error_box:.5} m; half-space: peak {peak_plane:.2} N, error {error_plane:.5} m");
    assert!(peak_box > 10.0);
    assert!((peak_box - peak_plane).abs() < 0.05 * peak_box);
    assert!((error_box - error_plane).abs() < 1e-3);
}

/// Every shipped rapier scene runs on MuJoCo (`--engine mujoco`): obstacles, pushes, torque
/// limits, the observer, full pose, three levels and their stiffness commands; with the tank the
/// controller makes nothing beyond what it could not pay (the `unsettled` variant clips its
/// limits without settling them in the tank, by design).
#[test]
fn every_rapier_scene_runs_passively_on_mujoco() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    let mut ran = 0;
    for path in names {
        let scene = Scene::load(&path).unwrap();
        if !matches!(scene.scene.engine, Engine::Rapier(_)) {
            continue;
        }
        // MuJoCo does not hold people yet: such a scene is refused in one line.
        if scene.scene.engine.world().is_some_and(|w| !w.humans.is_empty()) {
            let e = scene.on_engine(EngineKind::Mujoco).unwrap_err().to_string();
            assert!(e.contains("humans") && !e.contains('\n'), "{e}");
            continue;
        }
        let moved = scene.on_engine(EngineKind::Mujoco).unwrap();
        let run = simulate(&moved).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for log in run.logs.iter().filter(|l| l.summary.tank_enabled && l.name != "unsettled") {
            let s = &log.summary;
            assert!(
                s.max_controller_residual_window <= s.unpaid_energy + 1e-9,
                "{} {}: the controller made {:e} J",
                moved.scene.name,
                log.name,
                s.max_controller_residual_window
            );
            assert!(s.max_residual_window <= s.max_engine_residual_window + s.unpaid_energy + 1e-9);
        }
        ran += 1;
    }
    assert!(ran >= 8, "only {ran} rapier scenes");
}

/// A chain with a massless link (allowed by the model: a frame-only link, its inertia folded
/// into the next) and names that are XML: MuJoCo gets an MJCF it loads, with the same M (a
/// joint's name has no quote: it names a CSV column; the model's and the frame's may).
#[test]
fn massless_links_and_xml_names_load_into_mujoco() {
    use nalgebra::{Isometry3, Matrix3, Vector3};
    let joints = vec![
        Joint::revolute("a'<&>", Isometry3::identity(), Vector3::z()),
        Joint::revolute("b", Isometry3::translation(0.3, 0.0, 0.0), Vector3::y()),
        Joint::prismatic("c", Isometry3::translation(0.3, 0.0, 0.0), Vector3::x()),
    ];
    let bodies = vec![
        passive_impedance::Inertia::point_mass(1.0, Vector3::new(0.15, 0.0, 0.0)),
        passive_impedance::Inertia {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        },
        passive_impedance::Inertia {
            mass: 0.7,
            com: Vector3::new(0.1, 0.0, 0.0),
            inertia: Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 2e-3)),
        },
    ];
    let frames = vec![passive_impedance::Frame {
        name: "tip<\"".into(),
        body: Some(2),
        placement: Isometry3::translation(0.2, 0.0, 0.0),
    }];
    let model = RobotModel::new(
        "weird \"<model>\" & co",
        joints,
        bodies,
        frames,
        "tip<\"",
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    let q = [0.3, -0.7, 0.05];
    let mut data = Data::new(&model);
    let mine = dynamics::mass_matrix(&model, &mut data, &q).unwrap().clone();
    let theirs = DMatrix::from_row_slice(3, 3, &mujoco_mass_matrix(&model, &q).unwrap());
    let e = (&theirs - &mine).norm() / mine.norm();
    println!("massless link: M within {e:.2e}");
    assert!(e < 1e-12, "{e}");
}

/// Scripted obstacles (mocap bodies) do not shift the arm's bodies: push_mujoco with two
/// scripted obstacles far from the arm is push_mujoco, sample for sample, and a push on a link
/// moves that link (its port work is the one booked for it).
#[test]
fn scripted_obstacles_leave_the_arms_bodies_in_place() {
    let scene = load("push_mujoco.ron");
    let mut spec = spec_of(&scene);
    let far = |x: f64| Obstacle {
        script: vec![
            passive_impedance::PoseWaypoint {
                t: 0.0,
                position: [x, 5.0, 0.0],
                rpy: [0.0; 3],
            },
            passive_impedance::PoseWaypoint {
                t: 6.0,
                position: [x, 6.0, 0.0],
                rpy: [0.0, 0.0, 1.0],
            },
        ],
        ..Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [0.0; 3])
    };
    let mut plain = MujocoSim::new(spec.clone()).unwrap();
    spec.obstacles = vec![far(5.0), far(-5.0)];
    let mut scripted = MujocoSim::new(spec).unwrap();
    let mut pushed = 0.0f64;
    for _ in 0..3000 {
        plain.step();
        scripted.step();
        assert_eq!(plain.sample(), scripted.sample(), "t = {}", plain.t());
        pushed = pushed.max(plain.sample().ledger.external_work_push.abs());
    }
    assert!(pushed > 1.0, "the pushes did {pushed} J");
}

/// A MuJoCo scene is not a rapier scene: `rapier_sim` refuses it rather than guess.
#[test]
fn rapier_sim_refuses_a_mujoco_scene() {
    let scene = load("push_mujoco.ron");
    let Err(e) = passive_impedance::rapier_sim(&scene, &scene.variants[0].params) else {
        panic!("a MuJoCo scene ran on rapier");
    };
    assert!(e.to_string().contains("not a rapier scene"), "{e}");
}

fn scene_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)
}

/// MuJoCo holds no people yet: a scene made in code with people on MuJoCo is refused by the
/// check every scene goes through, naming `engine.humans`, with the words `on_engine` refuses
/// the move with; a checked scene changed to that afterwards is refused by `mujoco_sim` and by
/// `simulate` (they ran it without its people: no contacts, where rapier has two).
#[test]
fn a_mujoco_scene_with_people_is_refused_by_the_one_check() {
    let path = scene_path("panda_human_hand.ron");
    let loaded = Scene::load(&path).unwrap();
    let Engine::Rapier(world) = &loaded.scene.engine else {
        panic!("panda_human_hand is a rapier scene")
    };
    assert!(!world.humans.is_empty());
    let on_mujoco = Engine::Mujoco(Box::new(passive_impedance::MujocoParams {
        integrator: MujocoIntegrator::Euler,
        world: passive_impedance::RapierParams {
            solver_iterations: 100,
            ..(**world).clone()
        },
    }));
    let mut scene = loaded.scene.clone();
    scene.engine = on_mujoco.clone();
    let e = scene.check(&path).expect_err("a MuJoCo scene with people was accepted");
    println!("check: {e}");
    assert_eq!(e.field, "engine.humans", "{e}");
    assert!(e.reason.contains("MuJoCo cannot hold the scene's humans"), "{e}");
    let moved = loaded.clone().on_engine(EngineKind::Mujoco).expect_err("moved with its people");
    assert_eq!((moved.field.as_str(), moved.reason.as_str()), ("engine.humans", e.reason.as_str()));
    // Changed after its check: the plant's check again where the MuJoCo world is built.
    let mut changed = loaded.clone();
    changed.scene.engine = on_mujoco;
    let e = passive_impedance::mujoco_sim(&changed, &changed.variants[0].params).expect_err("built without its people");
    assert!(e.to_string().contains("engine.humans"), "{e}");
    let e = simulate(&changed).expect_err("ran without its people");
    assert!(e.to_string().contains("engine.humans") && !e.to_string().contains('\n'), "{e}");
}

/// MuJoCo's M at a state too large for the model is refused as the crate's own is (f64::MAX on
/// a slide joint made NaN entries that were returned as Ok).
#[test]
fn mujoco_mass_matrix_refuses_a_non_finite_result() {
    use nalgebra::{Isometry3, Matrix3, Vector3};
    let joints = vec![
        Joint::prismatic("slide", Isometry3::identity(), Vector3::x()),
        Joint::revolute("hinge", Isometry3::translation(0.3, 0.0, 0.0), Vector3::z()),
    ];
    let body = passive_impedance::Inertia {
        mass: 1.0,
        com: Vector3::new(0.15, 0.0, 0.0),
        inertia: Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 2e-3)),
    };
    let frames = vec![passive_impedance::Frame {
        name: "tip".into(),
        body: Some(1),
        placement: Isometry3::translation(0.3, 0.0, 0.0),
    }];
    let model = RobotModel::new(
        "slide_hinge",
        joints,
        vec![body, body],
        frames,
        "tip",
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    let q = [f64::MAX, 0.0];
    let mut data = Data::new(&model);
    let mine = dynamics::mass_matrix(&model, &mut data, &q).expect_err("the crate's M accepted it");
    assert_eq!(mine, StateError::NonFiniteResult { what: "mass matrix" });
    let theirs = mujoco_mass_matrix(&model, &q).expect_err("MuJoCo's M accepted it");
    println!("{theirs}");
    assert_eq!(theirs.to_string(), format!("q: {mine}"));
    // The same model at a plain state is still the crate's M.
    let q = [0.2, 0.7];
    let mine = dynamics::mass_matrix(&model, &mut data, &q).unwrap().clone();
    let theirs = DMatrix::from_row_slice(2, 2, &mujoco_mass_matrix(&model, &q).unwrap());
    assert!((&theirs - &mine).norm() < 1e-12 * mine.norm());
    // q is checked as dynamics::mass_matrix checks it.
    assert!(mujoco_mass_matrix(&model, &[f64::NAN, 0.0]).is_err());
    assert!(mujoco_mass_matrix(&model, &[0.0]).is_err());
}

/// An obstacle that overlaps a link where the arm starts is refused by MuJoCo as by the scene
/// loader, in the same words, naming the obstacle (MuJoCo pushed it out with 17 kN).
#[test]
fn mujoco_refuses_an_obstacle_the_arm_starts_in() {
    let path = scene_path("contact_wall_mujoco.ron");
    let scene = Scene::load(&path).unwrap();
    let mut spec = spec_of(&scene);
    let base = spec.arm.options.base;
    let inside = Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, base);
    spec.obstacles.push(inside.clone());
    let k = spec.obstacles.len() - 1;
    let e = MujocoSim::new(spec).expect_err("an obstacle inside the arm was accepted");
    println!("MujocoSim::new: {e}");
    let passive_impedance::MujocoError::Field(e) = e else {
        panic!("{e}")
    };
    assert_eq!(e.field, format!("obstacles[{k}]"));
    let mut file = scene.scene.clone();
    file.engine.world_mut().unwrap().obstacles.push(inside);
    let loader = file.check(&path).expect_err("the loader accepted it");
    assert_eq!((loader.field, loader.reason), (format!("engine.obstacles[{k}]"), e.reason));
    // Away from the arm, it is accepted.
    let mut spec = spec_of(&scene);
    spec.obstacles
        .push(Obstacle::fixed(ObstacleShape::Ball { radius: 0.1 }, [3.0, 3.0, 0.0]));
    assert!(MujocoSim::new(spec).is_ok());
}
