//! A method registered by a test, outside the harness's crates, reaches every output with no
//! other file changed: `mirl train` (in process), a sweep with its tables, summary, figures and
//! performance profiles, the CI gate's baseline and check, and `mirl compare` against the paper's
//! methods. Its loss is written on the taped trajectory costs (no hand-written gradient).

mod common;
use common::{TINY_DATASET, read};
use masked_irl::commands::TrainOptions;
use mirl_learn::costs::BatchCosts;
use mirl_learn::method::{
    BatchInfo, BatchNeeds, LossTerms, MaskOrigin, MaskRole, MethodFamily, MethodId, MethodInfo,
    MethodLoss, MethodSettings, RewardMethod, register,
};
use mirl_learn::model::Conditioning;
use std::path::Path;
use std::sync::{Arc, OnceLock};

/// A hinge on the cost margin between each demonstration and its 2 alternatives.
#[derive(Debug)]
struct Hinge;

impl RewardMethod for Hinge {
    fn batch(&self) -> BatchNeeds {
        BatchNeeds {
            contrast: true,
            copies: None,
            alternatives: 2,
        }
    }

    fn shift_invariant(&self) -> bool {
        true
    }

    fn loss(&self, costs: &BatchCosts, _: &BatchInfo<'_>) -> mirl_learn::Result<MethodLoss> {
        use mirl_learn::dfdx::prelude::*;
        let shape = (costs.demo_count(), 2);
        let d = costs.demos().broadcast_like::<_, Axis<1>>(&shape);
        let a = costs.alternatives().reshape_like(&shape);
        let loss = ((d - a) + 1.0).relu().mean::<(), _>();
        let value = loss.as_vec()[0] as f64;
        Ok(MethodLoss {
            loss,
            terms: LossTerms {
                total: value,
                irl: value,
                mask: 0.0,
            },
            proposal: None,
        })
    }
}

fn build(
    _: &MethodSettings,
    _: Option<&serde_json::Value>,
) -> mirl_learn::Result<Arc<dyn RewardMethod>> {
    Ok(Arc::new(Hinge))
}

/// The test method, registered once per test process.
fn hinge() -> MethodId {
    static ID: OnceLock<MethodId> = OnceLock::new();
    *ID.get_or_init(|| {
        register(MethodInfo {
            id: "test-hinge",
            name: "Test hinge",
            family: MethodFamily::Added,
            role: MaskRole::None,
            origin: MaskOrigin::None,
            conditioning: Conditioning::Language,
            color: (1, 2, 3),
            build,
        })
        .unwrap()
    })
}

fn scenario(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("ext.toml");
    std::fs::write(
        &path,
        format!(
            r#"name = "ext"
seed = 5

{}
[training]
encoder = "hash"
preference_split = "seeded"
train_preferences = 4
test_preferences = 2
mask_repeats = 2

[training.settings]
epochs = 6
finetune_epochs = 2
variance_repeats = 2
demos_per_preference = 2

[sweep]
methods = ["lcrl", "masked-oracle", "test-hinge"]
seeds = [1, 2, 3]
demos = [2, 10]
"#,
            // Fig. 3's 10 demonstrations per preference.
            TINY_DATASET.replace("per_preference = 2", "per_preference = 10")
        ),
    )
    .unwrap();
    path
}

#[test]
fn a_method_registered_outside_the_harness_reaches_every_output() {
    let id = hinge();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = scenario(tmp.path());
    let parsed = masked_irl::scenario::Scenario::from_file(&scenario).unwrap();
    assert!(parsed.sweep.methods.contains(&id));

    // A sweep: its runs, tables, summary, figures and performance profiles.
    let out = tmp.path().join("results");
    let outcome = masked_irl::run::sweep(&parsed, &out).unwrap();
    outcome.check_failures().unwrap();
    masked_irl::analysis::report::report(&out).unwrap();
    let md = read(&out.join("summary.md"));
    assert!(md.contains("| Test hinge | 2 |"), "{md}");
    assert!(read(&out.join("tables/summary.csv")).contains("test-hinge"));
    assert!(read(&out.join("tables/profiles.csv")).contains("test-hinge"));
    let svg = read(&out.join("figures/demos.svg"));
    assert!(
        svg.contains("Test hinge") && svg.contains("#010203"),
        "demos.svg"
    );
    assert!(read(&out.join("figures/profiles-demos10.svg")).contains("Test hinge"));

    // `mirl train` of one of its runs, in process.
    let data = out.join("data");
    let run = tmp.path().join("run");
    masked_irl::commands::train(TrainOptions {
        scenario: Some(scenario.clone()),
        data: data.clone(),
        method: id,
        demos: Some(2),
        seed: Some(1),
        epochs: None,
        finetune_epochs: None,
        llm_masks: None,
        lambda: None,
        instructions: None,
        mask_noise: None,
        out: run.clone(),
    })
    .unwrap();
    assert!(read(&run.join("run.json")).contains("\"method\": \"test-hinge\""));
    // The same run as the sweep's: the same id.
    let record: serde_json::Value = serde_json::from_str(&read(&run.join("run.json"))).unwrap();
    let id_of_run = record["run_id"].as_str().unwrap();
    assert!(out.join("runs").join(format!("{id_of_run}.json")).is_file());

    // The gate: a baseline written from the sweep, then checked against it, bit for bit.
    let baseline = tmp.path().join("baseline");
    masked_irl::commands::check(
        &scenario,
        &baseline,
        None,
        Some(out.clone()),
        Some("the extension test".into()),
    )
    .unwrap();
    assert!(read(&baseline.join("baseline.json")).contains("test-hinge"));
    masked_irl::commands::check(&scenario, &baseline, None, Some(out.clone()), None).unwrap();

    // `mirl compare` against the paper's methods of the same sweep.
    let compared = tmp.path().join("compare");
    let c = masked_irl::analysis::compare::run(id, &out, &out, Some(0.03), &compared).unwrap();
    // 2 paper methods x 2 phases x (all + the densities the tiny split has).
    let densities = c.cells.len() / 4 - 1;
    assert!(
        c.cells.len() == 2 * 2 * (1 + densities) && densities >= 1,
        "{:?}",
        c.cells.len()
    );
    let csv = read(&compared.join("compare.csv"));
    assert_eq!(csv.lines().count(), 1 + c.cells.len(), "{csv}");
    assert!(
        csv.lines().skip(1).all(|l| l.starts_with("test-hinge,")),
        "{csv}"
    );
    assert!(read(&compared.join("compare.md")).contains("Test hinge against the paper's methods"));
    assert!(compared.join("figures/fig3a-train-pretrain.svg").is_file());
}
