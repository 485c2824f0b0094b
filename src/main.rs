//! `drape`: check, compile and run garment-flattening strategies on Baxter.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
