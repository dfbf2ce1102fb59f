//! Malformed scenes, as a careless or hostile user writes them, through the command line: each
//! is refused with exit status 1 and exactly one line `FILE:LINE:COLUMN: FIELD.PATH: reason`
//! naming the expected field (and, where the edit is unique, its line), nothing is created in
//! `--out`, an unrelated folder in it is untouched, and sentinels beside and above `--out`
//! survive.

mod common;
use common::hostile::*;

/// A case: an edit of a shipped scene (replace the first `from` by `to`), the field the error
/// must name, and a text whose line the error must point at (if any).
struct Case {
    id: &'static str,
    base: &'static str,
    edits: Vec<(&'static str, String)>,
    field: &'static str,
    at: Option<&'static str>,
}

fn case(id: &'static str, base: &'static str, from: &'static str, to: &str, field: &'static str, at: Option<&'static str>) -> Case {
    Case {
        id,
        base,
        edits: vec![(from, to.to_string())],
        field,
        at,
    }
}

impl Case {
    fn and(mut self, from: &'static str, to: &str) -> Self {
        self.edits.push((from, to.to_string()));
        self
    }
}

const P1: &str = "paper_experiment_1.ron";
const P2: &str = "paper_experiment_2.ron";
const PUSH: &str = "push.ron";
const WALL: &str = "contact_wall.ron";
const PANDA: &str = "panda_push.ron";

#[rustfmt::skip]
fn cases() -> Vec<Case> {
    let long_name = "n".repeat(65);
    let long_text = "x".repeat(5000);
    let many_variants: String = (0..17).map(|i| format!("(name: \"v{i}\"),")).collect();
    let many_obstacles: String = (0..257)
        .map(|i| format!("(shape: Ball(radius: 0.01), position: (5.0, {i}.0, 0.0)),"))
        .collect();
    vec![
        // Names that would be paths.
        case("name-dotdot", P1, r#"name: "paper_experiment_1""#, r#"name: "..""#, "name", Some(r#"name: "..""#)),
        case("name-dot", P1, r#"name: "paper_experiment_1""#, r#"name: ".""#, "name", Some(r#"name: ".""#)),
        case("name-absolute", P1, r#"name: "paper_experiment_1""#, r#"name: "/tmp/passive-impedance-victim""#, "name", Some("victim")),
        case("name-nested", P1, r#"name: "paper_experiment_1""#, r#"name: "a/b""#, "name", Some(r#""a/b""#)),
        case("name-up-and-over", P1, r#"name: "paper_experiment_1""#, r#"name: "../x""#, "name", Some(r#""../x""#)),
        case("name-empty", P1, r#"name: "paper_experiment_1""#, r#"name: """#, "name", None),
        case("name-too-long", P1, r#"name: "paper_experiment_1""#, &format!(r#"name: "{long_name}""#), "name", None),
        case("name-space", P1, r#"name: "paper_experiment_1""#, r#"name: "a b""#, "name", None),
        case("name-newline", P1, r#"name: "paper_experiment_1""#, r#"name: "a\nb""#, "name", None),
        case("name-escape-sequence", P1, r#"name: "paper_experiment_1""#, r#"name: "\u{1b}[2J""#, "name", None),
        case("name-unicode", P1, r#"name: "paper_experiment_1""#, r#"name: "café""#, "name", None),
        case("name-leading-dot", P1, r#"name: "paper_experiment_1""#, r#"name: ".hidden""#, "name", None),
        case("variant-name-dotdot", P1, r#"(name: "1a""#, r#"(name: "..""#, "variants[0].name", Some(r#"(name: "..""#)),
        case("variant-name-path", P1, r#"(name: "1b""#, r#"(name: "../../x""#, "variants[1].name", Some("../../x")),
        case("variant-name-duplicate", P1, r#"(name: "1b""#, r#"(name: "1a""#, "variants[1].name", None),
        case("variants-too-many", P1, "variants: [", &format!("variants: [{many_variants}"), "variants", None),
        case("description-too-long", P1, r#"description: ""#, &format!(r#"description: "{long_text}"#), "description", None),
        case("label-too-long", P1, r#"label: "1a: tank off""#, &format!(r#"label: "{long_text}""#), "variants[0].label", None),
        // Syntax and types.
        case("double-comma", P1, "dt: 0.001,", "dt: 0.001,,", "scene", Some("dt: 0.001,,")),
        case("unknown-top-level-field", P1, "dt: 0.001,", "dt: 0.001, dtt: 0.002,", "dtt", Some("dtt:")),
        case("missing-field", P1, "    dt: 0.001,\n", "", "scene", None),
        case("wrong-type-dt", P1, "dt: 0.001,", r#"dt: "fast","#, "dt", Some(r#"dt: "fast""#)),
        case("wrong-type-q", P1, "initial: (q: [135.0, -90.0, -45.0, -45.0])", "initial: (q: 3.0)", "initial.q", Some("(q: 3.0)")),
        case("unknown-builtin-variant", P1, r#"robot: Builtin("planar_4r")"#, r#"robot: Builtin2("planar_4r")"#, "robot", Some("Builtin2")),
        case("unknown-coordinate", P1, "coordinates: [X, Y]", "coordinates: [X, W]", "controller.primary.coordinates[1]", Some("[X, W]")),
        case("unknown-angle-unit", P1, "angle_unit: Degrees", "angle_unit: Gradians", "angle_unit", Some("Gradians")),
        case("unknown-profile", P2, "Sinusoid(amplitude: 10.0, omega: 5.0)", "Sawtooth(amplitude: 10.0)", "controller.primary.stiffness.variable", Some("Sawtooth")),
        case("unknown-engine", P1, "engine: Reference", "engine: Mujoco", "engine", Some("Mujoco")),
        case("unknown-figure", P1, "figure: Tracking", "figure: Pie", "figure", Some("Pie")),
        case("truncated", P1, "    dt: 0.001,\n", "    dt: 0.0", "scene", None),
        case("unterminated-string", P1, r#"description: "Planar"#, r#"description: "Planar\"#, "description", None),
        case("unterminated-comment", P1, "engine: Reference", "/* engine: Reference", "controller", Some("/* engine")),
        case("bool-for-number", P1, "drift_gain: 5.0", "drift_gain: true", "controller.null_space.drift_gain", Some("drift_gain: true")),
        case("negative-for-unsigned", PUSH, "substeps: 1", "substeps: -1", "engine.substeps", Some("substeps: -1")),
        case("huge-unsigned", PUSH, "count: 8", "count: 99999999999999999999999", "engine.random_pushes.count", Some("99999999999999999999999")),
        // Unknown fields, in every type a scene can contain.
        case("unknown-in-urdf-robot", PANDA, r#"tip: "panda_hand_tcp")"#, r#"tip: "panda_hand_tcp", gravty: (0.0, 0.0, -1.0))"#, "robot.gravty", Some("gravty")),
        case("unknown-in-initial", P1, "initial: (q:", "initial: (qdd: [0.0], q:", "initial.qdd", Some("qdd")),
        case("unknown-in-controller", P1, "controller: (", "controller: (gain: 1.0,", "controller.gain", Some("gain: 1.0")),
        case("unknown-in-primary", P1, "coordinates: [X, Y],", "coordinates: [X, Y], weight: 2.0,", "controller.primary.weight", Some("weight")),
        case("unknown-in-stiffness", P1, "stiffness: (constant: Isotropic(100.0))", "stiffness: (constant: Isotropic(100.0), kind: 1)", "controller.primary.stiffness.kind", Some("kind: 1")),
        case("unknown-in-profile", P2, "omega: 5.0)", "omega: 5.0, freq: 2.0)", "controller.primary.stiffness.variable.freq", Some("freq")),
        case("unknown-in-null-space", P1, "drift_gain: 5.0,", "drift_gain: 5.0, rho: 2.0,", "controller.null_space.rho", Some("rho: 2.0")),
        case("unknown-in-tank", P1, "kappa: (0.8, 0.8)),", "kappa: (0.8, 0.8), volume: 3.0),", "controller.tank.volume", Some("volume")),
        case("unknown-in-singularity", P1, "tank: (s_min", "singularity: (threshold: 0.05, max_damping: 0.01, w0: 1.0),\n        tank: (s_min", "controller.singularity.w0", Some("w0")),
        case("unknown-in-variant", P1, r#"(name: "1a","#, r#"(name: "1a", colour: "red","#, "variants[0].colour", Some("colour")),
        case("unknown-in-tank-override", P1, "tank: (enabled: false)", "tank: (enabled: false, size: 3.0)", "variants[0].tank.size", Some("size: 3.0")),
        case("unknown-in-rapier", PUSH, "substeps: 1,", "substeps: 1, substep: 2,", "engine.substep", Some("substep: 2")),
        case("unknown-in-arm", PUSH, "substeps: 1,", "substeps: 1, arm: (radius: 0.1),", "engine.arm.radius", Some("arm: (radius")),
        case("unknown-in-obstacle", WALL, "position: (1.05, 0.5, 0.0)", "position: (1.05, 0.5, 0.0), color: 1", "engine.obstacles[0].color", Some("color: 1")),
        case("unknown-in-shape", WALL, "Cuboid(half_extents: (0.05, 1.5, 0.5))", "Cuboid(half_extents: (0.05, 1.5, 0.5), colour: 3)", "engine.obstacles[0].shape.colour", Some("colour: 3")),
        case("unknown-in-script", WALL, "position: (1.05, 0.5, 0.0)", "position: (1.05, 0.5, 0.0), script: [(t: 0.0, position: (1.05, 0.5, 0.0), when: 1.0)]", "engine.obstacles[0].script[0].when", Some("when")),
        case("unknown-in-push", PUSH, "peak: 25.0, onset: 1.0", "peak: 25.0, force: 3.0, onset: 1.0", "engine.pushes[0].force", Some("force: 3.0")),
        case("unknown-in-random-pushes", PUSH, "seed: 2024, count: 8,", "seed: 2024, cont: 3, count: 8,", "engine.random_pushes.cont", Some("cont: 3")),
        case("unknown-in-fault-reaction", PUSH, "substeps: 1,", "substeps: 1, fault_reaction: Brake(damping: 1.0, gain: 2.0),", "engine.fault_reaction.gain", Some("gain: 2.0")),
        // Numbers out of range.
        case("dt-nan", P1, "dt: 0.001,", "dt: NaN,", "dt", Some("dt: NaN")),
        case("dt-zero", P1, "dt: 0.001,", "dt: 0.0,", "dt", Some("dt: 0.0")),
        case("dt-negative", P1, "dt: 0.001,", "dt: -0.001,", "dt", Some("dt: -0.001")),
        case("dt-too-long", P1, "dt: 0.001,", "dt: 10.0,", "dt", Some("dt: 10.0")),
        case("duration-inf", P1, "duration: 3.0,", "duration: inf,", "duration", Some("duration: inf")),
        case("duration-too-many-steps", P1, "duration: 3.0,", "duration: 1e12,", "duration", Some("duration: 1e12")),
        case("duration-no-step", P1, "duration: 3.0,", "duration: 0.0004,", "duration", Some("duration: 0.0004")),
        case("q-wrong-length", P1, "q: [135.0, -90.0, -45.0, -45.0]", "q: [135.0, -90.0, -45.0]", "initial.q", Some("q: [135.0, -90.0, -45.0]")),
        case("q-nan", P1, "q: [135.0, -90.0, -45.0, -45.0]", "q: [135.0, NaN, -45.0, -45.0]", "initial.q", Some("NaN")),
        case("q-far-beyond-limits", P1, "q: [135.0, -90.0, -45.0, -45.0]", "q: [1e6, -90.0, -45.0, -45.0]", "initial.q", Some("1e6")),
        case("qd-huge", P1, "q: [135.0, -90.0, -45.0, -45.0]", "q: [135.0, -90.0, -45.0, -45.0], qd: [1e9, 0.0, 0.0, 0.0]", "initial.qd", Some("1e9")),
        case("stiffness-negative", P1, "stiffness: (constant: Isotropic(20.0))", "stiffness: (constant: Isotropic(-20.0))", "controller.null_space.stiffness.constant", Some("-20.0")),
        case("stiffness-huge", P1, "stiffness: (constant: Isotropic(100.0))", "stiffness: (constant: Isotropic(1e300))", "controller.primary.stiffness.constant", Some("1e300")),
        case("damping-not-spd", P1, "damping: Isotropic(5.0),", "damping: Matrix([[1.0, 2.0], [2.0, 1.0]]),", "controller.primary.damping", Some("Matrix")),
        case("damping-wrong-length", P1, "damping: Isotropic(1.0),", "damping: Diagonal([1.0, 1.0]),", "controller.null_space.damping", Some("Diagonal")),
        case("damping-matrix-ragged", P1, "damping: Isotropic(5.0),", "damping: Matrix([[1.0], [2.0, 1.0]]),", "controller.primary.damping", Some("Matrix")),
        case("target-wrong-length", P1, "target: [0.6, 0.7]", "target: [0.6]", "controller.primary.target", Some("target: [0.6]")),
        case("target-nan", P1, "target: [0.6, 0.7]", "target: [0.6, NaN]", "controller.primary.target", Some("[0.6, NaN]")),
        case("target-far", P1, "target: [0.6, 0.7]", "target: [0.6, 1e9]", "controller.primary.target", Some("1e9")),
        case("null-target-wrong-length", P1, "target: [90.0, 0.0, 0.0, 0.0]", "target: [90.0, 0.0]", "controller.null_space.target", Some("[90.0, 0.0]")),
        case("drift-gain-negative", P1, "drift_gain: 5.0", "drift_gain: -5.0", "controller.null_space.drift_gain", Some("-5.0")),
        case("drift-gain-inf", P1, "drift_gain: 5.0", "drift_gain: inf", "controller.null_space.drift_gain", Some("drift_gain: inf")),
        case("tank-s-min-zero", P1, "s_min: 0.1", "s_min: 0.0", "controller.tank.s_min", Some("s_min: 0.0")),
        case("tank-s-max-low", P1, "s_max: 40.0", "s_max: 0.3", "controller.tank.s_max", Some("s_max: 0.3")),
        case("tank-initial-low", P1, "initial: 20.0", "initial: 0.05", "controller.tank.initial", Some("initial: 0.05")),
        case("tank-kappa", P1, "kappa: (0.8, 0.8)),", "kappa: (0.8, 1.5)),", "controller.tank.kappa", Some("(0.8, 1.5)")),
        case("tank-s-max-huge", P1, "s_max: 40.0", "s_max: 1e300", "controller.tank.s_max", Some("1e300")),
        case("variant-tank-initial", P1, "tank: (kappa: (0.0, 0.0))", "tank: (kappa: (0.0, 0.0), initial: 0.01)", "variants[1].tank.initial", Some("initial: 0.01")),
        case("variant-tank-kappa", P1, "tank: (kappa: (0.0, 0.0))", "tank: (kappa: (0.0, -1.0))", "variants[1].tank.kappa", Some("(0.0, -1.0)")),
        case("profile-omega-nan", P2, "omega: 5.0)", "omega: NaN)", "controller.primary.stiffness.variable.omega", Some("omega: NaN")),
        case("profile-ramp-backwards", P2, "t_min: 1.0, t_max: 2.0", "t_min: 2.0, t_max: 1.0", "controller.null_space.stiffness.variable.t_max", Some("t_max: 1.0")),
        case("profile-samples-backwards", P1, "stiffness: (constant: Isotropic(20.0))", "stiffness: (constant: Isotropic(20.0), variable: PiecewiseLinear(samples: [(1.0, 1.0), (0.5, 2.0)]))", "controller.null_space.stiffness.variable.samples[1].t", Some("PiecewiseLinear")),
        case("stiffness-goes-negative", P2, "amplitude: 10.0", "amplitude: 200.0", "controller.primary.stiffness.variable", None),
        case("weights-wrong-length", P1, "stiffness: (constant: Isotropic(100.0))", "stiffness: (constant: Isotropic(100.0), weights: Some([1.0]))", "controller.primary.stiffness.weights", Some("weights")),
        case("coordinates-empty", P1, "coordinates: [X, Y]", "coordinates: []", "controller.primary.coordinates", Some("coordinates: []")),
        case("coordinates-repeated", P1, "coordinates: [X, Y]", "coordinates: [X, X]", "controller.primary.coordinates", Some("[X, X]")),
        case("singularity-threshold", P1, "tank: (s_min", "singularity: (threshold: 0.0, max_damping: 0.01),\n        tank: (s_min", "controller.singularity.threshold", Some("threshold: 0.0")),
        case("unknown-builtin-robot", P1, r#"Builtin("planar_4r")"#, r#"Builtin("planar_5r")"#, "robot", Some("planar_5r")),
        case("urdf-missing", P1, r#"robot: Builtin("planar_4r"),"#, r#"robot: Urdf(path: "no/such/robot.urdf", tip: "ee"),"#, "robot", Some("no/such")),
        case("gravity-nan", PANDA, r#"tip: "panda_hand_tcp")"#, r#"tip: "panda_hand_tcp", gravity: Some((0.0, NaN, -9.81)))"#, "robot.gravity", None),
        // The rapier engine.
        case("substeps-zero", PUSH, "substeps: 1,", "substeps: 0,", "engine.substeps", Some("substeps: 0")),
        case("substeps-huge", PUSH, "substeps: 1,", "substeps: 1000,", "engine.substeps", Some("substeps: 1000")),
        case("physics-steps-too-many", PUSH, "duration: 6.0,", "duration: 9000.0,", "engine.substeps", Some("substeps: 20"))
        .and("substeps: 1,", "substeps: 20,"),
        case("solver-iterations-zero", PUSH, "solver_iterations: 4,", "solver_iterations: 0,", "engine.solver_iterations", Some("solver_iterations: 0")),
        case("link-radius-zero", PUSH, "substeps: 1,", "substeps: 1, arm: (link_radius: 0.0),", "engine.arm.link_radius", Some("link_radius")),
        case("link-radius-huge", PUSH, "substeps: 1,", "substeps: 1, arm: (link_radius: 1e300),", "engine.arm.link_radius", Some("link_radius")),
        case("armature-negative", PUSH, "substeps: 1,", "substeps: 1, arm: (armature: -1.0),", "engine.arm.armature", Some("armature")),
        case("base-nan", PUSH, "substeps: 1,", "substeps: 1, arm: (base: (0.0, NaN, 0.0)),", "engine.arm.base", Some("base: (0.0, NaN")),
        case("obstacle-huge", WALL, "half_extents: (0.05, 1.5, 0.5)", "half_extents: (1e300, 1e300, 1e300)", "engine.obstacles[0].shape.half_extents", Some("1e300")),
        case("obstacle-radius-zero", WALL, "Cuboid(half_extents: (0.05, 1.5, 0.5))", "Ball(radius: 0.0)", "engine.obstacles[0].shape.radius", Some("Ball(radius: 0.0)")),
        case("obstacle-far", WALL, "position: (1.05, 0.5, 0.0)", "position: (1e9, 0.5, 0.0)", "engine.obstacles[0].position", Some("1e9")),
        case("obstacle-friction", WALL, "position: (1.05, 0.5, 0.0)", "position: (1.05, 0.5, 0.0), friction: -1.0", "engine.obstacles[0].friction", Some("friction: -1.0")),
        case("halfspace-zero-normal", WALL, "Cuboid(half_extents: (0.05, 1.5, 0.5))", "HalfSpace(normal: (0.0, 0.0, 0.0))", "engine.obstacles[0].shape.normal", Some("HalfSpace")),
        case("obstacle-overlaps-arm", WALL, "position: (1.05, 0.5, 0.0)", "position: (0.6, 0.4, 0.0)", "engine.obstacles[0]", Some("(0.6, 0.4, 0.0)")),
        case("obstacles-too-many", WALL, "obstacles: [", &format!("obstacles: [{many_obstacles}"), "engine.obstacles", None),
        case("script-backwards", WALL, "position: (1.05, 0.5, 0.0)", "position: (1.05, 0.5, 0.0), script: [(t: 1.0, position: (1.05, 0.5, 0.0)), (t: 0.5, position: (1.1, 0.5, 0.0))]", "engine.obstacles[0].script[1].t", None),
        case("push-unknown-link", PUSH, r#"(link: "link3""#, r#"(link: "link9""#, "engine.pushes[0].link", Some("link9")),
        case("push-base-link", PUSH, r#"(link: "link3""#, r#"(link: "base""#, "engine.pushes[0].link", Some(r#"(link: "base""#)),
        case("push-peak-negative", PUSH, "peak: 25.0", "peak: -25.0", "engine.pushes[0].peak", Some("peak: -25.0")),
        case("push-peak-huge", PUSH, "peak: 25.0", "peak: 1e9", "engine.pushes[0].peak", Some("peak: 1e9")),
        case("push-duration-zero", PUSH, "onset: 1.0, duration: 0.4", "onset: 1.0, duration: 0.0", "engine.pushes[0].duration", Some("duration: 0.0")),
        case("push-direction-zero", PUSH, "direction: (0.0, -1.0, 0.0)", "direction: (0.0, 0.0, 0.0)", "engine.pushes[0].direction", Some("direction: (0.0, 0.0, 0.0)")),
        case("push-onset-nan", PUSH, "onset: 1.0,", "onset: NaN,", "engine.pushes[0].onset", Some("onset: NaN")),
        case("random-count-max", PUSH, "count: 8", "count: 18446744073709551615", "engine.random_pushes.count", Some("18446744073709551615")),
        case("random-count-billion", PUSH, "count: 8", "count: 1000000000", "engine.random_pushes.count", Some("1000000000")),
        case("random-count-million", PUSH, "count: 8", "count: 1000000", "engine.random_pushes.count", Some("1000000")),
        case("random-links-empty", PUSH, r#"links: ["link2", "link3", "link4"]"#, "links: []", "engine.random_pushes.links", Some("links: []")),
        case("random-links-unknown", PUSH, r#"links: ["link2", "link3", "link4"]"#, r#"links: ["link2", "elbow"]"#, "engine.random_pushes.link", None),
        case("random-plane-parallel", PUSH, "plane: ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))", "plane: ((1.0, 0.0, 0.0), (2.0, 0.0, 0.0))", "engine.random_pushes.plane", Some("(2.0, 0.0, 0.0)")),
        case("random-gap-reversed", PUSH, "gap: (0.05, 0.25)", "gap: (0.25, 0.05)", "engine.random_pushes.gap", Some("gap: (0.25, 0.05)")),
        case("random-peak-inf", PUSH, "peak: (5.0, 30.0)", "peak: (5.0, inf)", "engine.random_pushes.peak", Some("peak: (5.0, inf)")),
        case("fault-reaction-negative", PUSH, "substeps: 1,", "substeps: 1, fault_reaction: Brake(damping: -1.0),", "engine.fault_reaction.damping", Some("damping: -1.0")),
    ]
}

#[test]
fn every_malformed_scene_is_refused_with_one_located_line_and_nothing_written() {
    let cases = cases();
    assert!(cases.len() >= 80, "{} cases", cases.len());
    let tree = Tree::new();
    let mut failures = Vec::new();
    for c in &cases {
        let mut text = shipped(c.base);
        for (from, to) in &c.edits {
            assert!(text.contains(from), "{}: the base scene has no '{from}'", c.id);
            text = text.replacen(from, to, 1);
        }
        let o = tree.run(text.as_bytes(), &[]);
        let r = std::panic::catch_unwind(|| {
            let loc = refused(c.id, &o, &tree.scene());
            assert_eq!(loc.field, c.field, "{}: field (reason: {})", c.id, loc.reason);
            if let Some(needle) = c.at {
                assert_eq!(
                    loc.line,
                    line_of(&text, needle),
                    "{}: line (field {}, reason: {})",
                    c.id,
                    loc.field,
                    loc.reason
                );
            }
            tree.assert_untouched(c.id);
        });
        if let Err(e) = r {
            failures.push(e.downcast_ref::<String>().cloned().unwrap_or_else(|| c.id.to_string()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// Files that are not text, empty, or too large are refused at 1:1 with the whole scene named.
#[test]
fn unreadable_scene_files_are_refused_with_one_line() {
    let tree = Tree::new();
    let mut invalid = shipped(P1).into_bytes();
    invalid.splice(100..100, [0xff, 0xfe, 0x00]);
    let huge = format!("{}// {}\n", shipped(P1), "x".repeat(5 << 20));
    for (id, bytes, says) in [
        ("invalid-utf8", invalid, "not UTF-8"),
        ("empty", Vec::new(), ""),
        ("too-large", huge.into_bytes(), "more than the"),
    ] {
        let o = tree.run(&bytes, &[]);
        let loc = refused(id, &o, &tree.scene());
        assert!(loc.reason.contains(says), "{id}: {}", loc.reason);
        assert_eq!((loc.line, loc.column), (1, 1), "{id}");
        tree.assert_untouched(id);
    }
}
