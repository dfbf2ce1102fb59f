//! One short ECS run (at most 30 control periods) of `scene_world` on scenes/push.ron or
//! scenes/contact_wall.ron (one or two arms), with arbitrary component values inserted at
//! arbitrary periods: `Pushes`, `HandForces`, `ObstaclePose`, `ObstacleCollider`,
//! `PassiveImpedanceParams`, `ArmControllerParams` edits, `TargetCommand`, `ArmFaultReaction`,
//! `ArmParamsComponent`, `InitialJointState`, `set_stiffness` on the running `ArmController`,
//! removals of `ArmFaulted`, despawns and new arms.
//!
//! Contract: no panic; after every period every arm's `JointState` is finite.
#![no_main]

use arbitrary::Arbitrary;
use bevy_ecs::prelude::*;
use libfuzzer_sys::fuzz_target;
use passive_impedance::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{ArmParams, HandForce, ObstacleShape, PoseWaypoint, PushProfile, ResolvedPush};
use passive_impedance_fuzz::*;
use std::sync::OnceLock;

const PERIODS: usize = 30;

fn scene(k: bool) -> &'static LoadedScene {
    static S: OnceLock<[LoadedScene; 2]> = OnceLock::new();
    let s = S.get_or_init(|| {
        let load = |name: &str| Scene::load(crate_dir().join("scenes").join(name)).expect("a shipped scene loads");
        [load("push.ron"), load("contact_wall.ron")]
    });
    &s[k as usize]
}

#[derive(Arbitrary, Debug)]
struct PushA {
    body: u8,
    point: [Num; 3],
    direction: [Num; 3],
    peak: Num,
    /// Periods from now.
    onset: u8,
    onset_raw: Option<Num>,
    duration: Num,
    raised_cosine: bool,
}

#[derive(Arbitrary, Debug)]
enum ShapeA {
    Cuboid([Num; 3]),
    Ball(Num),
    Capsule(Num, Num),
    HalfSpace([Num; 3]),
}

#[derive(Arbitrary, Debug)]
struct ObstacleA {
    shape: ShapeA,
    position: [Num; 3],
    rpy: [Num; 3],
    friction: Num,
    script: Vec<(Num, [Num; 3], [Num; 3])>,
}

impl ObstacleA {
    fn get(&self) -> Obstacle {
        Obstacle {
            shape: match &self.shape {
                ShapeA::Cuboid(h) => ObstacleShape::Cuboid { half_extents: num3(h) },
                ShapeA::Ball(r) => ObstacleShape::Ball { radius: r.get() },
                ShapeA::Capsule(h, r) => ObstacleShape::Capsule {
                    half_height: h.get(),
                    radius: r.get(),
                },
                ShapeA::HalfSpace(n) => ObstacleShape::HalfSpace { normal: num3(n) },
            },
            position: num3(&self.position),
            rpy: num3(&self.rpy),
            friction: self.friction.get(),
            script: self
                .script
                .iter()
                .take(8)
                .map(|(t, p, r)| PoseWaypoint {
                    t: t.get(),
                    position: num3(p),
                    rpy: num3(r),
                })
                .collect(),
        }
    }
}

#[derive(Arbitrary, Debug)]
enum Edit {
    Pushes {
        arm: u8,
        add: bool,
        pushes: Vec<PushA>,
    },
    HandForces {
        arm: u8,
        forces: Vec<(u8, [Num; 3], [Num; 3])>,
    },
    ObstaclePose {
        obstacle: u8,
        position: [Num; 3],
        rpy: [Num; 3],
    },
    SpawnObstacle(ObstacleA, Option<([Num; 3], [Num; 3])>),
    ReplaceCollider {
        obstacle: u8,
        with: ObstacleA,
    },
    DespawnObstacle(u8),
    Params {
        gravity: Option<[Num; 3]>,
        period: Option<Num>,
        substeps: Option<u8>,
        iterations: Option<u8>,
        reaction: Option<ReactionA>,
    },
    ControllerParams {
        arm: u8,
        edits: Vec<ParamEdit>,
    },
    SetStiffness {
        arm: u8,
        command: StiffnessCommandA,
    },
    Target {
        arm: u8,
        primary: Option<PoseA>,
        null: Option<(Joints, Speeds)>,
    },
    FaultReaction {
        arm: u8,
        reaction: ReactionA,
    },
    RemoveFaulted(u8),
    ArmOptions {
        arm: u8,
        base: [Num; 3],
        link_radius: Num,
        armature: Num,
    },
    Initial {
        arm: u8,
        q: Joints,
        qd: Speeds,
    },
    DespawnArm(u8),
    SpawnArm {
        base: [Num; 3],
        q: Joints,
        qd: Speeds,
        edits: Vec<ParamEdit>,
    },
}

#[derive(Arbitrary, Debug)]
struct Input {
    contact_wall: bool,
    two_arms: bool,
    periods: u8,
    edits: Vec<(u8, Edit)>,
}

fn pick<T: Copy>(v: &[T], k: u8) -> Option<T> {
    (!v.is_empty()).then(|| v[k as usize % v.len()])
}

fn arms(world: &mut World) -> Vec<Entity> {
    let mut q = world.query_filtered::<Entity, With<Arm>>();
    let mut v: Vec<Entity> = q.iter(world).collect();
    v.sort();
    v
}

fn obstacles(world: &mut World) -> Vec<Entity> {
    let mut q = world.query_filtered::<Entity, With<ObstacleCollider>>();
    let mut v: Vec<Entity> = q.iter(world).collect();
    v.sort();
    v
}

fn pose(position: &[Num; 3], rpy: &[Num; 3]) -> Isometry3<f64> {
    let [a, b, c] = num3(rpy);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(num3(position))),
        UnitQuaternion::from_euler_angles(a, b, c),
    )
}

fn apply(world: &mut World, edit: &Edit, scene: &LoadedScene, period: usize) {
    let t_now = world.resource::<SimClock>().t;
    let dt = scene.scene.dt;
    let n = scene.model.nq();
    match edit {
        Edit::Pushes { arm, add, pushes } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            let new: Vec<ResolvedPush> = pushes
                .iter()
                .take(8)
                .map(|p| ResolvedPush {
                    body: p.body as usize % (n + 2),
                    point: Vector3::from(num3(&p.point)),
                    direction: Vector3::from(num3(&p.direction)),
                    peak: p.peak.get(),
                    onset: p.onset_raw.map_or(t_now + p.onset as f64 * dt, |x| x.get()),
                    duration: p.duration.get(),
                    profile: if p.raised_cosine {
                        PushProfile::RaisedCosine
                    } else {
                        PushProfile::MinimumJerk
                    },
                })
                .collect();
            let mut all = if *add {
                world.get::<Pushes>(e).map(|p| p.0.clone()).unwrap_or_default()
            } else {
                Vec::new()
            };
            all.extend(new);
            world.entity_mut(e).insert(Pushes(all));
        }
        Edit::HandForces { arm, forces } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            let hands = forces
                .iter()
                .take(8)
                .map(|(b, p, f)| HandForce {
                    body: *b as usize % (n + 2),
                    point: Vector3::from(num3(p)),
                    force: Vector3::from(num3(f)),
                })
                .collect();
            world.entity_mut(e).insert(HandForces(hands));
        }
        Edit::ObstaclePose { obstacle, position, rpy } => {
            let Some(e) = pick(&obstacles(world), *obstacle) else { return };
            world.entity_mut(e).insert(ObstaclePose(pose(position, rpy)));
        }
        Edit::SpawnObstacle(o, p) => {
            let mut e = world.spawn(ObstacleCollider(o.get()));
            if let Some((position, rpy)) = p {
                e.insert(ObstaclePose(pose(position, rpy)));
            }
        }
        Edit::ReplaceCollider { obstacle, with } => {
            let Some(e) = pick(&obstacles(world), *obstacle) else { return };
            world.entity_mut(e).insert(ObstacleCollider(with.get()));
        }
        Edit::DespawnObstacle(k) => {
            if let Some(e) = pick(&obstacles(world), *k) {
                world.despawn(e);
            }
        }
        Edit::Params {
            gravity,
            period,
            substeps,
            iterations,
            reaction,
        } => {
            let mut p = world.resource::<PassiveImpedanceParams>().clone();
            if let Some(g) = gravity {
                p.gravity = Vector3::from(num3(g));
            }
            if let Some(x) = period {
                p.control_period = x.get();
            }
            if let Some(s) = substeps {
                p.substeps = *s as usize;
            }
            if let Some(s) = iterations {
                p.solver_iterations = *s as usize;
            }
            if let Some(r) = reaction {
                p.fault_reaction = r.get();
            }
            world.insert_resource(p);
        }
        Edit::ControllerParams { arm, edits } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            let Some(p) = world.get::<ArmControllerParams>(e).map(|p| p.0.clone()) else {
                return;
            };
            world.entity_mut(e).insert(ArmControllerParams(edited(&p, edits, n)));
        }
        Edit::SetStiffness { arm, command } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            if let Some(mut c) = world.get_mut::<ArmController>(e) {
                let mt = c.0.params().primary.translations().count();
                let before = format!("{:?}{:?}", c.0.state(), c.0.params());
                let command = command.get(mt, n);
                let level = if matches!(command, StiffnessCommand::Joint(_)) { c.0.level_count() } else { 1 };
                if c.0.set_stiffness(level, command).is_err() {
                    assert_eq!(
                        before,
                        format!("{:?}{:?}", c.0.state(), c.0.params()),
                        "a refused set_stiffness changed the controller"
                    );
                }
            }
        }
        Edit::Target { arm, primary, null } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            let current = world.get::<ArmController>(e).map(|c| c.0.primary_command(t_now));
            let target = world
                .get::<ArmControllerParams>(e)
                .map(|p| p.0.null_space.target.clone())
                .unwrap_or_default();
            let fallback = PoseCommand::at_rest(Vector3::new(0.6, 0.7, 0.0), UnitQuaternion::identity());
            let cmd = TargetCommand {
                primary: primary.as_ref().map(|p| p.get(&current.unwrap_or(fallback))),
                null: null.as_ref().map(|(q, qd)| (q.get(&target), qd.get(n))),
            };
            world.entity_mut(e).insert(cmd);
        }
        Edit::FaultReaction { arm, reaction } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            world.entity_mut(e).insert(ArmFaultReaction(reaction.get()));
        }
        Edit::RemoveFaulted(arm) => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            world.entity_mut(e).remove::<ArmFaulted>();
        }
        Edit::ArmOptions {
            arm,
            base,
            link_radius,
            armature,
        } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            world.entity_mut(e).insert(ArmParamsComponent(ArmParams {
                base: num3(base),
                link_radius: link_radius.get(),
                armature: armature.get(),
            }));
        }
        Edit::Initial { arm, q, qd } => {
            let Some(e) = pick(&arms(world), *arm) else { return };
            world.entity_mut(e).insert(InitialJointState {
                q: q.get(&scene.q0),
                qd: qd.get(n),
            });
        }
        Edit::DespawnArm(k) => {
            if let Some(e) = pick(&arms(world), *k) {
                world.despawn(e);
            }
        }
        Edit::SpawnArm { base, q, qd, edits } => {
            if arms(world).len() >= 4 {
                return;
            }
            let _ = period;
            world.spawn((
                Arm::new(scene.model.clone()),
                ArmControllerParams(edited(&scene.variants[0].params, edits, n)),
                InitialJointState {
                    q: q.get(&scene.q0),
                    qd: qd.get(n),
                },
                ArmParamsComponent(ArmParams {
                    base: num3(base),
                    ..ArmParams::default()
                }),
            ));
        }
    }
}

fuzz_target!(|input: Input| {
    let scene = scene(input.contact_wall);
    let bases: Vec<[f64; 3]> = if input.two_arms {
        vec![[0.0; 3], [0.0, 0.0, 2.0]]
    } else {
        Vec::new()
    };
    let (mut world, mut schedule, _) = scene_world(scene, &scene.variants[0].params, &bases, false).expect("a shipped scene's world");
    let periods = 1 + input.periods as usize % PERIODS;
    for k in 0..periods {
        for (_, edit) in input.edits.iter().take(64).filter(|(at, _)| *at as usize % periods == k) {
            apply(&mut world, edit, scene, k);
        }
        schedule.run(&mut world);
        world.resource_mut::<bevy_ecs::message::Messages<PassiveImpedanceError>>().update();
        let mut q = world.query::<(Entity, &JointState)>();
        for (e, s) in q.iter(&world) {
            assert!(
                s.q.iter().chain(s.qd.iter()).all(|x| x.is_finite()),
                "period {k}: arm {e:?} has a non-finite joint state q = {}, qd = {}",
                s.q,
                s.qd
            );
        }
    }
});
