//! The command line: `profile`, `bench`, `info`, `apply` and `figure`.
//!
//! Parsing is clap's (bad arguments: a message and exit status 2); each command returns
//! `anyhow::Result` and `main` prints `error: {err:#}` once.

pub mod apply;
mod bench;
pub mod figure;
mod info;
mod mesh_bench;
mod profile;
mod render_bench;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

/// Physically based sculpting with Sharp Kelvinlets (de Goes & James 2019).
#[derive(Debug, Parser)]
#[command(name = "kelvin-sculpt", version, about)]
pub struct Cli {
    /// What to do; with none, open the sculpting window.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// A mesh to open in the window (.obj, .gltf, .glb); without one, the built-in Spot.
    pub file: Option<std::path::PathBuf>,
    /// Open the most recent autosaved sculpt that was never exported, without asking.
    #[arg(long, conflicts_with = "file")]
    pub recover: bool,
}

/// The subcommands.
// parsed once per run: the size of the largest, `apply`'s flags, costs nothing
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a kernel's radial coefficients A, B and its profile P = A + B·r² as CSV.
    Profile(profile::ProfileArgs),
    /// Time one full brush pass over a point cloud for every kernel (median of many runs).
    Bench(bench::BenchArgs),
    /// Describe a mesh file: meshes, instances, counts, bounds, attributes, extensions.
    Info(info::InfoArgs),
    /// Apply grabs to a mesh and write the result (headless sculpting).
    Apply(apply::ApplyArgs),
    /// Render brushes side by side under the same grab, coloured by displacement on one
    /// scale (the paper's Figure 11), to a PNG.
    Figure(figure::FigureArgs),
}

/// Exit status for arguments that parse but make no sense (as clap uses for bad syntax).
pub const EXIT_BAD_ARGUMENTS: u8 = 2;

/// An error in the user's arguments (reported with exit status 2, not 1).
#[derive(Debug, thiserror::Error)]
#[error("invalid arguments: {0}")]
pub struct BadArguments(pub String);

/// Parses the process arguments and runs the command.
pub fn main() -> ExitCode {
    let matches = Cli::command().get_matches();
    let mut cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let (Some(Command::Apply(args)), Some(("apply", m))) =
        (&mut cli.command, matches.subcommand())
    {
        args.note_order(m);
    }
    if cli.recover && cli.command.is_some() {
        eprintln!("error: --recover opens the window; it does not go with a subcommand");
        return ExitCode::from(EXIT_BAD_ARGUMENTS);
    }
    let mut stdout = std::io::stdout().lock();
    let result = match cli.command {
        None => window(cli.file, cli.recover),
        Some(command) => match command {
            Command::Profile(args) => profile::run(&args, &mut stdout),
            Command::Bench(args) => bench::run(&args, &mut stdout),
            Command::Info(args) => info::run(&args, &mut stdout),
            Command::Apply(args) => apply::run(&args, &mut stdout),
            Command::Figure(args) => figure::run(&args, &mut stdout),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // the reader went away (`profile … | head`): nothing is wrong, as with any filter
        Err(err) if is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            if err.downcast_ref::<BadArguments>().is_some() {
                ExitCode::from(EXIT_BAD_ARGUMENTS)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Opens the window, with autosave and the start-up recovery question (or, with `recover`,
/// the newest recovery at once).
fn window(file: Option<std::path::PathBuf>, recover: bool) -> anyhow::Result<()> {
    use crate::document::autosave::Config;
    use crate::ui::recovery_prompt::{Recovery, Start};
    let (config, warning) = Config::from_env();
    if let Some(w) = &warning {
        eprintln!("warning: {w}");
    }
    let start = if recover { Start::Newest } else { Start::Ask };
    let dir = config.dir.clone();
    let mut recovery = Recovery::start(config, start);
    if recover && !recovery.is_loading() {
        let where_ = dir.map_or_else(
            || "there is no data folder (HOME is not set)".to_string(),
            |d| format!("no recovery file in {}", d.display()),
        );
        anyhow::bail!("nothing to recover: {where_}");
    }
    if let Some(w) = warning {
        recovery.warn(w);
    }
    crate::ui::app::run(file, recovery)
}

/// Whether `err` comes from writing to a pipe whose reader has closed it.
fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
