//! Every bound the crate puts on its input, in one table.
//!
//! Counts and sizes that drive memory or time are checked against these before anything is
//! allocated; numbers that would let a solver or a collision routine overflow are checked
//! against their ranges. `docs/limits.md` lists this table (`tests/readme.rs` checks that it
//! lists exactly these entries); the crate documentation's "Limits and errors" section shows
//! what an error looks like when a bound is exceeded.

/// Largest scene file \[bytes\].
pub const MAX_SCENE_BYTES: usize = 4 << 20;
/// Largest sweep file \[bytes\].
pub const MAX_SWEEP_BYTES: usize = 1 << 20;
/// Largest URDF file \[bytes\].
pub const MAX_URDF_BYTES: usize = 16 << 20;
/// Deepest nesting of XML elements in a URDF (a URDF needs 5).
pub const MAX_XML_DEPTH: usize = 32;
/// Most XML elements in a URDF.
pub const MAX_XML_ELEMENTS: usize = 200_000;
/// Most degrees of freedom of a robot model.
pub const MAX_DOF: usize = 32;
/// Longest scene or variant name \[characters\] (they name files).
pub const MAX_NAME_CHARS: usize = 64;
/// Longest scene name \[characters\]: `<scene>_reference_compare` (another engine's run, compared)
/// must still be a name.
pub const MAX_SCENE_NAME_CHARS: usize = MAX_NAME_CHARS - "_reference_compare".len();
/// Longest variant name \[characters\]: `<variant>_reference` (a comparison's variant) must still
/// be a name.
pub const MAX_VARIANT_NAME_CHARS: usize = MAX_NAME_CHARS - "_reference".len();
/// Longest name of a moving joint of a URDF \[characters\] (it names CSV columns).
pub const MAX_JOINT_NAME_CHARS: usize = 128;
/// Longest name of a robot's frame (a URDF link) \[characters\]: a pushed link's name, which a
/// push train copies into each of its pushes.
pub const MAX_FRAME_NAME_CHARS: usize = 1024;
/// Longest free text (description, label) \[characters\].
pub const MAX_TEXT_CHARS: usize = 4096;
/// Control period range \[s\].
pub const DT_RANGE: (f64, f64) = (1e-6, 1.0);
/// Most control periods of one run (duration / dt).
pub const MAX_STEPS: u64 = 10_000_000;
/// Most physics substeps per control period.
pub const MAX_SUBSTEPS: usize = 100;
/// Most physics steps of one run (control periods × substeps).
pub const MAX_PHYSICS_STEPS: u64 = 100_000_000;
/// Solver iterations per physics step.
pub const SOLVER_ITERATIONS_RANGE: (usize, usize) = (1, 100);
/// Most variants of a scene.
pub const MAX_VARIANTS: usize = 16;
/// Most pushes of a scene (listed plus random).
pub const MAX_PUSHES: usize = 10_000;
/// Most obstacles of a scene.
pub const MAX_OBSTACLES: usize = 256;
/// People (body regions) in a world.
pub const MAX_PEOPLE: usize = 16;
/// A body region's effective mass \[kg\].
pub const BODY_MASS_RANGE: (f64, f64) = (1e-3, 1e3);
/// Most samples of a piecewise-linear profile, waypoints of a trajectory, or entries of a
/// gain vector.
pub const MAX_SAMPLES: usize = 10_000;
/// Obstacle dimensions (half extents, radii, half heights) \[m\].
pub const OBSTACLE_SIZE_RANGE: (f64, f64) = (1e-4, 100.0);
/// Largest coordinate of a position (obstacles, arm base, push points, targets) \[m\].
pub const MAX_POSITION: f64 = 1e3;
/// Radius of the capsules generated along the links \[m\].
pub const LINK_RADIUS_RANGE: (f64, f64) = (1e-4, 1.0);
/// Largest stiffness or damping entry, largest stiffness-profile value, and largest joint torque
/// the controller takes (an external one, the one the motors hold on resuming, a restored
/// state's applied one) \[SI\].
pub const MAX_GAIN: f64 = 1e9;
/// Most forces held on one arm at a time (`HandForce`s: a few hands or tools per link).
pub const MAX_HAND_FORCES: usize = 64;
/// Shortest push, listed or drawn by a random train \[s\].
pub const MIN_PUSH_DURATION: f64 = 1e-6;
/// Largest push force \[N\].
pub const MAX_FORCE: f64 = 1e5;
/// Largest joint torque the rapier plant takes from code ([`crate::RapierArm::add_joint_torques`]):
/// the largest push force at the largest distance \[N m\].
pub const MAX_JOINT_TORQUE: f64 = MAX_FORCE * MAX_POSITION;
/// Largest tank energy (S_min, S_max, initial) \[J\].
pub const MAX_ENERGY: f64 = 1e9;
/// Largest time in a scene (onsets, durations, profile times) \[s\].
pub const MAX_TIME: f64 = 1e7;
/// Largest frequency or rate (profile ω, drift and target gains, observer gain) [1/s].
pub const MAX_RATE: f64 = 1e6;
/// Largest product of a gain with the control period (drift, target and observer gains): an
/// explicit step with ρ·dt beyond about 2 is unstable.
pub const MAX_GAIN_TIMES_DT: f64 = 1.0;
/// Shortest interval between two waypoints of a trajectory \[s\].
pub const MIN_WAYPOINT_GAP: f64 = 1e-3;
/// Largest joint velocity the controller accepts as a measurement, and the largest peak speed of
/// a joint target on its waypoints [rad/s or m/s].
pub const MAX_JOINT_SPEED: f64 = 1e3;
/// How far beyond its position limits the controller accepts a joint measurement [rad or m].
pub const JOINT_LIMIT_MARGIN: f64 = 1.0;
/// Largest joint position the controller accepts (also for joints without limits) [rad or m].
pub const MAX_JOINT_POSITION: f64 = 1e6;
/// Largest absolute time the controller accepts \[s\].
pub const MAX_CONTROL_TIME: f64 = 1e9;
/// Longest control step the controller accepts \[s\].
pub const MAX_CONTROL_DT: f64 = 1.0;
/// Most cases of a sweep.
pub const MAX_SWEEP_CASES: usize = 1_000_000;
/// Longest sweep name \[characters\]: `<sweep>_case_<K>` (the folder of `--case K`) must still be
/// a name, for every K below `MAX_SWEEP_CASES`.
pub const MAX_SWEEP_NAME_CHARS: usize = MAX_NAME_CHARS - "_case_".len() - 6;
/// Most threads of a campaign (`--jobs`).
pub const MAX_JOBS: usize = 1024;
/// Most base scenes of a sweep.
pub const MAX_SWEEP_SCENES: usize = 64;
/// Most varied values (columns of `cases.csv`) a campaign folder may name.
pub const MAX_SWEEP_COLUMNS: usize = 4096;
/// Largest bookkeeping file of a campaign folder (`sweep.json`, a case file) \[bytes\].
pub const MAX_CAMPAIGN_FILE_BYTES: usize = 1 << 20;
/// Largest speed (and turn rate) of a commanded target, streamed, on a circle or at the peak of a
/// waypoint segment, and of a person's anchor along its path [m/s, rad/s].
pub const MAX_TARGET_SPEED: f64 = 1e3;
/// Largest damping added at a singularity, relative to the mean eigenvalue of the task's Gram
/// matrix (`singularity.max_damping`; the default is 0.01).
pub const MAX_SINGULARITY_DAMPING: f64 = 1.0;
/// Largest angle given as roll, pitch, yaw or a phase \[rad\].
pub const MAX_ANGLE: f64 = 1e3;
/// Most priority levels of the hierarchy (the primary task, the middle `levels`, the joint
/// posture).
pub const MAX_LEVELS: usize = 8;

/// One documented bound: what it bounds and its value as text.
pub struct Bound {
    /// What is bounded (e.g. `scene file size`).
    pub what: &'static str,
    /// The bound, with its unit, as text (e.g. `4 MiB`).
    pub value: String,
}

fn range<T: std::fmt::Display>(r: (T, T), unit: &str) -> String {
    format!("{} to {} {unit}", r.0, r.1)
}

/// The table of every bound, in the order `docs/limits.md` lists them.
pub fn table() -> Vec<Bound> {
    let b = |what, value: String| Bound { what, value };
    vec![
        b("scene file size", format!("{} MiB", MAX_SCENE_BYTES >> 20)),
        b("sweep file size", format!("{} MiB", MAX_SWEEP_BYTES >> 20)),
        b("URDF file size", format!("{} MiB", MAX_URDF_BYTES >> 20)),
        b("URDF element nesting depth", MAX_XML_DEPTH.to_string()),
        b("URDF elements", MAX_XML_ELEMENTS.to_string()),
        b("degrees of freedom of a robot", MAX_DOF.to_string()),
        b(
            "scene names (room for `_<engine>_compare`) and variant names (room for `_<engine>`)",
            format!("1 to {MAX_SCENE_NAME_CHARS} and 1 to {MAX_VARIANT_NAME_CHARS} ASCII letters, digits, `_` or `-`"),
        ),
        b(
            "names of a robot's moving joints (URDF or built in code), distinct",
            format!("1 to {MAX_JOINT_NAME_CHARS} characters, no space, comma, quote or control character"),
        ),
        b(
            "names of a robot's frames (URDF links), distinct",
            format!("1 to {MAX_FRAME_NAME_CHARS} characters, no control character"),
        ),
        b("description and label", format!("{MAX_TEXT_CHARS} characters")),
        b("control period dt", range(DT_RANGE, "s")),
        b("control periods of a run (duration / dt)", format!("1 to {MAX_STEPS}")),
        b("physics substeps per period", format!("1 to {MAX_SUBSTEPS}")),
        b("physics steps of a run (periods × substeps)", MAX_PHYSICS_STEPS.to_string()),
        b("solver iterations", range(SOLVER_ITERATIONS_RANGE, "")),
        b("variants of a scene", format!("1 to {MAX_VARIANTS}")),
        b("pushes of a scene (listed plus random)", MAX_PUSHES.to_string()),
        b("obstacles of a scene", MAX_OBSTACLES.to_string()),
        b("people (body regions) of a scene", MAX_PEOPLE.to_string()),
        b("a body region's effective mass", range(BODY_MASS_RANGE, "kg")),
        b("profile samples, waypoints, gain entries", MAX_SAMPLES.to_string()),
        b("obstacle half extents, radii, half heights", range(OBSTACLE_SIZE_RANGE, "m")),
        b(
            "coordinates of positions (obstacles, base, push points, targets)",
            format!("|x| ≤ {MAX_POSITION} m"),
        ),
        b("link capsule radius", range(LINK_RADIUS_RANGE, "m")),
        b("stiffness and damping entries, profile values", format!("|x| ≤ {MAX_GAIN:e}")),
        b("push force", format!("0 to {MAX_FORCE:e} N")),
        b(
            "push duration (listed or drawn by a random train)",
            format!("{MIN_PUSH_DURATION:e} s or more, and at least two control periods (a push's force is read once per period)"),
        ),
        b("forces held on one arm at a time", MAX_HAND_FORCES.to_string()),
        b(
            "joint torque given to `RapierArm::add_joint_torques`",
            format!("|τ| ≤ {MAX_JOINT_TORQUE:e} N m"),
        ),
        b(
            "joint torque given to the controller (external, held on resuming, a restored state's applied torque)",
            format!("|τ| ≤ {MAX_GAIN:e} N m"),
        ),
        b("tank energies (S_min, band, S_max, initial)", format!("0 to {MAX_ENERGY:e} J")),
        b("times (onsets, durations, profile times)", format!("|t| ≤ {MAX_TIME:e} s")),
        b(
            "rates (ω, drift and target gains, observer gain)",
            format!("|x| ≤ {MAX_RATE:e} 1/s"),
        ),
        b("drift, target and observer gains times dt", format!("≤ {MAX_GAIN_TIMES_DT}")),
        b("interval between waypoints", format!("≥ {MIN_WAYPOINT_GAP} s")),
        b(
            "joint speed accepted by the controller (measured) and by the rapier plant (spawned or set); a joint trajectory's peak speed",
            format!("|q̇ᵢ| ≤ {MAX_JOINT_SPEED} rad/s (m/s)"),
        ),
        b(
            "joint position accepted by the controller (measured), and by the rapier plant (spawned or set)",
            format!(
                "within the joint's limits ± {JOINT_LIMIT_MARGIN} rad (m), |qᵢ| ≤ {MAX_JOINT_POSITION:e}; the plant |qᵢ| ≤ {MAX_JOINT_POSITION:e}"
            ),
        ),
        b(
            "controller time and step",
            format!("|t| ≤ {MAX_CONTROL_TIME:e} s, 0 < dt ≤ {MAX_CONTROL_DT} s"),
        ),
        b("cases of a sweep", MAX_SWEEP_CASES.to_string()),
        b(
            "sweep names",
            format!("1 to {MAX_SWEEP_NAME_CHARS} ASCII letters, digits, `_` or `-`"),
        ),
        b("threads of a campaign (`--jobs`)", format!("1 to {MAX_JOBS}")),
        b("base scenes of a sweep", format!("1 to {MAX_SWEEP_SCENES}")),
        b("varied values of a campaign folder", MAX_SWEEP_COLUMNS.to_string()),
        b(
            "a campaign folder's `sweep.json` and case files",
            format!("{} MiB each", MAX_CAMPAIGN_FILE_BYTES >> 20),
        ),
        b("roll, pitch, yaw and phase angles", format!("|angle| ≤ {MAX_ANGLE} rad")),
        b("singularity damping (relative)", format!("0 to {MAX_SINGULARITY_DAMPING}")),
        b(
            "commanded target speed and turn rate (streamed, circle, waypoint segments' peak), a person's anchor, a kinematic obstacle's script segments and `ObstaclePose` moves",
            format!("≤ {MAX_TARGET_SPEED} m/s (rad/s)"),
        ),
        b(
            "priority levels (primary, middle levels, joint posture)",
            format!("2 to {MAX_LEVELS}"),
        ),
    ]
}

/// The bounds as `docs/limits.md` lists them (markdown).
pub fn markdown_table() -> String {
    let mut out = String::from("| what | bound |\n|---|---|\n");
    for b in table() {
        // `|` inside a cell (|x| ≤ …) is escaped, or it would split the cell.
        out.push_str(&format!("| {} | {} |\n", b.what.replace('|', "\\|"), b.value.replace('|', "\\|")));
    }
    out
}
