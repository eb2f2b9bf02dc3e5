//! A step of an episode as one readable line (what `run` prints and the
//! report's `index.html` shows).

use search::episode::StepLog;

/// The top `k` hypotheses of a step's belief summary, largest first.
pub fn top_beliefs(log: &StepLog, k: usize) -> Vec<(String, f32)> {
    let mut b = log.belief.clone();
    b.sort_by(|a, b| b.1.total_cmp(&a.1));
    b.truncate(k);
    b
}

/// A step as one readable line.
pub fn step_line(s: &StepLog) -> String {
    use std::fmt::Write;
    let mut out = format!(
        "step {:>2}  {:<18} r={:<8}",
        s.step,
        s.action,
        format!("{:.0}", s.reward)
    );
    if let Some(ok) = s.removed {
        let _ = write!(out, " removed={ok}");
    }
    out.push_str(" | seen:");
    if s.seen.is_empty() {
        out.push_str(" nothing");
    }
    for o in &s.seen {
        let _ = write!(
            out,
            " o{} {:.2} ({}c{})",
            o.id,
            o.score,
            o.seen_cells.count_ones(),
            if o.new { ", NEW" } else { "" }
        );
    }
    out.push_str(" | belief:");
    for (name, share) in top_beliefs(s, 3) {
        let _ = write!(out, " {name} {share:.2}");
    }
    let _ = write!(
        out,
        " | plan {:.1} ms, {} sims ({} replayed), {} nodes, root {:.0}",
        s.planning_ms, s.sims, s.replayed, s.tree_nodes, s.root_value
    );
    out.push_str(if s.reused_branch {
        ", re-rooted"
    } else {
        ", fresh tree"
    });
    if s.reinvigorated > 0 {
        let _ = write!(out, ", {} reinvigorated", s.reinvigorated);
    }
    if let (Some(ms), Some(n)) = (s.grow_ms, s.grow_replayed) {
        let _ = write!(
            out,
            " | grown: {n} histories replayed in {ms:.1} ms, differs {:.2}",
            s.grow_differs.unwrap_or(0.0)
        );
    }
    out
}
