//! `campaign merge`: shard folders of one campaign into the files of one unsharded run.
use std::path::{Path, PathBuf};

use msgs::folder::campaign as files;

use super::records::{CampaignMeta, SampleLine, ShardRecord};
use super::{io_err, line, CampaignError, SamplesFile, CAMPAIGN_FILES};

/// The `campaign.json` at `p`.
fn read_meta(p: &Path) -> Result<CampaignMeta, CampaignError> {
    let text = msgs::file::read_bounded_text(p, msgs::file::MAX_TEXT_LEN).map_err(|e| {
        CampaignError::Io {
            what: format!("cannot read {}", p.display()),
            error: e.to_string(),
        }
    })?;
    let meta: CampaignMeta = serde_json::from_str(&text).map_err(|e| {
        CampaignError::Merge(format!(
            "{} is not the campaign.json of a `campaign run`: {e}",
            p.display()
        ))
    })?;
    meta.check_version()
        .map_err(|e| CampaignError::Merge(format!("{} {e}", p.display())))?;
    Ok(meta)
}

/// Merges shard folders into `out`: the same `samples.jsonl` (sorted by index), `summary.json`
/// and report as one unsharded run. The shards must come from one spec and cover every sample
/// exactly once. An `out` that already holds a campaign's files is refused unless `force`
/// (then they are replaced), so a merge never overwrites a campaign silently.
pub fn merge(out: &Path, shards: &[PathBuf], force: bool) -> Result<u64, CampaignError> {
    let no_shards =
        || CampaignError::Merge("campaign merge needs at least one shard folder".into());
    if shards.is_empty() {
        return Err(no_shards());
    }
    let held: Vec<&str> = CAMPAIGN_FILES
        .iter()
        .copied()
        .filter(|f| std::fs::symlink_metadata(out.join(f)).is_ok())
        .collect();
    if !held.is_empty() && !force {
        return Err(CampaignError::Merge(format!(
            "--out {} already holds a campaign's files ({}); give another --out, or add --force \
             to replace them",
            out.display(),
            held.join(", ")
        )));
    }
    let mut first: Option<CampaignMeta> = None;
    let mut lines: Vec<(u64, String)> = Vec::new();
    for dir in shards {
        let mut m = read_meta(&dir.join(files::META))?;
        // Shards of one campaign differ only in their shard.
        m.shard = ShardRecord::whole(m.samples);
        match &first {
            None => first = Some(m),
            Some(f) if *f == m => {}
            Some(f) => {
                return Err(CampaignError::Merge(format!(
                "{} is another campaign than {} (spec {:?} hash {:?} against {:?} hash {:?}): merge the \
                     shards of one spec only",
                dir.display(),
                shards[0].display(),
                m.spec,
                m.spec_hash,
                f.spec,
                f.spec_hash
            )))
            }
        }
        let p = dir.join(files::SAMPLES);
        let text = msgs::file::read_bounded_text(&p, msgs::file::MAX_RECORD_LEN).map_err(|e| {
            CampaignError::Io {
                what: format!("cannot read {}", p.display()),
                error: e.to_string(),
            }
        })?;
        for (n, l) in text.lines().enumerate() {
            line::check(l).map_err(|why| {
                CampaignError::Merge(format!(
                    "{} line {} {why}; fly that shard again with `campaign run` (a merge takes \
                     only the lines a campaign wrote)",
                    p.display(),
                    n + 1
                ))
            })?;
            let v: SampleLine = serde_json::from_str(l).map_err(|e| {
                CampaignError::Merge(format!("{} line {}: {e}", p.display(), n + 1))
            })?;
            v.check_version()
                .map_err(|e| CampaignError::Merge(format!("{} line {} {e}", p.display(), n + 1)))?;
            lines.push((v.index, l.to_string()));
        }
    }
    let meta = first.ok_or_else(no_shards)?;
    let samples = meta.samples;
    lines.sort_by_key(|(i, _)| *i);
    for w in lines.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(CampaignError::Merge(format!(
                "sample {} is in two shard folders: merge each shard once",
                w[0].0
            )));
        }
    }
    let have: Vec<u64> = lines.iter().map(|(i, _)| *i).collect();
    if have.len() as u64 != samples || have.iter().enumerate().any(|(k, i)| k as u64 != *i) {
        let missing = (0..samples).find(|i| have.binary_search(i).is_err());
        return Err(CampaignError::Merge(format!(
            "the shards hold {} of the campaign's {samples} samples (first missing: {}); merge \
             every shard's folder",
            have.len(),
            missing.map_or("none".into(), |i| i.to_string())
        )));
    }
    std::fs::create_dir_all(out).map_err(io_err(format!("cannot create {}", out.display())))?;
    let mut file = SamplesFile::create(out, &meta)?;
    let lines: Vec<String> = lines.into_iter().map(|(_, l)| l).collect();
    file.write(&lines)?;
    drop(lines);
    file.finish(out, &meta)?;
    Ok(samples)
}
