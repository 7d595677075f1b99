//! The Python package's pytest suite (`crates/python/tests`), run from `cargo test`: builds the
//! wheel with maturin into a venv under the target directory and runs pytest against it, with
//! the `qpath` binary for the CLI comparisons. Skipped, with a message, only when `python3` is
//! missing; a failed install or test fails this test.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"))
}

fn run(command: &mut Command, what: &str) {
    let output = command.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{what} failed:\n{text}");
    println!("{text}");
}

fn with_venv_bin(venv: &Path) -> std::ffi::OsString {
    let mut dirs = vec![venv.join("bin")];
    dirs.extend(std::env::split_paths(
        &std::env::var_os("PATH").unwrap_or_default(),
    ));
    std::env::join_paths(dirs).expect("PATH entries join")
}

/// A venv under the target directory with the package installed from this checkout.
fn venv(work: &Path) -> PathBuf {
    let venv = work.join("python-venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        run(
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
            "python3 -m venv",
        );
    }
    let requirements = root().join("crates/python/requirements-dev.txt");
    let pip = |args: &[&str]| {
        let mut command = Command::new(&python);
        command
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .args(args);
        command
    };
    run(
        pip(&["-r"]).arg(&requirements),
        "pip install -r crates/python/requirements-dev.txt",
    );
    // Its own target folder: the outer cargo still holds the lock on this one.
    run(
        pip(&["--no-build-isolation", "--force-reinstall", "--no-deps"])
            .arg(root().join("crates/python"))
            .env("CARGO_TARGET_DIR", work.join("python-target"))
            // The build backend runs the venv's `maturin` executable.
            .env("PATH", with_venv_bin(&venv)),
        "pip install ./crates/python",
    );
    python
}

#[test]
fn pytest_suite_passes() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("skipping the Python package tests: python3 is not installed");
        return;
    }
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let python = venv(&work);
    run(
        Command::new(&python)
            .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
            .arg(root().join("crates/python/tests"))
            .env("QPATH_BIN", env!("CARGO_BIN_EXE_qpath"))
            .env("QPATH_ROOT", root()),
        "pytest crates/python/tests",
    );
}
