//! Shared helpers of the integration tests: the Pinocchio fixtures and the two robots.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use passive_impedance::RobotModel;
use serde::Deserialize;
use std::path::PathBuf;

pub mod full_pose_cases;
#[cfg(feature = "cli")]
pub mod hostile;

#[derive(Deserialize)]
pub struct Fixture {
    pub urdf: String,
    pub ee_frame: String,
    pub gravity: [f64; 3],
    pub joint_names: Vec<String>,
    pub samples: Vec<Sample>,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
pub struct Sample {
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub M: Vec<Vec<f64>>,
    pub C: Vec<Vec<f64>>,
    pub Mdot: Vec<Vec<f64>>,
    pub g: Vec<f64>,
    pub nle: Vec<f64>,
    pub ee_pos: Vec<f64>,
    pub ee_rot: Vec<Vec<f64>>,
    pub J_pos: Vec<Vec<f64>>,
    pub Jdot_qd_pos: Vec<f64>,
}

pub fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

pub fn load_fixture(name: &str) -> Fixture {
    let path = fixtures_dir().join(format!("{name}_pinocchio.json"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

pub fn mat(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

pub fn vecd(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// Max-norm error relative to the max-norm of the reference (both column-major, same shape).
pub fn rel_err(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len());
    let e = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    e / want.iter().map(|b| b.abs()).fold(1e-300, f64::max)
}

pub fn panda() -> RobotModel {
    RobotModel::from_urdf_file(fixtures_dir().join("panda_arm.urdf"), "panda_hand_tcp").unwrap()
}

pub fn planar_4r_urdf() -> RobotModel {
    RobotModel::from_urdf_file(fixtures_dir().join("planar_4r.urdf"), "ee")
        .unwrap()
        .with_gravity(nalgebra::Vector3::new(0.0, -9.81, 0.0))
        .unwrap()
}

/// A serial arm of `n` revolute joints (axes alternating z, y, x), 0.15 m links of 1 kg: a
/// generic long chain for the sizes the two shipped robots do not reach.
pub fn chain(n: usize) -> RobotModel {
    let mut xml = String::from("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for i in 1..=n {
        let axis = ["0 0 1", "0 1 0", "1 0 0"][i % 3];
        xml += &format!(
            "<link name=\"l{i}\"><inertial><origin xyz=\"0.075 0 0\"/><mass value=\"1\"/><inertia ixx=\"0.002\" iyy=\"0.003\" izz=\"0.003\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\n\
             <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/><origin xyz=\"{}\"/><axis xyz=\"{axis}\"/><limit lower=\"-3\" upper=\"3\" effort=\"100\" velocity=\"5\"/></joint>\n",
            i - 1,
            if i == 1 { "0 0 0" } else { "0.15 0 0" }
        );
    }
    xml += &format!(
        "<link name=\"tip\"/><joint name=\"jt\" type=\"fixed\"><parent link=\"l{n}\"/><child link=\"tip\"/><origin xyz=\"0.15 0 0\"/></joint>\n</robot>\n"
    );
    RobotModel::from_urdf_str(&xml, "tip", "chain.urdf").expect("the chain parses")
}
