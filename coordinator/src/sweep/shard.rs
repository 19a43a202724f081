//! Which part of a sweep one shard runs: `--shard K/N` takes every N-th condition-seed of the
//! sweep's fixed enumeration ([`super::runner::jobs`]) starting with the K-th.
//!
//! Shards are numbered from 0 (K = 0 … N−1), as Slurm numbers the tasks of a job array
//! (`SLURM_ARRAY_TASK_ID`), so a task passes its id unchanged. Striding rather than cutting the
//! enumeration into N blocks spreads the conditions over the shards: neighbouring
//! condition-seeds (same condition, next seed) cost about the same, so every shard gets a
//! similar mix of cheap and dear conditions and they finish at about the same time.

use std::fmt;
use std::str::FromStr;

/// Shard `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// A `--shard` value that is not `K/N` with N ≥ 1 and K < N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardSpecError {
    #[error("`{0}` is not K/N (shard K of N, e.g. 0/4)")]
    Form(String),
    #[error("`{0}`: N must be at least 1")]
    NoShards(String),
    #[error("`{0}`: K must be below N (shards are numbered from 0: 0/{1} … {max}/{1})", max = .1 - 1)]
    IndexTooLarge(String, usize),
}

impl FromStr for Shard {
    type Err = ShardSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let form = || ShardSpecError::Form(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(form)?;
        let index: usize = k.trim().parse().map_err(|_| form())?;
        let count: usize = n.trim().parse().map_err(|_| form())?;
        if count == 0 {
            return Err(ShardSpecError::NoShards(s.to_string()));
        }
        if index >= count {
            return Err(ShardSpecError::IndexTooLarge(s.to_string(), count));
        }
        Ok(Shard { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Whether the condition-seed at `position` of the enumeration belongs to this shard.
    pub fn holds(self, position: usize) -> bool {
        position % self.count == self.index
    }

    /// This shard's items of `all` (the enumeration), in enumeration order.
    pub fn select<T: Clone>(self, all: &[T]) -> Vec<T> {
        all.iter()
            .enumerate()
            .filter(|&(i, _)| self.holds(i))
            .map(|(_, t)| t.clone())
            .collect()
    }

    /// The folder name a shard writes to by default, beside the sweep's (`NAME-shard-K-of-N`).
    pub fn folder_name(self, experiment: &str) -> String {
        format!("{experiment}-shard-{}-of-{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_k_of_n_and_refuses_the_rest() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        assert_eq!("0/1".parse::<Shard>(), Ok(Shard { index: 0, count: 1 }));
        let err = |s: &str| s.parse::<Shard>().unwrap_err().to_string();
        assert_eq!(
            err("3/3"),
            "`3/3`: K must be below N (shards are numbered from 0: 0/3 … 2/3)"
        );
        assert_eq!(err("0/0"), "`0/0`: N must be at least 1");
        assert_eq!(err("1"), "`1` is not K/N (shard K of N, e.g. 0/4)");
        assert_eq!(err("-1/3"), "`-1/3` is not K/N (shard K of N, e.g. 0/4)");
        assert_eq!(err("a/b"), "`a/b` is not K/N (shard K of N, e.g. 0/4)");
    }

    #[test]
    fn shards_stride_and_together_cover_each_item_once() {
        let all: Vec<usize> = (0..8).collect();
        let parts: Vec<Vec<usize>> = (0..3)
            .map(|index| Shard { index, count: 3 }.select(&all))
            .collect();
        assert_eq!(parts, [vec![0, 3, 6], vec![1, 4, 7], vec![2, 5]]);
    }
}
