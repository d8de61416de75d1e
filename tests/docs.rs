//! The README and the manual (docs/) say true things about the binary and the repository: every
//! relative link resolves to a file, and every `mirl` command in their shell blocks names a
//! subcommand that exists with flags that subcommand accepts (checked against its `--help`).

mod common;
use common::mirl;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The README and every chapter of docs/.
fn pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    pages.extend(docs);
    pages
}

/// Markdown link targets `](target)` of `text`, without their anchors; web links left out.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("](") {
        rest = &rest[at + 2..];
        let Some(end) = rest.find(')') else { break };
        let target = rest[..end].split('#').next().unwrap_or("").trim();
        if !target.is_empty() && !target.contains("://") && !target.starts_with("mailto:") {
            out.push(target.to_string());
        }
        rest = &rest[end..];
    }
    out
}

#[test]
fn every_relative_link_of_the_readme_and_the_manual_resolves() {
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for target in links(&text) {
            let path = page.parent().unwrap().join(&target);
            assert!(
                path.exists(),
                "{}: the link {target:?} does not resolve ({})",
                page.display(),
                path.display()
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "only {checked} links found");
    // The front door stays a front door.
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    assert!(
        readme.lines().count() <= 200,
        "README.md is {} lines",
        readme.lines().count()
    );
}

/// The `mirl` commands of a page's shell blocks: (subcommand, flags), continuation lines joined.
fn commands(text: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut in_shell = false;
    let mut pending = String::new();
    for line in text.lines() {
        let trimmed = line.trim_start();
        if trimmed.starts_with("```") {
            in_shell = !in_shell && (trimmed == "```sh" || trimmed == "```bash");
            pending.clear();
            continue;
        }
        if !in_shell {
            continue;
        }
        let code = line.split(" # ").next().unwrap_or("");
        if let Some(head) = code.trim_end().strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        pending.push_str(code);
        let full = std::mem::take(&mut pending);
        for simple in full.split(['&', ';', '|']) {
            if let Some(found) = invocation(simple) {
                out.push(found);
            }
        }
    }
    out
}

/// The subcommand and flags of one simple shell command when it runs the binary (`mirl`,
/// `path/to/mirl` or `cargo run [--release] [--features F] -- `), past environment assignments
/// and `nice`/`nohup`.
fn invocation(simple: &str) -> Option<(String, Vec<String>)> {
    let mut words = simple.split_whitespace().peekable();
    while let Some(w) = words.peek() {
        if w.contains('=') && !w.starts_with('-') || *w == "nohup" || *w == "time" {
            words.next();
        } else if *w == "nice" {
            words.next();
            if words.peek() == Some(&"-n") {
                words.next();
                words.next();
            }
        } else {
            break;
        }
    }
    let program = words.next()?;
    if program == "cargo" {
        if words.next()? != "run" {
            return None;
        }
        // Past cargo's own options, up to `--`.
        words.by_ref().find(|w| *w == "--")?;
    } else if program != "mirl" && !program.ends_with("/mirl") {
        return None;
    }
    let sub = words.next()?;
    if sub.starts_with('-') {
        return None;
    }
    let rest: Vec<&str> = words.collect();
    // A subcommand with subcommands of its own (`llm masks`): the second word, when the first's
    // help lists commands.
    let mut sub = sub.to_string();
    if let Some(second) = rest.first().filter(|w| !w.starts_with('-'))
        && help(&sub).1.contains("\nCommands:")
    {
        sub = format!("{sub} {second}");
    }
    let flags = rest
        .iter()
        .filter(|w| w.starts_with("--"))
        .map(|w| w.split('=').next().unwrap().to_string())
        .collect();
    Some((sub, flags))
}

/// `mirl SUB --help` (SUB one or two words): whether it succeeded and its output, each asked once.
fn help(sub: &str) -> (bool, String) {
    static ASKED: Mutex<BTreeMap<String, (bool, String)>> = Mutex::new(BTreeMap::new());
    let mut asked = ASKED.lock().unwrap();
    asked
        .entry(sub.to_string())
        .or_insert_with(|| {
            let mut args: Vec<&str> = sub.split(' ').collect();
            args.push("--help");
            let out = mirl(&args);
            (
                out.status.success(),
                String::from_utf8_lossy(&out.stdout).to_string(),
            )
        })
        .clone()
}

#[test]
fn every_command_of_the_readme_and_the_manual_names_real_flags() {
    let mut by_sub: BTreeMap<String, BTreeSet<(String, String)>> = BTreeMap::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let name = page.file_name().unwrap().to_string_lossy().to_string();
        for (sub, flags) in commands(&text) {
            let entry = by_sub.entry(sub).or_default();
            entry.insert((name.clone(), String::new()));
            for f in flags {
                entry.insert((name.clone(), f));
            }
        }
    }
    assert!(
        by_sub.contains_key("sweep") && by_sub.len() >= 8,
        "{:?}",
        by_sub.keys()
    );
    for (sub, uses) in &by_sub {
        let (success, help) = help(sub);
        assert!(
            success,
            "`mirl {sub}` (named in {:?}) is not a subcommand",
            uses.iter().map(|(p, _)| p).collect::<BTreeSet<_>>()
        );
        for (page, flag) in uses {
            if flag.is_empty() || flag == "--help" {
                continue;
            }
            assert!(
                help.contains(&format!("{flag} ")) || help.contains(&format!("{flag}\n")),
                "{page}: `mirl {sub}` has no flag {flag}:\n{help}"
            );
        }
    }
}
