//! A campaign's shards: which samples one process flies, from `--shard` or a batch system's
//! array variables.
use super::CampaignError;

/// Shard `index` of `count`: the samples [index * n / count, (index + 1) * n / count).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The sample indices of this shard of `samples`.
    pub fn range(&self, samples: u64) -> std::ops::Range<u64> {
        let at = |i: u64| ((i as u128 * samples as u128) / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }

    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Shard, CampaignError> {
        let bad = || {
            CampaignError::Shard(format!(
                "--shard {s} is not allowed: write I/N with 0 <= I < N (e.g. 0/4)"
            ))
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        Shard::new(index, count).map_err(|_| bad())
    }

    fn new(index: u64, count: u64) -> Result<Shard, CampaignError> {
        if count == 0 || index >= count {
            return Err(CampaignError::Shard(format!(
                "shard {index} of {count} is not allowed: need 0 <= index < count"
            )));
        }
        Ok(Shard { index, count })
    }

    /// The shard: `--shard` when given; else a Slurm array task (`SLURM_ARRAY_TASK_ID` less
    /// `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT`); else a Kubernetes Indexed Job
    /// (`JOB_COMPLETION_INDEX` of `--shard-count`); else the whole campaign. `env` reads a
    /// variable (`std::env::var` in the binary).
    pub fn resolve(
        flag: Option<&str>,
        shard_count: Option<u64>,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Shard, CampaignError> {
        if let Some(s) = flag {
            return Shard::parse(s);
        }
        let num = |name: &str| -> Result<Option<u64>, CampaignError> {
            env(name)
                .map(|v| {
                    v.trim().parse::<u64>().map_err(|_| {
                        CampaignError::Shard(format!(
                            "{name}={v} is not a whole number; unset it or pass --shard I/N"
                        ))
                    })
                })
                .transpose()
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                CampaignError::Shard(
                    "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; pass --shard I/N"
                        .into(),
                )
            })?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            return Shard::new(id.saturating_sub(min), count);
        }
        if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                CampaignError::Shard(
                    "JOB_COMPLETION_INDEX is set: pass --shard-count N (the Job's completions)"
                        .into(),
                )
            })?;
            return Shard::new(i, count);
        }
        match shard_count {
            Some(_) => Err(CampaignError::Shard(
                "--shard-count needs JOB_COMPLETION_INDEX (a Kubernetes Indexed Job); \
                 elsewhere pass --shard I/N"
                    .into(),
            )),
            None => Ok(Shard::WHOLE),
        }
    }
}
