//! URDF loading: bad input gets an error that names the file, the element and the reason.

mod common;
use passive_impedance::RobotModel;
use passive_impedance::{JointKind, ModelError};

fn load(xml: &str, tip: &str) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_str(xml, tip, "test.urdf")
}

const ONE: &str = r#"<robot name="r"><link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<joint name="j" type="JTYPE"><parent link="a"/><child link="b"/><axis xyz="AXIS"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;

fn one(jtype: &str, axis: &str) -> String {
    ONE.replace("JTYPE", jtype).replace("AXIS", axis)
}

#[test]
fn missing_file_names_the_path() {
    let e = RobotModel::from_urdf_file("/nonexistent/robot.urdf", "ee").unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/robot.urdf"), "{e}");
}

#[test]
fn malformed_xml() {
    let e = load("<robot name='r'><link name='a'>", "a").unwrap_err();
    assert!(matches!(e, ModelError::Xml { .. }), "{e}");
    assert!(
        e.to_string().starts_with("test.urdf:1:") && e.to_string().contains("malformed XML"),
        "{e}"
    );
}

#[test]
fn unknown_tip_lists_the_links() {
    let e = load(&one("revolute", "0 0 1"), "hand").unwrap_err();
    assert!(matches!(e, ModelError::UnknownFrame { .. }));
    assert!(e.to_string().contains("'hand'") && e.to_string().contains("a, b"), "{e}");
}

#[test]
fn unsupported_joint_type() {
    let e = load(&one("floating", "0 0 1"), "b").unwrap_err();
    assert!(
        matches!(e, ModelError::UnsupportedJoint { ref kind, .. } if kind == "floating"),
        "{e}"
    );
    assert!(e.to_string().contains("joint 'j'"), "{e}");
}

#[test]
fn zero_axis_is_rejected() {
    let e = load(&one("revolute", "0 0 0"), "b").unwrap_err();
    assert!(e.to_string().contains("joint 'j': axis:"), "{e}");
}

#[test]
fn negative_mass_is_rejected() {
    let xml = one("revolute", "0 0 1").replace(r#"<mass value="1"/>"#, r#"<mass value="-2"/>"#);
    let e = load(&xml, "b").unwrap_err();
    assert!(e.to_string().contains("link 'b': mass:"), "{e}");
}

#[test]
fn non_psd_inertia_is_rejected() {
    let xml = one("revolute", "0 0 1").replace(r#"ixx="1""#, r#"ixx="-1""#);
    let e = load(&xml, "b").unwrap_err();
    assert!(e.to_string().contains("link 'b': inertia:"), "{e}");
}

#[test]
fn only_fixed_joints_is_an_error() {
    let e = load(&one("fixed", "0 0 1"), "b").unwrap_err();
    assert!(matches!(e, ModelError::NoMovingJoint { .. }), "{e}");
}

#[test]
fn continuous_and_prismatic_joints() {
    let m = load(&one("continuous", "0 0 2"), "b").unwrap();
    assert_eq!(m.joints()[0].kind, JointKind::Continuous);
    assert_eq!(m.joints()[0].limits.upper, f64::INFINITY);
    assert!((m.joints()[0].axis.norm() - 1.0).abs() < 1e-15);
    let m = load(&one("prismatic", "1 0 0"), "b").unwrap();
    assert_eq!(m.joints()[0].kind, JointKind::Prismatic);
    // A prismatic joint along x moves a 1 kg body: M = [1], g = 0 along z-gravity.
    let mut d = passive_impedance::Data::new(&m);
    let mm = passive_impedance::dynamics::mass_matrix(&m, &mut d, &[0.3]).unwrap();
    assert!((mm[(0, 0)] - 1.0).abs() < 1e-15);
}

#[test]
fn panda_merges_fixed_hand_and_fingers() {
    let m = common::panda();
    assert_eq!(m.nq(), 7);
    // links 1..7 + hand 0.73 + fingers 2 × 0.015 (link0 is the fixed base)
    let expected = 4.970684 + 0.646926 + 3.228604 + 3.587895 + 1.225946 + 1.666555 + 0.735522 + 0.73 + 0.03;
    assert!((m.total_mass() - expected).abs() < 1e-12, "{}", m.total_mass());
    assert_eq!(m.tip().name, "panda_hand_tcp");
    assert_eq!(m.tip().body, Some(6));
    assert!(m.excluded_joints().is_empty());
}

#[test]
fn builtin_4r_equals_its_urdf() {
    let a = RobotModel::planar_4r();
    let b = common::planar_4r_urdf();
    for (ja, jb) in a.joints().iter().zip(b.joints()) {
        assert!((ja.origin.translation.vector - jb.origin.translation.vector).norm() < 1e-15);
        assert_eq!(ja.limits, jb.limits);
    }
    for (ba, bb) in a.bodies().iter().zip(b.bodies()) {
        assert_eq!(ba.mass, bb.mass);
        assert!((ba.com - bb.com).norm() < 1e-15);
    }
}
