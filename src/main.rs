fn main() {
    std::process::exit(platoon_cli::main());
}
mod platoon_cli {
    pub fn main() -> i32 { 0 }
}
