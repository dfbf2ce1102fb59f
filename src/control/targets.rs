//! Moving targets on both levels (`extensions.md`, "Moving targets"). The springs act on
//! internal targets, controller states like x̂₂, that follow the commanded ones while the tank
//! can pay for what moving a spring's equilibrium injects, and fall behind when it cannot:
//!
//! ```text
//! ν_p = α₁ (ṗ_d + ρ₁ (p_d − p̂))                      internal target position p̂
//! ν_ω = α₁ (ω_d + ρ₁ log(R_d R̂ᵀ))                    internal target orientation R̂ (world ω)
//! ν₂  = α₂ (q̇_d + ρ₂ (q_d − x̂₂d))                   internal joint target x̂₂d
//! ```
//!
//! A commanded target comes from the task's trajectory, from the application (streamed: held
//! until the next command), or is the fixed target. What each motion injects into the springs
//! is a tank flow (see the law).

use super::params::{ControllerParams, TaskFrame};
use super::state::ControllerState;
use super::trajectory::{JointTrajectory, PoseCommand, Trajectory, Waypoint};
use nalgebra::{DVector, Quaternion, UnitQuaternion, Vector3};

/// The targets of a controller: how commands are made, and the latest streamed ones.
#[derive(Clone, Debug)]
pub(crate) struct Targets {
    /// The fixed primary target (world position, orientation), and the task's trajectory.
    pub fixed: PoseCommand,
    pub trajectory: Option<Trajectory>,
    /// Maps a waypoint's `position` to the world position (the task's translational axes).
    pub axes: [Option<usize>; 3],
    pub frame: TaskFrame,
    /// The latest streamed primary command, if any (it replaces the trajectory).
    pub streamed: Option<PoseCommand>,
    pub null_fixed: DVector<f64>,
    pub null_trajectory: Option<JointTrajectory>,
    pub null_streamed: Option<(DVector<f64>, DVector<f64>)>,
    pub rho1: f64,
    pub rho2: f64,
}

/// This evaluation's commanded targets and the internal targets' rates at unit valves.
#[derive(Clone, Debug)]
pub(crate) struct TargetMotion {
    pub command: PoseCommand,
    /// p̂, R̂ (normalised from the state).
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    /// ν_p, ν_ω at α₁ = 1 (world frame).
    pub nu_p: Vector3<f64>,
    pub nu_w: Vector3<f64>,
    /// q_d, q̇_d and ν₂ at α₂ = 1.
    pub q_d: DVector<f64>,
    pub qd_d: DVector<f64>,
    pub nu_2: DVector<f64>,
}

impl TargetMotion {
    pub fn new(n: usize) -> Self {
        Self {
            command: PoseCommand::at_rest(Vector3::zeros(), UnitQuaternion::identity()),
            position: Vector3::zeros(),
            orientation: UnitQuaternion::identity(),
            nu_p: Vector3::zeros(),
            nu_w: Vector3::zeros(),
            q_d: DVector::zeros(n),
            qd_d: DVector::zeros(n),
            nu_2: DVector::zeros(n),
        }
    }
}

impl Targets {
    pub fn new(params: &ControllerParams) -> Self {
        let p = &params.primary;
        let mut axes = [None; 3];
        for (k, c) in p.translations().enumerate() {
            axes[k] = Some(c.index());
        }
        let rpy = p.orientation.unwrap_or([0.0; 3]);
        let orientation = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        let mut t = Self {
            fixed: PoseCommand::at_rest(Vector3::zeros(), orientation),
            trajectory: p.trajectory.clone(),
            axes,
            frame: p.frame,
            streamed: None,
            null_fixed: DVector::from_column_slice(&params.null_space.target),
            null_trajectory: params.null_space.trajectory.clone(),
            null_streamed: None,
            rho1: p.target_gain,
            rho2: params.null_space.target_gain,
        };
        t.fixed.position = t.world_position(&p.target);
        t
    }

    /// A target's world position from the task's layout of `target` (one value per
    /// translational coordinate in the world frame, three in the target frame).
    pub fn world_position(&self, v: &[f64]) -> Vector3<f64> {
        match self.frame {
            TaskFrame::Target if v.len() == 3 => Vector3::from_column_slice(v),
            _ => {
                let mut p = Vector3::zeros();
                for (k, axis) in self.axes.iter().enumerate() {
                    if let (Some(a), Some(x)) = (axis, v.get(k)) {
                        p[*a] = *x;
                    }
                }
                p
            }
        }
    }

    fn waypoint_orientation(&self, w: &Waypoint) -> UnitQuaternion<f64> {
        match w.rpy {
            Some(r) => UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
            None => self.fixed.orientation,
        }
    }

    /// The commanded primary target at time `t`.
    pub fn primary_command(&self, t: f64) -> PoseCommand {
        if let Some(c) = self.streamed {
            return c;
        }
        match &self.trajectory {
            Some(tr) => tr.at(t, |v| self.world_position(v), |w| self.waypoint_orientation(w)),
            None => self.fixed,
        }
    }

    /// The commands at `t` and the internal targets' rates at unit valves, from `st`.
    pub fn motion(&self, t: f64, st: &ControllerState, m: &mut TargetMotion) {
        m.command = self.primary_command(t);
        m.position = st.primary_target;
        m.orientation = UnitQuaternion::from_quaternion(st.primary_orientation);
        m.nu_p = m.command.velocity + (m.command.position - m.position) * self.rho1;
        m.nu_w = m.command.angular_velocity + (m.command.orientation * m.orientation.inverse()).scaled_axis() * self.rho1;
        match (&self.null_streamed, &self.null_trajectory) {
            (Some((q, qd)), _) => {
                m.q_d.copy_from(q);
                m.qd_d.copy_from(qd);
            }
            (None, Some(tr)) => tr.at(t, &mut m.q_d, &mut m.qd_d),
            (None, None) => {
                m.q_d.copy_from(&self.null_fixed);
                m.qd_d.fill(0.0);
            }
        }
        m.nu_2.copy_from(&m.q_d);
        m.nu_2 -= &st.null_target;
        m.nu_2 *= self.rho2;
        m.nu_2 += &m.qd_d;
    }
}

/// `q̇ = ½ (0, ω) ⊗ q`: the rate of a quaternion turning at `omega` (world frame).
pub(crate) fn quaternion_rate(q: &Quaternion<f64>, omega: &Vector3<f64>) -> Quaternion<f64> {
    Quaternion::from_parts(0.0, *omega) * *q * 0.5
}
