//! `edfj-mc`: parse the command line, run the command, map errors to exit codes
//! (0 success, 1 run failed, 2 bad input).

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Mesa's Vulkan drivers load the Wayland client library, which prints "error:
    // XDG_RUNTIME_DIR is invalid or not set" on headless machines. edfj-mc never opens a
    // window; give it a directory so that message does not read as one of ours. This runs
    // before any other thread exists.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let cli = edfj_mc::cli::args::Cli::parse();
    match edfj_mc::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let code = e.exit_code();
            // Each error's message already carries its cause (key path and reason, or path
            // and I/O error), so only the top level is printed.
            let err = anyhow::Error::new(e);
            eprintln!("edfj-mc: error: {err}");
            std::process::ExitCode::from(code as u8)
        }
    }
}
