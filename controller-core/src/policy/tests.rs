use super::*;
use msgs::policy::{encode, encode_unchecked, PolicyHeader, Provenance};

pub(crate) fn header(role: Role, hidden: &[usize], act: Activation) -> PolicyHeader {
    let (o, a) = (role.obs_dim(), role.act_dim());
    let lim = role.action_limit();
    PolicyHeader::mlp(
        role,
        hidden,
        act,
        (&vec![-1.0; o], &vec![2.0; o]),
        (&vec![-lim; a], &vec![lim; a]),
        Provenance::default(),
    )
    .unwrap()
}

fn weights(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2.0 * scale
        })
        .collect()
}

/// The plain textbook forward, in f64, from the file's row-major weights.
fn reference_forward(h: &PolicyHeader, w: &[f32], x: &[f32]) -> Vec<f64> {
    let mut a: Vec<f64> = x.iter().map(|&v| v as f64).collect();
    let mut off = 0;
    for l in &h.layers {
        let (i, o) = (l.inputs as usize, l.outputs as usize);
        let mut y = vec![0.0f64; o];
        for (r, yr) in y.iter_mut().enumerate() {
            let mut s = w[off + i * o + r] as f64;
            for c in 0..i {
                s += w[off + r * i + c] as f64 * a[c];
            }
            *yr = match Activation::from_code(l.activation).unwrap() {
                Activation::Identity => s,
                Activation::Relu => s.max(0.0),
                Activation::Tanh => s.tanh(),
            };
        }
        off += (i + 1) * o;
        a = y;
    }
    a.iter().map(|v| (v + 1.0) / 2.0).collect()
}

#[test]
fn forward_matches_the_textbook_mlp_for_both_roles_and_activations() {
    for (act, hidden) in [
        (Activation::Relu, vec![256, 256]),
        (Activation::Tanh, vec![64, 32]),
        (Activation::Relu, vec![8]),
        (Activation::Relu, vec![128, 128, 128]),
        // Widths that are not a multiple of the register tile (the tail path).
        (Activation::Relu, vec![100, 40]),
        (Activation::Tanh, vec![200, 17]),
    ] {
        let h = header(Role::Satellite, &hidden, act);
        let w = weights(h.param_count(), 5, 0.1);
        let file = encode(&h, &w).unwrap();
        let mut m = SatelliteMlp::boxed();
        m.load_bytes(&file).unwrap();
        for case in 0..CANNED_CASES {
            let x = canned_observation_of::<42>(case, 36);
            let got = m.forward(&x);
            let want = reference_forward(&h, &w, &x[..36]);
            for k in 0..6 {
                assert!(
                    (got[k] as f64 - want[k]).abs() < 1e-5,
                    "{hidden:?} case {case} out {k}: {} vs {}",
                    got[k],
                    want[k]
                );
            }
        }
        let h = header(Role::Tether, &hidden, act);
        let w = weights(h.param_count(), 6, 0.1);
        let mut m = TetherMlp::boxed();
        m.load_bytes(&encode(&h, &w).unwrap()).unwrap();
        let x = canned_observation::<18>(4);
        let want = reference_forward(&h, &w, &x);
        for (k, g) in m.forward(&x).iter().enumerate() {
            assert!((*g as f64 - want[k]).abs() < 1e-5);
        }
    }
}

#[test]
fn the_batched_forward_equals_the_single_forward_bit_for_bit() {
    // Shapes with tails (outputs not a multiple of the tiles), ReLU zeros, both roles; lane
    // counts around the lane tile.
    for (act, hidden) in [
        (Activation::Relu, vec![64, 64]),
        (Activation::Relu, vec![256, 256]),
        (Activation::Tanh, vec![64, 32]),
        (Activation::Relu, vec![100, 40]),
        (Activation::Relu, vec![8]),
    ] {
        let h = header(Role::Satellite, &hidden, act);
        let w = weights(h.param_count(), 9, 0.3);
        let mut m = SatelliteMlp::boxed();
        m.load_bytes(&encode(&h, &w).unwrap()).unwrap();
        let mut scratch = LaneScratch::default();
        for lanes in [1usize, 3, 4, 5, 8, 13] {
            let obs: Vec<[f32; 42]> = (0..lanes)
                .map(|l| {
                    let mut x = canned_observation_of::<42>(l % CANNED_CASES, 36);
                    for (i, v) in x.iter_mut().enumerate().take(36) {
                        *v += 0.37 * ((l * 7 + i) % 5) as f32 - 0.6;
                    }
                    x
                })
                .collect();
            let mut got = vec![[0.0f32; 6]; lanes];
            m.forward_tanh_lanes(&obs, &mut got, &mut scratch);
            for (l, o) in obs.iter().enumerate() {
                let want = m.forward_tanh(o);
                for k in 0..6 {
                    assert_eq!(got[l][k], want[k], "{hidden:?} lane {l} of {lanes} out {k}");
                    let unit = |v: f32| ((v + 1.0) * 0.5).to_bits();
                    assert_eq!(unit(got[l][k]), unit(want[k]));
                }
            }
        }
        let h = header(Role::Tether, &hidden, act);
        let w = weights(h.param_count(), 4, 0.3);
        let mut m = TetherMlp::boxed();
        m.load_bytes(&encode(&h, &w).unwrap()).unwrap();
        let obs: Vec<[f32; 18]> = (0..6).map(canned_observation::<18>).collect();
        let mut got = vec![[0.0f32; 3]; 6];
        m.forward_tanh_lanes(&obs, &mut got, &mut scratch);
        for (l, o) in obs.iter().enumerate() {
            let want = m.forward_tanh(o);
            for k in 0..3 {
                assert_eq!(got[l][k], want[k], "tether lane {l}");
                let unit = |v: f32| ((v + 1.0) * 0.5).to_bits();
                assert_eq!(unit(got[l][k]), unit(want[k]));
            }
        }
    }
}

#[test]
fn a_wrong_role_leaves_the_network_empty_and_says_why() {
    let h = header(Role::Satellite, &[16], Activation::Relu);
    let file = encode(&h, &weights(h.param_count(), 1, 0.1)).unwrap();
    let mut m = TetherMlp::boxed();
    let e = m.load_bytes(&file).unwrap_err();
    assert!(e
        .to_string()
        .starts_with("policy rejected: this is a satellite policy, the tether slot"));
    assert!(!m.is_loaded());
    assert_eq!(m.forward_tanh(&[0.5; 18]), [0.0; 3]);
}

#[test]
fn a_policy_over_a_smaller_capacity_is_refused_and_one_within_it_flies_alike() {
    let h = header(Role::Tether, &[16, 16], Activation::Relu);
    let w = weights(h.param_count(), 3, 0.1);
    let file = encode(&h, &w).unwrap();
    let mut small: TetherMlpOf<100> = Mlp::new(Held::Boxed(Box::new([0.0; 100])));
    let e = small.load_bytes(&file).unwrap_err();
    assert_eq!(
        e,
        LoadError::Capacity {
            role: Role::Tether,
            params: h.param_count(),
            capacity: 100
        }
    );
    assert_eq!(
        e.to_string(),
        "policy rejected: the tether policy has 627 parameters, this build's tether buffer \
             holds 100; train a smaller network or build with a larger capacity"
    );
    assert!(!small.is_loaded());
    let mut exact: TetherMlpOf<627> = Mlp::new(Held::Boxed(Box::new([0.0; 627])));
    let mut full = TetherMlp::boxed();
    assert_eq!(exact.load_bytes(&file), full.load_bytes(&file));
    for case in 0..CANNED_CASES {
        let x = canned_observation::<18>(case);
        assert_eq!(exact.forward_tanh(&x), full.forward_tanh(&x));
    }
}

#[test]
fn weights_that_overflow_fail_the_behavioural_check() {
    let h = header(Role::Tether, &[8], Activation::Identity);
    let mut w = weights(h.param_count(), 1, 0.1);
    // Finite weights whose products overflow f32: inf - inf = NaN at the output.
    for v in w[..19 * 8].iter_mut() {
        *v = 3.0e38;
    }
    for (k, v) in w[19 * 8..].iter_mut().enumerate() {
        *v = if k % 2 == 0 { 3.0e38 } else { -3.0e38 };
    }
    let file = encode_unchecked(&h, &w).unwrap();
    let mut m = TetherMlp::boxed();
    let e = m.load_bytes(&file).unwrap_err();
    assert!(
        e.to_string().starts_with(
            "policy rejected: behavioural check failed, output 0 is NaN on canned observation 0"
        ),
        "{e}"
    );
    assert!(!m.is_loaded());
    assert_eq!(m.hash(), 0);
}

#[test]
fn a_disturbance_policy_reads_all_42_inputs_and_a_standard_one_the_first_36() {
    use msgs::policy::Observation;
    let mut h = header(Role::Satellite, &[32, 16], Activation::Relu)
        .with_observation(Observation::WithDisturbance);
    h.obs_min = msgs::policy::heapless::Vec::from_slice(&[-1.0; 42]).unwrap();
    h.obs_max = msgs::policy::heapless::Vec::from_slice(&[2.0; 42]).unwrap();
    let w = weights(h.param_count(), 11, 0.3);
    let mut m = SatelliteMlp::boxed();
    m.load_bytes(&encode(&h, &w).unwrap()).unwrap();
    assert_eq!(
        (m.observation(), m.obs_len()),
        (Observation::WithDisturbance, 42)
    );
    assert_eq!(m.obs_bounds().min, [-1.0; 42]);
    let x = canned_observation_of::<42>(4, 42);
    let got = m.forward(&x);
    let want = reference_forward(&h, &w, &x);
    for k in 0..6 {
        assert!((got[k] as f64 - want[k]).abs() < 1e-5, "out {k}");
    }
    // The disturbance's inputs move the output.
    let mut moved = x;
    moved[40] += 0.5;
    assert_ne!(m.forward(&moved), got);

    // A standard policy in the same network type reads the first 36 only; its bounds past
    // them are 0..1.
    let h = header(Role::Satellite, &[32, 16], Activation::Relu);
    let w = weights(h.param_count(), 12, 0.3);
    m.load_bytes(&encode(&h, &w).unwrap()).unwrap();
    assert_eq!((m.observation(), m.obs_len()), (Observation::Standard, 36));
    assert_eq!(m.obs_bounds().max[36..], [1.0; 6]);
    let before = m.forward(&x);
    assert_eq!(m.forward(&moved), before);
}
