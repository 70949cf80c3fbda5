//! `cargo xtask test [ARGS]` (the alias in .cargo/config.toml): the README's test command.
//!
//! 1. Installs the targets rust-toolchain.toml names that the toolchain lacks (rustup installs
//!    them with a toolchain it installs, not into one already there).
//! 2. Runs the workspace's tests with `--release --no-fail-fast ARGS` (without `--workspace`
//!    when ARGS name packages: `cargo xtask test -p pil`), the output passed through unchanged:
//!    with cargo-nextest when it is installed (`cargo nextest run`: every test its own process,
//!    the test binaries side by side, `.config/nextest.toml`), then `cargo test --doc` for the
//!    doctests, which nextest does not run; else, and when ARGS hold arguments for the test
//!    harness (after `--`), `cargo test`. The first line says which.
//! 3. Lists the test groups that did not run on this machine and why (xtask's [`skip`]
//!    records), and exits non-zero if any test failed.
//!
//! [`skip`]: xtask::skip
use std::path::Path;
use std::process::{Command, ExitCode};

const USAGE: &str = "usage: cargo xtask test [ARGS...]  (runs `cargo nextest run --workspace \
                     --release --no-fail-fast ARGS...` and the doctests when cargo-nextest is \
                     installed, else `cargo test --workspace --release --no-fail-fast ARGS...`, \
                     then lists the tests that did not run here; with -p CRATE only those \
                     packages; arguments after `--` go to the test harness, under cargo test)";

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("test") => test(args.collect()),
        Some("-h" | "--help") => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        other => {
            eprintln!(
                "xtask: {} is not a task; {USAGE}",
                other.map_or("nothing".to_string(), |o| format!("`{o}`"))
            );
            ExitCode::from(2)
        }
    }
}

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The cargo that runs the tests, in the environment the user's own `cargo test` would have.
///
/// `cargo xtask` is `cargo run`, which sets xtask's package variables (`CARGO_PKG_NAME`,
/// `CARGO_MANIFEST_DIR`, ...) for it. Build scripts that track those variables
/// (`cargo:rerun-if-env-changed`, ring's among them) would see them change against a plain
/// `cargo build` and rebuild, with everything above them (rustls, zenoh, the gateway): minutes
/// on every switch between the two. So they are removed for the child cargo.
fn cargo() -> Command {
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    for (key, _) in std::env::vars_os() {
        let Some(key) = key.to_str() else { continue };
        if is_set_by_cargo_run(key) {
            cmd.env_remove(key);
        }
    }
    cmd
}

/// The variables `cargo run` sets for the binary it runs, beside the ones every cargo child
/// gets (`CARGO`, and the dynamic library path, which no build script here tracks).
fn is_set_by_cargo_run(key: &str) -> bool {
    key.starts_with("CARGO_PKG_")
        || key.starts_with("CARGO_MANIFEST_")
        || matches!(
            key,
            "CARGO_CRATE_NAME" | "CARGO_BIN_NAME" | "CARGO_PRIMARY_PACKAGE"
        )
}

fn test(args: Vec<String>) -> ExitCode {
    install_missing_targets();
    let Some(skips) = xtask::skips_dir() else {
        eprintln!(
            "xtask: cannot find the target folder above {:?} (no CACHEDIR.TAG): the skipped \
             tests cannot be listed",
            std::env::current_exe().ok()
        );
        return ExitCode::from(2);
    };
    let _ = std::fs::remove_dir_all(&skips);
    // `-p CRATE` narrows the run to those packages (cargo refuses it beside --workspace).
    let (packages, rest) = split_packages(&args);
    let selection = |sub: &[&str], packages: &[String]| {
        let mut argv: Vec<String> = sub.iter().map(|a| a.to_string()).collect();
        if args == rest {
            argv.push("--workspace".into());
        }
        for p in packages {
            argv.extend(["--package".into(), p.clone()]);
        }
        argv.extend(["--release".into(), "--no-fail-fast".into()]);
        argv.extend(rest.iter().cloned());
        argv
    };
    let mut runs = Vec::new();
    match runner(&args) {
        Runner::Nextest(version) => {
            eprintln!(
                "xtask: running the tests with {version} (`cargo nextest run`), then the \
                 doctests with `cargo test --doc`"
            );
            runs.push(selection(&["nextest", "run"], &packages));
            // `cargo test --doc -p CRATE` refuses a package without a library.
            let libraries = with_doctests(&packages);
            if args != rest && libraries.is_empty() {
                eprintln!("xtask: no doctests: none of {packages:?} has a library with doctests");
            } else {
                runs.push(selection(&["test", "--doc"], &libraries));
            }
        }
        Runner::CargoTest(why) => {
            eprintln!("xtask: running the tests with `cargo test`: {why}");
            runs.push(selection(&["test"], &packages));
        }
    }
    // Each command that failed, with its exit code.
    let mut failed: Vec<(String, u8)> = Vec::new();
    for argv in runs {
        let line = format!("cargo {}", argv.join(" "));
        eprintln!("xtask: {line}");
        match cargo().args(&argv).current_dir(root()).status() {
            Ok(s) if s.success() => {}
            Ok(s) => {
                failed.push((line, s.code().map_or(1, |c| c.clamp(1, 255) as u8)));
            }
            Err(e) => {
                eprintln!("xtask: cannot run cargo: {e}");
                return ExitCode::from(2);
            }
        }
    }
    let skipped = xtask::read_skips(&skips);
    let lines = xtask::summary(&skipped);
    if lines.is_empty() {
        eprintln!("\nxtask: every test ran (none was skipped for want of a prerequisite)");
    } else if skipped.iter().any(|s| s.required) {
        eprintln!(
            "\nxtask: {} test(s) lack a prerequisite on this machine, which fails them here:",
            skipped.len()
        );
    } else {
        eprintln!(
            "\nxtask: {} test(s) did not run on this machine; a pass says nothing of them \
             ({}=1 makes each a failure):",
            skipped.len(),
            xtask::REQUIRE_ALL
        );
    }
    for l in lines {
        eprintln!("{l}");
    }
    for (line, code) in &failed {
        eprintln!("xtask: `{line}` failed (exit code {code}); the failures are above");
    }
    match failed.first() {
        None => {
            eprintln!("xtask: the tests passed");
            ExitCode::SUCCESS
        }
        Some((_, code)) => ExitCode::from(*code),
    }
}

/// The packages `-p`/`--package` name in `args` (before `--`), and the other arguments.
fn split_packages(args: &[String]) -> (Vec<String>, Vec<String>) {
    let (mut packages, mut rest) = (Vec::new(), Vec::new());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--" {
            rest.push(a.clone());
            rest.extend(it.by_ref().cloned());
            break;
        }
        match a.as_str() {
            "-p" | "--package" => packages.extend(it.next().cloned()),
            _ if a.starts_with("--package=") => packages.push(a["--package=".len()..].into()),
            _ if a.starts_with("-p") => packages.push(a[2..].into()),
            _ => rest.push(a.clone()),
        }
    }
    (packages, rest)
}

/// Of `packages`, those with a library whose doctests run (`cargo metadata`); all of them
/// when the metadata cannot be read (cargo test then says what is wrong).
fn with_doctests(packages: &[String]) -> Vec<String> {
    let metadata = cargo()
        .args(["metadata", "--no-deps", "--format-version", "1"])
        .current_dir(root())
        .output();
    let Some(meta) = metadata
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok())
    else {
        return packages.to_vec();
    };
    let has_doctests = |name: &str| {
        meta["packages"].as_array().into_iter().flatten().any(|p| {
            p["name"] == name
                && p["targets"].as_array().into_iter().flatten().any(|t| {
                    t["doctest"] == true
                        && t["kind"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .any(|k| k == "lib" || k == "rlib" || k == "proc-macro")
                })
        })
    };
    packages
        .iter()
        .filter(|p| has_doctests(p))
        .cloned()
        .collect()
}

/// What runs the tests.
enum Runner {
    /// cargo-nextest, with the version line it prints.
    Nextest(String),
    /// `cargo test`, and why not cargo-nextest.
    CargoTest(&'static str),
}

/// cargo-nextest when it is installed and `args` hold no arguments for the test harness (after
/// `--`: libtest's, which nextest takes in its own words), else `cargo test`.
fn runner(args: &[String]) -> Runner {
    if args.iter().any(|a| a == "--") {
        return Runner::CargoTest(
            "the arguments after `--` are for the test harness, which cargo test passes on",
        );
    }
    match cargo()
        .args(["nextest", "--version"])
        .current_dir(root())
        .output()
    {
        Ok(o) if o.status.success() => Runner::Nextest(
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .next()
                .unwrap_or("cargo-nextest")
                .trim()
                .to_string(),
        ),
        _ => Runner::CargoTest(
            "cargo-nextest is not installed (with it, the test binaries run side by side: \
             `cargo install cargo-nextest --locked`)",
        ),
    }
}

/// The targets rust-toolchain.toml names.
fn toolchain_targets() -> Vec<String> {
    let file = root().join("rust-toolchain.toml");
    let Ok(text) = std::fs::read_to_string(&file) else {
        return Vec::new();
    };
    let table: toml::Table = match toml::from_str(&text) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("xtask: {} cannot be read: {e}", file.display());
            return Vec::new();
        }
    };
    table
        .get("toolchain")
        .and_then(|t| t.get("targets"))
        .and_then(toml::Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(toml::Value::as_str)
                .map(String::from)
                .collect()
        })
        .unwrap_or_default()
}

/// The target's standard library folder when the active toolchain lacks it, else None (also
/// when rustc cannot say: the build will).
fn missing_target(target: &str) -> Option<String> {
    let o = Command::new("rustc")
        .args(["--print", "target-libdir", "--target", target])
        .current_dir(root())
        .output()
        .ok()
        .filter(|o| o.status.success())?;
    let libdir = String::from_utf8_lossy(&o.stdout).trim().to_string();
    (!Path::new(&libdir).is_dir()).then_some(libdir)
}

fn install_missing_targets() {
    for target in toolchain_targets() {
        let Some(libdir) = missing_target(&target) else {
            continue;
        };
        eprintln!(
            "xtask: rust-toolchain.toml names the target {target}, which this toolchain lacks \
             ({libdir} is missing); installing it: rustup target add {target}"
        );
        match Command::new("rustup")
            .args(["target", "add", &target])
            .current_dir(root())
            .status()
        {
            Ok(s) if s.success() => {}
            Ok(s) => eprintln!(
                "xtask: `rustup target add {target}` failed ({s}); the tests that need it will \
                 say so"
            ),
            Err(e) => eprintln!(
                "xtask: rustup cannot run ({e}), so {target} cannot be installed; the tests that \
                 need it will say so"
            ),
        }
    }
}
