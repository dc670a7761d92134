//! `edfj-mc merge`: combine shard outputs into the output of the whole campaign.

use crate::campaign::merge::merge;
use crate::cli::args::MergeArgs;
use crate::cli::error::CliError;

/// Runs the command.
pub fn run(a: MergeArgs) -> Result<(), CliError> {
    let report = merge(&a.shards, &a.out, a.force)?;
    println!(
        "merged {} shards: {} plants",
        a.shards.len(),
        report.plants.len()
    );
    super::run::print_headline(&report.aggregated);
    println!("wrote {}", report.out.display());
    Ok(())
}
