//! The cost of one logged row: the CSV writer on a sample of the 4R arm's push scene (every
//! column it writes, into memory) against the same row formatted with `write!("{x}")`, and one
//! number each way; next to it, the 4R RK4 step it must stay well under.

use criterion::{Criterion, criterion_group, criterion_main};
use passive_impedance::{CsvWriter, ReferenceSimulator, Scene, run_info, write_f64};
use std::hint::black_box;
use std::io::Write;
use std::path::Path;

fn logging(c: &mut Criterion) {
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_experiment_1.ron")).unwrap();
    let info = run_info(&scene);
    let controller = passive_impedance::Controller::new(scene.model.clone(), scene.variants[2].params.clone(), &scene.q0).unwrap();
    let mut sim = ReferenceSimulator::new(controller, &scene.q0, &scene.qd0).unwrap();
    for _ in 0..500 {
        sim.step(1e-3).unwrap();
    }
    let sample = sim.step(1e-3).unwrap().clone();
    let mut writer = CsvWriter::new(Vec::with_capacity(1 << 26), &info.features, &info.joint_names).unwrap();
    let columns = passive_impedance::csv_row_values(&info.features, info.joint_names.len(), &sample).unwrap();
    println!("a row of paper_experiment_1 has {} numbers", columns.len());
    let mut g = c.benchmark_group("logging");
    g.bench_function("CSV row (CsvWriter: the columns' values and their text)", |b| {
        b.iter(|| {
            writer.write(black_box(&sample)).unwrap();
            if writer.get_ref().len() > 1 << 25 {
                writer.get_mut().clear();
            }
        })
    });
    let mut out = Vec::with_capacity(1 << 26);
    g.bench_function("the row's numbers (ryu, positional)", |b| {
        b.iter(|| {
            for (i, x) in columns.iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                write_f64(&mut out, black_box(*x)).unwrap();
            }
            out.push(b'\n');
            if out.len() > 1 << 25 {
                out.clear();
            }
        })
    });
    g.bench_function("the row's numbers (write!(\"{x}\"))", |b| {
        b.iter(|| {
            for (i, x) in columns.iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                write!(out, "{}", black_box(*x)).unwrap();
            }
            out.push(b'\n');
            if out.len() > 1 << 25 {
                out.clear();
            }
        })
    });
    let mut one = Vec::with_capacity(64);
    let x = 0.00012803840832020796f64;
    g.bench_function("one number (ryu, positional)", |b| {
        b.iter(|| {
            one.clear();
            write_f64(&mut one, black_box(x)).unwrap();
        })
    });
    g.bench_function("one number (write!(\"{x}\"))", |b| {
        b.iter(|| {
            one.clear();
            write!(one, "{}", black_box(x)).unwrap();
        })
    });
    g.bench_function("4R RK4 step (reference engine)", |b| b.iter(|| sim.step(1e-3).map(|_| ()).unwrap()));
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = logging
}
criterion_main!(benches);
