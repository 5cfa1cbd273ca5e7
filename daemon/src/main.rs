//! `servod`: the command-line entry point. All work is in the library.

fn main() -> std::process::ExitCode {
    servod::cli::main()
}
