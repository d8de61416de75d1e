//! Prompt templates: versioned text files (`scenarios/prompts/*.txt`) with a system and a user
//! message and `{{name}}` template variables; and the compact table a trajectory is rendered as.

use crate::error::{LangError, Result};
use crate::llm::Message;
use mirl_sim::state::StateLayout;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A loaded template.
#[derive(Clone, Debug, PartialEq)]
pub struct PromptTemplate {
    /// Where it was read from.
    pub path: PathBuf,
    system: String,
    user: String,
}

const SYSTEM: &str = "=== system ===";
const USER: &str = "=== user ===";

fn variables_in(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("{{") {
        let after = &rest[i + 2..];
        let Some(j) = after.find("}}") else { break };
        out.push(after[..j].to_string());
        rest = &after[j + 2..];
    }
    out
}

impl PromptTemplate {
    /// Reads a template: comment lines (`#`) are dropped; `=== system ===` and `=== user ===`
    /// each start a message and must appear once, in that order.
    pub fn load(path: &Path) -> Result<PromptTemplate> {
        let text = std::fs::read_to_string(path).map_err(|e| LangError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses template text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<PromptTemplate> {
        let bad = |message: String| LangError::File {
            path: path.to_path_buf(),
            message,
        };
        let body: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
        let find = |marker: &str| -> Result<usize> {
            let at: Vec<usize> = body
                .iter()
                .enumerate()
                .filter(|(_, l)| l.trim() == marker)
                .map(|(i, _)| i)
                .collect();
            match at[..] {
                [i] => Ok(i),
                _ => Err(bad(format!(
                    "needs exactly one line {marker:?} (found {})",
                    at.len()
                ))),
            }
        };
        let (s, u) = (find(SYSTEM)?, find(USER)?);
        if s > u || body[..s].iter().any(|l| !l.trim().is_empty()) {
            return Err(bad(format!(
                "must start with {SYSTEM:?}, followed later by {USER:?}"
            )));
        }
        let system = body[s + 1..u].join("\n").trim().to_string();
        let user = body[u + 1..].join("\n").trim().to_string();
        Ok(PromptTemplate {
            path: path.to_path_buf(),
            system,
            user,
        })
    }

    /// The variables the template uses, in order of appearance.
    pub fn variables(&self) -> Vec<String> {
        let mut all = variables_in(&self.system);
        all.extend(variables_in(&self.user));
        all
    }

    /// The two messages with every variable filled from `values`; a variable without a
    /// value, or a value the template does not use, is an error naming it.
    pub fn render(&self, values: &[(&str, &str)]) -> Result<Vec<Message>> {
        let used = self.variables();
        let bad = |message: String| LangError::File {
            path: self.path.clone(),
            message,
        };
        if let Some(p) = used.iter().find(|p| !values.iter().any(|(k, _)| k == p)) {
            return Err(bad(format!("template variable {{{{{p}}}}} has no value")));
        }
        if let Some((k, _)) = values.iter().find(|(k, _)| !used.iter().any(|p| p == k)) {
            return Err(bad(format!("the template has no variable {{{{{k}}}}}")));
        }
        let fill = |text: &str| {
            values.iter().fold(text.to_string(), |t, (k, v)| {
                t.replace(&format!("{{{{{k}}}}}"), v)
            })
        };
        Ok(vec![
            Message::system(fill(&self.system)),
            Message::user(fill(&self.user)),
        ])
    }
}

/// A trajectory (rows of 19-d states) as a compact text table: a header of the dimension names,
/// then one row per timestep, 3 decimals.
pub fn trajectory_table(states: &[f32]) -> String {
    let mut out = String::from("t");
    for name in StateLayout::NAMES {
        let _ = write!(out, " {name}");
    }
    out.push('\n');
    for (t, row) in states.chunks_exact(StateLayout::DIM).enumerate() {
        let _ = write!(out, "{t}");
        for v in row {
            let _ = write!(out, " {v:.3}");
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_templates_render_and_bad_ones_are_named() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/prompts");
        let mask = PromptTemplate::load(&dir.join("mask-v1.txt")).unwrap();
        assert_eq!(mask.variables(), ["instruction"]);
        let m = mask
            .render(&[("instruction", "Keep the cup upright.")])
            .unwrap();
        assert_eq!(m[0].role, "system");
        assert!(m[0].content.contains("\"eef_pos\"") && !m[0].content.contains('#'));
        assert!(m[1].content.ends_with("Keep the cup upright."));
        let e = mask.render(&[]).unwrap_err().to_string();
        assert!(
            e.contains("{{instruction}}") && e.contains("mask-v1.txt"),
            "{e}"
        );
        let e = mask
            .render(&[("instruction", "x"), ("demo", "y")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("{{demo}}"), "{e}");

        let dis = PromptTemplate::load(&dir.join("disambiguate-v1.txt")).unwrap();
        let mut p = dis.variables();
        p.sort();
        assert_eq!(p, ["demo", "instruction", "reference"]);

        let e = PromptTemplate::parse("=== user ===\nx\n=== system ===\ny", Path::new("t.txt"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.txt"), "{e}");
        assert!(PromptTemplate::parse("=== system ===\nx", Path::new("t.txt")).is_err());
    }

    #[test]
    fn trajectories_render_as_a_table() {
        let states = vec![0.5f32; 2 * StateLayout::DIM];
        let t = trajectory_table(&states);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("t eef_x eef_y eef_z R00"));
        assert_eq!(lines[2].split(' ').count(), 20);
        assert!(lines[1].starts_with("0 0.500 0.500"));
    }
}
