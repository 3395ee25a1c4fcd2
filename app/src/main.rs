//! `kelvin-sculpt`: see `kelvin_sculpt::cli` for the commands.

fn main() -> std::process::ExitCode {
    kelvin_sculpt::cli::main()
}
