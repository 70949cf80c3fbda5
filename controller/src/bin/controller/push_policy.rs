//! `controller push-policy --prefix P FILE`: swap a policy into a running controller.
use std::path::PathBuf;
use std::time::Duration;

use controller::policy_cli::read_policy_file;
use controller::swap::client::push_policy;
use controller::swap::SwapError;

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
    let timeout = Duration::try_from_secs_f64(args.timeout)
        .ok()
        .filter(|d| !d.is_zero() && d.as_secs() <= 3_600)
        .ok_or_else(|| {
            format!(
                "--timeout {} is not allowed: it must be a positive number of seconds, at most \
                 3600",
                shown(args.timeout)
            )
        })?;
    let bytes = read_policy_file(&args.file)?;
    let ack = push_policy(&args.prefix, &bytes, timeout)?;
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

/// A number as a user typed it, or in exponent form when it is huge.
fn shown(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}
