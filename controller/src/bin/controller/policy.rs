//! `controller policy inspect | verify | init`: policy files on the host.
use std::path::PathBuf;

use controller::policy_cli::{describe, init_policy, read_policy_file, verify, InitOptions};
use msgs::policy::{self, Activation, Role};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Prints a policy file's header (role, layers, bounds, provenance, hash).
    Inspect {
        /// The policy file.
        file: PathBuf,
    },
    /// Checks everything (format, CRC, shapes, finite weights, bounds, behaviour); exits
    /// non-zero with the reason if the controller would refuse the file.
    Verify {
        /// The policy file.
        file: PathBuf,
        /// Also require this role.
        #[arg(long, value_enum)]
        role: Option<RoleArg>,
    },
    /// Signs a policy file with a secret key (`controller keys init`): the signature covers
    /// the file, its role and a counter, so a controller with the public key (`--trust`)
    /// flies it, and never an older one again. Writes FILE in place, or --out.
    Sign {
        /// The secret key file (`policy-signing.key`).
        #[arg(long, value_name = "KEY")]
        key: PathBuf,
        /// The policy file (unsigned or signed; a signed one is signed anew).
        file: PathBuf,
        /// The signature's counter (>= 1). By default one above the counter of FILE and of
        /// --out, when they are signed, else 1.
        #[arg(long, value_name = "N")]
        counter: Option<u64>,
        /// Where to write the signed file (default: FILE itself).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Writes a valid, seeded random policy with small outputs (tests, benchmarks, first runs).
    Init {
        /// `tether` (18 -> ... -> 3) or `satellite` (36 -> ... -> 6).
        #[arg(long, value_enum)]
        role: RoleArg,
        /// Hidden layer widths.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "256,256",
            value_name = "W1,W2,.."
        )]
        hidden: Vec<usize>,
        /// Seed of the weights.
        #[arg(long)]
        seed: u64,
        /// Hidden activation.
        #[arg(long, value_enum, default_value_t = ActivationArg::Relu)]
        activation: ActivationArg,
        /// Horizon the observation bounds cover [s] (the scenario's duration).
        #[arg(long, default_value_t = 100.0, value_name = "SECONDS")]
        t_f: f64,
        /// Where to write the file.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
}

/// A policy's slot on the command line (`--help` lists the choices; nothing else parses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RoleArg {
    Tether,
    Satellite,
}

impl From<RoleArg> for Role {
    fn from(r: RoleArg) -> Role {
        match r {
            RoleArg::Tether => Role::Tether,
            RoleArg::Satellite => Role::Satellite,
        }
    }
}

/// The hidden activation of `policy init`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ActivationArg {
    Relu,
    Tanh,
}

impl From<ActivationArg> for Activation {
    fn from(a: ActivationArg) -> Activation {
        match a {
            ActivationArg::Relu => Activation::Relu,
            ActivationArg::Tanh => Activation::Tanh,
        }
    }
}

/// `policy verify` rejects the file: the verdict, not a failure to judge it (exit 1).
#[derive(Debug)]
pub struct Refused(String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    match args.command {
        Cmd::Inspect { file } => {
            let bytes = read_policy_file(&file)?;
            let v = policy::decode(&bytes).map_err(|e| format!("{}: {e}", file.display()))?;
            print!(
                "file            {}\n{}",
                file.display(),
                describe(&v, bytes.len())
            );
            Ok(())
        }
        Cmd::Verify { file, role: r } => {
            let bytes = read_policy_file(&file)?;
            let (r, hash) = verify(&bytes, r.map(Role::from))
                .map_err(|e| Refused(format!("{}: {e}", file.display())))?;
            println!("{}: ok, {r} policy {hash:08x}", file.display());
            Ok(())
        }
        Cmd::Sign {
            key,
            file,
            counter,
            out,
        } => {
            let bytes = read_policy_file(&file)?;
            let out = out.unwrap_or_else(|| file.clone());
            let previous = [controller::keys::signed_counter(&out)];
            let (signed, s) = controller::keys::sign_file(&bytes, &key, counter, &previous)
                .map_err(|e| format!("{}: {e}", file.display()))?;
            msgs::file::write_atomic(&out, &signed)
                .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
            println!(
                "{}: {} policy {:08x}, signed by key {} for the {} slot, counter {}",
                out.display(),
                s.role,
                s.hash,
                s.signer,
                s.role,
                s.counter
            );
            Ok(())
        }
        Cmd::Init {
            role: r,
            hidden,
            seed,
            activation,
            t_f,
            out,
        } => {
            let mut o = InitOptions::new(r.into(), seed);
            o.hidden = hidden;
            o.t_f = t_f;
            o.activation = activation.into();
            let bytes = init_policy(&o)?;
            std::fs::write(&out, &bytes)
                .map_err(|e| format!("cannot write {}: {e}", out.display()))?;
            let v = policy::decode(&bytes)?;
            println!(
                "{}: {} policy {:08x}, {} parameters, seed {seed}",
                out.display(),
                v.role(),
                v.hash(),
                v.param_count()
            );
            Ok(())
        }
    }
}
