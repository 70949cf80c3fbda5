//! Starting the two processes: where their binaries are, their command lines, their logs.
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

use controller::setup;
use msgs::folder::run;
use msgs::ipc::clock::monotonic_ns;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::serve::TimeMode;

use super::{LaunchError, PolicyPlan, RunArgs};

pub(super) fn binary(dir: &Path, name: &str) -> Result<PathBuf, LaunchError> {
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        let profile = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        Err(LaunchError::MissingBinary {
            name: name.to_string(),
            path: p,
            release: profile == "release",
        })
    }
}

pub(super) fn bin_dir(args: &RunArgs) -> Result<PathBuf, LaunchError> {
    match &args.bin_dir {
        Some(d) => Ok(d.clone()),
        None => std::env::current_exe()
            .map_err(|e| LaunchError::OwnPath(Some(e)))?
            .parent()
            .map(Path::to_path_buf)
            .ok_or(LaunchError::OwnPath(None)),
    }
}

pub(super) fn fresh_prefix() -> String {
    format!(
        "ttfs-{}-{:x}",
        std::process::id(),
        monotonic_ns() % (1 << 40)
    )
}

pub(super) fn default_out(mode: TimeMode) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let m = match mode {
        TimeMode::Lockstep => "lockstep",
        TimeMode::Realtime => "realtime",
    };
    PathBuf::from("out").join(format!("sil-{m}-{secs}-{}", std::process::id()))
}

pub(super) fn log_file(out: &Path, name: &str) -> Result<File, LaunchError> {
    let p = out.join(name);
    msgs::file::create_nofollow(&p, true).map_err(|e| LaunchError::io("open", p.display(), e))
}

/// Starts `cmd` as one of the run's processes: no stdin, its stdout and stderr to `out/log`
/// (made anew), and ended with sil (`os::die_with_parent`).
pub(super) fn spawn_logged(mut cmd: Command, out: &Path, log: &str) -> Result<Child, LaunchError> {
    let f = log_file(out, log)?;
    let g = f
        .try_clone()
        .map_err(|e| LaunchError::io("open", out.join(log).display(), e))?;
    crate::os::die_with_parent(&mut cmd);
    cmd.stdout(Stdio::from(f))
        .stderr(Stdio::from(g))
        .stdin(Stdio::null())
        .spawn()
        .map_err(|source| LaunchError::Spawn {
            binary: PathBuf::from(cmd.get_program()),
            source,
        })
}

pub(super) fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".to_string(),
    }
}

/// Writes the controller's setup for `scenario` into the run folder ([`run::CONTROLLER_SETUP`]),
/// where it stays as the record of what flew, and returns its path.
pub(super) fn write_setup(scenario: &Scenario, out: &Path) -> Result<PathBuf, LaunchError> {
    let path = out.join(run::CONTROLLER_SETUP);
    scenario
        .controller_setup()
        .write(&path)
        .map_err(|e| LaunchError::Io {
            action: "write the controller's setup",
            path: path.display().to_string(),
            source: match e {
                setup::SetupError::Write { error, .. } => error,
                other => std::io::Error::other(other.to_string()),
            },
        })?;
    Ok(path)
}

/// The controller's command line for `scenario`, its setup written into the run folder
/// ([`write_setup`]).
pub(super) fn controller_args(
    scenario: &Scenario,
    prefix: &str,
    args: &RunArgs,
    plan: &PolicyPlan,
    out: &Path,
) -> Result<Vec<String>, LaunchError> {
    let setup = write_setup(scenario, out)?;
    let mut v = vec![
        "run".to_string(),
        "--prefix".into(),
        prefix.into(),
        "--setup".into(),
        setup.display().to_string(),
    ];
    v.push(format!("--wait={}", args.wait_mode()));
    if args.rt {
        v.push("--rt".into());
    }
    if plan.pd_only {
        v.push("--no-swap".into());
    } else {
        v.push("--swap-record".into());
        v.push(out.join(run::SWAP_RECORD).display().to_string());
        v.push("--policy-store".into());
        v.push(out.join(run::POLICY_STORE).display().to_string());
        if let Some(key) = &scenario.policies.trust {
            v.push("--trust".into());
            v.push(key.display().to_string());
        }
        push_start_policies(&mut v, plan);
    }
    Ok(v)
}

/// What a PIL run cannot do, refused before anything starts: the firmware flies the policies
/// embedded at its build (the bridge checks the run's are those) and has no swap service. It
/// flies every controller setup `controller run` flies: the bridge sends it the run's.
///
/// Returns the firmware ELF, named by its absolute path and SHA-256: `--firmware`, else
/// `TTFS_FIRMWARE_ELF`, else built from firmware/ now (once; a first build takes a while), so
/// that the bridge boots at once.
pub(super) fn check_pil(args: &RunArgs) -> Result<pil::firmware::Identity, LaunchError> {
    if !args.swaps.is_empty() {
        return Err(LaunchError::Pil(
            "--swap needs the controller's swap service, which the firmware has not; run it \
             with --controller sil"
                .into(),
        ));
    }
    // What the bridge will start, before anything starts: a firmware named is checked first
    // (cheap), then QEMU, and only then is the firmware built.
    let given = match &args.firmware {
        Some(p) => match pil::firmware::check_elf(p) {
            Ok(()) => Some((p.clone(), "--firmware".to_string())),
            Err(why) => {
                return Err(LaunchError::Pil(format!(
                    "--firmware {} {why}; pass the ELF `cargo build --release` in firmware/ \
                     writes, or leave --firmware out to have it built",
                    p.display()
                )))
            }
        },
        None if std::env::var_os(pil::firmware::ELF_VAR).is_some() => Some((
            pil::firmware::elf().map_err(|e| LaunchError::Pil(e.to_string()))?,
            pil::firmware::elf_source(),
        )),
        None => None,
    };
    if let Some(why) = pil::target::qemu_missing(Path::new(pil::target::QEMU)) {
        return Err(LaunchError::Pil(why));
    }
    let (elf, source) = match given {
        Some(g) => g,
        None => (
            pil::firmware::elf().map_err(|e| LaunchError::Pil(e.to_string()))?,
            pil::firmware::elf_source(),
        ),
    };
    pil::firmware::Identity::of(&elf, &source).map_err(|e| LaunchError::Pil(e.to_string()))
}

/// `--tether-policy FILE` and `--satellite-policy FILE` for the start policies that `plan` has.
fn push_start_policies(v: &mut Vec<String>, plan: &PolicyPlan) {
    for (flag, p) in [
        ("--tether-policy", &plan.tether),
        ("--satellite-policy", &plan.satellite),
    ] {
        if let Some(p) = p {
            v.push(flag.into());
            v.push(p.file.display().to_string());
        }
    }
}

/// `pil-bridge run`'s command line: the run's prefix, the policies it flies (the bridge checks
/// the firmware holds them) and where pil.json goes.
pub(super) fn bridge_args(
    scenario: &Scenario,
    prefix: &str,
    elf: &Path,
    args: &RunArgs,
    plan: &PolicyPlan,
    out: &Path,
) -> Result<Vec<String>, LaunchError> {
    let mut v = vec![
        "run".to_string(),
        "--prefix".into(),
        prefix.into(),
        "--pil-json".into(),
        out.join(run::PIL).display().to_string(),
    ];
    v.push("--elf".into());
    v.push(elf.display().to_string());
    v.push("--setup".into());
    v.push(write_setup(scenario, out)?.display().to_string());
    v.push(format!("--wait={}", args.wait_mode()));
    if !plan.pd_only {
        push_start_policies(&mut v, plan);
    }
    if let Some(key) = &scenario.policies.trust {
        v.push("--trust".into());
        v.push(key.display().to_string());
    }
    Ok(v)
}

/// `ttfs-gateway plant`'s command line: the run's prefix, the endpoint it listens on, its TLS
/// folder, the link's secret (or `--insecure`), and the run folder for link.json and link.csv.
pub(super) fn gateway_args(
    prefix: &str,
    endpoint: &str,
    args: &RunArgs,
    out: &Path,
) -> Vec<String> {
    let mut v = vec![
        "plant".to_string(),
        "--prefix".into(),
        prefix.into(),
        "--listen".into(),
        endpoint.into(),
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(dir) = &args.tls {
        v.push("--tls".into());
        v.push(dir.display().to_string());
    }
    if let Some(key) = &args.link_key {
        v.push("--link-key".into());
        v.push(key.display().to_string());
    }
    if args.insecure {
        v.push("--insecure".into());
    }
    v
}
