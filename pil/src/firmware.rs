//! Where the firmware ELF comes from: `TTFS_FIRMWARE_ELF` when set (CI builds it once), else
//! a `cargo build --release` in `firmware/` (its own workspace and target dir), done at most
//! once per process and a no-op when nothing changed.
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The firmware package folder in this source tree.
pub fn dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../firmware"))
}

/// The ELF `cargo build --release` writes in [`dir`].
pub fn built_path() -> PathBuf {
    dir().join("target/thumbv7em-none-eabihf/release/ttfs-firmware")
}

/// The firmware ELF: `TTFS_FIRMWARE_ELF`, or [`built_path`] after building it.
pub fn elf() -> Result<PathBuf, String> {
    static BUILT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    if let Some(p) = std::env::var_os("TTFS_FIRMWARE_ELF") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!(
                "TTFS_FIRMWARE_ELF={} is not a file; build it with `cargo build --release` in \
                 firmware/ or unset it",
                p.display()
            ))
        };
    }
    BUILT.get_or_init(build).clone()
}

fn build() -> Result<PathBuf, String> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--quiet"])
        .current_dir(dir())
        .env("CARGO_TARGET_DIR", dir().join("target"))
        // The host build's flags (x86-64-v3) are not the target's.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .map_err(|e| format!("cannot run cargo to build the firmware: {e}"))?;
    if !status.success() {
        return Err(format!(
            "building the firmware failed ({status}); run `cargo build --release` in {}",
            dir().display()
        ));
    }
    Ok(built_path())
}
