//! Training across dispersions: episodes drawn from a campaign spec with `plant-sim
//! campaign`'s drawing code, deterministic from the run's seed, resumed exactly; bad specs
//! refused by key; and without a dispersion, the training trajectory of before.
use std::path::{Path, PathBuf};

use trainer::env::LevelKind;
use trainer::run::{train, RunConfig, RunOptions};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-disp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn quiet() -> RunOptions {
    RunOptions {
        quiet: true,
        ..RunOptions::default()
    }
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped level defaults, shrunk to a few hundred steps on a short deployment.
fn small(level: LevelKind, scenario: &Path, steps: u64) -> RunConfig {
    let mut c = RunConfig::default_for(level);
    c.seed = 5;
    c.total_steps = steps;
    c.warmup_steps = 64;
    c.actor_delay = 50;
    c.replay_capacity = 10_000;
    c.checkpoint_every = 0;
    c.eval_every = 100;
    c.scenario = scenario.display().to_string();
    c.sac.hidden = vec![16, 16];
    c.sac.batch = 32;
    c.env.episode_steps = 100;
    if level == LevelKind::Satellite {
        // A fixed tether policy (the one shipped when the trajectories below were pinned), not
        // whatever policies/ ships now: the satellite trajectory depends on it.
        c.tether_policy = repo()
            .join("trainer/tests/data/tether-b0123337.policy")
            .display()
            .to_string();
    }
    c
}

/// Without `--dispersion` a run is the one the trainer made before dispersions existed: the
/// hashes of its final actors were taken from the trainer of that time (on an x86-64 CPU with
/// this binary's target features; another CPU level rounds differently). The curves' and
/// evaluations' hashes were taken again when the reference came to take one sin/cos a step and
/// rotate it (its last bits moved, and with them the last digits of the rewards and figures
/// these files print); the actors, the trajectory itself, stayed the same bits. The satellite
/// evaluations' hash was taken again when the plant came to take its own sine and cosine
/// (`plant_sim::plant::trig`, within 2 ulps of the C library's): only the last digits of an
/// evaluation's figures moved, and the actors and curves kept their bits.
#[test]
fn without_a_dispersion_the_training_trajectory_is_unchanged() {
    let dir = tmp("unchanged");
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, "duration = 3.0\nsettle_time = 1.0\n").unwrap();
    let mut differ = Vec::new();
    for level in [LevelKind::Tether, LevelKind::Satellite] {
        let out = dir.join(format!("{level:?}"));
        train(&small(level, &scenario, 300), &out, &quiet()).unwrap();
        // The actor without its config hash, which names this test's temporary folder.
        let mut actor: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("final.actor.json")).unwrap()).unwrap();
        actor.as_object_mut().unwrap().remove("config_hash");
        let actor = actor.to_string().into_bytes();
        let curves = std::fs::read(out.join("curves.csv")).unwrap();
        let evals = std::fs::read(out.join("evals.csv")).unwrap();
        let got = (fnv1a(&actor), fnv1a(&curves), fnv1a(&evals));
        let want = match level {
            LevelKind::Tether => (
                0xbebe_03c5_e38b_0f56,
                0x2de5_acf2_ce0e_6568,
                0x56ea_0693_22ba_f8cf,
            ),
            _ => (
                0x21f7_758f_91ea_b017,
                0xa0b1_cf61_36a1_f2f9,
                0x7113_0a47_d534_3b65,
            ),
        };
        if got != want {
            differ.push(format!(
                "{level:?}: (actor, curves, evals) hashes {got:x?} differ from the trainer's \
                 before dispersions {want:x?}"
            ));
        }
    }
    assert!(differ.is_empty(), "{}", differ.join("; "));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A short base scenario and a spec that disperses the plant, the start, the sensors and the
/// thrusters and flies the navigation filter, in `dir`.
fn spec(dir: &Path, extra: &str) -> PathBuf {
    std::fs::write(dir.join("base.toml"), "duration = 3.0\nsettle_time = 1.0\n").unwrap();
    let p = dir.join("spec.toml");
    std::fs::write(
        &p,
        format!(
            "scenario = \"base.toml\"\nsamples = 10\nseed = 3\n[dispersion]\n\
             \"plant.m\" = {{ uniform = [45.0, 55.0] }}\n\
             \"initial.position_offset\" = {{ uniform = [-0.05, 0.05] }}\n\
             \"sensors.position_noise\" = {{ uniform = [0.0, 0.01] }}\n\
             \"actuators.max_thrust\" = {{ choice = [1.0] }}\n\
             \"estimator.enabled\" = {{ choice = [true] }}\n{extra}"
        ),
    )
    .unwrap();
    p
}

fn dispersed(level: LevelKind, spec: &Path, steps: u64) -> RunConfig {
    let mut c = small(level, Path::new(""), steps);
    c.scenario = String::new();
    c.dispersion = Some(trainer::config::DispersionConfig {
        spec: spec.display().to_string(),
        evaluation_samples: 2,
        estimator: None,
    });
    c
}

/// What an episode flies: its plant mass, sensor noise and seed, thrust limit, filter, start.
fn episodes(cfg: &RunConfig, seed: u64, n: usize) -> Vec<String> {
    let mut env = trainer::run::make_env(cfg).unwrap();
    let mut rng = trainer::rng::Rng::seeded(seed);
    (0..n)
        .map(|_| {
            let obs = env.try_reset(&mut rng).unwrap();
            let s = env.episode_scenario();
            format!(
                "m {} noise {} seed {} thrust {:?} filter {} start {:?} obs {:?}",
                s.params.m,
                s.sensors.position_noise,
                s.sensors.seed,
                s.actuators.max_thrust,
                s.estimator.is_some(),
                env.state().y,
                obs
            )
        })
        .collect()
}

/// Each episode flies a sample of the spec, drawn by `plant-sim campaign`'s code from the
/// run's seed: the same seed draws the same episodes, another seed others; the true plant is
/// dispersed while the navigation filter keeps the base's nominal model.
#[test]
fn dispersed_episodes_are_drawn_deterministically_from_the_seed() {
    let dir = tmp("draws");
    let p = spec(&dir, "");
    let cfg = dispersed(LevelKind::Satellite, &p, 100);
    let a = episodes(&cfg, 1, 6);
    assert_eq!(
        a,
        episodes(&cfg, 1, 6),
        "the same seed draws the same episodes"
    );
    let b = episodes(&cfg, 2, 6);
    assert!(a.iter().zip(&b).all(|(x, y)| x != y), "{a:?}\n{b:?}");
    let mut env = trainer::run::make_env(&cfg).unwrap();
    let mut rng = trainer::rng::Rng::seeded(1);
    let mut masses = Vec::new();
    for _ in 0..20 {
        env.try_reset(&mut rng).unwrap();
        let s = env.episode_scenario();
        assert!((45.0..=55.0).contains(&s.params.m));
        assert!((0.0..=0.01).contains(&s.sensors.position_noise));
        assert_eq!(s.actuators.max_thrust, Some(1.0));
        // The flight computer's model is the nominal plant, whatever the true mass.
        let filter = s.estimator.expect("the spec flies the filter");
        assert_eq!(filter.settings().mass, 50.0, "true mass {}", s.params.m);
        assert_eq!(filter.settings().max_thrust, 1.0);
        masses.push(s.params.m);
    }
    masses.dedup();
    assert!(masses.len() > 10, "{masses:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `[dispersion] estimator = true` flies the navigation filter in every episode of a spec that
/// does not, with the same draws: the episodes equal those of the same spec with
/// `"estimator.enabled" = { choice = [true] }` added; `false` takes the filter off a spec that
/// flies it, and changes nothing else.
#[test]
fn the_config_switches_the_filter_of_every_episode_without_changing_the_draws() {
    let dir = tmp("filter-switch");
    let with = spec(&dir, "");
    let text = std::fs::read_to_string(&with).unwrap();
    let without = dir.join("spec-raw.toml");
    let raw: String = text
        .lines()
        .filter(|l| !l.starts_with("\"estimator.enabled\""))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(raw, text);
    std::fs::write(&without, raw).unwrap();
    let switched = |p: &Path, on: Option<bool>| {
        let mut c = dispersed(LevelKind::Satellite, p, 100);
        c.dispersion.as_mut().unwrap().estimator = on;
        episodes(&c, 1, 6)
    };
    let flown = switched(&with, None);
    assert!(flown.iter().all(|e| e.contains("filter true")), "{flown:?}");
    assert_eq!(switched(&without, Some(true)), flown);
    let off = switched(&with, Some(false));
    assert_eq!(off, switched(&without, None));
    let draws = |e: &String| e.split(" filter ").next().unwrap().to_string();
    for (a, b) in off.iter().zip(&flown) {
        assert!(a.contains("filter false"), "{a}");
        assert_eq!(draws(a), draws(b));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dispersed run stopped at an episode end and resumed from its checkpoint draws the
/// episodes the uninterrupted run drew: the same actor; a run of another seed learns another.
#[test]
fn a_dispersed_run_resumes_exactly_and_its_seed_decides_the_draws() {
    let dir = tmp("resume");
    let p = spec(&dir, "");
    let whole = dispersed(LevelKind::Tether, &p, 300);
    train(&whole, &dir.join("a"), &quiet()).unwrap();
    let first = RunConfig {
        total_steps: 100,
        ..whole.clone()
    };
    train(&first, &dir.join("b"), &quiet()).unwrap();
    let resumed = RunOptions {
        resume: true,
        quiet: true,
        ..RunOptions::default()
    };
    train(&whole, &dir.join("b"), &resumed).unwrap();
    let read = |d: &str, f: &str| std::fs::read_to_string(dir.join(d).join(f)).unwrap();
    assert_eq!(read("a", "final.actor.json"), read("b", "final.actor.json"));
    let other = RunConfig {
        seed: 6,
        ..whole.clone()
    };
    train(&other, &dir.join("c"), &quiet()).unwrap();
    assert_ne!(read("a", "curves.csv"), read("c", "curves.csv"));
    // The saved config names the spec; a resume with another dispersion is refused.
    assert!(read("a", "config.toml").contains("[dispersion]"));
    let mut moved = whole.clone();
    moved.dispersion.as_mut().unwrap().evaluation_samples = 3;
    let e = train(&moved, &dir.join("b"), &resumed)
        .unwrap_err()
        .to_string();
    assert!(e.contains("dispersion"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A spec that does not parse, a key the trainer cannot apply and a distribution that draws a
/// refused scenario are refused before anything is written, naming the key and the value.
#[test]
fn a_bad_dispersion_is_refused_by_key_with_nothing_written() {
    let dir = tmp("bad");
    let refused = |extra: &str| -> String {
        let p = spec(&dir, extra);
        let out = dir.join("out");
        let e = train(&dispersed(LevelKind::Tether, &p, 100), &out, &quiet())
            .unwrap_err()
            .to_string();
        assert!(!out.exists(), "{} was written for: {e}", out.display());
        e
    };
    let e = refused("\"gains.kp2\" = { uniform = [0.5, 2.0] }\n");
    assert!(
        e.contains("gains.kp2")
            && e.contains("uniform = [0.5, 2]")
            && e.contains("nothing was written"),
        "{e}"
    );
    let e = refused("\"plant.a\" = { uniform = [0.9, 1.1] }\n");
    assert!(e.contains("plant.a") && e.contains("reference"), "{e}");
    let e = refused("\"plant.m\" = { uniform = [-5.0, 55.0] }\n");
    assert!(e.contains("plant.m") && e.contains("-5"), "{e}");
    let e = refused("\"plant.q\" = { uniform = [1.0, 2.0] }\n");
    assert!(e.contains("plant.q"), "{e}");
    let e = refused("oops = 1\n");
    assert!(e.contains("oops") && e.contains("spec.toml"), "{e}");
    // The run's own scenario and a spec's base cannot both be trained on.
    let p = spec(&dir, "");
    let mut both = dispersed(LevelKind::Tether, &p, 100);
    both.scenario = dir.join("base.toml").display().to_string();
    let e = train(&both, &dir.join("out"), &quiet())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("scenario") && e.contains("dispersion.spec"),
        "{e}"
    );
    assert!(!dir.join("out").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The training streams' seeds set bit 63, which no campaign spec's seed can: a spec with
/// that seed is refused, so no campaign (the evaluation's or any other) draws a training
/// episode or a training-time evaluation sample.
#[test]
fn no_campaign_spec_can_draw_the_training_streams() {
    for s in [0u64, 1, 7, 20_261_216, i64::MAX as u64] {
        for seed in [
            trainer::dispersion::training_seed(s),
            trainer::dispersion::evaluation_seed(s),
        ] {
            assert!(seed >= 1 << 63, "{seed:x}");
        }
        assert_ne!(
            trainer::dispersion::training_seed(s),
            trainer::dispersion::evaluation_seed(s)
        );
    }
    let dir = tmp("seed");
    let p = spec(&dir, "");
    let text = std::fs::read_to_string(&p).unwrap();
    // The largest seed a spec can write, and the training seed read as a TOML integer.
    for seed in [
        (trainer::dispersion::training_seed(3) as i64).to_string(),
        "9223372036854775808".to_string(),
    ] {
        std::fs::write(&p, text.replace("seed = 3", &format!("seed = {seed}"))).unwrap();
        assert!(
            campaign::Spec::load_dispersion(&p).is_err(),
            "a spec with seed {seed} was accepted"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A satellite run with its own gain bounds and initial gains (`env.satellite_gain_max`,
/// `env.satellite_initial_gains`), the peak-thrust charge and `selection = "front"` across a
/// dispersion: the exported flight file declares the configured bounds, and the actor that
/// has not moved yet flies the initial gains (kp 10 s^-2, kd 30 s^-1, above the default
/// kd bound of 20) through the controller's own network.
#[test]
fn configured_satellite_gain_bounds_and_initial_gains_reach_the_flight_file() {
    use trainer::env::SatelliteGains;
    let dir = tmp("gains");
    let spec = spec(&dir, "");
    let mut cfg = dispersed(LevelKind::Satellite, &spec, 150);
    // The actor never moves in this run: every evaluation is the initial one.
    cfg.actor_delay = 10_000;
    cfg.env.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 40.0 });
    cfg.env.satellite_initial_gains = Some(SatelliteGains { kp: 10.0, kd: 30.0 });
    cfg.env.rewards.thrust_charge = 1.0;
    cfg.selection = trainer::run::Selection::Front;
    let out = dir.join("run");
    let s = train(&cfg, &out, &quiet()).unwrap();
    assert!(!s.evals.is_empty());
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        saved.contains("satellite_gain_max") && saved.contains("thrust_charge"),
        "{saved}"
    );
    let file = dir.join("sat.policy");
    trainer::export::export(&out.join("best.actor.json"), &file).unwrap();
    let mut m = controller::core::policy::SatelliteMlp::boxed();
    m.load_bytes(&std::fs::read(&file).unwrap()).unwrap();
    let b = *m.action_bounds();
    assert_eq!(b.min, [0.0; 6]);
    assert_eq!(b.max, [30.0, 40.0, 30.0, 40.0, 30.0, 40.0]);
    // The near-zero head's output varies by well under a percent over observations.
    for obs in [[0.5f32; 42], [0.2; 42], [0.8; 42]] {
        let g = b.denormalise(&m.forward(&obs));
        for (i, v) in g.iter().enumerate() {
            let want = if i % 2 == 0 { 10.0 } else { 30.0 };
            assert!(
                (v - want).abs() < 0.02 * want,
                "output {i}: {v} against {want}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A vectorised environment: `envs = 1` written out is the single environment (the pinned
/// trajectory above), and `envs = 4` trains across the dispersion with four environments at
/// once, one transition from each per step and one update per transition, reproducibly, its
/// config saying so.
#[test]
fn a_vectorised_environment_of_one_is_the_single_one_and_of_four_is_reproducible() {
    let dir = tmp("envs");
    let p = spec(&dir, "");
    let single = dispersed(LevelKind::Tether, &p, 300);
    train(&single, &dir.join("single"), &quiet()).unwrap();
    let one = RunConfig {
        envs: 1,
        ..single.clone()
    };
    train(&one, &dir.join("one"), &quiet()).unwrap();
    let read = |d: &str, f: &str| std::fs::read_to_string(dir.join(d).join(f)).unwrap();
    for f in ["final.actor.json", "curves.csv", "evals.csv", "config.toml"] {
        assert_eq!(read("single", f), read("one", f), "{f}");
    }
    let four = RunConfig {
        envs: 4,
        ..single.clone()
    };
    let a = train(&four, &dir.join("four-a"), &quiet()).unwrap();
    train(&four, &dir.join("four-b"), &quiet()).unwrap();
    for f in ["final.actor.json", "curves.csv", "evals.csv"] {
        assert_eq!(read("four-a", f), read("four-b", f), "{f}");
    }
    assert_ne!(read("four-a", "curves.csv"), read("single", "curves.csv"));
    assert!(read("four-a", "config.toml").contains("envs = 4"));
    // Every step collected four transitions and made four updates after the warm-up.
    assert!(a.env_steps >= 300 && a.env_steps < 304, "{}", a.env_steps);
    assert_eq!(a.updates, a.env_steps - 64 + 1);
    assert!(!a.evals.is_empty(), "the run ends with an evaluation");
    let bad = RunConfig {
        envs: 0,
        ..single.clone()
    };
    let e = train(&bad, &dir.join("never"), &quiet())
        .unwrap_err()
        .to_string();
    assert!(e.contains("`envs` = 0"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
