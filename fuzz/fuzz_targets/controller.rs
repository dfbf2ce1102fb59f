//! A sequence of calls on a `Controller` (the planar 4R arm or the Panda, from the crate's
//! documented parameters edited by the fuzzer): `new`, `step`, `evaluate`, `set_state`,
//! `set_primary_target`, `set_null_target`, `set_stiffness`, `set_params`,
//! `plant_acceleration`.
//!
//! Contract: every `Ok` result is finite (`Diagnostics::all_finite`, the plant acceleration);
//! a refused call leaves the controller bit-identical (`state()`, `diagnostics()`, `params()`
//! and the torque, compared by their Debug text, which prints every f64 exactly); and refused
//! calls leave no trace: a twin that only ever gets the accepted calls accepts each of them too
//! and stays identical to the controller after every call.
#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use passive_impedance::nalgebra::DVector;
use passive_impedance::prelude::*;
use passive_impedance_fuzz::*;

#[derive(Arbitrary, Debug)]
enum Time {
    /// The last step's time plus its dt.
    Next,
    Same,
    Given(Num),
}

#[derive(Arbitrary, Debug)]
enum Dt {
    Millisecond,
    Given(Num),
}

#[derive(Arbitrary, Debug)]
enum Op {
    Step {
        t: Time,
        q: Joints,
        qd: Speeds,
        dt: Dt,
    },
    /// Several steps at rest near the start, to let the state evolve.
    Run {
        steps: u8,
        q: Joints,
        qd: Speeds,
    },
    Evaluate {
        t: Time,
        q: Joints,
        qd: Speeds,
        state: Vec<StateEdit>,
        scales: ScalesA,
    },
    SetState(Vec<StateEdit>),
    SetPrimaryTarget(PoseA),
    SetNullTarget(Joints, Speeds),
    SetStiffness(StiffnessCommandA),
    SetParams(Vec<ParamEdit>),
    PlantAcceleration(Option<Vec<Num>>),
}

#[derive(Arbitrary, Debug)]
struct Input {
    preset: u8,
    edits: Vec<ParamEdit>,
    q0: Joints,
    ops: Vec<Op>,
}

fn snapshot(c: &Controller) -> String {
    format!("{:?}\n{:?}\n{:?}\n{:?}", c.state(), c.diagnostics(), c.params(), c.torque())
}

/// One call on a controller; `Ok(text)` is the Debug text of what it returned.
fn call(c: &mut Controller, op: &Op, clock: &mut (f64, f64), p: &Preset) -> Result<String, String> {
    let n = c.model().nq();
    let time = |t: &Time, clock: &(f64, f64)| match t {
        Time::Next => clock.0 + clock.1,
        Time::Same => clock.0,
        Time::Given(x) => x.get(),
    };
    let checked = |d: &Diagnostics, what: &str| -> String {
        assert!(d.all_finite(), "{what} returned Ok with a non-finite {:?}", d.first_non_finite());
        format!("{d:?}")
    };
    match op {
        Op::Step { t, q, qd, dt } => {
            let t = time(t, clock);
            let dt = match dt {
                Dt::Millisecond => 1e-3,
                Dt::Given(x) => x.get(),
            };
            let r = c
                .step(t, &q.get(&p.q0), &qd.get(n), dt)
                .map(|d| checked(d, "step"))
                .map_err(|e| e.to_string());
            if r.is_ok() {
                *clock = (t, dt);
            }
            r
        }
        Op::Run { steps, q, qd } => {
            let (q, qd) = (q.get(&p.q0), qd.get(n));
            let mut out = String::new();
            for _ in 0..(*steps % 32) {
                let t = clock.0 + clock.1;
                let d = c.step(t, &q, &qd, 1e-3).map_err(|e| e.to_string())?;
                out = checked(d, "step");
                *clock = (t, 1e-3);
            }
            Ok(out)
        }
        Op::Evaluate { t, q, qd, state, scales } => {
            let s = edited_state(c.state(), state);
            let t = time(t, clock);
            c.evaluate(t, &q.get(&p.q0), &qd.get(n), &s, scales.get())
                .map(|d| checked(d, "evaluate"))
                .map_err(|e| e.to_string())
        }
        Op::SetState(edits) => {
            let s = edited_state(c.state(), edits);
            c.set_state(&s).map(|()| String::new()).map_err(|e| e.to_string())
        }
        Op::SetPrimaryTarget(pose) => {
            let cmd = pose.get(&c.primary_command(clock.0));
            c.set_primary_target(cmd).map(|()| String::new()).map_err(|e| e.to_string())
        }
        Op::SetNullTarget(q, qd) => c
            .set_null_target(&q.get(&c.params().null_space.target.clone()), &qd.get(n))
            .map(|()| String::new())
            .map_err(|e| e.to_string()),
        Op::SetStiffness(k) => {
            let mt = c.params().primary.translations().count();
            let command = k.get(mt, n);
            let level = if matches!(command, StiffnessCommand::Joint(_)) { c.level_count() } else { 1 };
            c.set_stiffness(level, command).map(|()| String::new()).map_err(|e| e.to_string())
        }
        Op::SetParams(edits) => {
            let params = edited(c.params(), edits, n);
            c.set_params(params).map(|()| String::new()).map_err(|e| e.to_string())
        }
        Op::PlantAcceleration(tau) => {
            let tau = tau.as_ref().map(|t| nums(t));
            let mut qdd = DVector::zeros(n);
            c.plant_acceleration(tau.as_deref(), &mut qdd).map_err(|e| e.to_string())?;
            assert!(qdd.iter().all(|x| x.is_finite()), "plant_acceleration returned Ok with {qdd}");
            Ok(String::new())
        }
    }
}

fuzz_target!(|input: Input| {
    let p = preset(input.preset);
    let n = p.model.nq();
    let params = edited(&p.params, &input.edits, n);
    let q0 = input.q0.get(&p.q0);
    let mut a = match Controller::new(p.model.clone(), params, &q0) {
        Ok(c) => c,
        Err(e) => {
            assert_one_line("Controller::new", &e.to_string());
            return;
        }
    };
    let mut b = a.clone();
    let (mut clock_a, mut clock_b) = ((0.0, 0.0), (0.0, 0.0));
    for (i, op) in input.ops.iter().take(48).enumerate() {
        let before = snapshot(&a);
        let result = call(&mut a, op, &mut clock_a, &p);
        if let Op::Run { .. } = op {
            // Several steps: the twin makes the same ones and stops at the same refusal.
            let twin = call(&mut b, op, &mut clock_b, &p);
            assert_eq!(result, twin, "op {i} {op:?}: another result than the twin's");
        } else {
            match result {
                Ok(out) => {
                    let twin = call(&mut b, op, &mut clock_b, &p).unwrap_or_else(|e| {
                        panic!("op {i} {op:?}: accepted, but refused by the twin that never saw the refused calls: {e}")
                    });
                    if !matches!(op, Op::PlantAcceleration(_)) {
                        assert_eq!(out, twin, "op {i} {op:?}: another result than the twin's");
                    }
                }
                Err(e) => {
                    assert_one_line("controller error", &e);
                    let after = snapshot(&a);
                    assert!(
                        before == after,
                        "op {i} {op:?}: refused ({e}) but the controller changed:\n{}",
                        diff(&before, &after)
                    );
                }
            }
        }
        let (sa, sb) = (snapshot(&a), snapshot(&b));
        assert!(sa == sb, "op {i} {op:?}: the controller differs from its twin:\n{}", diff(&sb, &sa));
    }
});

fn diff(a: &str, b: &str) -> String {
    a.lines()
        .zip(b.lines())
        .filter(|(x, y)| x != y)
        .map(|(x, y)| format!("  before/twin: {x}\n  after:       {y}"))
        .collect::<Vec<_>>()
        .join("\n")
}
