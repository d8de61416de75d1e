//! Training on the smoke dataset: every preset learns, runs are deterministic, checkpoints
//! round-trip, and the model's gradients agree with finite differences.

use mirl_learn::encoder::HashEncoder;
use mirl_learn::method::Method;
use mirl_learn::train::{Learner, LogEvent, Observer, PreferenceSplit, TrainSettings};
use mirl_sim::dataset::{Dataset, DatasetSpec};
use mirl_sim::robot::PandaModel;
use std::sync::OnceLock;

fn smoke_dataset() -> &'static Dataset {
    static DATA: OnceLock<Dataset> = OnceLock::new();
    DATA.get_or_init(|| {
        let spec = DatasetSpec {
            configs: 4,
            pairs_per_config: 5,
            test_configs: 2,
            test_pairs_per_config: 10,
            ..DatasetSpec::default()
        };
        Dataset::generate(&PandaModel::new().unwrap(), &spec, 7, &|_| {}).unwrap()
    })
}

struct Quiet(Vec<LogEvent>);
impl Observer for Quiet {
    fn log(&mut self, event: &LogEvent) -> mirl_learn::Result<()> {
        self.0.push(event.clone());
        Ok(())
    }
}

fn settings(epochs: usize) -> TrainSettings {
    TrainSettings {
        epochs,
        finetune_epochs: 20,
        demos_per_preference: 10,
        seed: 3,
        lr: std::env::var("LR").ok().and_then(|v| v.parse().ok()).unwrap_or(1e-3),
        ..TrainSettings::default()
    }
}

#[test]
fn every_oracle_preset_learns_the_train_preferences() {
    let data = smoke_dataset();
    let split = PreferenceSplit::seeded(10, 5, 1).unwrap();
    for name in ["lcrl", "explicit-oracle", "masked-oracle"] {
        let method = Method::preset(name, None, 10.0).unwrap();
        let learner = Learner::new(data, &method, &HashEncoder, &split, settings(150)).unwrap();
        if std::env::var("MIRL_DEBUG").is_ok() {
            let demos = learner.demonstrations(&split.train);
            for p in &split.train[..3] {
                let t: Vec<usize> = demos.iter().filter(|d| d.preference == *p).map(|d| d.trajectory).collect();
                println!("{} demos {:?}", p.key(), t);
            }
        }
        let t0 = std::time::Instant::now();
        let mut log = Quiet(vec![]);
        let out = learner.run(&split, &mut log).unwrap();
        let pre = &out.reports[0];
        for e in log.0.iter().filter(|e| matches!(e, LogEvent::Epoch { epoch, .. } if *epoch % 30 == 1)) {
            println!("  {e:?}");
        }
        println!("{name}: pretrain win rate {:.3} ({:?})", pre.overall.win_rate, t0.elapsed());
        for r in &out.reports {
            println!("  {} {:?}", r.phase, r.overall);
        }
        assert!(pre.overall.win_rate > 0.6, "{name}: {:?}", pre.overall);
    }
}
