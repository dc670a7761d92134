//! The command-line interface: flags ([`args`]), one module per command ([`commands`]), and
//! the error type that maps failures to exit codes ([`error`]: 0 success, 1 run failed, 2 bad
//! input).

pub mod args;
pub mod commands;
pub mod error;

pub use error::{io_err, CliError};

/// Runs a parsed command line.
pub fn run(cli: args::Cli) -> Result<(), CliError> {
    match cli.command {
        args::Command::Simulate(a) => commands::simulate::run(a),
        args::Command::Run(a) => commands::run::run(a),
        args::Command::Sensitivity(a) => commands::sensitivity::run(a),
        args::Command::Merge(a) => commands::merge::run(a),
        args::Command::Replay(a) => commands::replay::run(a),
        args::Command::Worst(a) => commands::worst::run(a),
        args::Command::Margin(a) => commands::margin::run(a),
        args::Command::Validate(a) => commands::validate::run(a),
        args::Command::Bench(a) => commands::bench::run(a),
        args::Command::GpuKernel(a) => {
            crate::backend::gpu::check_lanes(a.gpu_lanes)
                .map_err(|e| CliError::BadInput(e.to_string()))?;
            if a.windows > crate::backend::gpu::pack::MAX_DIST {
                return Err(CliError::BadInput(format!(
                    "--windows: at most {}",
                    crate::backend::gpu::pack::MAX_DIST
                )));
            }
            print!(
                "{}",
                crate::backend::gpu::kernel::shader_source(crate::backend::gpu::codegen::Variant {
                    lanes: a.gpu_lanes,
                    n_dist: a.windows,
                    traced: a.traced,
                    flush: a.flush,
                })
            );
            Ok(())
        }
    }
}
