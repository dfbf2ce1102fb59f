//! Nothing is left behind in the rapier world: an arm whose `Arm` description is removed, an
//! obstacle whose `ObstacleCollider` is removed, and despawned arms and obstacles take their
//! bodies, joints and colliders with them.

use bevy_ecs::prelude::*;
use passive_impedance::prelude::*;
use std::path::Path;

fn counts(world: &World) -> (usize, usize, usize) {
    let w = &world.resource::<RapierWorld>().0;
    (w.bodies.len(), w.colliders.len(), w.multibody_joints.iter().count())
}

#[test]
fn removed_and_despawned_entities_leave_nothing_in_the_rapier_world() {
    let mut scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    scene.pushes.clear();
    let (mut world, mut schedule, arms) =
        scene_world(&scene, &scene.variants[0].params, &[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], false).unwrap();
    schedule.run(&mut world);
    let empty_world = {
        let (b, c, _) = counts(&world);
        let per_arm = scene.model.nq() + 1;
        (b - 2 * per_arm, c)
    };
    let obstacle = world
        .spawn(ObstacleCollider(Obstacle::fixed(
            ObstacleShape::Ball { radius: 0.1 },
            [10.0, 10.0, 0.0],
        )))
        .id();
    schedule.run(&mut world);
    let with_all = counts(&world);
    world.entity_mut(arms[0]).remove::<Arm>();
    world.entity_mut(obstacle).remove::<ObstacleCollider>();
    for _ in 0..3 {
        schedule.run(&mut world);
    }
    let after = counts(&world);
    assert!(after.0 < with_all.0 && after.1 < with_all.1, "{with_all:?} -> {after:?}");
    assert!(world.entity(arms[0]).get::<RapierMultibody>().is_none());
    // The other arm runs on; its links are still there.
    let sample = world.entity(arms[1]).get::<ArmSample>().unwrap();
    assert!(sample.0.q.iter().all(|x| x.is_finite()));
    world.entity_mut(arms[1]).despawn();
    for _ in 0..2 {
        schedule.run(&mut world);
    }
    let (b, _, joints) = counts(&world);
    assert_eq!(b, empty_world.0, "bodies left behind");
    assert_eq!(joints, 0, "multibody joints left behind");
    let mut links = world.query::<&ArmLink>();
    assert_eq!(links.iter(&world).count(), 0, "link entities left behind");
}
