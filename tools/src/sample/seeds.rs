//! `sample --seeds A..B` / `--seeds 1,5,9` and `--shard I/K`: one request split over K
//! processes. Seed s belongs to shard s mod K, so the shards are disjoint, their union is the
//! request, and which shard makes a shape never changes what the shape is (each seed runs
//! as its own batch of one: `--seeds s` makes exactly what `--num 1 --seed s` makes).

use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;

use crate::error::CliError;

/// At most this many seeds per request.
pub const MAX_SEEDS: u64 = 1_000_000;
/// At most this many shards.
pub const MAX_SHARDS: u64 = 100_000;

/// The environment variables `--shard auto/K` reads the shard index from, in order.
pub const SHARD_INDEX_VARS: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

/// The seeds of a request, ascending, each once.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Seeds(pub Vec<u64>);

impl FromStr for Seeds {
    type Err = String;

    /// `A..B` (inclusive), or a comma-separated list, or one seed.
    fn from_str(s: &str) -> Result<Self, String> {
        let num = |t: &str| {
            t.trim()
                .parse::<u64>()
                .map_err(|_| format!("`{}` is not a seed (a number from 0 to {})", t.trim(), u64::MAX))
        };
        if let Some((a, b)) = s.split_once("..") {
            let (a, b) = (num(a)?, num(b.strip_prefix('=').unwrap_or(b))?);
            if a > b {
                return Err(format!("`{s}`: the range is empty (A..B needs A <= B)"));
            }
            if b - a >= MAX_SEEDS {
                return Err(format!("`{s}`: {} seeds, at most {MAX_SEEDS}", u128::from(b - a) + 1));
            }
            return Ok(Seeds((a..=b).collect()));
        }
        let list: Vec<u64> = s.split(',').map(num).collect::<Result<_, _>>()?;
        if list.len() as u64 > MAX_SEEDS {
            return Err(format!("{} seeds, at most {MAX_SEEDS}", list.len()));
        }
        let mut seen = BTreeSet::new();
        if let Some(d) = list.iter().find(|&&v| !seen.insert(v)) {
            return Err(format!("seed {d} is listed twice"));
        }
        Ok(Seeds(seen.into_iter().collect()))
    }
}

/// `--shard I/K`, or `auto/K`: the index from `SHARD_INDEX_VARS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardSpec {
    Fixed(Shard),
    Auto { count: u64 },
}

/// Shard `index` of `count`: the seeds s with s mod count == index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn parse_count(k: &str) -> Result<u64, String> {
    match k.trim().parse::<u64>() {
        Ok(k) if (1..=MAX_SHARDS).contains(&k) => Ok(k),
        _ => Err(format!("shard count `{}` must be a number from 1 to {MAX_SHARDS}", k.trim())),
    }
}

fn shard(index: u64, count: u64) -> Result<Shard, String> {
    if index >= count {
        return Err(format!(
            "shard index {index} must be below the shard count {count} (shards are 0 to {})",
            count - 1
        ));
    }
    Ok(Shard { index, count })
}

impl FromStr for ShardSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (i, k) = s.split_once('/').ok_or_else(|| format!("`{s}`: give I/K (shard I of K, from 0) or auto/K"))?;
        let count = parse_count(k)?;
        if i.trim() == "auto" {
            return Ok(ShardSpec::Auto { count });
        }
        let index = i.trim().parse::<u64>().map_err(|_| format!("shard index `{}` is not a number", i.trim()))?;
        Ok(ShardSpec::Fixed(shard(index, count)?))
    }
}

impl ShardSpec {
    /// The shard; `auto` reads the first of `SHARD_INDEX_VARS` that is set (through `var`).
    pub fn resolve(self, var: impl Fn(&str) -> Option<String>) -> crate::error::Result<Shard> {
        match self {
            ShardSpec::Fixed(s) => Ok(s),
            ShardSpec::Auto { count } => {
                let (name, value) = SHARD_INDEX_VARS.iter().find_map(|n| var(n).map(|v| (*n, v))).ok_or_else(|| {
                    format!("--shard auto/{count}: neither {} is set", SHARD_INDEX_VARS.join(" nor "))
                })?;
                let index = value
                    .trim()
                    .parse::<u64>()
                    .map_err(|_| format!("--shard auto: {name}=`{value}` is not a number"))?;
                shard(index, count).map_err(|e| CliError::context(format!("--shard auto/{count} ({name}={value})"), e))
            }
        }
    }

    /// The seeds of `seeds` in shard `s`.
    pub fn select(s: Shard, seeds: &Seeds) -> Vec<u64> {
        seeds.0.iter().copied().filter(|v| v % s.count == s.index).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_ranges_and_lists() {
        assert_eq!("0..3".parse::<Seeds>().unwrap().0, vec![0, 1, 2, 3]);
        assert_eq!("5..=5".parse::<Seeds>().unwrap().0, vec![5]);
        assert_eq!("9,1,5".parse::<Seeds>().unwrap().0, vec![1, 5, 9]);
        assert_eq!("7".parse::<Seeds>().unwrap().0, vec![7]);
        assert!("3..1".parse::<Seeds>().unwrap_err().contains("empty"));
        assert!("1,1".parse::<Seeds>().unwrap_err().contains("twice"));
        assert!("0..18446744073709551615".parse::<Seeds>().unwrap_err().contains("at most"));
        assert!("a..3".parse::<Seeds>().unwrap_err().contains("`a`"));
        assert!("1,,2".parse::<Seeds>().is_err());
    }

    #[test]
    fn shards_partition_the_seeds() {
        let seeds: Seeds = "0..10".parse().unwrap();
        let mut all = Vec::new();
        for i in 0..3 {
            let ShardSpec::Fixed(s) = format!("{i}/3").parse::<ShardSpec>().unwrap() else { panic!() };
            all.extend(ShardSpec::select(s, &seeds));
        }
        all.sort();
        assert_eq!(all, seeds.0);
        assert!("2/2".parse::<ShardSpec>().unwrap_err().contains("below"));
        assert!("0/0".parse::<ShardSpec>().unwrap_err().contains("from 1"));
        assert!("1".parse::<ShardSpec>().unwrap_err().contains("I/K"));
        assert!("0/1000000".parse::<ShardSpec>().is_err());
    }

    #[test]
    fn auto_reads_the_job_index() {
        let spec: ShardSpec = "auto/4".parse().unwrap();
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |n: &str| vars.iter().find(|(k, _)| *k == n).map(|(_, v)| v.to_string())
        };
        assert_eq!(spec.resolve(env(&[("SLURM_ARRAY_TASK_ID", "3")])).unwrap(), Shard { index: 3, count: 4 });
        assert_eq!(spec.resolve(env(&[("JOB_COMPLETION_INDEX", "1")])).unwrap(), Shard { index: 1, count: 4 });
        assert!(spec.resolve(env(&[("JOB_COMPLETION_INDEX", "4")])).unwrap_err().to_string().contains("below"));
        assert!(spec.resolve(env(&[])).unwrap_err().to_string().contains("SLURM_ARRAY_TASK_ID"));
    }
}
