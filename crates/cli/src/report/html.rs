//! `index.html` of a report folder. The page itself lives in the template
//! files beside this one (`index.html`, `steps_table.html`, `step_row.html`,
//! `step.html`); this module only fills in their `{{name}}` fields.

use search::episode::StepLog;

use super::EpisodeReport;
use crate::lines::{step_line, top_beliefs};

const INDEX: &str = include_str!("index.html");
const STEPS_TABLE: &str = include_str!("steps_table.html");
const STEP_ROW: &str = include_str!("step_row.html");
const STEP: &str = include_str!("step.html");

/// The whole page for the report as it stands; `target_known[i]` is the known
/// object that is the true target at step `i`, where one is.
pub(super) fn index(r: &EpisodeReport, target_known: &[Option<usize>]) -> String {
    let title = format!(
        "{} / {} / seed {}",
        r.scene,
        r.config.planner.name(),
        r.config.seed
    );
    let steps = r.log.as_ref().map(|l| l.steps.as_slice()).unwrap_or(&[]);
    let sections: String = steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let picture = r.pictures.get(i).and_then(|p| p.as_deref());
            step_section(s, picture, target_known.get(i).copied().flatten())
        })
        .collect();
    let config = serde_json::to_string_pretty(&r.config).unwrap_or_default();
    fill(
        INDEX,
        &[
            ("title", &esc(&title)),
            ("scenario", &esc(&r.scenario)),
            ("origin", &esc(&r.scene_origin)),
            ("perception", &esc(&r.perception)),
            ("status", &esc(&r.status)),
            ("outcome", &outcome(r)),
            ("notes", &notes(r)),
            ("config", &esc(&config)),
            ("steps_table", &steps_table(steps)),
            ("step_sections", &sections),
        ],
    )
}

/// Success or failure with the episode's figures, or that no step was taken.
fn outcome(r: &EpisodeReport) -> String {
    let Some(log) = &r.log else {
        return "<p class=\"bad\">No step was taken.</p>\n".into();
    };
    format!(
        "<p class=\"{}\"><b>{}</b>: discounted return {:.1}, {} steps, declared {}, {} objects detected</p>\n",
        if log.success { "ok" } else { "bad" },
        if log.success { "success" } else { "failure" },
        log.discounted_return,
        log.n_steps,
        log.declared
            .map_or("nothing".to_string(), |i| format!("object_{i}")),
        log.objects_detected
    )
}

/// The error and the warnings, one paragraph each.
fn notes(r: &EpisodeReport) -> String {
    let error = r
        .error
        .iter()
        .map(|e| format!("<p class=\"bad\">error: {}</p>\n", esc(e)));
    let warnings = r
        .warnings
        .iter()
        .map(|w| format!("<p>warning: {}</p>\n", esc(w)));
    error.chain(warnings).collect()
}

/// The overview table, one row per step linking to its section.
fn steps_table(steps: &[StepLog]) -> String {
    if steps.is_empty() {
        return String::new();
    }
    let rows: String = steps
        .iter()
        .map(|s| {
            let top = top_beliefs(s, 1)
                .first()
                .map(|(n, p)| format!("{n} {p:.2}"))
                .unwrap_or_default();
            let seen: Vec<String> = s
                .seen
                .iter()
                .map(|o| format!("o{}{}", o.id, if o.new { "*" } else { "" }))
                .collect();
            fill(
                STEP_ROW,
                &[
                    ("step", &s.step.to_string()),
                    ("action", &esc(&s.action)),
                    ("reward", &format!("{:.0}", s.reward)),
                    ("seen", &esc(&seen.join(" "))),
                    ("top", &esc(&top)),
                    ("planning_ms", &format!("{:.1}", s.planning_ms)),
                    ("sims", &s.sims.to_string()),
                    ("nodes", &s.tree_nodes.to_string()),
                ],
            )
        })
        .collect();
    fill(STEPS_TABLE, &[("rows", &rows)])
}

/// One step's section: its picture and a table of what happened.
fn step_section(s: &StepLog, picture: Option<&str>, true_target: Option<usize>) -> String {
    let picture = picture.map_or(String::new(), |p| {
        format!(
            "<img src=\"{}\" alt=\"step {}\" loading=\"lazy\">\n",
            esc(p),
            s.step
        )
    });
    let rows: String = step_facts(s, true_target)
        .iter()
        .map(|(k, v)| format!("<tr><th>{}</th><td>{}</td></tr>\n", esc(k), esc(v)))
        .collect();
    fill(
        STEP,
        &[
            ("step", &s.step.to_string()),
            ("action", &esc(&s.action)),
            ("picture", &picture),
            ("rows", &rows),
        ],
    )
}

/// The (label, text) rows of a step's table.
fn step_facts(s: &StepLog, true_target: Option<usize>) -> Vec<(&'static str, String)> {
    let mut rows = vec![("reward", format!("{:.1}", s.reward))];
    if let Some(ok) = s.removed {
        rows.push(("removed", ok.to_string()));
    }
    let seen: Vec<String> = s
        .seen
        .iter()
        .map(|o| {
            format!(
                "o{} score {:.2}, {} cells{}",
                o.id,
                o.score,
                o.seen_cells.count_ones(),
                if o.new { ", new" } else { "" }
            )
        })
        .collect();
    rows.push((
        "seen",
        if seen.is_empty() {
            "nothing".into()
        } else {
            seen.join("; ")
        },
    ));
    let belief: Vec<String> = top_beliefs(s, 5)
        .iter()
        .map(|(n, p)| format!("{n} {p:.3}"))
        .collect();
    rows.push(("belief (top 5)", belief.join(", ")));
    if let Some(t) = true_target {
        rows.push(("true target", format!("object_{t}")));
    }
    rows.push((
        "planning",
        format!(
            "{:.1} ms, {} sims ({} replayed), {} tree nodes, best root value {:.1}",
            s.planning_ms, s.sims, s.replayed, s.tree_nodes, s.root_value
        ),
    ));
    let tree = if s.reused_branch {
        "tree re-rooted on the real branch"
    } else {
        "fresh tree"
    };
    rows.push((
        "filter",
        format!("{tree}, {} particles reinvigorated", s.reinvigorated),
    ));
    if let (Some(ms), Some(n)) = (s.grow_ms, s.grow_replayed) {
        rows.push((
            "tree grown",
            format!(
                "{n} histories replayed in {ms:.1} ms, {:.2} observed differently",
                s.grow_differs.unwrap_or(0.0)
            ),
        ));
    }
    rows.push(("line", step_line(s)));
    rows
}

/// Replaces each `{{key}}` of `template` by its value; values go in as given
/// (text is escaped by the caller). An unknown key stays as written, which
/// the tests below catch.
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out =
        String::with_capacity(template.len() + values.iter().map(|v| v.1.len()).sum::<usize>());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find("}}") else {
            rest = &rest[start..];
            break;
        };
        let key = &after[..end];
        match values.iter().find(|(k, _)| *k == key) {
            Some((_, v)) => out.push_str(v),
            None => out.push_str(&rest[start..start + end + 4]),
        }
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    out
}

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_replaces_known_keys_and_keeps_unknown_ones() {
        assert_eq!(
            fill("a{{x}}b{{y}}c", &[("x", "1"), ("y", "<2>")]),
            "a1b<2>c"
        );
        assert_eq!(fill("a{{z}}b", &[("x", "1")]), "a{{z}}b");
        assert_eq!(fill("a{{x", &[("x", "1")]), "a{{x");
    }

    /// Every field of every template is one that its caller fills.
    #[test]
    fn templates_have_no_field_left_unfilled() {
        let fields = |t: &str| -> Vec<String> {
            t.split("{{")
                .skip(1)
                .filter_map(|s| s.split_once("}}").map(|(k, _)| k.to_string()))
                .collect()
        };
        let filled: [(&str, &[&str]); 4] = [
            (
                INDEX,
                &[
                    "title",
                    "scenario",
                    "origin",
                    "perception",
                    "status",
                    "outcome",
                    "notes",
                    "config",
                    "steps_table",
                    "step_sections",
                ],
            ),
            (STEPS_TABLE, &["rows"]),
            (
                STEP_ROW,
                &[
                    "step",
                    "action",
                    "reward",
                    "seen",
                    "top",
                    "planning_ms",
                    "sims",
                    "nodes",
                ],
            ),
            (STEP, &["step", "action", "picture", "rows"]),
        ];
        for (t, keys) in filled {
            let f = fields(t);
            assert!(!f.is_empty());
            for k in &f {
                assert!(keys.contains(&k.as_str()), "{{{{{k}}}}} is not filled");
            }
        }
    }
}
