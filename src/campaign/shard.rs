//! Shards: plant ranges of a campaign split across processes or cluster jobs
//! (campaign.md: shard s of S covers plants [⌊sN/S⌋, ⌊(s+1)N/S⌋)).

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
}
