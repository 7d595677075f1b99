//! Link-time settings of the `qpath` binary.

fn main() {
    // qpath's own line tables (the only debug info the release profile keeps, for backtraces
    // with file and line) are ~22 MB as written and ~6 MB compressed; the standard library's
    // backtrace reads compressed sections. Linux and GNU-compatible linkers only.
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-link-arg-bins=-Wl,--compress-debug-sections=zlib");
    }
}
