//! The plugin's online stiffness against an app's later edits (the sixth adversarial round): a
//! commanded stiffness survives an edit of another parameter (it had been undone silently), and
//! a schedule whose `next` is past its commands is reported (nothing had been handed over, and
//! nothing said).

use bevy_ecs::message::Messages;
use bevy_ecs::prelude::*;
use passive_impedance::prelude::*;
use passive_impedance::{ArmControllerParams, Gain, ScheduledStiffness, StiffnessCommand};

fn push_world() -> (World, Schedule, Entity) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/push.ron");
    let s = Scene::load(path).unwrap();
    let (mut world, schedule, arms) = passive_impedance::scene_world(&s, &s.variants[0].params, &[], false).unwrap();
    world.entity_mut(arms[0]).insert(Pushes::default());
    (world, schedule, arms[0])
}

fn messages(world: &mut World) -> Vec<String> {
    let mut m = world.resource_mut::<Messages<PassiveImpedanceError>>();
    m.drain().map(|e| e.error.to_string()).collect()
}

fn null_goal(world: &World, arm: Entity) -> Gain {
    world
        .get::<ArmController>(arm)
        .unwrap()
        .0
        .params()
        .null_space
        .stiffness
        .constant
        .clone()
}

#[test]
fn a_commanded_stiffness_survives_an_edit_of_another_parameter() {
    let (mut world, mut schedule, arm) = push_world();
    for _ in 0..20 {
        schedule.run(&mut world);
    }
    world
        .entity_mut(arm)
        .insert(StiffnessCommands(vec![(2, StiffnessCommand::Joint(vec![30.0; 4]))]));
    schedule.run(&mut world);
    assert_eq!(null_goal(&world, arm), Gain::Diagonal(vec![30.0; 4]));
    // The component holds what runs, so an edit of the damping keeps the commanded stiffness.
    let p = &world.get::<ArmControllerParams>(arm).unwrap().0;
    assert_eq!(p.null_space.stiffness.constant, Gain::Diagonal(vec![30.0; 4]));
    world.get_mut::<ArmControllerParams>(arm).unwrap().0.null_space.damping = Gain::Isotropic(1.5);
    for _ in 0..5 {
        schedule.run(&mut world);
    }
    assert_eq!(null_goal(&world, arm), Gain::Diagonal(vec![30.0; 4]), "the edit undid the command");
    let c = &world.get::<ArmController>(arm).unwrap().0;
    assert_eq!(c.params().null_space.damping, Gain::Isotropic(1.5), "the edit was not applied");
    assert!(messages(&mut world).is_empty());
    // A schedule's command is kept the same way.
    world.entity_mut(arm).insert(StiffnessSchedule {
        commands: vec![ScheduledStiffness {
            t: 0.0,
            level: 2,
            command: StiffnessCommand::Joint(vec![40.0; 4]),
        }],
        next: 0,
    });
    schedule.run(&mut world);
    world.get_mut::<ArmControllerParams>(arm).unwrap().0.primary.damping = Gain::Isotropic(6.0);
    schedule.run(&mut world);
    assert_eq!(null_goal(&world, arm), Gain::Diagonal(vec![40.0; 4]));
}

#[test]
fn a_schedule_whose_next_is_past_its_commands_is_reported() {
    let (mut world, mut schedule, arm) = push_world();
    schedule.run(&mut world);
    let before = null_goal(&world, arm);
    let late = |next| StiffnessSchedule {
        commands: vec![ScheduledStiffness {
            t: 0.01,
            level: 2,
            command: StiffnessCommand::Joint(vec![50.0; 4]),
        }],
        next,
    };
    world.entity_mut(arm).insert(late(7));
    for _ in 0..30 {
        schedule.run(&mut world);
    }
    let said = messages(&mut world);
    assert!(
        said.iter()
            .any(|m| m.contains("StiffnessSchedule.next") && m.contains("past the schedule's 1 commands")),
        "{said:?}"
    );
    assert_eq!(null_goal(&world, arm), before, "a refused schedule handed a command over");
    // Mended in place, it runs from its first command.
    world.get_mut::<StiffnessSchedule>(arm).unwrap().next = 0;
    schedule.run(&mut world);
    assert_eq!(null_goal(&world, arm), Gain::Diagonal(vec![50.0; 4]));
    assert!(messages(&mut world).is_empty());
}
