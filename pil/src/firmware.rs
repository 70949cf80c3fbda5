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

/// The variable that names a firmware ELF built beforehand (CI builds it once).
pub const ELF_VAR: &str = "TTFS_FIRMWARE_ELF";

/// Why there is no firmware ELF to fly. Clone: a failed build is remembered for the process
/// ([`elf`]), so the OS's words are kept as text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FirmwareError {
    /// The current folder cannot be read.
    CurrentDir(String),
    /// The current folder is not inside a checkout.
    NoCheckout(PathBuf),
    /// `TTFS_FIRMWARE_ELF` names no Arm ELF; `build` is where a build would write one.
    BadElfVar {
        path: PathBuf,
        why: ElfCheckError,
        build: String,
    },
    /// The toolchain cannot build for [`TARGET`] ([`target_missing`]'s line).
    TargetMissing(String),
    /// cargo could not be run.
    Cargo { dir: PathBuf, error: String },
    /// `cargo build --release` failed.
    BuildFailed {
        dir: PathBuf,
        status: String,
        stderr: String,
    },
}

impl std::fmt::Display for FirmwareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FirmwareError::CurrentDir(e) => {
                write!(f, "cannot read the current folder to find firmware/: {e}")
            }
            FirmwareError::NoCheckout(cwd) => write!(
                f,
                "{} is not inside a ttfs checkout (no folder from it upward holds a workspace \
                 Cargo.toml and firmware/), so there is no firmware to build: run from a \
                 checkout, or pass --firmware ELF (or set TTFS_FIRMWARE_ELF)",
                cwd.display()
            ),
            FirmwareError::BadElfVar { path, why, build } => write!(
                f,
                "{ELF_VAR}={} {why}; point it at the firmware `cargo build --release` in \
                 firmware/ writes ({build}), or unset it to have the firmware built",
                path.display()
            ),
            FirmwareError::TargetMissing(why) => f.write_str(why),
            FirmwareError::Cargo { dir, error } => write!(
                f,
                "cannot run cargo to build the firmware in {}: {error}",
                dir.display()
            ),
            FirmwareError::BuildFailed {
                dir,
                status,
                stderr,
            } => write!(
                f,
                "`cargo build --release` of the firmware in {} failed ({status}); cargo \
                 said:\n{stderr}",
                dir.display()
            ),
        }
    }
}

impl std::error::Error for FirmwareError {}

/// What a file that should be the firmware ELF is instead ([`check_elf`]; the caller names
/// the file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ElfCheckError {
    Open(String),
    NotAFile,
    Read(String),
    NotElf,
    NotArm { class: u8, data: u8, machine: u16 },
}

impl std::fmt::Display for ElfCheckError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ElfCheckError::Open(e) => write!(f, "cannot be opened ({e})"),
            ElfCheckError::NotAFile => f.write_str("is not a file"),
            ElfCheckError::Read(e) => write!(f, "cannot be read ({e})"),
            ElfCheckError::NotElf => f.write_str("is not an ELF file"),
            ElfCheckError::NotArm {
                class,
                data,
                machine,
            } => write!(
                f,
                "is not a 32-bit little-endian Arm ELF (class {class}, data {data}, machine \
                 {machine}), so not a {TARGET} firmware"
            ),
        }
    }
}

impl std::error::Error for ElfCheckError {}

/// The firmware package folder of the checkout around the current folder, or why there is
/// none and what to pass.
pub fn dir() -> Result<PathBuf, FirmwareError> {
    let cwd = std::env::current_dir().map_err(|e| FirmwareError::CurrentDir(e.to_string()))?;
    let cwd = cwd.canonicalize().unwrap_or(cwd);
    checkout_root_from(&cwd)
        .map(|root| root.join("firmware"))
        .ok_or(FirmwareError::NoCheckout(cwd))
}

/// The target the firmware is built for (firmware/.cargo/config.toml).
pub const TARGET: &str = "thumbv7em-none-eabihf";

/// The ELF `cargo build --release` writes in the firmware folder `dir`.
pub fn built_path(dir: &Path) -> PathBuf {
    dir.join("target")
        .join(TARGET)
        .join("release/ttfs-firmware")
}

/// The firmware ELF: `TTFS_FIRMWARE_ELF` (checked by [`check_elf`]), or [`built_path`] of
/// [`dir`] after building it.
pub fn elf() -> Result<PathBuf, FirmwareError> {
    static BUILT: OnceLock<Result<PathBuf, FirmwareError>> = OnceLock::new();
    if let Some(p) = std::env::var_os(ELF_VAR) {
        let p = PathBuf::from(p);
        let Err(why) = check_elf(&p) else {
            return Ok(p);
        };
        let build = dir().map_or_else(
            |_| "firmware/".to_string(),
            |d| built_path(&d).display().to_string(),
        );
        return Err(FirmwareError::BadElfVar {
            path: p,
            why,
            build,
        });
    }
    BUILT.get_or_init(build).clone()
}

/// ELF's `e_machine` of a 32-bit Arm image.
const EM_ARM: u16 = 40;

/// Checks that `path` is a 32-bit little-endian Arm ELF file, as the firmware is, before QEMU
/// is asked to load it; `Err` says what it is instead (the caller names the file).
pub fn check_elf(path: &Path) -> Result<(), ElfCheckError> {
    use std::io::Read as _;
    let mut head = [0u8; 20];
    let mut f = std::fs::File::open(path).map_err(|e| ElfCheckError::Open(e.to_string()))?;
    if !f.metadata().is_ok_and(|m| m.is_file()) {
        return Err(ElfCheckError::NotAFile);
    }
    let n = f
        .read(&mut head)
        .map_err(|e| ElfCheckError::Read(e.to_string()))?;
    if n < head.len() || head[..4] != *b"\x7fELF" {
        return Err(ElfCheckError::NotElf);
    }
    let machine = u16::from_le_bytes([head[18], head[19]]);
    if head[4] != 1 || head[5] != 1 || machine != EM_ARM {
        return Err(ElfCheckError::NotArm {
            class: head[4],
            data: head[5],
            machine,
        });
    }
    Ok(())
}

/// The `rustc` the firmware build will use: the one beside `$CARGO` (the toolchain running
/// this), else `rustc` on PATH.
fn rustc() -> PathBuf {
    std::env::var_os("CARGO")
        .map(PathBuf::from)
        .map(|c| c.with_file_name("rustc"))
        .filter(|r| r.is_file())
        .unwrap_or_else(|| "rustc".into())
}

/// Why the toolchain that builds the firmware in `dir` cannot, in one line with the command
/// that installs what it lacks: [`TARGET`]'s standard library is not installed. `None` when it
/// is (or when rustc cannot say: the build will).
pub fn target_missing(dir: &Path) -> Option<String> {
    let o = Command::new(rustc())
        .args(["--print", "target-libdir", "--target", TARGET])
        .current_dir(dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .output()
        .ok()
        .filter(|o| o.status.success())?;
    let libdir = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
    if libdir.is_dir() {
        return None;
    }
    let version = Command::new(rustc())
        .arg("--version")
        .current_dir(dir)
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    Some(format!(
        "the {TARGET} target the firmware is built for is not installed for {version} ({} is \
         missing); install it with `rustup target add {TARGET}`",
        libdir.display()
    ))
}

/// What a PIL run on this machine lacks, in one line with the command that installs it:
/// `qemu` ([`crate::target::qemu_missing`]), then, when the firmware is to be built (no
/// `TTFS_FIRMWARE_ELF`), the target ([`target_missing`]). `None`: nothing is missing.
pub fn missing_prerequisite(qemu: &Path) -> Option<String> {
    crate::target::qemu_missing(qemu).or_else(|| {
        if std::env::var_os(ELF_VAR).is_some() {
            return None;
        }
        dir().ok().and_then(|d| target_missing(&d))
    })
}

/// Largest firmware ELF read to name it [bytes]: the part has 1 MiB of flash, an ELF with
/// its debug sections a few MiB.
pub const MAX_ELF_LEN: u64 = 256 << 20;

/// What flies in a PIL run, named as the start policies are: the firmware ELF's absolute path,
/// the SHA-256 of its bytes, and where it came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Absolute, through links.
    pub file: PathBuf,
    /// SHA-256 of the file, 64 lower-case hex digits (as `sha256sum` prints it).
    pub sha256: String,
    /// `--firmware`, `TTFS_FIRMWARE_ELF`, or `built in <firmware folder>`.
    pub source: String,
}

/// Why a firmware ELF cannot be named ([`Identity::of`]).
#[derive(Debug)]
pub enum IdentityError {
    Read(msgs::file::ReadError),
    Resolve {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for IdentityError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IdentityError::Read(e) => write!(f, "cannot read the firmware ELF: {e}"),
            IdentityError::Resolve { path, source } => write!(
                f,
                "cannot resolve the firmware ELF {}: {source}",
                path.display()
            ),
        }
    }
}

impl std::error::Error for IdentityError {}

impl Identity {
    /// Reads `path` (bounded, [`MAX_ELF_LEN`]) and names it; `source` says where it came from.
    pub fn of(path: &Path, source: &str) -> Result<Identity, IdentityError> {
        use sha2::Digest as _;
        let bytes = msgs::file::read_bounded(path, MAX_ELF_LEN).map_err(IdentityError::Read)?;
        let digest = sha2::Sha256::digest(&bytes);
        let sha256 = digest.iter().fold(String::with_capacity(64), |mut s, b| {
            use std::fmt::Write as _;
            let _ = write!(s, "{b:02x}");
            s
        });
        let file = path
            .canonicalize()
            .map_err(|source| IdentityError::Resolve {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Identity {
            file,
            sha256,
            source: source.to_string(),
        })
    }

    /// The line `sil run` prints first, beside the start policies'.
    pub fn line(&self) -> String {
        format!(
            "firmware {} sha256 {} ({})",
            self.file.display(),
            self.sha256,
            self.source
        )
    }
}

/// Where [`elf`] takes the firmware from, as [`Identity::source`] says it.
pub fn elf_source() -> String {
    if std::env::var_os(ELF_VAR).is_some() {
        ELF_VAR.to_string()
    } else {
        dir().map_or_else(
            |_| "built in firmware/".to_string(),
            |d| format!("built in {}", d.display()),
        )
    }
}

fn build() -> Result<PathBuf, FirmwareError> {
    let dir = dir()?;
    if let Some(why) = target_missing(&dir) {
        return Err(FirmwareError::TargetMissing(why));
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    // cargo's own output, shown whole when the build fails.
    let o = Command::new(cargo)
        .args(["build", "--release"])
        .current_dir(&dir)
        .env("CARGO_TARGET_DIR", dir.join("target"))
        .env("CARGO_TERM_COLOR", "never")
        // The host build's flags (x86-64-v3) are not the target's.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .output()
        .map_err(|e| FirmwareError::Cargo {
            dir: dir.clone(),
            error: e.to_string(),
        })?;
    if !o.status.success() {
        return Err(FirmwareError::BuildFailed {
            dir,
            status: o.status.to_string(),
            stderr: String::from_utf8_lossy(&o.stderr).trim_end().to_string(),
        });
    }
    Ok(built_path(&dir))
}

#[cfg(test)]
mod tests {
    use super::{checkout_root_from, Identity};

    #[test]
    fn a_firmware_is_named_by_its_absolute_path_and_sha256() {
        let d = std::env::temp_dir().join(format!("pil-identity-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("fw.elf"), b"abc").unwrap();
        let id = Identity::of(&d.join("sub/../fw.elf"), "--firmware").unwrap();
        assert_eq!(id.file, d.canonicalize().unwrap().join("fw.elf"));
        // SHA-256("abc"), FIPS 180-2 appendix B.1.
        assert_eq!(
            id.sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            id.line(),
            format!(
                "firmware {} sha256 {} (--firmware)",
                id.file.display(),
                id.sha256
            )
        );
        assert!(Identity::of(&d.join("missing.elf"), "x").is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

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
