//! Per-episode evaluation records and the success-horizon table built from them.
//!
//! A sweep records every episode ([`EpisodeRecord`]) so that any figure can be recomputed.
//! [`success_horizon`] groups them by policy, checkpoint and execution horizon `T_exec`, and picks
//! for each policy and `T_exec` the best checkpoint the way the paper's evaluation does: among the
//! checkpoints with the most trials, the one with the highest success rate.
//!
//! Files other tools can read ([`write_episodes_csv`], [`write_success_horizon_csv`],
//! [`write_subtasks_csv`]):
//! - `episodes.csv`: `policy,t_o,t_exec,checkpoint,seed,success,steps,failure`, and a last
//!   column `subtasks_done` for tasks made of subtasks (Kitchen)
//! - `success_horizon.csv`: `policy,t_o,t_exec,checkpoint,n,successes,rate,ci_low,ci_high`
//! - `subtasks.csv`, for tasks made of subtasks: per policy, `T_o`, `T_exec` and checkpoint,
//!   the mean number of subtasks done and how many episodes did at least 1, 2, … of them
//!   (Diffusion Policy's p1–p4 on Kitchen)
//!
//! ```
//! use olx::report::{success_horizon, EpisodeRecord};
//!
//! let ep = |t_exec, checkpoint: &str, seed, success| EpisodeRecord {
//!     policy: "markovian".into(), t_o: 2, t_exec, checkpoint: checkpoint.into(),
//!     seed, success, steps: 100, failure: None, subtasks_done: None,
//! };
//! let records = vec![
//!     ep(1, "epoch5", 0, true), ep(1, "epoch5", 1, false),
//!     ep(1, "epoch10", 0, true), ep(1, "epoch10", 1, true),
//! ];
//! let table = success_horizon(&records);
//! assert_eq!(table.len(), 1);
//! assert_eq!(table[0].checkpoint, "epoch10");
//! assert_eq!(table[0].rate.successes, 2);
//! ```

use olx_core::stats::{Interval, SuccessRate};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io;
use std::path::Path;

/// One evaluated episode.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Name of the policy (e.g. `markovian`, `non_markovian`).
    pub policy: String,
    /// Observation context length `T_o` of the policy.
    pub t_o: usize,
    /// Execution horizon `T_exec`: actions executed open loop per predicted chunk.
    pub t_exec: usize,
    /// Name of the checkpoint evaluated.
    pub checkpoint: String,
    /// Seed of the environment reset.
    pub seed: u64,
    /// Whether the episode succeeded.
    pub success: bool,
    /// Environment steps taken.
    pub steps: usize,
    /// Failure mode (`timeout`, `unstable`, …), `None` on success.
    pub failure: Option<String>,
    /// Subtasks achieved by the episode's end, for tasks made of subtasks (Kitchen); `None`
    /// otherwise.
    #[serde(default)]
    pub subtasks_done: Option<usize>,
}

/// Success of one policy at one `T_exec` with its best checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonPoint {
    /// Policy name.
    pub policy: String,
    /// Observation context length `T_o`.
    pub t_o: usize,
    /// Execution horizon.
    pub t_exec: usize,
    /// The checkpoint chosen for this point.
    pub checkpoint: String,
    /// Successes out of trials.
    pub rate: SuccessRate,
    /// 95% Wilson interval of the rate.
    pub ci: Interval,
}

/// Groups `records` by (policy, `T_o`, `T_exec`, checkpoint) and keeps, for each policy, `T_o` and
/// `T_exec`, the checkpoint with the most trials and, among those, the highest success rate (ties
/// broken by checkpoint name, so the result does not depend on record order). Sorted by policy,
/// `T_o`, `T_exec`.
pub fn success_horizon(records: &[EpisodeRecord]) -> Vec<HorizonPoint> {
    let mut groups: BTreeMap<(&str, usize, usize, &str), (u64, u64)> = BTreeMap::new();
    for r in records {
        let g = groups
            .entry((&r.policy, r.t_o, r.t_exec, &r.checkpoint))
            .or_default();
        g.0 += u64::from(r.success);
        g.1 += 1;
    }
    let mut best: BTreeMap<(&str, usize, usize), (&str, u64, u64)> = BTreeMap::new();
    for (&(policy, t_o, t_exec, ckpt), &(k, n)) in &groups {
        let slot = best.entry((policy, t_o, t_exec)).or_insert((ckpt, k, n));
        let (_, bk, bn) = *slot;
        // k/n > bk/bn without division; BTreeMap order makes the first-seen name the smallest.
        let better = n > bn || (n == bn && k * bn > bk * n);
        if better {
            *slot = (ckpt, k, n);
        }
    }
    best.into_iter()
        .map(|((policy, t_o, t_exec), (ckpt, k, n))| {
            let rate = SuccessRate { successes: k, n };
            HorizonPoint {
                policy: policy.to_string(),
                t_o,
                t_exec,
                checkpoint: ckpt.to_string(),
                rate,
                ci: rate.wilson95(),
            }
        })
        .collect()
}

/// The column of [`EpisodeRecord::subtasks_done`] in `episodes.csv`.
const SUBTASKS_COLUMN: &str = "subtasks_done";

/// Writes `records` as `episodes.csv` (header
/// `policy,t_o,t_exec,checkpoint,seed,success,steps,failure`, then `subtasks_done` when any
/// record has it) atomically: a reader never sees a half-written file, and an existing file is
/// replaced only once the new one is complete. Errors on I/O failure.
pub fn write_episodes_csv(path: &Path, records: &[EpisodeRecord]) -> io::Result<()> {
    let subtasks = records.iter().any(|r| r.subtasks_done.is_some());
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec![
        "policy",
        "t_o",
        "t_exec",
        "checkpoint",
        "seed",
        "success",
        "steps",
        "failure",
    ];
    if subtasks {
        header.push(SUBTASKS_COLUMN);
    }
    w.write_record(&header)?;
    for r in records {
        let mut row = vec![
            r.policy.clone(),
            r.t_o.to_string(),
            r.t_exec.to_string(),
            r.checkpoint.clone(),
            r.seed.to_string(),
            r.success.to_string(),
            r.steps.to_string(),
            r.failure.clone().unwrap_or_default(),
        ];
        if subtasks {
            row.push(r.subtasks_done.map_or(String::new(), |n| n.to_string()));
        }
        w.write_record(&row)?;
    }
    write_atomic(path, &w.into_inner().map_err(|e| e.into_error())?)
}

/// Reads an `episodes.csv` written by [`write_episodes_csv`] (with or without the
/// `subtasks_done` column); errors name the line that does not parse.
pub fn read_episodes_csv(path: &Path) -> io::Result<Vec<EpisodeRecord>> {
    let mut r = csv::Reader::from_path(path)?;
    let subtasks_at = r.headers()?.iter().position(|h| h == SUBTASKS_COLUMN);
    let mut out = Vec::new();
    for (i, row) in r.records().enumerate() {
        let row = row?;
        let bad = |what: &str| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{}: line {}: bad {what}", path.display(), i + 2),
            )
        };
        let field = |j: usize| row.get(j).ok_or_else(|| bad("number of fields"));
        out.push(EpisodeRecord {
            policy: field(0)?.to_string(),
            t_o: field(1)?.parse().map_err(|_| bad("t_o"))?,
            t_exec: field(2)?.parse().map_err(|_| bad("t_exec"))?,
            checkpoint: field(3)?.to_string(),
            seed: field(4)?.parse().map_err(|_| bad("seed"))?,
            success: field(5)?.parse().map_err(|_| bad("success"))?,
            steps: field(6)?.parse().map_err(|_| bad("steps"))?,
            failure: Some(field(7)?)
                .filter(|s| !s.is_empty())
                .map(str::to_string),
            subtasks_done: match subtasks_at {
                Some(j) => Some(field(j)?)
                    .filter(|s| !s.is_empty())
                    .map(str::parse)
                    .transpose()
                    .map_err(|_| bad(SUBTASKS_COLUMN))?,
                None => None,
            },
        });
    }
    Ok(out)
}

/// Writes the success-horizon table as CSV (header
/// `policy,t_o,t_exec,checkpoint,n,successes,rate,ci_low,ci_high`) atomically.
pub fn write_success_horizon_csv(path: &Path, points: &[HorizonPoint]) -> io::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "policy",
        "t_o",
        "t_exec",
        "checkpoint",
        "n",
        "successes",
        "rate",
        "ci_low",
        "ci_high",
    ])?;
    for p in points {
        w.write_record([
            p.policy.as_str(),
            &p.t_o.to_string(),
            &p.t_exec.to_string(),
            &p.checkpoint,
            &p.rate.n.to_string(),
            &p.rate.successes.to_string(),
            &format!("{:.4}", p.rate.rate()),
            &format!("{:.4}", p.ci.low),
            &format!("{:.4}", p.ci.high),
        ])?;
    }
    write_atomic(path, &w.into_inner().map_err(|e| e.into_error())?)
}

/// Partial success of one policy, `T_o`, `T_exec` and checkpoint on a task made of subtasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubtaskPoint {
    /// Policy name.
    pub policy: String,
    /// Observation context length `T_o`.
    pub t_o: usize,
    /// Execution horizon.
    pub t_exec: usize,
    /// The checkpoint evaluated.
    pub checkpoint: String,
    /// Episodes with a subtask count.
    pub n: u64,
    /// Mean subtasks done per episode.
    pub mean: f64,
    /// `at_least[k - 1]`: episodes that did at least `k` subtasks, for `k` = 1 up to the most
    /// any episode of the table did.
    pub at_least: Vec<u64>,
}

/// Groups the records that have [`EpisodeRecord::subtasks_done`] by policy, `T_o`, `T_exec` and
/// checkpoint (sorted so); empty when none has it. Every point counts the same `k` range.
pub fn subtask_table(records: &[EpisodeRecord]) -> Vec<SubtaskPoint> {
    let most = records.iter().filter_map(|r| r.subtasks_done).max();
    let Some(most) = most else {
        return Vec::new();
    };
    let mut groups: BTreeMap<(&str, usize, usize, &str), Vec<usize>> = BTreeMap::new();
    for r in records {
        if let Some(n) = r.subtasks_done {
            groups
                .entry((&r.policy, r.t_o, r.t_exec, &r.checkpoint))
                .or_default()
                .push(n);
        }
    }
    groups
        .into_iter()
        .map(|((policy, t_o, t_exec, checkpoint), done)| SubtaskPoint {
            policy: policy.to_string(),
            t_o,
            t_exec,
            checkpoint: checkpoint.to_string(),
            n: done.len() as u64,
            mean: done.iter().sum::<usize>() as f64 / done.len() as f64,
            at_least: (1..=most)
                .map(|k| done.iter().filter(|&&d| d >= k).count() as u64)
                .collect(),
        })
        .collect()
}

/// Writes [`subtask_table`] as CSV (header `policy,t_o,t_exec,checkpoint,n,mean,at_least_1,…`)
/// atomically. Errors on I/O failure.
pub fn write_subtasks_csv(path: &Path, points: &[SubtaskPoint]) -> io::Result<()> {
    let most = points.iter().map(|p| p.at_least.len()).max().unwrap_or(0);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = ["policy", "t_o", "t_exec", "checkpoint", "n", "mean"]
        .map(String::from)
        .to_vec();
    header.extend((1..=most).map(|k| format!("at_least_{k}")));
    w.write_record(&header)?;
    for p in points {
        let mut row = vec![
            p.policy.clone(),
            p.t_o.to_string(),
            p.t_exec.to_string(),
            p.checkpoint.clone(),
            p.n.to_string(),
            format!("{:.3}", p.mean),
        ];
        row.extend((0..most).map(|k| p.at_least.get(k).copied().unwrap_or(0).to_string()));
        w.write_record(&row)?;
    }
    write_atomic(path, &w.into_inner().map_err(|e| e.into_error())?)
}

/// Formats [`subtask_table`] for a terminal: a line per point with the mean and the episodes
/// that did at least 1, 2, … subtasks.
pub fn format_subtask_table(points: &[SubtaskPoint]) -> String {
    let most = points.iter().map(|p| p.at_least.len()).max().unwrap_or(0);
    let ks: Vec<String> = (1..=most).map(|k| format!("≥{k}")).collect();
    let mut out = format!(
        "subtasks done: policy (T_o), T_exec, checkpoint: mean; episodes with {} of n\n",
        ks.join(" ")
    );
    for p in points {
        let counts: Vec<String> = p.at_least.iter().map(u64::to_string).collect();
        out.push_str(&format!(
            "{} ({}), {}, {}: {:.2}; {} of {}\n",
            p.policy,
            p.t_o,
            p.t_exec,
            p.checkpoint,
            p.mean,
            counts.join(" "),
            p.n
        ));
    }
    out
}

/// Formats the success-horizon table for a terminal: one row per policy, one column per `T_exec`.
pub fn format_table(points: &[HorizonPoint]) -> String {
    let mut horizons: Vec<usize> = points.iter().map(|p| p.t_exec).collect();
    horizons.sort_unstable();
    horizons.dedup();
    let mut rows: BTreeMap<(String, usize), BTreeMap<usize, &HorizonPoint>> = BTreeMap::new();
    for p in points {
        rows.entry((p.policy.clone(), p.t_o))
            .or_default()
            .insert(p.t_exec, p);
    }
    let mut out = format!("{:<22}", "policy (T_o) \\ T_exec");
    for h in &horizons {
        out.push_str(&format!("{h:>16}"));
    }
    out.push('\n');
    for ((policy, t_o), cells) in rows {
        out.push_str(&format!("{:<22}", format!("{policy} ({t_o})")));
        for h in &horizons {
            match cells.get(h) {
                Some(p) => out.push_str(&format!(
                    "{:>16}",
                    format!(
                        "{:.0}% [{:.0},{:.0}]",
                        100.0 * p.rate.rate(),
                        100.0 * p.ci.low,
                        100.0 * p.ci.high
                    )
                )),
                None => out.push_str(&format!("{:>16}", "-")),
            }
        }
        out.push('\n');
    }
    out
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so the
/// file at `path` is either the old one or the complete new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    olx_core::fsio::write_atomic(path, bytes, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(policy: &str, t_exec: usize, ckpt: &str, seed: u64, success: bool) -> EpisodeRecord {
        EpisodeRecord {
            policy: policy.into(),
            t_o: 2,
            t_exec,
            checkpoint: ckpt.into(),
            seed,
            success,
            steps: 10 + seed as usize,
            failure: (!success).then(|| "timeout".to_string()),
            subtasks_done: None,
        }
    }

    #[test]
    fn best_checkpoint_prefers_more_trials_then_higher_rate() {
        let mut rs = vec![
            // "a": 2/2 but only two trials; "b": 2/3; "c": 1/3.
            rec("p", 4, "a", 0, true),
            rec("p", 4, "a", 1, true),
        ];
        for (s, ok) in [(0, true), (1, true), (2, false)] {
            rs.push(rec("p", 4, "b", s, ok));
        }
        for (s, ok) in [(0, true), (1, false), (2, false)] {
            rs.push(rec("p", 4, "c", s, ok));
        }
        rs.push(rec("q", 1, "z", 0, false));
        let t = success_horizon(&rs);
        assert_eq!(t.len(), 2);
        assert_eq!((t[0].policy.as_str(), t[0].checkpoint.as_str()), ("p", "b"));
        assert_eq!((t[0].rate.successes, t[0].rate.n), (2, 3));
        assert_eq!((t[1].policy.as_str(), t[1].rate.successes), ("q", 0));
        // Order of records must not matter.
        rs.reverse();
        assert_eq!(success_horizon(&rs), t);
    }

    #[test]
    fn csv_round_trip_and_header() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out/episodes.csv");
        let rs = vec![
            rec("markovian", 1, "e5", 3, true),
            rec("non,markovian", 8, "e10", 4, false),
        ];
        write_episodes_csv(&path, &rs).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("policy,t_o,t_exec,checkpoint,seed,success,steps,failure\n"));
        assert_eq!(read_episodes_csv(&path).unwrap(), rs);

        let sh = dir.path().join("success_horizon.csv");
        write_success_horizon_csv(&sh, &success_horizon(&rs)).unwrap();
        let text = std::fs::read_to_string(&sh).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("policy,t_o,t_exec,checkpoint,n,successes,rate,ci_low,ci_high")
        );
        assert_eq!(
            lines.next(),
            Some("markovian,2,1,e5,1,1,1.0000,0.2065,1.0000")
        );
    }

    #[test]
    fn malformed_csv_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        std::fs::write(
            &path,
            "policy,t_o,t_exec,checkpoint,seed,success,steps,failure\np,2,x,c,0,true,3,\n",
        )
        .unwrap();
        let err = read_episodes_csv(&path).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("t_exec"), "{err}");
    }

    #[test]
    fn subtask_counts_round_trip_and_make_the_at_least_table() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        // Push-T-like records have no column for it.
        let plain = vec![rec("m", 1, "c", 0, true)];
        write_episodes_csv(&path, &plain).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(!text.contains(SUBTASKS_COLUMN), "{text}");
        assert_eq!(read_episodes_csv(&path).unwrap(), plain);
        assert!(subtask_table(&plain).is_empty());
        // Kitchen-like ones do.
        let mut rs: Vec<EpisodeRecord> = [0, 1, 1, 3, 4]
            .into_iter()
            .enumerate()
            .map(|(seed, done)| EpisodeRecord {
                subtasks_done: Some(done),
                ..rec("k", 4, "c", seed as u64, done >= 4)
            })
            .collect();
        rs.push(EpisodeRecord {
            subtasks_done: Some(2),
            ..rec("k", 8, "c", 9, false)
        });
        write_episodes_csv(&path, &rs).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(
                "policy,t_o,t_exec,checkpoint,seed,success,steps,failure,subtasks_done\n"
            ),
            "{text}"
        );
        assert_eq!(read_episodes_csv(&path).unwrap(), rs);
        let table = subtask_table(&rs);
        assert_eq!(table.len(), 2);
        assert_eq!(table[0].t_exec, 4);
        assert_eq!(table[0].n, 5);
        assert!((table[0].mean - 9.0 / 5.0).abs() < 1e-12);
        // At least 1, 2, 3, 4 subtasks, up to the most any episode did.
        assert_eq!(table[0].at_least, vec![4, 2, 2, 1]);
        assert_eq!(table[1].at_least, vec![1, 1, 0, 0]);
        let csv_path = dir.path().join("subtasks.csv");
        write_subtasks_csv(&csv_path, &table).unwrap();
        let text = std::fs::read_to_string(&csv_path).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("policy,t_o,t_exec,checkpoint,n,mean,at_least_1,at_least_2,at_least_3,at_least_4")
        );
        assert_eq!(lines.next(), Some("k,2,4,c,5,1.800,4,2,2,1"));
    }

    #[test]
    fn a_bad_subtask_count_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        std::fs::write(
            &path,
            "policy,t_o,t_exec,checkpoint,seed,success,steps,failure,subtasks_done\np,2,1,c,0,false,3,timeout,2\np,2,1,c,1,false,3,timeout,x\n",
        )
        .unwrap();
        let err = read_episodes_csv(&path).unwrap_err().to_string();
        assert!(
            err.contains("line 3") && err.contains("subtasks_done"),
            "{err}"
        );
    }

    #[test]
    fn table_has_a_column_per_horizon() {
        let rs = vec![rec("m", 1, "c", 0, true), rec("m", 8, "c", 0, false)];
        let s = format_table(&success_horizon(&rs));
        let header = s.lines().next().unwrap();
        assert!(header.contains('1') && header.contains('8'));
        assert!(s.contains("m (2)") && s.contains("100%") && s.contains("0%"));
    }
}
