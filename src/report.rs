//! Per-episode evaluation records and the success-horizon table built from them.
//!
//! A sweep records every episode ([`EpisodeRecord`]) so that any figure can be recomputed.
//! [`success_horizon`] groups them by policy, checkpoint and execution horizon `T_exec`, and picks
//! for each policy and `T_exec` the best checkpoint the way the paper's evaluation does: among the
//! checkpoints with the most trials, the one with the highest success rate.
//!
//! Files other tools can read ([`write_episodes_csv`], [`write_success_horizon_csv`]):
//! - `episodes.csv`: `policy,t_o,t_exec,checkpoint,seed,success,steps,failure`
//! - `success_horizon.csv`: `policy,t_o,t_exec,checkpoint,n,successes,rate,ci_low,ci_high`
//!
//! ```
//! use olx::report::{success_horizon, EpisodeRecord};
//!
//! let ep = |t_exec, checkpoint: &str, seed, success| EpisodeRecord {
//!     policy: "markovian".into(), t_o: 2, t_exec, checkpoint: checkpoint.into(),
//!     seed, success, steps: 100, failure: None,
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

/// Writes `records` as `episodes.csv` (header
/// `policy,t_o,t_exec,checkpoint,seed,success,steps,failure`) atomically: a reader never sees a
/// half-written file, and an existing file is replaced only once the new one is complete.
/// Errors on I/O failure.
pub fn write_episodes_csv(path: &Path, records: &[EpisodeRecord]) -> io::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "policy",
        "t_o",
        "t_exec",
        "checkpoint",
        "seed",
        "success",
        "steps",
        "failure",
    ])?;
    for r in records {
        w.write_record([
            r.policy.as_str(),
            &r.t_o.to_string(),
            &r.t_exec.to_string(),
            &r.checkpoint,
            &r.seed.to_string(),
            if r.success { "true" } else { "false" },
            &r.steps.to_string(),
            r.failure.as_deref().unwrap_or(""),
        ])?;
    }
    write_atomic(path, &w.into_inner().map_err(|e| e.into_error())?)
}

/// Reads an `episodes.csv` written by [`write_episodes_csv`]; errors name the line that does not
/// parse.
pub fn read_episodes_csv(path: &Path) -> io::Result<Vec<EpisodeRecord>> {
    let mut r = csv::Reader::from_path(path)?;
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
    fn table_has_a_column_per_horizon() {
        let rs = vec![rec("m", 1, "c", 0, true), rec("m", 8, "c", 0, false)];
        let s = format_table(&success_horizon(&rs));
        let header = s.lines().next().unwrap();
        assert!(header.contains('1') && header.contains('8'));
        assert!(s.contains("m (2)") && s.contains("100%") && s.contains("0%"));
    }
}
