//! End-to-end tests of `mirl llm masks`, `mirl llm disambiguate` and `mirl table1`, against a
//! chat-completions server on 127.0.0.1 that answers like an LLM would (and sometimes badly).

mod common;
#[path = "../lang/tests/support/http.rs"]
mod http;
use common::{fails, mirl, ok, read, s, smoke_data};
use std::io::Write;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A server that answers mask prompts with the table mask (junk for "Stay close."), and
/// disambiguation prompts with the table (junk for "human."). Returns its URL and request count.
fn llm_server() -> (String, Arc<AtomicUsize>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let count = Arc::new(AtomicUsize::new(0));
    let seen = count.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let Some(body) = http::read_request_body(&stream) else {
                continue;
            };
            seen.fetch_add(1, Ordering::SeqCst);
            let request: serde_json::Value = serde_json::from_slice(&body).unwrap();
            let user = request["messages"][1]["content"]
                .as_str()
                .unwrap_or("")
                .to_string();
            let content = if user.starts_with("Language instruction:") {
                if user.ends_with("Stay close.") {
                    "I am not sure.".to_string()
                } else {
                    "Reasoning...\n{\"eef_pos\": [0, 0, 1], \"eef_rot\": [0,0,0,0,0,0,0,0,0], \"human\": [0, 0, 0], \"laptop\": [0, 0, 0], \"table\": [1]}".to_string()
                }
            } else if user.contains("\"human.\"") {
                "[\"Stay away from the sofa\"]".to_string()
            } else {
                "The demonstration rises above the table.\n[\"Stay away from the table\"]"
                    .to_string()
            };
            let reply = serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]})
                .to_string();
            let _ = write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (url, count)
}

/// A scenario whose [llm] table points at `url` with the committed prompts and no API key.
fn scenario(dir: &Path, url: &str) -> PathBuf {
    let prompts = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/prompts");
    let path = dir.join("llm.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"llm\"\nseed = 1\n[llm]\nrounds = 2\ndemos = 2\nmask_prompt = \"{}\"\n\
             disambiguation_prompt = \"{}\"\n[llm.endpoint]\nbase_url = \"{url}\"\nmodel = \"fake\"\n\
             api_key_env = \"\"\ntimeout_seconds = 5.0\nbackoff_seconds = 0.0\n",
            s(&prompts.join("mask-v1.txt")),
            s(&prompts.join("disambiguate-v1.txt"))
        ),
    )
    .unwrap();
    path
}

#[test]
fn llm_masks_and_disambiguations_are_cached_and_replay_offline() {
    let tmp = tempfile::tempdir().unwrap();
    let (url, count) = llm_server();
    let sc = scenario(tmp.path(), &url);
    let cache = tmp.path().join("cache");
    let out = tmp.path().join("masks");
    let args = |mode: &str, out: &Path| -> Vec<String> {
        [
            "llm",
            "masks",
            "--style",
            "omit-referent",
            "--scenario",
            s(&sc),
            "--cache",
            s(&cache),
            "--llm",
            mode,
            "--out",
            s(out),
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |a: Vec<String>| mirl(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let stdout = ok(&run(args("live", &out)));
    // 6 preferences x 2 rounds; the 3 "Stay close." ones fail in both rounds.
    assert!(
        stdout.contains("6 masks in 2 round(s)") && stdout.contains("6 invalid"),
        "{stdout}"
    );
    let round0: serde_json::Value =
        serde_json::from_str(&read(&out.join("masks-omit_referent-round0.json"))).unwrap();
    assert_eq!(round0.as_object().unwrap().len(), 3);
    assert_eq!(round0["-1_0_0_0_0"][18], 1);
    let failures = read(&out.join("failures.json"));
    assert!(
        failures.contains("I am not sure") || failures.contains("no JSON"),
        "{failures}"
    );
    // Two distinct instructions ("Stay away.", "Stay close.") x 2 rounds, the failing one
    // asked 3 times (2 retries) per round; the same question is asked once: 2 + 3*2 = 8.
    assert_eq!(count.load(Ordering::SeqCst), 8);

    let again = tmp.path().join("again");
    ok(&run(args("offline", &again)));
    assert_eq!(count.load(Ordering::SeqCst), 8, "offline asked the server");
    for f in [
        "masks-omit_referent-round0.json",
        "masks-omit_referent-round1.json",
        "failures.json",
    ] {
        assert_eq!(read(&out.join(f)), read(&again.join(f)), "{f}");
    }
    let e = fails(&run([
        "llm",
        "masks",
        "--style",
        "clear",
        "--scenario",
        s(&sc),
        "--cache",
        s(&cache),
        "--llm",
        "offline",
        "--out",
        s(&again),
    ]
    .map(String::from)
    .to_vec()));
    assert!(
        e.contains("offline") && e.contains("not in the cache"),
        "{e}"
    );

    let data = tmp.path().join("data");
    smoke_data(&data);
    let dis = tmp.path().join("dis");
    let stdout = ok(&mirl(&[
        "llm",
        "disambiguate",
        "--data",
        s(&data),
        "--scenario",
        s(&sc),
        "--cache",
        s(&cache),
        "--out",
        s(&dis),
    ]));
    // 6 preferences x 2 styles x 2 demos = 24 queries per round; "human." (4) fails.
    assert!(
        stdout.contains("24 queries x 2 round(s)") && stdout.contains("8 failed"),
        "{stdout}"
    );
    let d: serde_json::Value =
        serde_json::from_str(&read(&dis.join("disambiguation-round0.json"))).unwrap();
    let referent = d["-1_0_0_0_0"]["omit_referent"].as_array().unwrap();
    assert_eq!(referent.len(), 2);
    assert_eq!(referent[0]["instructions"][0], "Stay away from the table");
    let human = d["0_1_0_0_0"]["omit_expression"].as_array().unwrap();
    assert!(human.iter().all(|e| e["failure"].is_string()), "{human:?}");

    // Clear masks of all 242 preferences train an explicit-LLM model.
    let clear = tmp.path().join("clear");
    let stdout = ok(&mirl(&[
        "llm",
        "masks",
        "--style",
        "clear",
        "--scenario",
        s(&sc),
        "--cache",
        s(&cache),
        "--rounds",
        "1",
        "--out",
        s(&clear),
    ]));
    assert!(stdout.contains("242 masks in 1 round(s)"), "{stdout}");
    let run = tmp.path().join("run");
    ok(&mirl(&[
        "train",
        "--scenario",
        "scenarios/smoke.toml",
        "--data",
        s(&data),
        "--method",
        "explicit-llm",
        "--llm-masks",
        s(&clear.join("masks-clear-round0.json")),
        "--epochs",
        "1",
        "--finetune-epochs",
        "1",
        "--out",
        s(&run),
    ]));
    assert!(run.join("metrics.json").exists());

    // Table I from the cache: the LLM rows are there and no request is made.
    let before = count.load(Ordering::SeqCst);
    let t1 = tmp.path().join("t1");
    let stdout = ok(&mirl(&[
        "table1",
        "--data",
        s(&data),
        "--demos",
        "2",
        "--out",
        s(&t1),
        "--scenario",
        s(&sc),
        "--cache",
        s(&cache),
        "--llm",
        "live",
    ]));
    let after_live = count.load(Ordering::SeqCst);
    assert!(
        after_live > before,
        "table1 asks the clear masks it has not cached"
    );
    assert!(
        stdout.contains("| LLM fake | ambiguous, RQ2 preferences |"),
        "{stdout}"
    );
    assert!(stdout.contains("| LLM fake | all | 24 |"), "{stdout}");
    let t2 = tmp.path().join("t2");
    ok(&mirl(&[
        "table1",
        "--data",
        s(&data),
        "--demos",
        "2",
        "--out",
        s(&t2),
        "--scenario",
        s(&sc),
        "--cache",
        s(&cache),
        "--llm",
        "offline",
    ]));
    assert_eq!(count.load(Ordering::SeqCst), after_live);
    assert_eq!(read(&t1.join("table1.csv")), read(&t2.join("table1.csv")));
}

#[test]
fn table1_without_an_llm_has_the_geometric_and_recorded_rows_and_names_what_it_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    smoke_data(&data);
    let out = tmp.path().join("t1");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mirl"))
        .args([
            "table1",
            "--data",
            s(&data),
            "--demos",
            "3",
            "--out",
            s(&out),
        ])
        .env_remove("MIRL_REFERENCE_DATA")
        .output()
        .unwrap();
    let stdout = ok(&o);
    assert!(stdout.contains("| geometric + template masks | disambiguated, RQ2 preferences |"));
    assert!(
        stdout.contains("| geometric (this dataset's demonstrations) | all | 36 |"),
        "{stdout}"
    );
    let md = read(&out.join("table1.md"));
    assert!(
        md.contains("live LLM: not asked") && !md.contains("no reference data"),
        "{md}"
    );
    assert!(out.join("table1.csv").exists() && out.join("table1.json").exists());
    let e = fails(&mirl(&[
        "table1",
        "--data",
        s(&data),
        "--demos",
        "4",
        "--out",
        s(&out),
    ]));
    assert!(
        e.contains("3 demonstrations per preference, 4 asked"),
        "{e}"
    );

    // The recorded rows of the same run, from the repository's reference/ (no variable set).
    assert!(
        stdout.contains("| recorded GPT-4o (release) | clear, all 242 preferences | 0.846 | 0.905 | 0.875 | 242 |"),
        "{stdout}"
    );
    assert!(stdout.contains("| all | 88 | 0.750 | 1.125 |"), "{stdout}");
    // The mask errors: the release's GPT-4o masks leave the cup's R20 out of 149 of the
    // 162 masks of preferences that weight it, 22 of 23 among the release's train ones.
    let md = read(&out.join("table1.md"));
    for row in [
        "### recorded GPT-4o (release), clear, all 242 preferences (242 masks)",
        "| coffee | R20 | 162 | 13 | 149 | 0.080 | R20: 149 |",
        "| R20 (9) | coffee | 162 | 13 | 149 | 0 | 1.000 | 0.080 |",
        "| human_z (14) | none | 0 | 69 | 0 | 69 | 0.000 | - |",
        "### recorded GPT-4o (release), clear, the release's 40 train preferences (40 masks)",
        "| coffee | R20 | 23 | 1 | 22 | 0.043 | R20: 22 |",
    ] {
        assert!(md.contains(row), "{row:?} not in\n{md}");
    }
}

/// An RQ2 sweep whose disambiguated instructions come from the LLM: asked per demonstration,
/// cached, replayed offline; an LLM that gives no valid answer fails those runs, with the reason,
/// and the others are saved.
#[test]
fn an_rq2_sweep_disambiguates_with_the_llm_and_replays_offline() {
    let (url, count) = llm_server();
    let tmp = tempfile::tempdir().unwrap();
    let prompts = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/prompts");
    let cache = tmp.path().join("cache");
    let write = |name: &str, test: &str, mode: &str| -> PathBuf {
        let path = tmp.path().join(name);
        std::fs::write(
            &path,
            format!(
                r#"name = "rq2-llm"
seed = 5

[dataset]
configs = 4
pairs_per_config = 5
test_configs = 2
test_pairs_per_config = 5

[dataset.demonstrations]
per_preference = 2

[training]
encoder = "hash"
preference_split = "listed"
train_preference_keys = ["-1_0_0_0_0"]
test_preference_keys = [{test}]
mask_repeats = 2
lambda = 0.01
disambiguator = "llm"

[training.settings]
epochs = 3
finetune_epochs = 2
variance_repeats = 2

[sweep]
methods = ["lcrl", "masked-oracle"]
seeds = [1]
demos = [2]
instructions = ["disambiguated"]

[llm]
mask_prompt = "{}"
disambiguation_prompt = "{}"
mode = "{mode}"
cache = "{}"

[llm.endpoint]
base_url = "{url}"
model = "fake"
api_key_env = ""
timeout_seconds = 5.0
backoff_seconds = 0.0
"#,
                s(&prompts.join("mask-v1.txt")),
                s(&prompts.join("disambiguate-v1.txt")),
                s(&cache),
            ),
        )
        .unwrap();
        path
    };
    let good = write("good.toml", "\"0_0_1_0_0\"", "live");
    let out = tmp.path().join("live");
    let stdout = ok(&mirl(&["sweep", "--scenario", s(&good), "--out", s(&out)]));
    assert!(stdout.contains("2 runs run"), "{stdout}");
    let asked = count.load(Ordering::SeqCst);
    // 2 preferences x 2 demonstrations x 2 forms, once per method at most (the two runs ask
    // in parallel, so the second may ask before the first has cached).
    assert!((1..=16).contains(&asked), "{asked} requests");
    assert!(read(&out.join("tables/runs_long.csv")).contains(",lcrl,none,disambiguated,"));
    let offline = write("offline.toml", "\"0_0_1_0_0\"", "offline");
    let out = tmp.path().join("offline");
    ok(&mirl(&[
        "sweep",
        "--scenario",
        s(&offline),
        "--out",
        s(&out),
    ]));
    assert_eq!(
        count.load(Ordering::SeqCst),
        asked,
        "offline asked the server"
    );
    // "human." gets no valid answer: those runs fail with the reason, the sweep says so.
    let bad = write("bad.toml", "\"0_-1_0_0_0\"", "live");
    let out = tmp.path().join("bad");
    let e = fails(&mirl(&["sweep", "--scenario", s(&bad), "--out", s(&out)]));
    assert!(
        e.contains("2 of 2 runs failed") && e.contains("no valid reply"),
        "{e}"
    );
    assert!(e.contains("human."), "{e}");
}
