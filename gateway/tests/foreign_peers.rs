//! Peers that are not the run's gateways, on a real zenoh link over loopback: what they put on
//! the link is dropped and counted, and the real peer's messages all come through.
use std::path::PathBuf;
use std::time::{Duration, Instant};

use ttfs_gateway::auth::{Kind, LinkKey, Seal};
use ttfs_gateway::link::{self, LinkArgs};
use ttfs_gateway::wire::{self, CommandMsg, Inbox};
use zenoh::Wait;

/// How long a test waits for what it waits on before it fails (a bound, not a measurement).
const DEADLINE: Duration = Duration::from_secs(120);

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-foreign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A loopback port free now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn args(listen: Option<String>, connect: Option<String>) -> LinkArgs {
    LinkArgs {
        listen,
        connect,
        tls: None,
        lease_ms: 1000,
        link_key: None,
        insecure: false,
    }
}

/// Waits until `publisher` reaches a subscriber.
fn wait_matching(publisher: &zenoh::pubsub::Publisher<'_>, who: &str) {
    let t = Instant::now();
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            t.elapsed() < DEADLINE,
            "{who} never reached the plant's side"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn command(prefix: &str, sender: u64, seq: u64) -> CommandMsg {
    CommandMsg {
        prefix: prefix.into(),
        sender,
        seq,
        state_published_ns: 0,
        held_ns: 0,
        received_after_ns: 0,
        published_after_ns: 0,
        compute_ns: 0,
        states_lost: 0,
        frame: msgs::frame::CommandFrame::of(&msgs::Command::ZERO, 0, 0),
    }
}

#[test]
fn a_flood_of_commands_from_a_peer_without_the_key_is_dropped_and_the_real_peer_flies() {
    let dir = tmp("flood");
    let key_file = dir.join("link.key");
    LinkKey::generate()
        .unwrap()
        .write(&key_file, false)
        .unwrap();
    let prefix = "ttfs-flood";
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let plant_args = LinkArgs {
        link_key: Some(key_file.clone()),
        ..args(Some(ep.clone()), None)
    };
    let key = link::link_key(&plant_args).unwrap();
    let seal = link::seal(key.as_ref(), prefix);
    assert!(seal.keyed());
    let plant = link::open(&plant_args, "plant").unwrap();
    let (commands, _states) = link::ends(&plant, prefix, Kind::Command, Kind::State).unwrap();

    let real = link::open(&args(None, Some(ep.clone())), "controller").unwrap();
    let (_, real_pub) = link::ends(&real, prefix, Kind::State, Kind::Command).unwrap();
    let attacker = link::open(&args(None, Some(ep)), "controller").unwrap();
    let (_, attack_pub) = link::ends(&attacker, prefix, Kind::State, Kind::Command).unwrap();
    wait_matching(&real_pub, "the real peer");
    wait_matching(&attack_pub, "the attacker");

    const REAL_ID: u64 = 0x7e57;
    const REAL: u64 = 300;
    const FLOOD: u64 = 20_000;
    let wrong = Seal::Keyed(LinkKey::generate().unwrap().for_run(prefix));
    let flood = std::thread::spawn(move || {
        // The lockout first (the real sender's id, the highest number), untagged and under a
        // wrong key; then commands from 20 000 senders.
        let lockout = wire::encode(&command(prefix, REAL_ID, u64::MAX));
        attack_pub.put(lockout.clone()).wait().unwrap();
        attack_pub
            .put(wrong.seal(Kind::Command, lockout))
            .wait()
            .unwrap();
        for i in 0..FLOOD {
            let c = command(prefix, i.wrapping_mul(0x9e37_79b9_7f4a_7c15), i);
            attack_pub.put(wire::encode(&c)).wait().unwrap();
        }
    });
    let sealer = seal.clone();
    let sender = std::thread::spawn(move || {
        for n in 0..REAL {
            let c = command(prefix, REAL_ID, n);
            real_pub
                .put(sealer.seal(Kind::Command, wire::encode(&c)))
                .wait()
                .unwrap();
        }
    });

    let mut inbox = Inbox::new(seal, Kind::Command);
    let mut taken = Vec::new();
    let t = Instant::now();
    while taken.len() < REAL as usize || inbox.unauthenticated < FLOOD + 2 {
        assert!(
            t.elapsed() < DEADLINE,
            "took {} of the real peer's {REAL} commands, dropped {} of the attacker's {}",
            taken.len(),
            inbox.unauthenticated,
            FLOOD + 2
        );
        if let Some((c, _)) = inbox
            .next::<CommandMsg>(&commands, "a command", prefix, Duration::from_millis(50))
            .unwrap()
        {
            taken.push(c);
        }
    }
    flood.join().unwrap();
    sender.join().unwrap();
    // Every command taken is the real peer's, each once, in its order; nothing else was.
    let seqs: Vec<u64> = taken.iter().map(|c| c.seq).collect();
    assert_eq!(seqs, (0..REAL).collect::<Vec<_>>());
    assert!(taken.iter().all(|c| c.sender == REAL_ID));
    assert_eq!(inbox.unauthenticated, FLOOD + 2);
    assert_eq!(
        (inbox.foreign, inbox.seq.lost, inbox.seq.senders),
        (0, 0, 1)
    );
}

#[test]
fn a_peer_showing_the_plants_own_certificate_is_refused_and_the_controllers_is_taken() {
    use std::sync::atomic::Ordering;
    link::LogCounter::install();
    let dir = tmp("roles");
    let certs = ttfs_gateway::certs::write(&ttfs_gateway::certs::CertsArgs {
        out: dir.clone(),
        hosts: vec!["127.0.0.1".into()],
        force: false,
    })
    .unwrap();
    let (plant_dir, controller_dir) = (&certs[0], &certs[1]);
    // The impostor holds the plant's certificate and key, and the plant's CA (the
    // controller's ca.pem) to take the plant's gateway for what it is.
    let impostor = dir.join("impostor");
    std::fs::create_dir_all(&impostor).unwrap();
    for (from, name) in [
        (plant_dir, "cert.pem"),
        (plant_dir, "key.pem"),
        (controller_dir, "ca.pem"),
    ] {
        std::fs::copy(from.join(name), impostor.join(name)).unwrap();
    }
    let ep = format!("tls/127.0.0.1:{}", free_port());
    let tls = |listen: Option<String>, connect: Option<String>, d: &PathBuf| LinkArgs {
        tls: Some(d.clone()),
        ..args(listen, connect)
    };
    let plant = link::open(&tls(Some(ep.clone()), None, plant_dir), "plant").unwrap();
    // The folder check cannot see the impostor (its certificate is the plant's, as its
    // files say); the plant's gateway refuses it in the handshake.
    let e = link::open(&tls(None, Some(ep.clone()), &impostor), "controller").unwrap_err();
    assert!(
        e.to_string().contains("holds the plant's certificate"),
        "{e}"
    );
    let impostor_args = tls(None, Some(ep.clone()), &impostor);
    let config = link::config(&impostor_args).unwrap();
    let _impostor = std::thread::spawn(move || zenoh::open(config).wait());
    let t = Instant::now();
    while link::REFUSED_HANDSHAKES.load(Ordering::Relaxed) == 0 {
        assert!(
            t.elapsed() < DEADLINE,
            "the plant's gateway never refused the impostor"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        plant.info().peers_zid().wait().count(),
        0,
        "the impostor got a session"
    );
    let real = link::open(&tls(None, Some(ep), controller_dir), "controller").unwrap();
    let t = Instant::now();
    while !plant.info().peers_zid().wait().any(|z| z == real.zid()) {
        assert!(
            t.elapsed() < DEADLINE,
            "the controller's gateway was not taken"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
