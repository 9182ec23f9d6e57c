fn main() -> std::process::ExitCode {
    probecal::cli::main()
}
