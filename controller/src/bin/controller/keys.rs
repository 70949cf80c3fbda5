//! `controller keys init`: a key pair for signing policies; `controller keys reset-counter`:
//! forget the highest counter a trusted key's slot has accepted.
use std::path::PathBuf;

use controller::keys::{init_keys, reset_counter};
use msgs::policy::{KeyId, Role};

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Writes a new Ed25519 key pair: DIR/policy-signing.key (secret, mode 0600; signs with
    /// `controller policy sign --key`) and DIR/policy-signing.pub (public; a controller
    /// trusts it with `--trust` or the scenario's `[policies] trust`). Refuses to overwrite
    /// either.
    Init {
        /// The folder to write the pair into (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Forgets the highest signature counter accepted for a slot in the counter state of a
    /// trusted key (PUBKEY with the extension `.counters`, which `controller run --trust`
    /// keeps), so a policy signed with a lower counter may fly there again. Each reset is
    /// printed and appended to the state's `.log` file beside it.
    ResetCounter {
        /// The trusted public key whose counter state is reset.
        #[arg(long, value_name = "PUBKEY")]
        trust: PathBuf,
        /// The slot to reset: tether, satellite or all.
        #[arg(long, value_enum)]
        slot: SlotArg,
    },
}

/// `--slot` of `keys reset-counter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SlotArg {
    Tether,
    Satellite,
    All,
}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    match args.command {
        Cmd::Init { out } => {
            let pair = init_keys(&out)?;
            println!(
                "key {}: secret {} (mode 0600, keep it with whoever signs), public {} (give it \
                 to the controller: --trust)",
                KeyId::of(&pair.public),
                pair.secret_file.display(),
                pair.public_file.display()
            );
            Ok(())
        }
        Cmd::ResetCounter { trust, slot } => {
            let slots: &[Role] = match slot {
                SlotArg::Tether => &[Role::Tether],
                SlotArg::Satellite => &[Role::Satellite],
                SlotArg::All => &Role::ALL,
            };
            let r = reset_counter(&trust, slots)?;
            for (role, was) in &r.reset {
                println!(
                    "counter state {}: key {}, {} slot reset from {} to none: a policy signed \
                     with any counter may fly in it again (logged in {})",
                    r.state.display(),
                    r.key,
                    role.name(),
                    was.map_or_else(|| "none".to_string(), |c| c.to_string()),
                    r.log.display()
                );
            }
            Ok(())
        }
    }
}
