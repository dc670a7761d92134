//! Shards: plant ranges of a campaign split across processes or cluster jobs
//! (campaign.md: shard s of S covers plants [⌊sN/S⌋, ⌊(s+1)N/S⌋)), and where a run takes
//! its shard from: `--shard`, else a Slurm job array, else a Kubernetes indexed Job
//! ([`resolve`]).

use std::ops::Range;

/// Shard `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// s, from 0.
    pub index: usize,
    /// S ≥ 1.
    pub count: usize,
}

impl Shard {
    /// The whole campaign.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses `s/S`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (s, n) = text
            .split_once('/')
            .ok_or_else(|| format!("`{text}`: expected s/S, e.g. 0/4"))?;
        let index: usize = s
            .trim()
            .parse()
            .map_err(|_| format!("`{text}`: s is not a number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("`{text}`: S is not a number"))?;
        Self::new(index, count).map_err(|e| format!("`{text}`: {e}"))
    }

    /// Checks 0 ≤ s < S.
    pub fn new(index: usize, count: usize) -> Result<Shard, String> {
        if count == 0 {
            return Err("the shard count S must be at least 1".into());
        }
        if index >= count {
            return Err(format!(
                "shard index {index} must be below the shard count {count}"
            ));
        }
        Ok(Shard { index, count })
    }

    /// The shard from Slurm's job-array variables, when both are set.
    pub fn from_slurm(
        task_id: Option<&str>,
        task_count: Option<&str>,
    ) -> Option<Result<Shard, String>> {
        let (id, count) = (task_id?, task_count?);
        Some((|| {
            let index: usize = id
                .trim()
                .parse()
                .map_err(|_| format!("SLURM_ARRAY_TASK_ID=`{id}` is not a number"))?;
            let count: usize = count
                .trim()
                .parse()
                .map_err(|_| format!("SLURM_ARRAY_TASK_COUNT=`{count}` is not a number"))?;
            Shard::new(index, count).map_err(|e| format!("from SLURM_ARRAY_TASK_ID/COUNT: {e}"))
        })())
    }

    /// The shard of a Kubernetes indexed Job: `JOB_COMPLETION_INDEX` (set by the Job
    /// controller in `completionMode: Indexed`) of `EDFJ_SHARD_COUNT` (set in the manifest, equal
    /// to the Job's `completions`). `None` when neither is set; one without the other is an
    /// error, so that a misconfigured Job does not run the whole campaign in every pod.
    pub fn from_k8s(index: Option<&str>, count: Option<&str>) -> Option<Result<Shard, String>> {
        let both = "JOB_COMPLETION_INDEX and EDFJ_SHARD_COUNT";
        match (index, count) {
            (None, None) => None,
            (Some(i), None) => Some(Err(format!(
                "JOB_COMPLETION_INDEX=`{i}` is set but EDFJ_SHARD_COUNT is not: set EDFJ_SHARD_COUNT to the indexed Job's completions (or pass --shard)"
            ))),
            (None, Some(n)) => Some(Err(format!(
                "EDFJ_SHARD_COUNT=`{n}` is set but JOB_COMPLETION_INDEX is not (a Kubernetes Job with completionMode: Indexed sets it; or pass --shard)"
            ))),
            (Some(i), Some(n)) => Some((|| {
                let index: usize = i.trim().parse().map_err(|_| {
                    format!("JOB_COMPLETION_INDEX=`{i}` is not a number (with EDFJ_SHARD_COUNT=`{n}`)")
                })?;
                let count: usize = n.trim().parse().map_err(|_| {
                    format!("EDFJ_SHARD_COUNT=`{n}` is not a number (with JOB_COMPLETION_INDEX=`{i}`)")
                })?;
                Shard::new(index, count).map_err(|e| {
                    format!("from {both} (JOB_COMPLETION_INDEX={index}, EDFJ_SHARD_COUNT={count}): {e}")
                })
            })()),
        }
    }

    /// The plants of this shard in a campaign of `n`.
    pub fn range(&self, n: usize) -> Range<usize> {
        let lo = (self.index as u128 * n as u128 / self.count as u128) as usize;
        let hi = ((self.index as u128 + 1) * n as u128 / self.count as u128) as usize;
        lo..hi
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Where a run's shard came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardSource {
    /// `--shard s/S`.
    Flag,
    /// `SLURM_ARRAY_TASK_ID` of `SLURM_ARRAY_TASK_COUNT`.
    Slurm,
    /// `JOB_COMPLETION_INDEX` of `EDFJ_SHARD_COUNT`.
    Kubernetes,
    /// Nothing: the whole campaign.
    Whole,
}

impl ShardSource {
    /// Names the source, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            ShardSource::Flag => "--shard",
            ShardSource::Slurm => "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT",
            ShardSource::Kubernetes => "JOB_COMPLETION_INDEX/EDFJ_SHARD_COUNT",
            ShardSource::Whole => "no shard given",
        }
    }
}

/// The shard of a run, by precedence: `flag` (`--shard s/S`), else Slurm's array variables
/// when both are set, else a Kubernetes indexed Job's variables ([`Shard::from_k8s`]), else
/// the whole campaign. `env` looks up an environment variable; variables of a lower source
/// are not read once a higher one applies. The error names the flag or the variables.
pub fn resolve(
    flag: Option<&str>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<(Shard, ShardSource), String> {
    if let Some(s) = flag {
        return Shard::parse(s)
            .map(|s| (s, ShardSource::Flag))
            .map_err(|e| format!("--shard {e}"));
    }
    let (id, count) = (env("SLURM_ARRAY_TASK_ID"), env("SLURM_ARRAY_TASK_COUNT"));
    if let Some(r) = Shard::from_slurm(id.as_deref(), count.as_deref()) {
        return r.map(|s| (s, ShardSource::Slurm));
    }
    let (index, count) = (env("JOB_COMPLETION_INDEX"), env("EDFJ_SHARD_COUNT"));
    match Shard::from_k8s(index.as_deref(), count.as_deref()) {
        Some(r) => r.map(|s| (s, ShardSource::Kubernetes)),
        None => Ok((Shard::WHOLE, ShardSource::Whole)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_plant_once() {
        for n in [0usize, 1, 7, 100, 1001] {
            for count in 1..9 {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard::new(index, count).unwrap().range(n);
                    assert_eq!(r.start, next, "n={n} S={count} s={index}");
                    next = r.end;
                }
                assert_eq!(next, n);
            }
        }
    }

    #[test]
    fn bad_shards_are_refused() {
        assert!(Shard::parse("4/4").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("1").is_err());
        assert!(Shard::parse("a/2").is_err());
        assert_eq!(Shard::parse("3/4").unwrap(), Shard { index: 3, count: 4 });
        assert!(Shard::from_slurm(Some("2"), None).is_none());
        assert!(Shard::from_slurm(Some("5"), Some("4")).unwrap().is_err());
        assert_eq!(
            Shard::from_slurm(Some("1"), Some("4")).unwrap().unwrap(),
            Shard { index: 1, count: 4 }
        );
    }

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(name, _)| *name == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn kubernetes_variables_give_the_shard() {
        let k8s = [("JOB_COMPLETION_INDEX", "2"), ("EDFJ_SHARD_COUNT", "4")];
        assert_eq!(
            resolve(None, env(&k8s)).unwrap(),
            (Shard { index: 2, count: 4 }, ShardSource::Kubernetes)
        );
        assert_eq!(
            resolve(None, env(&[])).unwrap(),
            (Shard::WHOLE, ShardSource::Whole)
        );
        for (vars, needles) in [
            (
                &[("JOB_COMPLETION_INDEX", "1")][..],
                &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT"],
            ),
            (
                &[("EDFJ_SHARD_COUNT", "4")][..],
                &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT"],
            ),
            (
                &[("JOB_COMPLETION_INDEX", "4"), ("EDFJ_SHARD_COUNT", "4")][..],
                &["JOB_COMPLETION_INDEX", "EDFJ_SHARD_COUNT"],
            ),
            (
                &[("JOB_COMPLETION_INDEX", "x"), ("EDFJ_SHARD_COUNT", "4")][..],
                &["JOB_COMPLETION_INDEX=`x`", "not a number"],
            ),
            (
                &[("JOB_COMPLETION_INDEX", "0"), ("EDFJ_SHARD_COUNT", "-1")][..],
                &["EDFJ_SHARD_COUNT=`-1`", "not a number"],
            ),
            (
                &[("JOB_COMPLETION_INDEX", "0"), ("EDFJ_SHARD_COUNT", "0")][..],
                &["EDFJ_SHARD_COUNT", "at least 1"],
            ),
        ] {
            let e = resolve(None, env(vars)).unwrap_err();
            for n in needles {
                assert!(e.contains(n), "{vars:?}: `{e}` should name {n}");
            }
        }
    }

    #[test]
    fn flag_beats_slurm_beats_kubernetes() {
        let all = [
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
            ("JOB_COMPLETION_INDEX", "9"),
            ("EDFJ_SHARD_COUNT", "x"),
        ];
        assert_eq!(
            resolve(Some("0/2"), env(&all)).unwrap(),
            (Shard { index: 0, count: 2 }, ShardSource::Flag)
        );
        // The (bad) Kubernetes variables are not read when Slurm's apply.
        assert_eq!(
            resolve(None, env(&all)).unwrap(),
            (Shard { index: 1, count: 3 }, ShardSource::Slurm)
        );
        // An incomplete pair of Slurm variables does not apply; Kubernetes' then do.
        let partial = [
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("JOB_COMPLETION_INDEX", "0"),
            ("EDFJ_SHARD_COUNT", "2"),
        ];
        assert_eq!(
            resolve(None, env(&partial)).unwrap(),
            (Shard { index: 0, count: 2 }, ShardSource::Kubernetes)
        );
        assert!(resolve(Some("2/2"), env(&[]))
            .unwrap_err()
            .contains("--shard"));
    }
}
