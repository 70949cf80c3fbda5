//! `controller push-policy --prefix P FILE`: swap a policy into a running controller.
use std::path::PathBuf;
use std::time::Duration;

use controller::policy_cli::read_policy_file;
use controller::swap::{push_policy, SwapError};

#[derive(clap::Args)]
pub struct Args {
    /// The run's service prefix (as `sil run` printed it).
    #[arg(long)]
    prefix: String,
    /// How long to wait for the controller's acknowledgement [s].
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    timeout: f64,
    /// The policy file.
    file: PathBuf,
}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    msgs::ipc::quiet_logs();
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        return Err(format!(
            "--timeout {} is not allowed: it must be a positive number of seconds",
            args.timeout
        )
        .into());
    }
    let bytes = read_policy_file(&args.file)?;
    let ack = push_policy(&args.prefix, &bytes, Duration::from_secs_f64(args.timeout))?;
    if ack.is_accepted() {
        println!(
            "{}: accepted, {} policy {:08x} active from step {}",
            args.file.display(),
            ack.role().map_or("?", |r| r.name()),
            ack.hash,
            ack.at_step
        );
        Ok(())
    } else {
        Err(Box::new(SwapError::Rejected {
            reason: format!(
                "{}: rejected at step {}: {}",
                args.file.display(),
                ack.at_step,
                ack.reason()
            ),
        }))
    }
}
