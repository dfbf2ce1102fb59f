//! The cases of a sweep: case `k`'s parameters from the sweep and `k` alone, the scene they
//! make, and the row each variant gives.

use super::{Campaign, Param, Sweep, Vary};
use crate::control::{Gain, Profile};
use crate::error::FieldError;
use crate::report::{RunSink, Summary, VariantInfo};
use crate::rng::SplitMix64;
use crate::scene::{LoadedScene, Scene};
use serde::{Deserialize, Serialize};

/// One case: its index, seed, the values it varies (column, value as written in `cases.csv`)
/// and the scene they make.
#[derive(Clone, Debug)]
pub struct Case {
    /// Its index k in the campaign (< [`Campaign::len`]).
    pub index: usize,
    /// The seed of its random draws, from the sweep's seed and k alone.
    pub seed: u64,
    /// What it varies: (`cases.csv` column, value as written there).
    pub values: Vec<(String, String)>,
    /// The variants it runs (of its base scene, in the scene's order).
    pub variants: Vec<String>,
    /// The case's scene, or why the changed scene was refused.
    pub scene: Result<LoadedScene, String>,
}

/// One variant's row of a case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseRow {
    /// The variant's name.
    pub variant: String,
    /// Energy made over any interval by the whole residual \[J\] (none if the run failed).
    pub made: Option<f64>,
    /// The same of the engine's part of the residual \[J\].
    pub made_engine: Option<f64>,
    /// The same of the controller's part of the residual \[J\].
    pub made_controller: Option<f64>,
    /// Lowest tank energy Σ S_t of the run \[J\] (none if the tank is off or the run failed).
    pub tank_min: Option<f64>,
    /// Energy the tank owed but could not pay over the run \[J\].
    pub unpaid: Option<f64>,
    /// ‖x₁ − x₁d‖ at the end of the run \[m\].
    pub final_primary_error: Option<f64>,
    /// ‖x₂ − x₂d‖ at the end of the run \[rad\].
    pub final_null_error: Option<f64>,
    /// Why the run did not finish (empty if it did).
    pub fault: String,
    /// Wall-clock time of the run \[s\].
    pub wall_seconds: f64,
    /// With people in the world: their contacts' figures.
    #[serde(default)]
    pub human: Option<crate::report::summary::HumanTotals>,
}

/// What a case's file holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// The fingerprint [`Campaign::id`] of the sweep it belongs to.
    pub sweep_id: String,
    /// The case's index k.
    pub index: usize,
    /// The case's seed.
    pub seed: u64,
    /// The name of its base scene (empty if its scene was refused).
    pub scene: String,
    /// What it varies: (`cases.csv` column, value).
    pub values: Vec<(String, String)>,
    /// One row per variant.
    pub rows: Vec<CaseRow>,
}

/// A sweep's name: an output name short enough that `<name>_case_<K>` is one too.
pub(super) fn is_sweep_name(name: &str) -> bool {
    name.len() <= crate::limits::MAX_SWEEP_NAME_CHARS && crate::report::output::is_identifier(name)
}

/// Checks the sweep's own numbers; returns the grid axes.
pub(super) fn check(s: &Sweep) -> Result<Vec<(Param, Vec<f64>)>, FieldError> {
    if !is_sweep_name(&s.name) {
        return Err(FieldError::new(
            "name",
            format!(
                "'{}' must be 1 to {} ASCII letters, digits, '_' or '-'",
                crate::text::escape(&s.name),
                crate::limits::MAX_SWEEP_NAME_CHARS
            ),
        ));
    }
    if s.scenes.is_empty() || s.scenes.len() > crate::limits::MAX_SWEEP_SCENES {
        return Err(FieldError::new(
            "scenes",
            format!("1 to {} base scenes", crate::limits::MAX_SWEEP_SCENES),
        ));
    }
    if let Some(d) = s.duration {
        crate::error::check_range("duration", d, 1e-6, crate::limits::MAX_TIME, " s")?;
    }
    let mut grids = Vec::new();
    let mut count = s.scenes.len() as f64 * s.samples as f64;
    for (i, v) in s.vary.iter().enumerate() {
        let f = |x: &str| format!("vary[{i}]{x}");
        match v {
            Vary::PushSeed => {}
            Vary::Uniform { low, high, .. } => {
                for (name, x) in [("low", low), ("high", high)] {
                    crate::error::check_range(&f(&format!(".{name}")), *x, -crate::limits::MAX_GAIN, crate::limits::MAX_GAIN, "")?;
                }
                if low > high {
                    return Err(FieldError::new(f(".high"), format!("{high} is below low = {low}")));
                }
            }
            Vary::Grid { param, values } => {
                if values.is_empty() || values.len() > crate::limits::MAX_SAMPLES {
                    return Err(FieldError::new(f(".values"), format!("1 to {} values", crate::limits::MAX_SAMPLES)));
                }
                for x in values {
                    crate::error::check_range(&f(".values"), *x, -crate::limits::MAX_GAIN, crate::limits::MAX_GAIN, "")?;
                }
                count *= values.len() as f64;
                grids.push((*param, values.clone()));
            }
            Vary::HumanWaypoint { t, position, .. } => {
                crate::error::check_range(&f(".t"), t.0, -crate::limits::MAX_TIME, crate::limits::MAX_TIME, "")?;
                crate::error::check_range(&f(".t"), t.1, t.0, crate::limits::MAX_TIME, "")?;
                for (lo, hi) in position {
                    crate::error::check_range(&f(".position"), *lo, -crate::limits::MAX_POSITION, crate::limits::MAX_POSITION, "")?;
                    crate::error::check_range(&f(".position"), *hi, *lo, crate::limits::MAX_POSITION, "")?;
                }
            }
            Vary::ObstaclePose { position, rpy, .. } => {
                for (name, ranges, bound) in [
                    ("position", position, crate::limits::MAX_POSITION),
                    ("rpy", rpy, crate::limits::MAX_ANGLE),
                ] {
                    for (lo, hi) in ranges {
                        crate::error::check_range(&f(&format!(".{name}")), *lo, -bound, bound, "")?;
                        crate::error::check_range(&f(&format!(".{name}")), *hi, *lo, bound, "")?;
                    }
                }
            }
        }
    }
    check_distinct(s)?;
    if !(1.0..=crate::limits::MAX_SWEEP_CASES as f64).contains(&count) {
        return Err(FieldError::new(
            "samples",
            format!("{count} cases (scenes × grids × samples); 1 to {}", crate::limits::MAX_SWEEP_CASES),
        ));
    }
    Ok(grids)
}

/// Each thing varied once, each base scene and variant named once: a second entry for the same
/// parameter overwrote the first in every case while `cases.csv` still recorded the first's value
/// (and a second grid multiplied the cases for nothing).
fn check_distinct(s: &Sweep) -> Result<(), FieldError> {
    /// What an entry of `vary` sets: the same key twice is the same thing varied twice.
    fn key(v: &Vary) -> (u8, usize, usize) {
        match v {
            Vary::PushSeed => (0, 0, 0),
            Vary::Uniform { param, .. } | Vary::Grid { param, .. } => (1, *param as usize, 0),
            Vary::ObstaclePose { obstacle, .. } => (2, *obstacle, 0),
            Vary::HumanWaypoint { human, waypoint, .. } => (3, *human, *waypoint),
        }
    }
    for (i, v) in s.vary.iter().enumerate() {
        if let Some(j) = s.vary[..i].iter().position(|w| key(w) == key(v)) {
            return Err(FieldError::new(
                format!("vary[{i}]"),
                format!("varies what vary[{j}] varies already (each thing is varied once)"),
            ));
        }
    }
    for (i, p) in s.scenes.iter().enumerate() {
        if s.scenes[..i].contains(p) {
            return Err(FieldError::new(
                format!("scenes[{i}]"),
                format!("'{}' is listed twice", crate::text::escape(&p.to_string_lossy())),
            ));
        }
    }
    for (i, v) in s.variants.iter().enumerate() {
        if s.variants[..i].contains(v) {
            return Err(FieldError::new(
                format!("variants[{i}]"),
                format!("'{}' is listed twice", crate::text::escape(v)),
            ));
        }
    }
    Ok(())
}

/// Checks what the sweep varies against a base scene (obstacles and push trains it has,
/// variants it names).
pub(super) fn check_against_scene(s: &Sweep, scene: &LoadedScene) -> Result<(), FieldError> {
    let rapier = scene.scene.engine.world();
    for (i, v) in s.vary.iter().enumerate() {
        match v {
            Vary::PushSeed if rapier.and_then(|r| r.random_pushes.as_ref()).is_none() => {
                return Err(FieldError::new(
                    format!("vary[{i}]"),
                    "the base scene has no random push train to reseed",
                ));
            }
            Vary::ObstaclePose { obstacle, .. } if rapier.is_none_or(|r| *obstacle >= r.obstacles.len()) => {
                return Err(FieldError::new(
                    format!("vary[{i}].obstacle"),
                    format!("the base scene has no obstacle {obstacle}"),
                ));
            }
            Vary::ObstaclePose { obstacle, .. } if rapier.is_some_and(|r| !r.obstacles[*obstacle].script.is_empty()) => {
                return Err(FieldError::new(
                    format!("vary[{i}].obstacle"),
                    format!("obstacle {obstacle} of the base scene moves by its script; only a fixed obstacle's pose can be varied"),
                ));
            }
            Vary::HumanWaypoint { human, waypoint, .. } => {
                let path = rapier.and_then(|r| r.humans.get(*human)).map(|h| h.path.len());
                match path {
                    None => {
                        return Err(FieldError::new(
                            format!("vary[{i}].human"),
                            format!("the base scene has no person {human}"),
                        ));
                    }
                    Some(len) if *waypoint >= len => {
                        return Err(FieldError::new(
                            format!("vary[{i}].waypoint"),
                            format!("person {human}'s path has {len} waypoints"),
                        ));
                    }
                    _ => {}
                }
            }
            Vary::Uniform {
                param: Param::TargetSpeed, ..
            }
            | Vary::Grid {
                param: Param::TargetSpeed, ..
            } if !matches!(
                scene.scene.controller.primary.trajectory,
                Some(crate::control::Trajectory::Waypoints { .. })
            ) =>
            {
                return Err(FieldError::new(
                    format!("vary[{i}]"),
                    "target_speed needs a primary waypoint trajectory in the base scene",
                ));
            }
            _ => {}
        }
    }
    check_variants_keep_the_values(s, scene)?;
    for (i, name) in s.variants.iter().enumerate() {
        if scene.variant(name).is_none() {
            return Err(FieldError::new(
                format!("variants[{i}]"),
                format!("the base scene has no variant '{}'", crate::text::escape(name)),
            ));
        }
    }
    Ok(())
}

/// A varied parameter that a selected variant sets itself is refused: that variant runs its own
/// value, and its rows in `cases.csv` would show the sweep's.
fn check_variants_keep_the_values(s: &Sweep, scene: &LoadedScene) -> Result<(), FieldError> {
    let selected = scene
        .scene
        .variants
        .iter()
        .filter(|v| s.variants.is_empty() || s.variants.contains(&v.name));
    for v in selected {
        for (i, vary) in s.vary.iter().enumerate() {
            let (Vary::Uniform { param, .. } | Vary::Grid { param, .. }) = vary else {
                continue;
            };
            if let Some(field) = set_by_variant(*param, v) {
                let why = format!(
                    "variant '{}' of base scene '{}' sets {field} itself, so its rows would show the sweep's {} while it ran its own: select the variants that do not (variants: [...])",
                    crate::text::escape(&v.name),
                    crate::text::escape(&scene.scene.name),
                    param.column()
                );
                return Err(FieldError::new(format!("vary[{i}]"), why));
            }
        }
    }
    Ok(())
}

/// The field of `v` that replaces what `param` sets, if it has one.
fn set_by_variant(param: Param, v: &crate::scene::Variant) -> Option<&'static str> {
    match param {
        Param::Kappa => v.tank.kappa.map(|_| "tank.kappa"),
        Param::TankInitial => v.tank.initial.map(|_| "tank.initial"),
        Param::PrimaryStiffnessAmplitude | Param::PrimaryStiffnessOmega => v.primary_variable.as_ref().map(|_| "primary_variable"),
        Param::NullStiffnessAmplitude | Param::NullStiffnessOmega => v.null_variable.as_ref().map(|_| "null_variable"),
        Param::PrimaryDamping | Param::NullDamping | Param::SMax | Param::Dt | Param::TargetSpeed => None,
    }
}

impl Campaign {
    /// The names of the values a case varies, in `cases.csv`'s order: `scene` (if there are
    /// several base scenes), then per entry of `vary` its parameter's column (six for a pose).
    pub fn columns(&self) -> Vec<String> {
        let mut names = Vec::new();
        if self.scenes.len() > 1 {
            names.push("scene".to_string());
        }
        for v in &self.sweep.vary {
            match v {
                Vary::PushSeed => names.push("push_seed".into()),
                Vary::Uniform { param, .. } | Vary::Grid { param, .. } => names.push(param.column().into()),
                Vary::ObstaclePose { obstacle, .. } => {
                    for axis in ["x", "y", "z", "roll", "pitch", "yaw"] {
                        names.push(format!("obstacle{obstacle}_{axis}"));
                    }
                }
                Vary::HumanWaypoint { human, waypoint, .. } => {
                    for axis in ["t", "x", "y", "z"] {
                        names.push(format!("human{human}_waypoint{waypoint}_{axis}"));
                    }
                }
            }
        }
        names
    }

    /// Case `index`: the same for the same sweep whatever else runs; `None` past the last case
    /// (`index` ≥ [`Campaign::len`]).
    pub fn case(&self, index: usize) -> Option<Case> {
        (index < self.len()).then(|| self.case_unchecked(index))
    }

    /// Case `index` < [`Campaign::len`].
    fn case_unchecked(&self, index: usize) -> Case {
        let seed = SplitMix64(self.sweep.seed ^ (index as u64 + 1).wrapping_mul(0xD1B54A32D192ED03)).next_u64();
        let mut rng = SplitMix64(seed);
        // index = ((scene · G₁ + g₁) · G₂ + g₂ …) · samples + sample.
        let mut rest = index / self.sweep.samples.max(1);
        let mut grid_values = vec![0.0; self.grids.len()];
        for (k, (_, values)) in self.grids.iter().enumerate().rev() {
            grid_values[k] = values[rest % values.len()];
            rest /= values.len();
        }
        let base = rest.min(self.scenes.len() - 1);
        let mut scene = self.scenes[base].scene.clone();
        if let Some(d) = self.sweep.duration {
            scene.duration = d;
        }
        let mut values = Vec::new();
        if self.scenes.len() > 1 {
            values.push(scene.name.clone());
        }
        let mut grid = grid_values.into_iter();
        for v in &self.sweep.vary {
            match v {
                Vary::PushSeed => {
                    let s = rng.next_u64();
                    if let Some(r) = scene.engine.world_mut()
                        && let Some(t) = &mut r.random_pushes
                    {
                        t.seed = s;
                    }
                    values.push(s.to_string());
                }
                Vary::Uniform { param, low, high } => {
                    let x = rng.range((*low, *high));
                    apply(&mut scene, *param, x);
                    values.push(x.to_string());
                }
                Vary::Grid { param, .. } => {
                    let x = grid.next().expect("one value per grid");
                    apply(&mut scene, *param, x);
                    values.push(x.to_string());
                }
                Vary::ObstaclePose { obstacle, position, rpy } => {
                    let p = position.map(|r| rng.range(r));
                    let a = rpy.map(|r| rng.range(r));
                    if let Some(r) = scene.engine.world_mut() {
                        r.obstacles[*obstacle].position = p;
                        r.obstacles[*obstacle].rpy = a;
                    }
                    values.extend(p.iter().chain(&a).map(|x| x.to_string()));
                }
                Vary::HumanWaypoint {
                    human,
                    waypoint,
                    t,
                    position,
                } => {
                    let at = rng.range(*t);
                    let p = position.map(|r| rng.range(r));
                    if let Some(w) = scene.engine.world_mut().and_then(|r| r.humans[*human].path.get_mut(*waypoint)) {
                        w.t = at;
                        w.position = p;
                    }
                    values.extend(std::iter::once(&at).chain(&p).map(|x| x.to_string()));
                }
            }
        }
        if !self.sweep.variants.is_empty() {
            scene.variants.retain(|v| self.sweep.variants.contains(&v.name));
        }
        // The loaded base scene's variants (a scene that lists none runs one named after it).
        let variants = self.scenes[base]
            .variants
            .iter()
            .map(|v| v.name.clone())
            .filter(|n| self.sweep.variants.is_empty() || self.sweep.variants.contains(n))
            .collect();
        let checked =
            Scene::check(scene, &self.scenes[base].path).map_err(|e| format!("the case's scene was refused: {}", e.field_and_reason()));
        Case {
            index,
            seed,
            values: self.columns().into_iter().zip(values).collect(),
            variants,
            scene: checked,
        }
    }

    /// Runs a case: one row per variant (a failed variant's row carries its fault).
    pub fn run_case(&self, case: &Case) -> CaseResult {
        let rows = match &case.scene {
            Err(reason) => case.variants.iter().map(|v| refused_row(v, reason)).collect(),
            Ok(scene) => run_rows(scene),
        };
        CaseResult {
            sweep_id: self.id.clone(),
            index: case.index,
            seed: case.seed,
            scene: case.scene.as_ref().map_or_else(|_| String::new(), |s| s.scene.name.clone()),
            values: case.values.clone(),
            rows,
        }
    }
}

/// Sets one parameter of a scene.
fn apply(scene: &mut Scene, param: Param, x: f64) {
    let c = &mut scene.controller;
    let sinusoid = |p: &mut Profile, set_amplitude: bool| {
        let (mut amplitude, mut omega, phase) = match p {
            Profile::Sinusoid { amplitude, omega, phase } => (*amplitude, *omega, *phase),
            _ => (0.0, 5.0, 0.0),
        };
        if set_amplitude {
            amplitude = x
        } else {
            omega = x
        }
        *p = Profile::Sinusoid { amplitude, omega, phase };
    };
    match param {
        Param::PrimaryStiffnessAmplitude => sinusoid(&mut c.primary.stiffness.variable, true),
        Param::PrimaryStiffnessOmega => sinusoid(&mut c.primary.stiffness.variable, false),
        Param::NullStiffnessAmplitude => sinusoid(&mut c.null_space.stiffness.variable, true),
        Param::NullStiffnessOmega => sinusoid(&mut c.null_space.stiffness.variable, false),
        Param::PrimaryDamping => c.primary.damping = Gain::Isotropic(x),
        Param::NullDamping => c.null_space.damping = Gain::Isotropic(x),
        Param::Kappa => c.tank.kappa = [x, x],
        Param::SMax => c.tank.s_max = x,
        Param::TankInitial => c.tank.initial = x,
        Param::Dt => scene.dt = x,
        Param::TargetSpeed => {
            if let Some(crate::control::Trajectory::Waypoints { points, .. }) = &mut c.primary.trajectory
                && let Some(t0) = points.first().map(|w| w.t)
            {
                for w in points.iter_mut() {
                    w.t = t0 + (w.t - t0) / x;
                }
            }
        }
    }
}

fn refused_row(variant: &str, reason: &str) -> CaseRow {
    CaseRow {
        variant: variant.to_string(),
        made: None,
        made_engine: None,
        made_controller: None,
        tank_min: None,
        unpaid: None,
        final_primary_error: None,
        final_null_error: None,
        fault: reason.to_string(),
        wall_seconds: 0.0,
        human: None,
    }
}

/// A sink that keeps nothing: a case needs only the summaries.
struct Discard;
impl RunSink for Discard {
    fn begin_variant(&mut self, _: &VariantInfo) -> std::io::Result<()> {
        Ok(())
    }
    fn sample(&mut self, _: &crate::engine::Sample) -> std::io::Result<()> {
        Ok(())
    }
    fn end_variant(&mut self, _: &Summary) -> std::io::Result<()> {
        Ok(())
    }
}

/// Every variant of a case's scene, run one by one, so that a fault ends only its own.
fn run_rows(scene: &LoadedScene) -> Vec<CaseRow> {
    scene
        .variants
        .iter()
        .map(|v| {
            let mut one = scene.clone();
            one.variants = vec![v.clone()];
            let started = std::time::Instant::now();
            match crate::scene::run::run(&one, &mut Discard) {
                Ok(s) => row_of(&s[0]),
                Err(e) => CaseRow {
                    wall_seconds: started.elapsed().as_secs_f64(),
                    ..refused_row(&v.name, &e.to_string())
                },
            }
        })
        .collect()
}

fn row_of(s: &Summary) -> CaseRow {
    CaseRow {
        variant: s.variant.clone(),
        made: Some(s.max_residual_window),
        made_engine: Some(s.max_engine_residual_window),
        made_controller: Some(s.max_controller_residual_window),
        tank_min: Some(s.min_tank_energy).filter(|_| s.tank_enabled),
        unpaid: Some(s.unpaid_energy),
        final_primary_error: Some(s.final_primary_error),
        final_null_error: Some(s.final_null_error),
        fault: String::new(),
        wall_seconds: s.wall_seconds,
        human: s.human_totals.clone(),
    }
}

/// The variants of the cases, in the order they first appear.
pub(super) fn variant_names(all: &[CaseResult]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in all.iter().flat_map(|c| &c.rows) {
        if !names.contains(&r.variant) {
            names.push(r.variant.clone());
        }
    }
    names
}
