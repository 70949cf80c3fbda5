//! What `sil run` checks before anything starts: the `--swap` files, `--live`, `--remote` and
//! the link's key.
use std::path::PathBuf;

use plant_sim::closed_loop::serve::TimeMode;

use super::{ControllerKind, LaunchError, RunArgs};

/// Checks every `--swap` file before anything starts: it must be readable. Its contents are
/// the controller's to judge while the run flies (a corrupt one is refused there, on the
/// record, with the active policy staying).
pub(super) fn check_swaps(swaps: &[(f64, PathBuf)]) -> Result<(), LaunchError> {
    for (seconds, file) in swaps {
        let bad = |reason: String| LaunchError::BadSwap {
            seconds: *seconds,
            file: file.clone(),
            reason,
        };
        controller::policy_cli::read_policy_file(file).map_err(|e| bad(e.to_string()))?;
    }
    Ok(())
}

/// Checks `--live` and `--live-rate` before anything starts: a loopback address that is
/// free, a positive rate of a lockstep run.
pub(super) fn check_live(args: &RunArgs) -> Result<(), LaunchError> {
    use plant_sim::closed_loop::runlog::live;
    if let Some(r) = args.live_rate {
        if args.mode == TimeMode::Realtime {
            return Err(LaunchError::Live(
                "--live-rate paces a lockstep run; a realtime run already goes at real time: \
                 drop --live-rate"
                    .into(),
            ));
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(LaunchError::Live(format!(
                "--live-rate {r} is not allowed: give a positive factor of real time (1.0: \
                 real time, 10: ten times faster)"
            )));
        }
    }
    if let Some(a) = &args.live {
        let addr = live::parse_addr(a).map_err(LaunchError::Live)?;
        std::net::TcpListener::bind(addr).map_err(|e| {
            LaunchError::Live(format!(
                "--live {a}: cannot listen there ({e}); another run's live view may hold it: \
                 give another port, e.g. --live 127.0.0.1:8766"
            ))
        })?;
    }
    Ok(())
}

/// Checks `--remote` before anything starts: the controller on the other host is a
/// `controller run` (`sil run-controller`), and the endpoint and TLS folder agree.
pub(super) fn check_remote(args: &RunArgs) -> Result<(), LaunchError> {
    let Some(endpoint) = &args.remote else {
        return Ok(());
    };
    if args.controller == ControllerKind::Pil {
        return Err(LaunchError::Remote(
            "--remote runs the controller on another host with `sil run-controller`;              --controller pil is for a controller on this host"
                .into(),
        ));
    }
    if !(endpoint.starts_with("tcp/") || endpoint.starts_with("tls/")) {
        return Err(LaunchError::Remote(format!(
            "--remote {endpoint}: give the endpoint to listen on as tcp/HOST:PORT or              tls/HOST:PORT (e.g. tcp/0.0.0.0:7447)"
        )));
    }
    if endpoint.starts_with("tls/") != args.tls.is_some() {
        return Err(LaunchError::Remote(format!(
            "--remote {endpoint}: a tls/ endpoint takes --tls DIR (from `ttfs-gateway certs`),              a tcp/ one none"
        )));
    }
    check_link_key("--remote", endpoint, args.link_key.is_some(), args.insecure)
}

/// A tcp/ endpoint (`flag`) takes `--link-key FILE` or, asked by name, `--insecure`; a tls/
/// one no `--insecure` (`ttfs-gateway` refuses the same, for a gateway started by hand).
pub(crate) fn check_link_key(
    flag: &str,
    endpoint: &str,
    key: bool,
    insecure: bool,
) -> Result<(), LaunchError> {
    let tls = endpoint.starts_with("tls/");
    if !tls && !key && !insecure {
        return Err(LaunchError::Remote(format!(
            "{flag} {endpoint} is a plain TCP link: give --link-key FILE, the link's secret \
             (`ttfs-gateway link-key --out FILE` writes one; give the same file on the other \
             host), so that only the two gateways can drive the link; or --insecure to let any \
             peer that reaches it send commands"
        )));
    }
    if tls && insecure {
        return Err(LaunchError::Remote(format!(
            "--insecure is for a plain tcp/ link, and {flag} {endpoint} is TLS: drop --insecure"
        )));
    }
    Ok(())
}
