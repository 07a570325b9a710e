//! Success statistics: rates with Wilson score confidence intervals.
//!
//! Every success rate olx reports comes with its number of trials and a 95% Wilson interval,
//! computed from the integer success count (the authors' evaluation code truncated `p·n` to an
//! integer before calling statsmodels; counting successes directly avoids that rounding).
//!
//! ```
//! use olx_core::stats::SuccessRate;
//!
//! let r = SuccessRate::new(81, 263).unwrap();
//! let ci = r.wilson95();
//! assert!((ci.low - 0.2553).abs() < 5e-5 && (ci.high - 0.3662).abs() < 5e-5);
//! println!("{r}"); // 30.8% (81/263, 95% CI 25.5–36.6%)
//! ```

use serde::{Deserialize, Serialize};
use std::fmt;

/// The two-sided 95% standard-normal quantile used by statsmodels' `proportion_confint`.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Errors of the statistics helpers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    /// More successes than trials.
    #[error("success count {successes} exceeds the number of trials {n}")]
    TooManySuccesses {
        /// Successes given.
        successes: u64,
        /// Trials given.
        n: u64,
    },
    /// A confidence level outside (0, 1).
    #[error("confidence level {0} is not in (0, 1)")]
    BadConfidence(f64),
}

/// A closed interval `[low, high]` of proportions in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
}

/// `successes` out of `n` Bernoulli trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SuccessRate {
    /// Number of successful trials.
    pub successes: u64,
    /// Number of trials.
    pub n: u64,
}

impl SuccessRate {
    /// A rate of `successes` out of `n`; errors when `successes > n`.
    pub fn new(successes: u64, n: u64) -> Result<Self, StatsError> {
        if successes > n {
            return Err(StatsError::TooManySuccesses { successes, n });
        }
        Ok(Self { successes, n })
    }

    /// Counts the `true` values of an iterator of outcomes.
    pub fn from_outcomes<I: IntoIterator<Item = bool>>(outcomes: I) -> Self {
        let (mut successes, mut n) = (0, 0);
        for ok in outcomes {
            n += 1;
            successes += u64::from(ok);
        }
        Self { successes, n }
    }

    /// The point estimate `successes / n` (0 when `n == 0`).
    pub fn rate(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.successes as f64 / self.n as f64
        }
    }

    /// The 95% Wilson score interval (statsmodels `method="wilson"`, `alpha=0.05`).
    pub fn wilson95(&self) -> Interval {
        wilson_interval(self.successes, self.n, Z_95)
    }

    /// The Wilson score interval at confidence `level` (e.g. 0.9); errors outside (0, 1).
    pub fn wilson(&self, level: f64) -> Result<Interval, StatsError> {
        if !(level > 0.0 && level < 1.0) {
            return Err(StatsError::BadConfidence(level));
        }
        Ok(wilson_interval(
            self.successes,
            self.n,
            normal_quantile(0.5 + level / 2.0),
        ))
    }
}

impl fmt::Display for SuccessRate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ci = self.wilson95();
        write!(
            f,
            "{:.1}% ({}/{}, 95% CI {:.1}–{:.1}%)",
            100.0 * self.rate(),
            self.successes,
            self.n,
            100.0 * ci.low,
            100.0 * ci.high
        )
    }
}

/// Wilson score interval for `k` successes in `n` trials with normal quantile `z`.
///
/// With `n == 0` nothing is known and the interval is `[0, 1]`.
pub fn wilson_interval(k: u64, n: u64, z: f64) -> Interval {
    if n == 0 {
        return Interval {
            low: 0.0,
            high: 1.0,
        };
    }
    let n = n as f64;
    let p = k as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let center = (p + z2 / (2.0 * n)) / denom;
    let half = (z / denom) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    Interval {
        low: (center - half).max(0.0),
        high: (center + half).min(1.0),
    }
}

/// Standard-normal quantile (inverse CDF) by Acklam's rational approximation (relative error
/// below 1.2e-9 on (0, 1)); only used for non-default confidence levels.
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let p_low = 0.02425;
    if p < p_low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - p_low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Newcombe (1998), "Two-sided confidence intervals for the single proportion", Table I,
    /// method 3 (Wilson score without continuity correction), published to 4 decimals.
    #[test]
    fn wilson_matches_newcombe_table() {
        let published = [
            (81, 263, 0.2553, 0.3662),
            (15, 148, 0.0624, 0.1605),
            (0, 20, 0.0000, 0.1611),
            (1, 29, 0.0061, 0.1718),
        ];
        for (k, n, lo, hi) in published {
            let ci = SuccessRate::new(k, n).unwrap().wilson95();
            assert!(
                close(ci.low, lo, 5e-5) && close(ci.high, hi, 5e-5),
                "{k}/{n}: got [{:.5}, {:.5}], published [{lo}, {hi}]",
                ci.low,
                ci.high
            );
        }
    }

    /// The closed form evaluated independently in double precision (Python `math`, the same
    /// formula statsmodels' `proportion_confint(method="wilson")` uses), to full precision.
    #[test]
    fn wilson_matches_closed_form_values() {
        let ci = SuccessRate::new(5, 10).unwrap().wilson95();
        assert!(close(ci.low, 0.236_593_090_512_564, 1e-12), "{ci:?}");
        assert!(close(ci.high, 0.763_406_909_487_436_1, 1e-12), "{ci:?}");
        let ci = SuccessRate::new(10, 10).unwrap().wilson95();
        assert!(close(ci.low, 0.722_467_200_137_110_7, 1e-12), "{ci:?}");
        assert!(close(ci.high, 1.0, 1e-12), "{ci:?}");
    }

    #[test]
    fn custom_level_reproduces_95_and_narrows_at_90() {
        let r = SuccessRate::new(30, 50).unwrap();
        let a = r.wilson(0.95).unwrap();
        let b = r.wilson95();
        assert!(
            close(a.low, b.low, 1e-8) && close(a.high, b.high, 1e-8),
            "{a:?} {b:?}"
        );
        let c = r.wilson(0.90).unwrap();
        assert!(c.low > a.low && c.high < a.high);
        assert!(matches!(r.wilson(1.0), Err(StatsError::BadConfidence(_))));
    }

    #[test]
    fn interval_contains_rate_and_shrinks_with_n() {
        let small = SuccessRate::new(7, 10).unwrap();
        let large = SuccessRate::new(700, 1000).unwrap();
        for r in [small, large] {
            let ci = r.wilson95();
            assert!(ci.low <= r.rate() && r.rate() <= ci.high);
        }
        let w = |r: SuccessRate| {
            let ci = r.wilson95();
            ci.high - ci.low
        };
        assert!(w(large) < w(small) / 5.0);
    }

    #[test]
    fn errors_and_edge_cases() {
        assert_eq!(
            SuccessRate::new(3, 2),
            Err(StatsError::TooManySuccesses { successes: 3, n: 2 })
        );
        assert_eq!(
            SuccessRate::new(0, 0).unwrap().wilson95(),
            Interval {
                low: 0.0,
                high: 1.0
            }
        );
        let r = SuccessRate::from_outcomes([true, false, true, true]);
        assert_eq!((r.successes, r.n), (3, 4));
        assert_eq!(r.to_string(), "75.0% (3/4, 95% CI 30.1–95.4%)");
    }
}
