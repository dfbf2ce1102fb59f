//! Evaluating the dynamics allocates nothing after setup (counting global allocator).

mod common;
use passive_impedance::dynamics::*;
use passive_impedance::{Data, RobotModel};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;
thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static A: Counting = Counting;

/// Allocations made on this thread while `f` runs.
fn allocations(f: impl FnOnce()) -> usize {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    COUNT.with(|c| c.get())
}

#[test]
fn counter_sees_allocations() {
    // The instrument works: a Vec allocates.
    assert!(allocations(|| drop(std::hint::black_box(vec![1.0f64; 8]))) >= 1);
}

#[test]
fn dynamics_allocate_nothing_after_setup() {
    for model in [RobotModel::planar_4r(), common::panda(), common::chain(12)] {
        let mut data = Data::new(&model);
        let n = model.nq();
        let q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64 - 0.5).collect();
        let qd: Vec<f64> = (0..n).map(|i| 0.2 - 0.1 * i as f64).collect();
        let tau = vec![0.5; n];
        let count = allocations(|| {
            for _ in 0..10 {
                std::hint::black_box(mass_matrix(&model, &mut data, &q).unwrap());
                std::hint::black_box(coriolis_matrix(&model, &mut data, &q, &qd).unwrap());
                std::hint::black_box(gravity_torque(&model, &mut data, &q).unwrap());
                std::hint::black_box(jacobian(&model, &mut data, &q).unwrap());
                std::hint::black_box(jacobian_time_derivative(&model, &mut data, &q, &qd).unwrap());
                std::hint::black_box(nonlinear_effects(&model, &mut data, &q, &qd).unwrap());
                std::hint::black_box(inverse_dynamics(&model, &mut data, &q, &qd, &tau).unwrap());
                let _ = std::hint::black_box(forward_dynamics(&model, &mut data, &q, &qd, &tau).unwrap());
                std::hint::black_box(kinetic_energy(&model, &mut data, &q, &qd).unwrap());
                compute_all_terms(&model, &mut data, &q, &qd).unwrap();
            }
        });
        assert_eq!(count, 0, "{}: {count} allocations in 10 evaluations", model.name());
    }
}

fn controller_for(model: RobotModel, m: usize, initial: f64, kappa: f64) -> (passive_impedance::Controller, Vec<f64>) {
    use passive_impedance::prelude::*;
    let n = model.nq();
    let coords = [Coordinate::X, Coordinate::Y, Coordinate::Z];
    let q0: Vec<f64> = (0..n).map(|i| 0.4 - 0.25 * i as f64).collect();
    let p = ControllerParams {
        primary: PrimaryTask {
            coordinates: coords[..m].to_vec(),
            target: vec![0.4; m],
            stiffness: Stiffness::varying(
                100.0,
                Profile::Sinusoid {
                    amplitude: 10.0,
                    omega: 5.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(5.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![0.0; n],
            stiffness: Stiffness::varying(
                20.0,
                Profile::PiecewiseLinear {
                    samples: vec![(0.0, 0.0), (0.01, 5.0)],
                },
            ),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial,
            kappa: [kappa; 2],
            ..Default::default()
        },
        singularity: Default::default(),
        ..Default::default()
    };
    (Controller::new(std::sync::Arc::new(model), p, &q0).unwrap(), q0)
}

#[test]
fn controller_step_allocates_nothing() {
    // The 12-joint chain: every matrix product then exceeds nalgebra's small-size path.
    for (model, m) in [(RobotModel::planar_4r(), 2), (common::panda(), 3), (common::chain(12), 3)] {
        let name = model.name().to_string();
        // A nearly empty tank, so that the steps go through the flow scaling.
        let (mut c, q0) = controller_for(model, m, 0.12, 0.0);
        let qd = vec![0.3; q0.len()];
        c.step(0.0, &q0, &qd, 1e-3).unwrap(); // first call outside the count
        let count = allocations(|| {
            for k in 1..50 {
                std::hint::black_box(c.step(k as f64 * 1e-3, &q0, &qd, 1e-3).unwrap());
            }
        });
        assert_eq!(count, 0, "{name}: {count} allocations in 49 controller steps");
    }
}

#[test]
fn reference_simulator_step_allocates_nothing() {
    for (model, m) in [(RobotModel::planar_4r(), 2), (common::panda(), 3)] {
        let name = model.name().to_string();
        // A nearly full tank with refill: the steps must cap the refill at S_max (bisection).
        let (c, q0) = controller_for(model, m, 40.0 - 1e-7, 0.8);
        let qd = vec![0.3; q0.len()];
        let mut sim = passive_impedance::ReferenceSimulator::new(c, &q0, &qd).unwrap();
        sim.step(1e-3).unwrap();
        let count = allocations(|| {
            for _ in 0..50 {
                std::hint::black_box(sim.step(1e-3).unwrap());
            }
        });
        assert_eq!(count, 0, "{name}: {count} allocations in 50 RK4 steps");
        assert!(sim.limited_steps > 0, "{name}: the flow scaling path was not exercised");
    }
}

/// The ECS systems of a pushed arm (without logging) allocate nothing, also with a kinematic
/// obstacle the app moves every period; rapier's own world step does, and is counted for the
/// record.
#[test]
fn ecs_tick_allocations() {
    use passive_impedance::prelude::*;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron");
    let loaded = passive_impedance::Scene::load(&path).unwrap();
    let (mut world, mut schedule, _) = scene_world(&loaded, &loaded.variants[0].params, &[], false).unwrap();
    // A kinematic obstacle the app moves every period (its pose is checked every period).
    let ball = Obstacle::fixed(ObstacleShape::Ball { radius: 0.05 }, [3.0, 3.0, 0.0]);
    let o = world
        .spawn((ObstacleCollider(ball), ObstaclePose(Isometry3::translation(3.0, 3.0, 0.0))))
        .id();
    let move_it = |world: &mut bevy_ecs::world::World, k: usize| {
        world.get_mut::<ObstaclePose>(o).unwrap().0 = Isometry3::translation(3.0, 3.0 + 1e-4 * (k % 100) as f64, 0.0);
    };
    for k in 0..1100 {
        move_it(&mut world, k);
        schedule.run(&mut world); // warm up, into the first push (t = 1 s)
    }
    // The arm's own systems, without the physics step, must not allocate.
    let mut ours = arm_systems_schedule();
    ours.run(&mut world);
    let arm_systems = allocations(|| {
        for k in 0..100 {
            move_it(&mut world, k);
            ours.run(&mut world);
        }
    });
    assert!(world.get::<ObstacleFailed>(o).is_none(), "{:?}", world.get::<ObstacleFailed>(o));
    let physics_only = allocations(|| {
        for _ in 0..100 {
            world.resource_mut::<RapierWorld>().0.step();
        }
    });
    eprintln!("allocations in 100 ticks: arm systems {arm_systems}; rapier's world step {physics_only}");
    assert_eq!(arm_systems, 0, "the arm systems allocate");
}

/// Full-pose tasks, moving targets, torque limits and the observer allocate nothing either: the
/// Panda holding a pose with a varying rotational stiffness while an application streams a
/// moving pose command (also with its effort and rate limits and the momentum observer), the 4R
/// arm tracking its circle with a moving posture, and the 4R arm at its torque limits, both
/// through the controller step and the RK4 step (with its passivity check and refinement).
#[test]
fn full_pose_and_moving_targets_allocate_nothing() {
    use passive_impedance::ReferenceSimulator;
    use passive_impedance::{Controller, PoseCommand};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for (scene, stream) in [
        ("panda_pose_push.ron", true),
        ("tracking_circle.ron", false),
        // Torque limits, the observer and the collision flag; limits settled on the RK4 path.
        ("panda_limits_push.ron", true),
        ("saturation.ron", false),
    ] {
        let loaded = passive_impedance::Scene::load(dir.join(scene)).unwrap();
        let params = loaded.variants[0].params.clone();
        let mut c = Controller::new(loaded.model.clone(), params, &loaded.q0).unwrap();
        let qd = vec![0.2; loaded.q0.len()];
        let base = c.primary_command(0.0);
        let command = |k: usize| PoseCommand {
            position: base.position + nalgebra::Vector3::new(1e-4 * k as f64, 0.0, 0.0),
            velocity: nalgebra::Vector3::new(0.1, 0.0, 0.0),
            orientation: nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 1e-3 * k as f64) * base.orientation,
            angular_velocity: nalgebra::Vector3::new(0.0, 0.0, 1.0),
        };
        c.step(0.0, &loaded.q0, &qd, 1e-3).unwrap();
        let mut steps = 0;
        for k in 1..200 {
            if stream {
                let streamed = allocations(|| c.set_primary_target(command(k)).unwrap());
                assert_eq!(streamed, 0, "{scene}: streaming a pose command allocates");
            }
            steps += allocations(|| {
                std::hint::black_box(c.step(1.0 + k as f64 * 1e-3, &loaded.q0, &qd, 1e-3).unwrap());
            });
        }
        assert_eq!(steps, 0, "{scene}: {steps} allocations in 199 controller steps");
        let mut sim = ReferenceSimulator::new(c, &loaded.q0, &qd).unwrap();
        sim.step(1e-3).unwrap();
        let rk4 = allocations(|| {
            for _ in 0..200 {
                std::hint::black_box(sim.step(1e-3).unwrap());
            }
        });
        assert_eq!(rk4, 0, "{scene}: {rk4} allocations in 200 RK4 steps");
    }
}

/// The reference engine's refinement of steps that make energy (a circle far faster than the
/// step) allocates nothing either.
#[test]
fn refined_reference_steps_allocate_nothing() {
    use passive_impedance::{Controller, Trajectory};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/tracking_circle.ron");
    let loaded = passive_impedance::Scene::load(&path).unwrap();
    let mut params = loaded.variants[0].params.clone();
    params.primary.trajectory = Some(Trajectory::Circle {
        center: [0.6, 0.6, 0.0],
        radius: 0.15,
        normal: [0.0, 0.0, 1.0],
        period: 0.002,
        phase: 0.0,
        start: 0.0,
        ramp: 0.0,
    });
    let c = Controller::new(loaded.model.clone(), params, &loaded.q0).unwrap();
    let mut sim = passive_impedance::ReferenceSimulator::new(c, &loaded.q0, &loaded.qd0).unwrap();
    sim.step(1e-3).unwrap();
    let count = allocations(|| {
        for _ in 0..100 {
            std::hint::black_box(sim.step(1e-3).unwrap());
        }
    });
    assert!(sim.refined_steps > 0, "no step was refined");
    assert_eq!(count, 0, "{count} allocations in 100 refined RK4 steps");
}

/// r = 3 … 8 priority levels on the 12-joint chain (one to three coordinates per middle level,
/// on frames along the chain; rotations as the quaternion spring), and the Panda's three
/// levels: the steps allocate nothing, through the flow scaling of a nearly empty tank.
#[test]
fn steps_with_up_to_eight_levels_allocate_nothing() {
    use Coordinate::*;
    use passive_impedance::prelude::*;
    let level = |frame: &str, coords: &[Coordinate], target: &[f64]| {
        let rot = coords.iter().any(|c| c.is_rotation());
        let mt = coords.len() - if rot { 3 } else { 0 };
        TaskLevel {
            frame: Some(frame.to_string()),
            coordinates: coords.to_vec(),
            target: target.to_vec(),
            orientation: rot.then_some([0.1, 0.2, 0.3]),
            stiffness: (mt > 0).then(|| {
                Stiffness::varying(
                    50.0,
                    Profile::Sinusoid {
                        amplitude: 20.0,
                        omega: 3.0,
                        phase: 0.0,
                    },
                )
            }),
            damping: (mt > 0).then_some(Gain::Isotropic(5.0)),
            rotational_stiffness: rot.then(|| {
                Stiffness::varying(
                    5.0,
                    Profile::Sinusoid {
                        amplitude: 2.0,
                        omega: 2.0,
                        phase: 0.0,
                    },
                )
            }),
            rotational_damping: rot.then_some(Gain::Isotropic(0.5)),
            drift_gain: 5.0,
        }
    };
    let all = [
        level("l8", &[RX, RY, RZ], &[]),
        level("l6", &[X], &[0.3]),
        level("l4", &[Z], &[0.1]),
        level("l3", &[Y], &[0.1]),
        level("l9", &[X], &[0.5]),
        level("l2", &[X], &[0.1]),
    ];
    for r in 3..=8 {
        let (mut c, q0) = controller_for(common::chain(12), 3, 0.12, 0.0);
        let mut p = c.params().clone();
        p.levels = all[..r - 2].to_vec();
        c = Controller::new(c.model().clone(), p, &q0).unwrap();
        assert_eq!(c.level_count(), r);
        let qd = vec![0.3; q0.len()];
        c.step(0.0, &q0, &qd, 1e-3).unwrap_or_else(|e| panic!("r = {r}: {e}"));
        let count = allocations(|| {
            for k in 1..30 {
                std::hint::black_box(c.step(k as f64 * 1e-3, &q0, &qd, 1e-3).unwrap());
            }
        });
        assert_eq!(count, 0, "r = {r}: {count} allocations in 29 steps");
    }
    let scene =
        passive_impedance::Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_three_levels.ron")).unwrap();
    let c = Controller::new(scene.model.clone(), scene.variants[0].params.clone(), &scene.q0).unwrap();
    let mut sim = passive_impedance::ReferenceSimulator::new(c, &scene.q0, &scene.qd0).unwrap();
    sim.step(1e-3).unwrap();
    let count = allocations(|| {
        for _ in 0..30 {
            std::hint::black_box(sim.step(1e-3).unwrap());
        }
    });
    assert_eq!(
        count, 0,
        "three levels on the reference engine: {count} allocations in 30 RK4 steps"
    );
}

/// The MuJoCo plant's period (forces, control, apply, MuJoCo's step in its own arena, contacts,
/// ledger) allocates nothing: the 4R arm pushed and pressed into the wall, and the Panda pushed.
#[cfg(feature = "mujoco")]
#[test]
fn mujoco_period_allocates_nothing() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for scene in ["push_mujoco.ron", "contact_wall_mujoco.ron", "panda_push.ron"] {
        let loaded = passive_impedance::Scene::load(dir.join(scene))
            .unwrap()
            .on_engine(passive_impedance::EngineKind::Mujoco)
            .unwrap();
        let mut sim = passive_impedance::mujoco_sim(&loaded, &loaded.variants[0].params).unwrap();
        for _ in 0..1100 {
            sim.step(); // warm up, into the first push and the wall
        }
        let n = allocations(|| {
            for _ in 0..500 {
                sim.step();
            }
        });
        eprintln!("{scene}: {n} allocations in 500 MuJoCo periods");
        assert_eq!(n, 0, "{scene}");
    }
}

/// The controller step with a person near the arm (the safety layer's distance queries, the
/// effective mass, the approach dampers and the yield at every near link) allocates nothing
/// (rapier's own step allocates, so the controller is stepped alone at the hand scene's states).
#[cfg(feature = "rapier")]
#[test]
fn controller_step_with_a_person_allocates_nothing() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let loaded = passive_impedance::Scene::load(dir.join("panda_human_hand.ron")).unwrap();
    let mut sim = passive_impedance::rapier_sim(&loaded, &loaded.variants[0].params).unwrap();
    let mut near = 0;
    let mut count = 0;
    for _ in 0..3000 {
        sim.step();
        let s = sim.arms()[0].sample().clone();
        if s.people[0].control.distance > 0.3 {
            continue;
        }
        near += 1;
        let mut ctrl = sim.arms()[0].controller().clone();
        let (p, v) = sim.humans()[0].motion(sim.world());
        let pose = passive_impedance::nalgebra::Isometry3::translation(p.x, p.y, p.z);
        ctrl.set_person_motion(0, &pose, &v).unwrap();
        let state = ctrl.state().clone();
        ctrl.step(s.t(), s.q.as_slice(), s.qd.as_slice(), 1e-3).unwrap();
        count += allocations(|| {
            ctrl.set_person_motion(0, &pose, &v).unwrap();
            std::hint::black_box(ctrl.step(s.t() + 1e-3, s.q.as_slice(), s.qd.as_slice(), 1e-3).unwrap());
        });
        ctrl.set_state(&state).unwrap();
    }
    assert!(near > 100, "the hand came within the band in {near} periods only");
    assert_eq!(count, 0, "{count} allocations in {near} controller steps near a person");
    // A capsule person (GJK closest points, never parry's allocating penetration depth), from
    // 0.3 m away to across the TCP's capsule.
    let model = loaded.model.clone();
    let mut ctrl = passive_impedance::Controller::new(model.clone(), loaded.variants[0].params.clone(), &loaded.q0).unwrap();
    let region = passive_impedance::BodyRegion {
        mass: 2.0,
        stiffness: 40_000.0,
        max_force: 300.0,
        max_energy: None,
    };
    ctrl.watch_people(
        0.03,
        &[(
            region,
            passive_impedance::ObstacleShape::Capsule {
                half_height: 0.1,
                radius: 0.04,
            },
        )],
    )
    .unwrap();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &loaded.q0, None).unwrap();
    let tip = data.frame_placement(&model, model.tip_index()).unwrap().translation.vector;
    let qd = vec![0.2; model.nq()];
    let v = passive_impedance::nalgebra::Vector3::new(-0.1, 0.0, 0.0);
    ctrl.step(0.0, &loaded.q0, &qd, 1e-3).unwrap();
    let state = ctrl.state().clone();
    let mut steps = 0;
    let capsule = allocations(|| {
        for k in 0..60 {
            let x = 0.3 - 0.3 * k as f64 / 50.0;
            let pose = passive_impedance::nalgebra::Isometry3::translation(tip.x + x, tip.y, tip.z + 0.05);
            ctrl.set_state(&state).unwrap();
            ctrl.set_person_motion(0, &pose, &v).unwrap();
            std::hint::black_box(ctrl.step(1e-3, &loaded.q0, &qd, 1e-3).unwrap());
            steps += 1;
        }
    });
    assert_eq!(capsule, 0, "{capsule} allocations in {steps} steps with a capsule person");
}

/// A faulted arm's periods allocate nothing either: the Panda braking (the implicit damper
/// factorises M + hD every period) after its collision flag fired, through the rapier engine and
/// through the ECS systems.
#[test]
fn fault_reaction_periods_allocate_nothing() {
    use passive_impedance::prelude::*;
    use passive_impedance::{CollisionDetection, FaultReaction};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_limits_push.ron");
    let loaded = passive_impedance::Scene::load(&path).unwrap();
    let mut params = loaded.variants[0].params.clone();
    params.collision = Some(CollisionDetection {
        threshold: 15.0,
        reaction: Some(FaultReaction::Brake { damping: 30.0 }),
    });
    let mut sim = passive_impedance::rapier_sim(&loaded, &params).unwrap();
    for _ in 0..1000 {
        sim.step();
    }
    let unfaulted = allocations(|| {
        for _ in 0..100 {
            sim.step();
        }
    });
    for _ in 0..200 {
        sim.step();
    }
    assert!(sim.arms()[0].fault().is_some(), "the push at 1.2 s trips the flag");
    let engine = allocations(|| {
        for _ in 0..100 {
            sim.step();
        }
    });
    let (mut world, mut schedule, entities) = scene_world(&loaded, &params, &[], false).unwrap();
    for _ in 0..1300 {
        schedule.run(&mut world);
    }
    assert!(world.get::<ArmFaulted>(entities[0]).is_some());
    let mut ours = arm_systems_schedule();
    ours.run(&mut world);
    let ecs = allocations(|| {
        for _ in 0..100 {
            ours.run(&mut world);
        }
    });
    eprintln!(
        "allocations in 100 periods: engine {unfaulted} controlled, {engine} faulted (physics included); ECS arm systems faulted {ecs}"
    );
    assert_eq!(ecs, 0, "the ECS arm systems allocate under the reaction");
    // The engine's periods allocate only in rapier's own step (its contact pairs), the same
    // under the reaction as under control.
    assert!(
        engine <= unfaulted,
        "the engine's faulted periods allocate more than its controlled ones: {engine} > {unfaulted}"
    );
}

/// The plugin's arm systems in their sets, without the physics step: what a period runs beyond
/// rapier's own step.
fn arm_systems_schedule() -> bevy_ecs::schedule::Schedule {
    use PassiveImpedanceSet::*;
    use passive_impedance::prelude::*;
    let mut ours = bevy_ecs::schedule::Schedule::default();
    ours.configure_sets(PassiveImpedancePlugin::sets());
    for set in [SyncBackend, ExternalForces, ReadState, Control, ApplyTorques, Ledger, Writeback] {
        ours.add_systems(PassiveImpedancePlugin::get_systems(set));
    }
    ours
}
