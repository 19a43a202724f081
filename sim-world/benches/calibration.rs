//! Cost of the mis-ordering calibration at the paper's size: drawing M = 2000 fields of 40
//! Beta(5, 5) values, and inverting the curve for the 10 paper levels. Prints the resulting
//! tables for both definitions once, so a release run also reports the numbers.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::field::{Calibration, MisorderDefinition, PAPER_LEVELS};

fn build(def: MisorderDefinition) -> Calibration {
    let mut rng = rng_for(0, Stream::Calibration);
    match Calibration::new(40, 5.0, 5.0, 2000, def, &mut rng) {
        Ok(c) => c,
        Err(e) => panic!("calibration parameters are constants: {e}"),
    }
}

fn print_tables() {
    let bayes = build(MisorderDefinition::BayesError);
    let swap = bayes
        .clone()
        .with_definition(MisorderDefinition::ReadingSwap);
    let (Ok(tb), Ok(ts)) = (bayes.table(&PAPER_LEVELS), swap.table(&PAPER_LEVELS)) else {
        panic!("paper levels are all in [0, 0.5)");
    };
    println!("mis-ordering -> sigma (40 nodes, Beta(5,5), M = 2000, seed 0)");
    println!("level  bayes_error  reading_swap");
    for ((p, sb), (_, ss)) in tb.iter().zip(&ts) {
        println!("{:>4.0}%  {sb:>11.6}  {ss:>12.6}", p * 100.0);
    }
}

fn bench(c: &mut Criterion) {
    print_tables();
    let mut g = c.benchmark_group("calibration");
    g.sample_size(10);
    g.bench_function("build_m2000_n40", |b| {
        b.iter(|| black_box(build(MisorderDefinition::BayesError)))
    });
    let cal = build(MisorderDefinition::BayesError);
    g.bench_function("misorder_at_one_sigma", |b| {
        b.iter(|| black_box(cal.misorder_at(black_box(0.1))))
    });
    g.bench_function("table_10_levels", |b| {
        b.iter(|| black_box(cal.table(black_box(&PAPER_LEVELS))))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
