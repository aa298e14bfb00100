//! `moca`: the command line of the runtime (one module per subcommand in [`cli`]).

mod cli;

use moca_runtime::signals;
use std::io::IsTerminal;

fn init_tracing() {
    // dust_dds logs every DDS sample at info: its warnings only, unless RUST_LOG says otherwise.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,dust_dds=warn".into());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .init();
}

fn main() {
    init_tracing();
    let cli = <cli::Cli as clap::Parser>::parse();
    if cli.ends_on_a_closed_pipe() {
        // SAFETY: setting a signal's disposition to its default has no preconditions.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    signals::install_stop_handler();
    if let Err(e) = cli::run(cli) {
        match e.downcast_ref::<cli::Failed>() {
            Some(failed) => {
                eprintln!("{failed}");
                std::process::exit(failed.code);
            }
            None => {
                eprintln!("error: {e:#}");
                std::process::exit(cli::EXIT_ERROR);
            }
        }
    }
}
