//! The empty-tank behaviour as a choice: `CloseValves` (the paper's) and `Taper` (the stiffness
//! valves close first, smoothly, over `width` J above the band). Both are passive; Taper starts
//! giving up the variable stiffness earlier and gradually instead of at the last moment.

use passive_impedance::Scene;
use passive_impedance::simulate;
use passive_impedance::{EmptyTank, TankParams};

#[test]
fn the_taper_is_a_raised_cosine_above_the_band() {
    let p = TankParams {
        empty: EmptyTank::Taper { width: 4.0 },
        ..Default::default()
    };
    let start = p.s_min + p.band;
    assert_eq!(p.stiffness_valve(start), 0.0);
    assert_eq!(p.stiffness_valve(start - 0.1), 0.0);
    assert!((p.stiffness_valve(start + 2.0) - 0.5).abs() < 1e-15);
    assert_eq!(p.stiffness_valve(start + 4.0), 1.0);
    // Monotone, and the projection's valve is the band's as before.
    let mut last = 0.0;
    for k in 0..100 {
        let v = p.stiffness_valve(start + 0.05 * k as f64);
        assert!(v >= last);
        last = v;
    }
    assert_eq!(p.valve(start), 1.0);
    let close = TankParams::default();
    for s in [0.1, 0.2, 0.3, 0.5, 3.0] {
        assert_eq!(close.stiffness_valve(s), close.valve(s));
    }
}

#[test]
fn a_taper_must_fit_below_s_max() {
    for width in [0.0, -1.0, f64::NAN, 39.6] {
        let p = TankParams {
            empty: EmptyTank::Taper { width },
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "empty.width", "{width}: {e}");
    }
}

/// push.ron without refill: the tank runs dry. With Taper the variable stiffness is given up
/// earlier and gradually, and neither behaviour makes energy.
#[test]
fn on_push_the_taper_gives_the_stiffness_up_earlier_and_both_stay_passive() {
    let base = Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    let departs = |behaviour: EmptyTank| {
        let mut scene = base.clone();
        scene.variants.retain(|v| v.name == "no_refill");
        scene.variants[0].params.tank.empty = behaviour;
        let run = simulate(&scene).unwrap();
        let log = &run.logs[0];
        let s = &log.summary;
        assert!(s.max_controller_residual_window <= s.unpaid_energy + 1e-9, "{behaviour:?}");
        log.samples
            .iter()
            .find(|s| (s.control.primary_stiffness - s.control.primary_stiffness_desired).abs() > 0.5)
            .map(|s| s.t())
            .unwrap()
    };
    let (close, taper) = (departs(EmptyTank::CloseValves), departs(EmptyTank::Taper { width: 10.0 }));
    eprintln!("the stiffness departs at {close:.3} s (CloseValves) and {taper:.3} s (Taper, 10 J)");
    assert!(taper < close);
}
