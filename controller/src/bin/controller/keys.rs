//! `controller keys init`: a key pair for signing policies.
use std::path::PathBuf;

use controller::keys::init_keys;
use msgs::policy::KeyId;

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
    }
}
