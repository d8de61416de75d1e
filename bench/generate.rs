//! Criterion benchmarks of the simulator: forward kinematics, IK and whole-dataset generation
//! at the paper's size (1000 training + 200 test trajectories, both cores).
//!
//! Run with `cargo bench --bench generate`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use masked_irl::scenario::Scenario;
use mirl_sim::dataset::Dataset;
use mirl_sim::ik::{IkOptions, IkSolver, IkTarget, random_orientation};
use mirl_sim::robot::PandaModel;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vector;
use std::hint::black_box;

fn kinematics(c: &mut Criterion) {
    let model = PandaModel::new().unwrap();
    let q = [0.1, -0.5, 0.2, -2.0, 0.1, 1.5, 0.3];
    c.bench_function("fk_hand", |b| b.iter(|| model.hand_pose(black_box(&q))));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let targets: Vec<IkTarget> = (0..64)
        .map(|_| IkTarget {
            position: Vector::new(
                rng.random_range(-1.1..-0.1),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.725..1.675),
            ),
            orientation: random_orientation(&mut rng),
        })
        .collect();
    let mut group = c.benchmark_group("ik");
    group.throughput(Throughput::Elements(targets.len() as u64));
    group.bench_function("random_workspace_targets", |b| {
        b.iter(|| {
            let mut solver = IkSolver::new(&model, IkOptions::default());
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            targets
                .iter()
                .filter(|t| solver.solve(t, &mut rng).is_some())
                .count()
        })
    });
    group.finish();
}

fn dataset(c: &mut Criterion) {
    let model = PandaModel::new().unwrap();
    let scenario = Scenario::builtin();
    let spec = scenario.dataset;
    let n = spec.configs * spec.pairs_per_config * spec.trajectories_per_pair
        + spec.test_configs * spec.test_pairs_per_config * 2;
    let mut group = c.benchmark_group("dataset");
    group.sample_size(10);
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("paper_size_generation", |b| {
        b.iter(|| Dataset::generate(&model, &spec, scenario.seed, &|_| {}).unwrap())
    });
    group.finish();
}

criterion_group!(benches, kinematics, dataset);
criterion_main!(benches);
