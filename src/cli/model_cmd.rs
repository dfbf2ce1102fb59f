//! `passive-impedance model`: the chain of a robot and its dynamics at a state.

use super::println;
use nalgebra::DMatrix;
use passive_impedance::dynamics::compute_all_terms;
use passive_impedance::{Data, RobotModel};

#[derive(clap::Args)]
pub struct ModelArgs {
    /// A URDF file, or the built-in model `planar_4r`.
    pub robot: String,
    /// Tip frame (a link of the URDF) that the Jacobian refers to; the built-in arm's is `ee`.
    #[arg(long)]
    pub tip: Option<String>,
    /// Joint positions, comma-separated (default: zeros).
    #[arg(long, allow_hyphen_values = true)]
    pub q: Option<String>,
    /// Joint velocities, comma-separated (default: zeros).
    #[arg(long, allow_hyphen_values = true)]
    pub qd: Option<String>,
    /// Print M, C, g, nle, ee_pos, ee_rot, J, Jdot_qd as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Loads the built-in arm by name or a URDF file.
pub fn load_robot(robot: &str, tip: Option<&str>) -> Result<RobotModel, String> {
    if robot == "planar_4r" {
        let m = RobotModel::planar_4r();
        return match tip {
            Some(t) => m.with_tip(t).map_err(|e| e.to_string()),
            None => Ok(m),
        };
    }
    let tip = tip.ok_or_else(|| format!("{robot}: a URDF needs --tip FRAME (the link the Jacobian refers to)"))?;
    RobotModel::from_urdf_file(robot, tip).map_err(|e| e.to_string())
}

fn parse_vector(what: &'static str, s: Option<&str>, model: &RobotModel) -> Result<Vec<f64>, String> {
    let Some(s) = s else { return Ok(vec![0.0; model.nq()]) };
    let v = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| format!("--{what}: '{}' is not a number", x.trim()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    model.check_vector(what, &v).map_err(|e| format!("--{what}: {e}"))?;
    Ok(v)
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect()
}

pub fn run(args: &ModelArgs) -> Result<(), String> {
    let model = load_robot(&args.robot, args.tip.as_deref())?;
    let q = parse_vector("q", args.q.as_deref(), &model)?;
    let qd = parse_vector("qd", args.qd.as_deref(), &model)?;
    let mut data = Data::new(&model);
    compute_all_terms(&model, &mut data, &q, &qd).map_err(|e| e.to_string())?;
    if args.json {
        let numbers = data
            .mass_matrix()
            .iter()
            .chain(data.coriolis_matrix().iter())
            .chain(data.gravity_torque().iter())
            .chain(data.nonlinear_effects().iter())
            .chain(data.jacobian().iter())
            .chain(data.jacobian_dot_qd().iter())
            .chain(data.tip_placement().translation.vector.iter());
        if let Some(x) = numbers.into_iter().find(|x| !x.is_finite()) {
            return Err(format!(
                "{}: the dynamics at this state are not finite numbers ({x}); JSON cannot hold them",
                passive_impedance::escape(&args.robot)
            ));
        }
        let j = DMatrix::from_iterator(6, model.nq(), data.jacobian().iter().copied());
        let rot = data.tip_placement().rotation.to_rotation_matrix();
        let rot = DMatrix::from_iterator(3, 3, rot.matrix().iter().copied());
        let out = serde_json::json!({
            "robot": model.name(),
            "tip": model.tip().name,
            "q": q, "qd": qd,
            "M": rows(data.mass_matrix()),
            "C": rows(data.coriolis_matrix()),
            "g": data.gravity_torque().as_slice(),
            "nle": data.nonlinear_effects().as_slice(),
            "ee_pos": data.tip_placement().translation.vector.as_slice(),
            "ee_rot": rows(&rot),
            "J": rows(&j),
            "Jdot_qd": data.jacobian_dot_qd().as_slice(),
        });
        println(&serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?);
        return Ok(());
    }
    let g = model.gravity();
    println(&format!(
        "robot '{}': {} DOF, tip frame '{}', total moving mass {:.4} kg, gravity [{}, {}, {}] m/s²",
        model.name(),
        model.nq(),
        model.tip().name,
        model.total_mass(),
        g.x,
        g.y,
        g.z
    ));
    println(&format!(
        "{:<16} {:<11} {:>22} {:>22} {:>10} {:>9} {:>9}",
        "joint", "type", "axis", "range [rad|m]", "vel max", "effort", "mass [kg]"
    ));
    for (j, b) in model.joints().iter().zip(model.bodies()) {
        let a = j.axis;
        println(&format!(
            "{:<16} {:<11} {:>22} {:>22} {:>10} {:>9} {:>9.4}",
            j.name,
            format!("{:?}", j.kind).to_lowercase(),
            format!("[{:.3}, {:.3}, {:.3}]", a.x, a.y, a.z),
            format!("[{:.4}, {:.4}]", j.limits.lower, j.limits.upper),
            format!("{}", j.limits.velocity),
            format!("{}", j.limits.effort),
            b.mass
        ));
    }
    if !model.excluded_joints().is_empty() {
        println(&format!(
            "left out (not on the chain to the tip): {}",
            model.excluded_joints().join(", ")
        ));
    }
    let p = data.tip_placement().translation.vector;
    println(&format!("at q = {q:?}, qd = {qd:?}:"));
    println(&format!("  tip position [{:.6}, {:.6}, {:.6}] m", p.x, p.y, p.z));
    println(&format!("  g(q)      = {:.6?}", data.gravity_torque().as_slice()));
    println(&format!("  C qd + g  = {:.6?}", data.nonlinear_effects().as_slice()));
    println(&format!("  M(q) ={:.6}", data.mass_matrix()));
    Ok(())
}
