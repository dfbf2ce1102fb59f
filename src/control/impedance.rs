//! Impedance commanded while the controller runs: [`StiffnessCommand`] and the transition of
//! the applied constant stiffness towards the commanded one.
//!
//! Raising a spring's constant stiffness from `K` to `K'` at the error `x̃` stores
//! `ΔV = ½ x̃ᵀ(K' − K)x̃` (translations and joints) or `ΔV = 2εᵀ(K'_o − K_o)ε` (the rotational
//! spring) that the controller did not have: a non-passive action like the variable part of a
//! profile. The tank pays it, so `S_o` does not jump; what it cannot pay is applied at later
//! steps as the tank refills (the log shows `*_stiffness` against `*_stiffness_desired`).
//!
//! Each spring counts on its own: a row of a Cartesian level (the primary task's or a middle
//! level's), a rotational spring (its 3 × 3 change as one), a joint. A lowering (`ΔV < 0` at the
//! present error, or a lower stiffness where the spring is at rest) is applied at once, and what
//! the lowerings release, `ΔV₋ ≥ 0`, pays the raises first. The raises, `ΔV₊`, take the share
//! `λ = min(1, (S + ΔV₋)/ΔV₊)` of their change, where `S = Σⱼ max(S_t,j − S_min, 0)` is what the
//! tanks hold above their floor, and the tank is debited `λΔV₊ − ΔV₋` (nothing when
//! `ΔV₊ ≤ ΔV₋`: the surplus is dissipated). So a raise the tank cannot pay never holds back a
//! lowering commanded with it, and the springs' storage never rises by more than the tank pays.
//! Without a lowering this is `λ = min(1, S/ΔV)` on every change. With the tank off every
//! change is applied at once.

use super::hierarchy::{LevelGains, storage_change};
use super::law::{LawInput, NullGains, PrimaryGains, RotationalGains};
use super::orientation;
use super::params::ControllerParams;
use super::state::ControllerState;
use nalgebra::{DVector, Matrix3};

/// A stiffness an application commands while the controller runs: the new constant part of
/// one level's stiffness (the variable part of its profile stays). It takes effect from the
/// next [`crate::Controller::step`], paid by the tank (see [`crate::Controller::set_stiffness`]).
/// `Translational` and `Rotational` command a Cartesian level (the primary task, level 1, or a
/// middle level), `Joint` the joint posture (the last level, r).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum StiffnessCommand {
    /// A Cartesian level's translational stiffness, one entry per translational coordinate
    /// [N/m].
    Translational(Vec<f64>),
    /// A Cartesian level's rotational stiffness `K_o` (3 × 3, symmetric positive semi-definite,
    /// target frame) [N m/rad].
    Rotational(Matrix3<f64>),
    /// The null-space joint stiffness, one entry per joint [N m/rad or N/m].
    Joint(Vec<f64>),
}

/// A stiffness command at a time: a scripted sequence of these is an online impedance schedule
/// (a rapier scene's `stiffness_commands`, the plugin's [`crate::StiffnessSchedule`]). The
/// command is handed to the controller before the first control period that starts at or after
/// `t − dt/2`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScheduledStiffness {
    /// When \[s\].
    pub t: f64,
    /// The level, 1 (the primary task) … r (the joint posture).
    pub level: usize,
    /// The commanded constant stiffness.
    pub command: StiffnessCommand,
}

impl ScheduledStiffness {
    /// The time `t` of a command (`field`) of a schedule after one at `previous`: in
    /// [0, [`crate::limits::MAX_TIME`]] s and not before it (the schedule's order). The one
    /// check of a scene's `stiffness_commands` and of the plugin's [`crate::StiffnessSchedule`].
    pub(crate) fn check_time(field: &str, t: f64, previous: Option<f64>) -> Result<(), crate::error::FieldError> {
        crate::error::check_range(field, t, 0.0, crate::limits::MAX_TIME, " s")?;
        if previous.is_some_and(|p| t < p) {
            return Err(crate::error::FieldError::new(
                field,
                format!(
                    "{} s is before the command above it: list the commands in time order",
                    crate::text::num(t)
                ),
            ));
        }
        Ok(())
    }

    /// At most [`crate::limits::MAX_SAMPLES`] commands (field `commands`), and
    /// [`Self::check_time`] for each (fields `commands[i].t`).
    pub(crate) fn check_order(schedule: &[ScheduledStiffness]) -> Result<(), crate::error::FieldError> {
        let max = crate::limits::MAX_SAMPLES;
        if schedule.len() > max {
            return Err(crate::error::FieldError::new(
                "commands",
                format!("{} commands; at most {max}", schedule.len()),
            ));
        }
        let mut previous = None;
        for (i, s) in schedule.iter().enumerate() {
            if let Err(e) = Self::check_time("t", s.t, previous) {
                return Err(e.within(&format!("commands[{i}]")));
            }
            previous = Some(s.t);
        }
        Ok(())
    }

    /// The command of `schedule` (in time order) that is due by `now + half_period` — the
    /// first control period starting at or after its time — from `*next` on, advancing `*next`
    /// past it; none once the next command is later.
    pub fn next_due<'a>(
        schedule: &'a [ScheduledStiffness],
        next: &mut usize,
        now: f64,
        half_period: f64,
    ) -> Option<&'a ScheduledStiffness> {
        let due = schedule.get(*next).filter(|c| c.t <= now + half_period)?;
        *next += 1;
        Some(due)
    }
}

/// The commanded constant stiffnesses (the parameters' constant parts), in task rows.
#[derive(Clone, Debug)]
pub(crate) struct StiffnessGoal {
    /// K₁c by task row (rows past the task's and rotation rows are zero).
    pub k1c: [f64; 6],
    pub k_oc: Matrix3<f64>,
    pub k2c: DVector<f64>,
    /// The middle levels' constant stiffnesses.
    pub levels: Vec<LevelGains>,
    /// True while the applied stiffness differs from the commanded one.
    pub pending: bool,
}

impl StiffnessGoal {
    /// The constant stiffnesses of validated parameters.
    pub fn of(params: &ControllerParams, n: usize, levels: &[LevelGains]) -> Self {
        let p = &params.primary;
        let mt = p.translations().count();
        let kc = p.stiffness.constant.diagonal(mt).unwrap_or_else(|_| vec![0.0; mt]);
        let mut k1c = [0.0; 6];
        let mut k = kc.iter();
        for (row, c) in p.coordinates.iter().enumerate() {
            if !c.is_rotation() {
                k1c[row] = *k.next().unwrap_or(&0.0);
            }
        }
        let k_oc = p
            .rotational_stiffness
            .as_ref()
            .filter(|_| p.has_rotation())
            .and_then(|s| s.constant.to_matrix(3).ok())
            .map_or(Matrix3::zeros(), |m| Matrix3::from_fn(|i, j| m[(i, j)]));
        let k2c = params.null_space.stiffness.constant.diagonal(n).unwrap_or_else(|_| vec![0.0; n]);
        Self {
            k1c,
            k_oc,
            k2c: DVector::from_vec(k2c),
            levels: levels.to_vec(),
            pending: false,
        }
    }

    /// Whether the applied gains differ from these.
    pub fn differs<const R: usize>(
        &self,
        primary: &PrimaryGains<R>,
        rotation: Option<&RotationalGains>,
        null: &NullGains,
        levels: &[LevelGains],
    ) -> bool {
        (0..R).any(|i| primary.k1c[i] != self.k1c[i])
            || rotation.is_some_and(|r| r.k_c != self.k_oc)
            || null.k2c != self.k2c
            || levels != self.levels.as_slice()
    }
}

/// The gains one step applies during a transition.
pub(crate) struct Candidate<const R: usize> {
    pub primary: PrimaryGains<R>,
    pub rotation: Option<RotationalGains>,
}

/// Moves the applied constant stiffness towards `goal` as far as the tank pays (module docs):
/// writes the step's gains into `cand` and `null_cand` (whose other gains must equal the
/// applied ones) and debits the tank of `st`. Returns the energy paid.
#[allow(clippy::too_many_arguments)]
pub(crate) fn transition<const R: usize>(
    goal: &StiffnessGoal,
    law: &LawInput<R>,
    rotation: Option<&RotationalGains>,
    st: &mut ControllerState,
    params: &ControllerParams,
    cand: &mut Candidate<R>,
    null_cand: &mut NullGains,
    level_cand: &mut [LevelGains],
) -> f64 {
    let (applied, null) = (law.primary, law.null);
    let x1err = law.primary_error();
    let applied_levels = law.levels.as_ref().map_or(&[][..], |l| l.gains);
    // ΔV of each spring's change at the present error: a task row, the rotational spring, a joint.
    let row = |i: usize| 0.5 * (goal.k1c[i] - applied.k1c[i]) * x1err[i] * x1err[i];
    let turn = match (rotation, &law.general) {
        (Some(r), Some(gp)) => {
            let (eta, eps) = orientation::error_quaternion(&gp.motion.orientation, &gp.tip.1);
            Some(orientation::spring(eta, &eps, &(goal.k_oc - r.k_c)).0)
        }
        _ => None,
    };
    let joint = |i: usize| {
        let target = if law.general.is_some() { st.null_target[i] } else { null.x2d[i] };
        let e = st.null_state[i] - target;
        0.5 * (goal.k2c[i] - null.k2c[i]) * e * e
    };
    // Each middle level's ΔV and its parts (rows, rotational spring).
    let mut levels = [(0.0, [0.0; 3], 0.0); crate::limits::MAX_LEVELS];
    if let Some(ll) = &law.levels {
        let each = levels.iter_mut().zip(ll.h.levels.iter()).zip(applied_levels).zip(&goal.levels);
        for ((((total, rows, turn), l), a), g) in each {
            (*total, *turn) = storage_change(l, a, g, st, rows);
        }
    }
    let levels = &levels[..applied_levels.len().min(crate::limits::MAX_LEVELS)];
    // ΔV in its order (rows, rotation, joints, levels); the raises' and the lowerings' parts
    // spring by spring (a level's rows one by one).
    let (mut dv, mut raised, mut released) = (0.0, 0.0, 0.0);
    let mut book = |x: f64| {
        if x < 0.0 {
            released -= x;
        } else {
            raised += x;
        }
    };
    for x in (0..R).map(row).chain(turn).chain((0..null.k2c.len()).map(joint)) {
        dv += x;
        book(x);
    }
    for (total, rows, turn) in levels {
        dv += total;
        rows.iter().chain([turn]).for_each(|&x| book(x));
    }
    let tank = &params.tank;
    let available: f64 = st.tank.energy[..tank.count()].iter().map(|e| (e - tank.s_min).max(0.0)).sum();
    let short = tank.enabled && dv > 0.0 && available < dv;
    // The raises' share: all of them when the tank pays; else what the tank and the lowerings'
    // release pay (without a lowering, the old λ = S/ΔV to the bit).
    let lambda = match (short, released == 0.0) {
        (false, _) => 1.0,
        (true, true) => (available / dv).min(1.0),
        (true, false) => ((available + released) / raised).min(1.0),
    };
    let paid = match (tank.enabled && dv > 0.0, lambda >= 1.0 || released == 0.0) {
        (false, _) => 0.0,
        (true, true) => (lambda * dv).min(available),
        (true, false) => (lambda * raised - released).clamp(0.0, available),
    };
    if paid > 0.0 {
        st.tank.debit(tank, paid);
        // Paying all that is available leaves S_min up to the rounding of the difference.
        for e in &mut st.tank.energy[..tank.count()] {
            *e = e.max(tank.s_min);
        }
    }
    // A lowering at once (ΔV < 0, or a lower stiffness where the spring is at rest), a raise by λ.
    let share = |dv: f64, lower: bool| if dv < 0.0 || (dv == 0.0 && lower) { 1.0 } else { lambda };
    let towards = |a: f64, g: f64, l: f64| if l >= 1.0 { g } else { a + l * (g - a) };
    let scalar = |a: f64, g: f64, dv: f64| towards(a, g, share(dv, g < a));
    for i in 0..R {
        cand.primary.k1c[i] = scalar(applied.k1c[i], goal.k1c[i], row(i));
    }
    if let (Some(c), Some(r)) = (cand.rotation.as_mut(), rotation) {
        let l = share(turn.unwrap_or(0.0), false);
        c.k_c = if l >= 1.0 { goal.k_oc } else { r.k_c + (goal.k_oc - r.k_c) * l };
    }
    for i in 0..null.k2c.len() {
        null_cand.k2c[i] = scalar(null.k2c[i], goal.k2c[i], joint(i));
    }
    for (((c, a), g), (_, rows, turn)) in level_cand.iter_mut().zip(applied_levels).zip(&goal.levels).zip(levels) {
        for i in 0..c.k_c.len() {
            c.k_c[i] = scalar(a.k_c[i], g.k_c[i], rows.get(i).copied().unwrap_or(0.0));
        }
        let l = share(*turn, false);
        c.k_oc = if l >= 1.0 { g.k_oc } else { a.k_oc + (g.k_oc - a.k_oc) * l };
    }
    paid
}
