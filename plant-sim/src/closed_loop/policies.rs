//! Which policies fly: the scenario's `[policies]` table, the `--tether-policy`,
//! `--satellite-policy`, `--pd-only` and `--policy-dir` flags, and the shipped `policies/`
//! files (those of the checkout around the current folder; outside any checkout, as for an
//! installed binary, the copies built into the binary: [`BUILT_IN`]). `plant-sim simulate`
//! and `sil run` plan the same way, so one scenario flies the same controller in both.
use std::path::{Path, PathBuf};

use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Mode};
use msgs::policy::Role;
use serde_json::{json, Value};

use crate::closed_loop::control::{FixedGain, ReelLaw, SatelliteBase, SatelliteLaw};
use crate::closed_loop::scenario::{PolicySource, Scenario};

mod error;

pub use error::PolicyError;

/// What the command line says about policies (`sil run` and `plant-sim simulate` alike).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PolicyArgs {
    /// Tether policy file the controller starts with (PD + policy, Eq. 12).
    pub tether_policy: Option<PathBuf>,
    /// Satellite policy file the controller starts with.
    pub satellite_policy: Option<PathBuf>,
    /// PD baseline only: no policies (and, in SIL, no swap service).
    pub pd_only: bool,
    /// Folder of the default policies instead of the shipped `policies/`.
    pub policy_dir: Option<PathBuf>,
}

/// A policy the controller starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct StartPolicy {
    pub role: Role,
    /// The file, absolute ([`absolute`]): summary.json, the report and the first printed lines
    /// name it so, and a copied checkout reads apart from the original.
    pub file: PathBuf,
    /// The policy's hash (CRC-32), as `controller policy inspect` prints it.
    pub hash: u32,
    /// `"default"` (the shipped `policies/` file), `"built-in"` (its copy built into the
    /// binary, [`BUILT_IN`]) or the flag that named it.
    pub source: &'static str,
}

/// The policies a run starts with, and why a slot is empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PolicyPlan {
    pub pd_only: bool,
    pub tether: Option<StartPolicy>,
    pub satellite: Option<StartPolicy>,
    /// A fixed extra satellite gain in the satellite slot (the scenario's `[policies]
    /// fixed_gain`; in-process runs only, see [`plan_policies_in_process`]).
    pub fixed_gain: Option<FixedGain>,
    /// A tuned reel law in the tether slot (the scenario's `[policies] reel_law`; in-process
    /// runs only).
    pub reel_law: Option<ReelLaw>,
    /// A scheduled gain or the LQR in the satellite slot (the scenario's `[policies]
    /// scheduled_gain` or `lqr`; in-process runs only).
    pub satellite_law: Option<SatelliteLaw>,
    /// The scheduled gain the satellite policy was trained on, flown under it (the
    /// scenario's `[policies] satellite_base`, checked against the planned satellite policy's
    /// hash; in-process runs only).
    pub satellite_base: Option<SatelliteBase>,
    /// One line per empty slot (a missing default, `--pd-only`, an open-loop scenario).
    pub notes: Vec<String>,
    /// The slots left on PD because their default policy was not found (a checkout's
    /// `policies/` or `--policy-dir` without it): the verdict says so ([`Self::pd_alone`]).
    pub missing_defaults: Vec<Role>,
}

impl PolicyPlan {
    /// The trace's `policy` column at step 0 ([`msgs::policy::pair_hash`]).
    pub fn pair_hash(&self) -> u32 {
        msgs::policy::pair_hash(
            self.tether.as_ref().map(|p| p.hash),
            self.satellite.as_ref().map(|p| p.hash),
        )
    }

    /// `summary.json`'s `policies`.
    pub fn to_json(&self) -> Value {
        let slot = |p: &Option<StartPolicy>| {
            p.as_ref().map_or(Value::Null, |p| {
                json!({"file": p.file.display().to_string(), "hash": format!("{:08x}", p.hash),
                       "source": p.source})
            })
        };
        let mut v = json!({
            "pd_only": self.pd_only,
            "tether": slot(&self.tether),
            "satellite": slot(&self.satellite),
            "trace_policy_at_start": format!("{:08x}", self.pair_hash()),
            "notes": self.notes,
        });
        if let Some(g) = self.fixed_gain {
            v["fixed_gain"] = json!({"kp": g.kp, "kd": g.kd});
        }
        if let Some(r) = self.reel_law {
            v["reel_law"] = json!({"kp": r.kp, "kd": r.kd, "feed_forward": r.feed_forward});
        }
        if let Some(l) = self.satellite_law {
            v[l.key()] = l.to_json();
        }
        if let Some(b) = self.satellite_base {
            v[SatelliteBase::KEY] = b.to_json();
        }
        v
    }

    /// The lines `sil run` and `plant-sim simulate` print first: each start policy's
    /// absolute path, hash and source.
    pub fn start_lines(&self) -> Vec<String> {
        [&self.tether, &self.satellite]
            .into_iter()
            .flatten()
            .map(|p| {
                format!(
                    "{} policy {} hash {:08x} ({})",
                    p.role,
                    p.file.display(),
                    p.hash,
                    p.source
                )
            })
            .collect()
    }

    /// Where a default policy was not found, what flew in its place, for the verdict line:
    /// "PD alone flew the thrusters: no default satellite policy was found". `None` when every
    /// default was found (or none was asked for).
    pub fn pd_alone(&self) -> Option<String> {
        let (levels, roles): (Vec<&str>, Vec<String>) = self
            .missing_defaults
            .iter()
            .map(|r| match r {
                Role::Tether => ("the reels", r.to_string()),
                Role::Satellite => ("the thrusters", r.to_string()),
            })
            .unzip();
        (!levels.is_empty()).then(|| {
            format!(
                "PD alone flew {}: no default {} policy was found",
                levels.join(" and "),
                roles.join(" or ")
            )
        })
    }

    /// One line for the short report: what flew.
    pub fn line(&self) -> String {
        if self.pd_only {
            return "policies: none (--pd-only: the PD baseline)".into();
        }
        let slot = |p: &Option<StartPolicy>, pd: &str| {
            p.as_ref().map_or_else(
                || format!("none ({pd} on PD alone)"),
                |p| format!("{} {:08x} ({})", p.file.display(), p.hash, p.source),
            )
        };
        let satellite = match (self.fixed_gain, self.satellite_law) {
            (Some(g), _) => format!("none, fixed gain {} (scenario [policies])", g.label()),
            (None, Some(l)) => format!("none, {} (scenario [policies])", l.label()),
            (None, None) => match self.satellite_base {
                Some(b) => format!(
                    "{} on the {} (scenario [policies])",
                    slot(&self.satellite, "thrusters"),
                    b.label()
                ),
                None => slot(&self.satellite, "thrusters"),
            },
        };
        let tether = match self.reel_law {
            Some(r) => format!("none, reel law {} (scenario [policies])", r.label()),
            None => slot(&self.tether, "reels"),
        };
        format!("policies: tether {tether}, satellite {satellite}")
    }
}

/// `p` absolute: resolved through links when it exists, else joined to the current folder.
pub fn absolute(p: &Path) -> PathBuf {
    p.canonicalize()
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_path_buf())
}

/// `p` relative to the current folder when it is inside it (as a user would type it).
pub fn shown(p: &Path) -> String {
    let canon = p.canonicalize().ok().or_else(|| {
        let parent = p.parent()?.canonicalize().ok()?;
        Some(parent.join(p.file_name()?))
    });
    let canon = canon.unwrap_or_else(|| p.to_path_buf());
    std::env::current_dir()
        .ok()
        .and_then(|d| d.canonicalize().ok())
        .and_then(|d| canon.strip_prefix(d).ok().map(Path::to_path_buf))
        .unwrap_or(canon)
        .display()
        .to_string()
}

/// The checkout a command stands in: the nearest folder, from `start` upward, that holds a
/// workspace `Cargo.toml` (one with a `[workspace]` table) and a `policies/` folder. The
/// default policies and the default scenario come from it, never from the tree a binary was
/// built from, so a copied checkout flies its own files.
pub fn checkout_root_from(start: &Path) -> Option<PathBuf> {
    msgs::file::workspace_root_from(start, |d| d.join("policies").is_dir())
}

/// [`checkout_root_from`] the current folder (absolute).
pub fn checkout_root() -> Option<PathBuf> {
    let cwd = std::env::current_dir().ok()?;
    checkout_root_from(&cwd.canonicalize().unwrap_or(cwd))
}

/// Why no default file was found outside a checkout, and what to pass instead.
pub fn no_checkout_note(what: &str, pass: &str) -> String {
    let cwd = std::env::current_dir()
        .map(|d| d.display().to_string())
        .unwrap_or_else(|_| "the current folder".into());
    format!(
        "{cwd} is not inside a ttfs checkout (no folder from it upward holds a workspace \
         Cargo.toml and policies/), so there is no default {what}: run from a checkout, or \
         pass {pass}"
    )
}

/// The shipped policies, `policies/NAME` of the tree the binary was built from: what flies by
/// default outside any checkout (an installed `sil`, `plant-sim` or `trainer` run from
/// anywhere). Named by hash as a file is; [`built_in_file`] gives the file the controller
/// process reads.
pub const BUILT_IN: [(&str, &[u8]); 2] = [
    (
        "tether.policy",
        include_bytes!("../../../policies/tether.policy"),
    ),
    (
        "satellite.policy",
        include_bytes!("../../../policies/satellite.policy"),
    ),
];

/// Where [`built_in_file`] writes the built-in policies: `$XDG_CACHE_HOME/ttfs/policies`, else
/// `$HOME/.cache/ttfs/policies`, else the temporary folder's `ttfs-policies`.
pub fn built_in_dir() -> PathBuf {
    let set = |v: &str| {
        std::env::var_os(v)
            .filter(|s| !s.is_empty())
            .map(PathBuf::from)
    };
    set("XDG_CACHE_HOME")
        .or_else(|| set("HOME").map(|h| h.join(".cache")))
        .map(|c| c.join("ttfs/policies"))
        .unwrap_or_else(|| std::env::temp_dir().join("ttfs-policies"))
}

/// The built-in copy of `policies/NAME` ([`BUILT_IN`]) as a file, `STEM-HASH.policy` in
/// [`built_in_dir`] (written once, rewritten when it holds other bytes), and its bytes.
pub fn built_in_file(name: &str) -> Result<(PathBuf, &'static [u8]), String> {
    let (_, bytes) = BUILT_IN
        .iter()
        .find(|(n, _)| *n == name)
        .ok_or_else(|| format!("no built-in policies/{name}"))?;
    let hash = msgs::policy::decode(bytes)
        .map_err(|e| format!("the built-in policies/{name} does not decode: {e}"))?
        .hash();
    let stem = name.strip_suffix(".policy").unwrap_or(name);
    let dir = built_in_dir();
    let file = dir.join(format!("{stem}-{hash:08x}.policy"));
    if std::fs::read(&file).ok().as_deref() != Some(*bytes) {
        std::fs::create_dir_all(&dir)
            .and_then(|()| msgs::file::write_atomic(&file, bytes))
            .map_err(|e| format!("cannot write it to {}: {e}", file.display()))?;
    }
    Ok((file, bytes))
}

/// Where `sil run` and `plant-sim simulate` look for the shipped policy `policies/NAME`: in
/// the checkout around the current folder ([`checkout_root`]); with `--policy-dir DIR`:
/// `DIR/NAME` only. Empty outside a checkout.
pub fn default_policy_candidates(dir: Option<&Path>, name: &str) -> Vec<PathBuf> {
    match dir {
        Some(d) => vec![d.join(name)],
        None => checkout_root()
            .map(|root| root.join("policies").join(name))
            .into_iter()
            .collect(),
    }
}

/// The shipped policy `policies/NAME`, if there is one.
pub fn default_policy(dir: Option<&Path>, name: &str) -> Option<PathBuf> {
    default_policy_candidates(dir, name)
        .into_iter()
        .find(|p| p.is_file())
}

/// The policies a run whose controller is a process starts with ([`plan_policies_in_process`]);
/// a scenario's fixed gain is refused ([`PolicyError::FixedGainInProcessOnly`]): the
/// controller process flies policy files only.
pub fn plan_policies(args: &PolicyArgs, scenario: &Scenario) -> Result<PolicyPlan, PolicyError> {
    let plan = plan_policies_in_process(args, scenario)?;
    if let Some(law) = plan.reel_law {
        return Err(PolicyError::ReelLawInProcessOnly { law });
    }
    if let Some(base) = plan.satellite_base {
        return Err(PolicyError::BaseInProcessOnly { base });
    }
    match (plan.fixed_gain, plan.satellite_law) {
        (Some(gain), _) => Err(PolicyError::FixedGainInProcessOnly { gain }),
        (None, Some(law)) => Err(PolicyError::LawInProcessOnly { law }),
        (None, None) => Ok(plan),
    }
}

/// The policies a run starts with: `--pd-only` none; otherwise each slot from its flag, else
/// from the scenario's `[policies]` table, else (`"default"`) the shipped
/// `policies/tether.policy` / `policies/satellite.policy` of the checkout when it exists (a
/// missing one leaves that level on PD, with a note and in [`PolicyPlan::missing_defaults`];
/// `"none"` leaves it on PD on purpose), or outside any checkout the built-in copy
/// ([`BUILT_IN`]). The scenario's
/// `fixed_gain` takes the satellite slot unless `--satellite-policy` names a file, and its
/// `reel_law` the tether slot unless `--tether-policy` does. Every file
/// is read and verified for its role before anything starts; a bad one is an error naming the
/// file and what to do.
pub fn plan_policies_in_process(
    args: &PolicyArgs,
    scenario: &Scenario,
) -> Result<PolicyPlan, PolicyError> {
    let mut plan = PolicyPlan {
        pd_only: args.pd_only,
        ..PolicyPlan::default()
    };
    if args.pd_only {
        plan.notes
            .push("--pd-only: the PD baseline alone, no policies and no swap service".into());
        return Ok(plan);
    }
    let open_loop = scenario.controller_config().mode == Mode::None;
    let fixed = scenario.policies.fixed_gain;
    let reel = scenario.policies.reel_law;
    let law = scenario.policies.satellite_law;
    for (role, flag, given, in_scenario, name, level) in [
        (
            Role::Tether,
            "--tether-policy",
            &args.tether_policy,
            &scenario.policies.tether,
            "tether.policy",
            "the reels",
        ),
        (
            Role::Satellite,
            "--satellite-policy",
            &args.satellite_policy,
            &scenario.policies.satellite,
            "satellite.policy",
            "the thrusters",
        ),
    ] {
        let given = match (given, in_scenario) {
            (Some(f), _) => Some((f.clone(), flag)),
            (None, PolicySource::File(f)) => Some((f.clone(), "scenario [policies]")),
            (None, PolicySource::None) if role == Role::Satellite && fixed.is_some() => {
                plan.fixed_gain = fixed;
                continue;
            }
            (None, PolicySource::None) if role == Role::Tether && reel.is_some() => {
                plan.reel_law = reel;
                continue;
            }
            (None, PolicySource::None) if role == Role::Satellite && law.is_some() => {
                if let Some(l) = law {
                    // Designed here once, so that a failing design is refused before the run.
                    l.law(&scenario.gains, &scenario.nominal, scenario.dt)
                        .map_err(|error| PolicyError::LawRefused { law: l, error })?;
                }
                plan.satellite_law = law;
                continue;
            }
            (None, PolicySource::None) => {
                plan.notes.push(format!(
                    "no {role} policy: the scenario's [policies] {role} = \"none\", {level} fly \
                     PD alone"
                ));
                continue;
            }
            (None, PolicySource::Default) => None,
        };
        let (file, source) = match given {
            Some(f) => f,
            None if open_loop => {
                plan.notes.push(format!(
                    "no default {role} policy: the scenario flies no controller \
                     (controller = \"none\")"
                ));
                continue;
            }
            None => match default_file(args.policy_dir.as_deref(), role, name)? {
                DefaultPolicy::Found(file, source) => (file, source),
                DefaultPolicy::Missing(looked) => {
                    plan.notes.push(format!(
                        "no {role} policy at {}: {level} fly PD alone (pass {flag} FILE to fly \
                         one)",
                        shown(&looked)
                    ));
                    plan.missing_defaults.push(role);
                    continue;
                }
            },
        };
        let p = start_policy(role, flag, &file, source)?;
        match role {
            Role::Tether => plan.tether = Some(p),
            Role::Satellite => plan.satellite = Some(p),
        }
    }
    if let Some(base) = scenario.policies.satellite_base {
        base.check(plan.satellite.as_ref().map(|p| p.hash))
            .map_err(|error| PolicyError::BaseRefused { base, error })?;
        plan.satellite_base = Some(base);
    }
    Ok(plan)
}

/// Where a level's default policy is.
enum DefaultPolicy {
    /// The file and its source, `"default"` or `"built-in"`.
    Found(PathBuf, &'static str),
    /// Not in the checkout: where it was looked for.
    Missing(PathBuf),
}

/// The default policy `name` of `role`: in `policy_dir`, else in `policies/` of the checkout
/// around the current folder; outside any checkout the copy built into this binary.
fn default_file(
    policy_dir: Option<&Path>,
    role: Role,
    name: &str,
) -> Result<DefaultPolicy, PolicyError> {
    if let Some(p) = default_policy(policy_dir, name) {
        return Ok(DefaultPolicy::Found(absolute(&p), "default"));
    }
    if let Some(looked) = default_policy_candidates(policy_dir, name).first() {
        return Ok(DefaultPolicy::Missing(looked.clone()));
    }
    // Outside any checkout: the copy built into this binary.
    let (file, _) = built_in_file(name).map_err(|error| PolicyError::Unreadable {
        what: format!("the built-in {role} policy"),
        error,
    })?;
    Ok(DefaultPolicy::Found(file, "built-in"))
}

/// The policy `file` for `role`, read and verified for its role; `source` is where it came
/// from (`"default"`, `"built-in"`, the scenario's `[policies]` or `flag`).
fn start_policy(
    role: Role,
    flag: &'static str,
    file: &Path,
    source: &'static str,
) -> Result<StartPolicy, PolicyError> {
    let what = if source == "default" || source == "built-in" {
        format!("the {source} {role} policy {}", shown(file))
    } else {
        format!("{flag} {}", file.display())
    };
    let bytes =
        controller::policy_cli::read_policy_file(file).map_err(|e| PolicyError::Unreadable {
            what: what.clone(),
            error: e.to_string(),
        })?;
    let (_, hash) =
        controller::policy_cli::verify(&bytes, Some(role)).map_err(|e| PolicyError::Invalid {
            what: what.clone(),
            role,
            flag,
            error: e.to_string(),
        })?;
    Ok(StartPolicy {
        role,
        file: absolute(file),
        hash,
        source,
    })
}

impl PolicyPlan {
    /// The controller an in-process run flies: the scenario's control core with the planned
    /// policies loaded, and the planned fixed gain as its extra law.
    pub fn in_process_controller(&self, scenario: &Scenario) -> Result<Controller, PolicyError> {
        let mut core = scenario.controller();
        self.activate(&mut core)?;
        core.set_extra_law(self.extra_law(scenario)?);
        core.set_disturbance_feed_forward(self.satellite_law.and_then(|l| l.feed_forward()));
        self.set_base(&mut core);
        core.set_tether_law(self.tether_law(scenario));
        Ok(core)
    }

    /// Sets the planned satellite base, if any, under `core`'s satellite policy (in place of
    /// the extra law: a plan with a base has none).
    pub fn set_base(&self, core: &mut Controller) {
        if let Some(b) = self.satellite_base {
            core.set_satellite_base(Some(b.law()));
            core.set_disturbance_feed_forward(b.law.feed_forward());
        }
    }

    /// The control core's tether law of the planned reel law, on `scenario`'s nominal model.
    pub fn tether_law(&self, scenario: &Scenario) -> Option<controller::core::law::TetherLaw> {
        self.reel_law.map(|r| r.law(&scenario.nominal))
    }

    /// The control core's extra law of the plan for `scenario`: the fixed gain's, or the
    /// scheduled gain's or the LQR's (designed on the scenario's nominal model); `None`: none.
    pub fn extra_law(
        &self,
        scenario: &Scenario,
    ) -> Result<Option<controller::core::law::ExtraLaw>, PolicyError> {
        if let Some(g) = self.fixed_gain {
            return Ok(Some(g.law()));
        }
        self.satellite_law
            .map(|l| {
                l.law(&scenario.gains, &scenario.nominal, scenario.dt)
                    .map_err(|error| PolicyError::LawRefused { law: l, error })
            })
            .transpose()
    }

    /// Loads the planned policies into `controller` (as `controller run` does with
    /// `--tether-policy` / `--satellite-policy`).
    pub fn activate(&self, controller: &mut Controller) -> Result<(), PolicyError> {
        for p in [&self.tether, &self.satellite].into_iter().flatten() {
            let what = format!("{} {}", p.source, p.file.display());
            let bytes = controller::policy_cli::read_policy_file(&p.file).map_err(|e| {
                PolicyError::Unreadable {
                    what: what.clone(),
                    error: e.to_string(),
                }
            })?;
            let invalid = |e: controller::core::policy::LoadError| PolicyError::Invalid {
                what: what.clone(),
                role: p.role,
                flag: match p.role {
                    Role::Tether => "--tether-policy",
                    Role::Satellite => "--satellite-policy",
                },
                error: e.to_string(),
            };
            let policy = match p.role {
                Role::Tether => {
                    let mut m = TetherMlp::boxed();
                    m.load_bytes(&bytes).map_err(invalid)?;
                    AnyPolicy::Tether(m)
                }
                Role::Satellite => {
                    let mut m = SatelliteMlp::boxed();
                    m.load_bytes(&bytes).map_err(invalid)?;
                    AnyPolicy::Satellite(m)
                }
            };
            controller.activate(policy);
        }
        Ok(())
    }
}
