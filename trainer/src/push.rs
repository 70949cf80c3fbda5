//! Sending a policy to a running controller the way flight software is updated: through the
//! controller's swap service (`controller push-policy`), reporting its acknowledgement.
use std::path::Path;
use std::process::Command;

/// Pushes `file` to the SIL at `prefix` and prints the controller's answer.
pub fn push(prefix: &str, file: &Path) {
    match Command::new("controller")
        .args(["push-policy", "--prefix", prefix])
        .arg(file)
        .output()
    {
        Ok(o) => {
            let text = String::from_utf8_lossy(&o.stdout);
            let err = String::from_utf8_lossy(&o.stderr);
            if o.status.success() {
                eprintln!("push {}: accepted: {}", file.display(), text.trim());
            } else {
                eprintln!("push {}: rejected ({}): {}{}", file.display(), o.status, text.trim(), err.trim());
            }
        }
        Err(e) => eprintln!(
            "push {}: could not run `controller push-policy` ({e}); is the controller binary on PATH?",
            file.display()
        ),
    }
}
