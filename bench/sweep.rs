//! A whole smoke sweep end to end (`cargo bench --bench sweep`): dataset generation, every run of
//! scenarios/smoke.toml's [sweep] with the pretraining shortened to 20 epochs and fine-tuning to
//! 5 (the LLM methods run when MIRL_REFERENCE_DATA is set, else they are skipped), tables, summary
//! and figures.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use std::path::PathBuf;

fn short_smoke(dir: &std::path::Path) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/smoke.toml")).unwrap();
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("epochs =") {
                "epochs = 20".to_string()
            } else if l.starts_with("finetune_epochs =") {
                "finetune_epochs = 5".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = dir.join("smoke-short.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn sweep_bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = masked_irl::scenario::Scenario::from_file(&short_smoke(dir.path())).unwrap();
    let mut group = c.benchmark_group("sweep");
    group.sample_size(10);
    let mut k = 0;
    group.bench_function("smoke_sweep_short_training", |b| {
        b.iter_batched(
            || {
                k += 1;
                dir.path().join(format!("results-{k}"))
            },
            |out| {
                let o = masked_irl::run::sweep(&scenario, &out).unwrap();
                masked_irl::analysis::report::report(&out).unwrap();
                o
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, sweep_bench);
criterion_main!(benches);
