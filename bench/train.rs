//! Criterion benchmarks of the learner at paper scale: one pretraining epoch of Masked IRL
//! (40 preferences x 10 demos, batch 512, release-form masking loss with 10 repeats) and the
//! evaluation of 70 preferences on the 100 test pairs (with and without reward variance).
//!
//! Run with `cargo bench --bench train`.

use criterion::{Criterion, criterion_group, criterion_main};
use masked_irl::scenario::Scenario;
use mirl_lang::encoder::HashEncoder;
use mirl_learn::method::Method;
use mirl_learn::model::RewardModel;
use mirl_learn::phase::{EvalPhase, TrainingPhase};
use mirl_learn::protocol::{Learner, LogEvent, Observer, PreferenceSplit};
use mirl_sim::dataset::Dataset;
use mirl_sim::robot::PandaModel;

struct Silent;
impl Observer for Silent {
    fn log(&mut self, _: &LogEvent) -> mirl_learn::Result<()> {
        Ok(())
    }
}

fn learner_benches(c: &mut Criterion) {
    let scenario = Scenario::builtin();
    let dataset = Dataset::generate(
        &PandaModel::new().unwrap(),
        &scenario.dataset,
        scenario.seed,
        &|_| {},
    )
    .unwrap();
    let split = PreferenceSplit::seeded(40, 30, 1).unwrap();
    let method = Method::preset("masked-oracle", None, 10.0).unwrap();
    let mut settings = scenario.training.settings;
    settings.variance_repeats = 0;
    let learner = Learner::new(&dataset, &method, &HashEncoder, &split, settings).unwrap();
    let mut group = c.benchmark_group("learner");
    group.sample_size(10);
    let mut model = RewardModel::new(1);
    group.bench_function("paper_epoch_masked_oracle", |b| {
        b.iter(|| {
            learner
                .train(&mut model, TrainingPhase::Pretrain, 1, &mut Silent, 0, 1)
                .unwrap()
        })
    });
    let all: Vec<_> = split.train.iter().chain(&split.test).copied().collect();
    group.bench_function("evaluate_70_preferences", |b| {
        b.iter(|| learner.evaluate(&model, EvalPhase::Pretrain, &all).unwrap())
    });
    let mut with_variance = settings;
    with_variance.variance_repeats = 5;
    let learner = Learner::new(&dataset, &method, &HashEncoder, &split, with_variance).unwrap();
    group.bench_function("evaluate_70_preferences_with_variance", |b| {
        b.iter(|| learner.evaluate(&model, EvalPhase::Pretrain, &all).unwrap())
    });
    group.finish();
}

criterion_group!(benches, learner_benches);
criterion_main!(benches);
