//! Where the firmware ELF comes from: `--firmware` or `TTFS_FIRMWARE_ELF` when set (CI builds
//! it once), else a `cargo build --release` in `firmware/` of the checkout around the current
//! folder (its own workspace and target dir), done at most once per process and a no-op when
//! nothing changed. Never from the tree this binary was built from: a copied checkout flies
//! its own firmware.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The checkout a command stands in: the nearest folder, from `start` upward, holding a
/// workspace `Cargo.toml` (with a `[workspace]` table) and `firmware/Cargo.toml`.
pub fn checkout_root_from(start: &Path) -> Option<PathBuf> {
    msgs::file::workspace_root_from(start, |d| d.join("firmware/Cargo.toml").is_file())
}

/// The firmware package folder of the checkout around the current folder, or why there is
/// none and what to pass.
pub fn dir() -> Result<PathBuf, String> {
    let cwd = std::env::current_dir()
        .map_err(|e| format!("cannot read the current folder to find firmware/: {e}"))?;
    let cwd = cwd.canonicalize().unwrap_or(cwd);
    checkout_root_from(&cwd)
        .map(|root| root.join("firmware"))
        .ok_or_else(|| {
            format!(
                "{} is not inside a ttfs checkout (no folder from it upward holds a workspace \
                 Cargo.toml and firmware/), so there is no firmware to build: run from a \
                 checkout, or pass --firmware ELF (or set TTFS_FIRMWARE_ELF)",
                cwd.display()
            )
        })
}

/// The ELF `cargo build --release` writes in the firmware folder `dir`.
pub fn built_path(dir: &Path) -> PathBuf {
    dir.join("target/thumbv7em-none-eabihf/release/ttfs-firmware")
}

/// The firmware ELF: `TTFS_FIRMWARE_ELF`, or [`built_path`] of [`dir`] after building it.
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
    let dir = dir()?;
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "--quiet"])
        .current_dir(&dir)
        .env("CARGO_TARGET_DIR", dir.join("target"))
        // The host build's flags (x86-64-v3) are not the target's.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .map_err(|e| format!("cannot run cargo to build the firmware: {e}"))?;
    if !status.success() {
        return Err(format!(
            "building the firmware failed ({status}); run `cargo build --release` in {}",
            dir.display()
        ));
    }
    Ok(built_path(&dir))
}

#[cfg(test)]
mod tests {
    use super::checkout_root_from;

    #[test]
    fn the_checkout_is_the_nearest_workspace_with_firmware_above_the_folder() {
        let d = std::env::temp_dir().join(format!("pil-checkout-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let deep = d.join("firmware/src");
        std::fs::create_dir_all(&deep).unwrap();
        // firmware/ is a workspace of its own: it is not the checkout.
        std::fs::write(d.join("firmware/Cargo.toml"), "[package]\n\n[workspace]\n").unwrap();
        assert_eq!(checkout_root_from(&deep), None);
        std::fs::write(d.join("Cargo.toml"), "[package]\nname = \"x\"\n").unwrap();
        assert_eq!(
            checkout_root_from(&deep),
            None,
            "a package is not a workspace"
        );
        std::fs::write(d.join("Cargo.toml"), "[workspace]\nmembers = []\n").unwrap();
        assert_eq!(checkout_root_from(&deep), Some(d.clone()));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
