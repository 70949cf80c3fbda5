//! `ttfs-gateway`: one side of a run across two hosts (see the crate's documentation).
use clap::{Parser, Subcommand};
use ttfs_gateway::{auth, certs, controller_side, plant_side, StopFlag};

#[derive(Parser)]
#[command(
    name = "ttfs-gateway",
    about = "Mirrors a run's iceoryx2 services between the plant's host and the controller's \
             host over zenoh"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Beside `plant-sim serve`: stands where the controller stands.
    Plant(plant_side::PlantSideArgs),
    /// Beside `controller run`: stands where the plant stands.
    Controller(controller_side::ControllerSideArgs),
    /// Writes the CA, keys and certificates of a mutual-TLS link (plant/ and controller/).
    Certs(certs::CertsArgs),
    /// Writes a new link secret (64 hex digits, mode 0600) for both gateways' --link-key.
    LinkKey(auth::LinkKeyArgs),
}

fn main() {
    msgs::ipc::quiet_logs();
    let cli = Cli::parse();
    let stop = StopFlag::on_signals();
    let code =
        match cli.command {
            Cmd::Plant(a) => match plant_side::run(&a, &stop) {
                Ok(r) => {
                    eprintln!(
                        "ttfs-gateway plant: {} states sent ({} republished), {} commands \
                     received, lost {} states and {} commands, {} disconnects, {} refused peers, \
                     {} messages without the run's tag dropped ({})",
                        r.states_sent,
                        r.states_republished,
                        r.commands_received,
                        r.states_lost,
                        r.commands_lost,
                        r.disconnects,
                        r.refused_peers,
                        r.unauthenticated,
                        r.protection
                    );
                    0
                }
                Err(e) => {
                    eprintln!("ttfs-gateway plant: {e}");
                    1
                }
            },
            Cmd::Controller(a) => {
                match controller_side::run(&a, &stop) {
                    Ok(s) => {
                        eprintln!(
                    "ttfs-gateway controller: run {}: {} states received ({} republished), {} \
                     commands sent, {} states lost, {} disconnects, {} refused peers, {} \
                     messages without the run's tag dropped",
                    s.run, s.states_received, s.states_republished, s.commands_sent,
                    s.states_lost, s.disconnects,
                    s.refused_peers, s.unauthenticated
                );
                        0
                    }
                    Err(e) => {
                        eprintln!("ttfs-gateway controller: {e}");
                        1
                    }
                }
            }
            Cmd::LinkKey(a) => match auth::write_link_key(&a) {
                Ok(()) => {
                    println!("{}", a.out.display());
                    0
                }
                Err(e) => {
                    eprintln!("ttfs-gateway link-key: {e}");
                    2
                }
            },
            Cmd::Certs(a) => match certs::write(&a) {
                Ok(dirs) => {
                    for d in dirs {
                        println!("{}", d.display());
                    }
                    0
                }
                Err(e) => {
                    eprintln!("ttfs-gateway certs: {e}");
                    2
                }
            },
        };
    std::process::exit(code);
}
