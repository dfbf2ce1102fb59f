//! XML text → `RobotModel::from_urdf_str`, with the tip "tip" and the last link named in the
//! text.
//!
//! Contract: an `Err` is one line; an `Ok` model has 1 to MAX_DOF joints and its mass matrix at
//! q = 0 is refused or finite (and symmetric), as are its gravity torque and Jacobian there.
#![no_main]

use libfuzzer_sys::fuzz_target;
use passive_impedance::prelude::*;
use passive_impedance_fuzz::assert_one_line;

/// The name of the last `<link name="...">` in the text, if any.
fn last_link(xml: &str) -> Option<&str> {
    let at = xml.rfind("<link")?;
    let rest = &xml[at..];
    let name = rest.find("name=")? + 5;
    let quote = rest[name..].chars().next()?;
    if quote != '"' && quote != '\'' {
        return None;
    }
    let body = &rest[name + 1..];
    Some(&body[..body.find(quote)?])
}

fn check(xml: &str, tip: &str) {
    match RobotModel::from_urdf_str(xml, tip, "fuzz") {
        Err(e) => assert_one_line("URDF error", &e.to_string()),
        Ok(model) => {
            let n = model.nq();
            assert!((1..=passive_impedance::limits::MAX_DOF).contains(&n), "{n} joints");
            let mut data = Data::new(&model);
            let q = vec![0.0; n];
            if let Ok(m) = dynamics::mass_matrix(&model, &mut data, &q) {
                assert!(m.iter().all(|x| x.is_finite()), "tip {tip}: M(0) not finite: {m}");
                let asym = (m - m.transpose()).abs().max();
                assert!(asym <= 1e-9 * (1.0 + m.abs().max()), "tip {tip}: M(0) not symmetric by {asym}");
            }
            if let Ok(g) = dynamics::gravity_torque(&model, &mut data, &q) {
                assert!(g.iter().all(|x| x.is_finite()), "tip {tip}: g(0) not finite: {g}");
            }
            if let Ok(j) = dynamics::jacobian(&model, &mut data, &q) {
                assert!(j.iter().all(|x| x.is_finite()), "tip {tip}: J(0) not finite");
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(xml) = std::str::from_utf8(data) else { return };
    check(xml, "tip");
    if let Some(tip) = last_link(xml)
        && tip != "tip"
    {
        check(xml, tip);
    }
});
