use super::decode::{u16_at, BodyInV1};
use super::header::PolicyHeaderV1;
use super::*;
use alloc::string::ToString;
use alloc::vec::Vec;

/// Deterministic small weights in [-0.1, 0.1].
fn weights(n: usize, seed: u64) -> Vec<f32> {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2
        })
        .collect()
}

fn header(role: Role, hidden: &[usize]) -> PolicyHeader {
    let (o, a) = (role.obs_dim(), role.act_dim());
    let lim = role.action_limit() / 2.0;
    PolicyHeader::mlp(
        role,
        hidden,
        Activation::Relu,
        (&alloc::vec![-1.0; o], &alloc::vec![2.0; o]),
        (&alloc::vec![-lim; a], &alloc::vec![lim; a]),
        Provenance {
            trainer_version: heapless::String::try_from("test 1").unwrap(),
            config_hash: 0xabcd,
            seed: 7,
            steps: 1000,
            plant_params_hash: 0x1234,
        },
    )
    .unwrap()
}

fn file(role: Role, hidden: &[usize]) -> Vec<u8> {
    let h = header(role, hidden);
    encode(&h, &weights(h.param_count(), 1)).unwrap()
}

/// Encodes without checks, for files that must be refused.
fn bad(h: &PolicyHeader, w: &[f32]) -> Vec<u8> {
    encode_unchecked(h, w).unwrap()
}

/// Rewrites the CRC after a deliberate edit, so the check under test is the one that fires.
fn recrc(mut b: Vec<u8>) -> Vec<u8> {
    let n = b.len();
    let c = crc32(&b[..n - 4]);
    b[n - 4..].copy_from_slice(&c.to_le_bytes());
    b
}

fn refusal(b: &[u8]) -> String {
    decode(b).unwrap_err().to_string()
}

use alloc::string::String;

#[test]
fn a_file_round_trips_header_and_weights_and_its_crc_is_its_hash() {
    let h = header(Role::Satellite, &[256, 256]);
    let w = weights(h.param_count(), 3);
    let b = encode(&h, &w).unwrap();
    assert_eq!(b.len(), encoded_len(&h, &w));
    let v = decode(&b).unwrap();
    assert_eq!(v.role(), Role::Satellite);
    assert_eq!(v.header(), &h);
    assert_eq!(v.params().collect::<Vec<_>>(), w);
    assert_eq!(
        v.hash(),
        u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap())
    );
    assert_eq!(v.param_count(), Role::Satellite.param_capacity());
    let shapes: Vec<_> = v.layers().collect();
    assert_eq!(
        shapes,
        [
            (36, 256, Activation::Relu),
            (256, 256, Activation::Relu),
            (256, 6, Activation::Tanh)
        ]
    );
    // The no-alloc writer gives the same bytes.
    let mut buf = alloc::vec![0u8; b.len()];
    assert_eq!(encode_into(&h, &w, &mut buf).unwrap(), b.len());
    assert_eq!(buf, b);
    let mut small = alloc::vec![0u8; 100];
    assert!(matches!(
        encode_into(&h, &w, &mut small),
        Err(EncodeError::BufferTooSmall { .. })
    ));
}

#[test]
fn the_preamble_is_as_documented() {
    let b = file(Role::Tether, &[4]);
    assert_eq!(&b[..8], b"TTFSPOL\0");
    assert_eq!(u16::from_le_bytes([b[8], b[9]]), 2);
    assert_eq!(
        u32::from_le_bytes(b[10..14].try_into().unwrap()) as usize,
        b.len()
    );
    // Body starts with the role code (postcard u8 = one raw byte), then the layer count.
    assert_eq!(b[14], Role::Tether.code());
    assert_eq!(b[15], 2);
}

#[test]
fn empty_file_is_refused() {
    assert_eq!(
        refusal(&[]),
        "policy rejected: the file is empty (0 bytes); was the export interrupted? re-export it"
    );
}

#[test]
fn truncated_files_are_refused_at_every_length() {
    let b = file(Role::Tether, &[4, 4]);
    assert_eq!(
        refusal(&b[..5]),
        "policy rejected: the file is 5 bytes, shorter than the 18-byte minimum of a policy \
         file (truncated copy? copy it again)"
    );
    let n = b.len();
    assert_eq!(
        refusal(&b[..n - 100]),
        alloc::format!(
            "policy rejected: truncated, the file declares {n} bytes but has {} (interrupted \
             copy or export? copy it again)",
            n - 100
        )
    );
    for cut in 0..n {
        assert!(
            decode(&b[..cut]).is_err(),
            "accepted a file cut at {cut} of {n}"
        );
    }
}

#[test]
fn trailing_bytes_are_refused() {
    let mut b = file(Role::Tether, &[4]);
    let n = b.len();
    b.push(0);
    assert_eq!(
        refusal(&b),
        alloc::format!(
            "policy rejected: the file declares {n} bytes but has {}; extra bytes after the \
             CRC (two files concatenated?)",
            n + 1
        )
    );
}

#[test]
fn a_flipped_bit_is_refused_by_the_crc() {
    let mut b = file(Role::Satellite, &[256, 256]);
    let stored = u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap());
    b[1000] ^= 0x10;
    let computed = crc32(&b[..b.len() - 4]);
    assert_eq!(
        refusal(&b),
        alloc::format!(
            "policy rejected: CRC-32 mismatch, stored {stored:08x}, computed {computed:08x}; \
             the file is corrupt (flipped bits), copy it again"
        )
    );
}

#[test]
fn no_single_bit_flip_anywhere_is_accepted() {
    let b = file(Role::Tether, &[3]);
    for byte in 0..b.len() {
        for bit in 0..8 {
            let mut c = b.clone();
            c[byte] ^= 1 << bit;
            assert!(
                decode(&c).is_err(),
                "accepted a flip of bit {bit} of byte {byte}"
            );
        }
    }
}

#[test]
fn wrong_magic_is_refused() {
    let mut b = file(Role::Tether, &[4]);
    b[..8].copy_from_slice(b"PK\x03\x04abcd");
    assert_eq!(
        refusal(&b),
        "policy rejected: the file does not start with the policy magic \"TTFSPOL\\0\" (found \
         [50, 4b, 03, 04, 61, 62, 63, 64]); this is not a ttfs policy file"
    );
}

#[test]
fn future_and_zero_versions_are_refused() {
    let mut b = file(Role::Tether, &[4]);
    b[8..10].copy_from_slice(&6u16.to_le_bytes());
    let b = recrc(b);
    assert_eq!(
        refusal(&b),
        "policy rejected: format version 6 is newer than this controller reads (versions 1 to \
         5); update the controller or export with a matching trainer"
    );
    let mut b = b;
    b[8..10].copy_from_slice(&0u16.to_le_bytes());
    assert_eq!(
        refusal(&recrc(b)),
        "policy rejected: format version 0 does not exist (this controller reads versions 1 to \
         5); the file is corrupt"
    );
}

#[test]
fn an_absurd_declared_length_is_refused() {
    let mut b = file(Role::Tether, &[4]);
    b[10..14].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(
        refusal(&b).starts_with("policy rejected: the file declares 4294967295 bytes, more than")
    );
}

#[test]
fn wrong_role_is_refused() {
    let b = file(Role::Satellite, &[8]);
    assert_eq!(
        decode_for(&b, Role::Tether).unwrap_err().to_string(),
        "policy rejected: this is a satellite policy, the tether slot needs a tether policy \
         (swapped the two files?)"
    );
    assert!(decode_for(&b, Role::Satellite).is_ok());
    let mut h = header(Role::Tether, &[4]);
    h.role = 9;
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: role code 9 is neither tether (1) nor satellite (2)"
    );
}

#[test]
fn wrong_layer_sizes_are_refused() {
    // A satellite-sized input on a tether policy.
    let mut h = header(Role::Tether, &[8]);
    h.layers[0].inputs = 36;
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: layer 0 takes 36 inputs, the tether observation has 18 (trained for \
         another observation? re-export with `trainer export`)"
    );
    // Layers that do not chain.
    let mut h = header(Role::Satellite, &[256, 256]);
    h.layers[1].outputs = 128;
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: layer 2 takes 256 inputs but layer 1 gives 128 outputs (wrong layer \
         sizes; re-export with `trainer export`)"
    );
    // Too few outputs.
    let mut h = header(Role::Satellite, &[16]);
    h.layers[1].outputs = 2;
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: the last layer gives 2 outputs, the satellite action has 6 (trained \
         for another agent? re-export with `trainer export`)"
    );
    // Header and weights disagree.
    let h = header(Role::Tether, &[8]);
    let n = h.param_count();
    assert_eq!(
        refusal(&bad(&h, &weights(n - 1, 1))),
        alloc::format!(
            "policy rejected: the layers need {n} weights ({} bytes), the file holds {} bytes \
             of weights",
            4 * n,
            4 * (n - 1)
        )
    );
    // A zero-width layer.
    let mut h = header(Role::Tether, &[8]);
    h.layers[0].outputs = 0;
    h.layers[1].inputs = 0;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .starts_with("policy rejected: layer 0 has zero inputs or outputs"));
}

#[test]
fn over_capacity_is_refused() {
    let h = header(Role::Tether, &[256, 256, 256]);
    let n = h.param_count();
    assert_eq!(
        refusal(&bad(&h, &weights(n, 1))),
        alloc::format!(
            "policy rejected: {n} parameters, over the controller's tether capacity of {} (two \
             hidden layers of 256); train a smaller network",
            Role::Tether.param_capacity()
        )
    );
    let h = header(Role::Tether, &[512]);
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: layer 0 is 512 wide, over the controller's capacity of 256 (train a \
         smaller network)"
    );
    let h = header(Role::Tether, &[4, 4, 4, 4]);
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: 5 linear layers, a policy has 1 to 4"
    );
    // Three hidden layers that fit the parameter budget are fine.
    assert!(decode(&file(Role::Tether, &[128, 128, 128])).is_ok());
}

#[test]
fn non_finite_weights_are_refused() {
    let h = header(Role::Tether, &[8, 8]);
    let mut w = weights(h.param_count(), 1);
    // Layer 1 starts after 19 * 8 parameters; its 5th parameter.
    w[19 * 8 + 4] = f32::NAN;
    assert_eq!(
        refusal(&bad(&h, &w)),
        "policy rejected: layer 1 parameter 4 is NaN; a policy must hold finite weights only \
         (training diverged? export an earlier checkpoint)"
    );
    let mut w = weights(h.param_count(), 1);
    *w.last_mut().unwrap() = f32::NEG_INFINITY;
    assert_eq!(
        refusal(&bad(&h, &w)),
        "policy rejected: layer 2 parameter 26 is -inf; a policy must hold finite weights \
         only (training diverged? export an earlier checkpoint)"
    );
}

#[test]
fn absurd_bounds_are_refused() {
    let mut h = header(Role::Tether, &[4]);
    h.obs_max[5] = h.obs_min[5];
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: observation bounds 5 are [-1, -1]; they must be finite, within \
         +-100000 and at least 0.000001 apart"
    );
    let mut h = header(Role::Tether, &[4]);
    h.obs_min[0] = f32::NAN;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .starts_with("policy rejected: observation bounds 0 are [NaN, 2]"));
    let mut h = header(Role::Tether, &[4]);
    h.obs_max[17] = 1e9;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .starts_with("policy rejected: observation bounds 17 are [-1, 1000000000]"));
    let mut h = header(Role::Tether, &[4]);
    h.act_max[2] = 100.0;
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: action bounds 2 are [-6, 100]; they must be finite, within +-12 and \
         min < max"
    );
    let mut h = header(Role::Satellite, &[4]);
    h.act_min[0] = 0.5;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .starts_with("policy rejected: action bounds 0 are [0.5, 0.5]"));
    let mut h = header(Role::Satellite, &[4]);
    h.obs_min.pop();
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: obs_min has 35 values, the network needs 36"
    );
}

#[test]
fn the_output_layer_must_be_tanh() {
    let mut h = header(Role::Tether, &[4]);
    h.layers[1].activation = Activation::Identity.code();
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: the output layer's activation is identity, it must be tanh (actions \
         are (tanh + 1) / 2 in [0, 1])"
    );
    h.layers[0].activation = 7;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .starts_with("policy rejected: layer 0 has activation code 7"));
}

#[test]
fn a_body_that_does_not_decode_is_refused_even_with_a_good_crc() {
    let mut b = file(Role::Tether, &[4]);
    // Claim 200 layers: the list does not fit the header.
    b[15] = 200;
    assert!(refusal(&recrc(b))
        .starts_with("policy rejected: the CRC matches but the body does not decode ("));
}

#[test]
fn pair_hash_is_zero_only_without_policies() {
    assert_eq!(pair_hash(None, None), 0);
    let a = pair_hash(Some(1), None);
    let b = pair_hash(None, Some(1));
    assert!(a != 0 && b != 0 && a != b);
    assert_ne!(pair_hash(Some(1), Some(2)), pair_hash(Some(2), Some(1)));
}

/// A format version 1 file (no law) of `h`'s network, as the code before version 2 wrote it.
fn version_1_file(h: &PolicyHeader, w: &[f32]) -> Vec<u8> {
    let mut weights = Vec::new();
    for v in w {
        weights.extend_from_slice(&v.to_le_bytes());
    }
    let body = BodyInV1 {
        header: PolicyHeaderV1 {
            role: h.role,
            layers: h.layers.clone(),
            obs_min: h.obs_min.clone(),
            obs_max: h.obs_max.clone(),
            act_min: h.act_min.clone(),
            act_max: h.act_max.clone(),
            provenance: h.provenance.clone(),
        },
        weights: &weights,
    };
    let body = postcard::to_allocvec(&body).unwrap();
    let len = PREAMBLE_LEN + body.len() + CRC_LEN;
    let mut b = Vec::with_capacity(len);
    b.extend_from_slice(&MAGIC);
    b.extend_from_slice(&1u16.to_le_bytes());
    b.extend_from_slice(&(len as u32).to_le_bytes());
    b.extend_from_slice(&body);
    let crc = crc32(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn a_version_1_file_loads_with_the_direct_law_and_the_same_weights() {
    let h = header(Role::Satellite, &[8]);
    let w = weights(h.param_count(), 3);
    let old = version_1_file(&h, &w);
    let view = decode(&old).unwrap();
    assert_eq!(view.law(), Law::Direct);
    assert_eq!(view.header(), &h);
    assert!(view.params().eq(w.iter().copied()));
    let new = encode(&h, &w).unwrap();
    assert_eq!(u16_at(&new, 8), 2);
    assert_eq!(decode(&new).unwrap().header(), &h);
}

#[test]
fn gain_law_bounds_are_checked_per_output() {
    let role = Role::Satellite;
    let (o, a) = (role.obs_dim(), role.act_dim());
    let mk = |act_min: [f32; 6], act_max: [f32; 6]| {
        PolicyHeader::mlp(
            role,
            &[4],
            Activation::Relu,
            (&alloc::vec![-1.0; o], &alloc::vec![2.0; o]),
            (&act_min, &act_max),
            Provenance::default(),
        )
        .unwrap()
        .with_law(Law::Gains)
    };
    assert_eq!(a, 6);
    // kp in [0, 60], kd in [0, 20]: beyond the direct law's +-1 m/s^2, fine for gains.
    let good = mk([0.0; 6], [60.0, 20.0, 60.0, 20.0, 60.0, 20.0]);
    let b = encode(&good, &weights(good.param_count(), 1)).unwrap();
    assert_eq!(decode(&b).unwrap().law(), Law::Gains);
    // The same bounds under the direct law exceed the thrust limit.
    let mut direct = good.clone();
    direct.law = Law::Direct.code();
    assert_eq!(
        refusal(&bad(&direct, &weights(direct.param_count(), 1))),
        "policy rejected: action bounds 0 are [0, 60]; they must be finite, within +-1 and \
         min < max"
    );
    // A negative gain is positive feedback.
    let neg = mk(
        [0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        [60.0, 20.0, 60.0, 20.0, 60.0, 20.0],
    );
    assert_eq!(
        refusal(&bad(&neg, &weights(neg.param_count(), 1))),
        "policy rejected: gain-law output 1 (kd [s^-1]) has bounds [-1, 20]; they must be \
         finite, within [0, 40] and min < max (a negative gain is positive feedback)"
    );
    let mut unknown = good.clone();
    unknown.law = 7;
    assert_eq!(
        refusal(&bad(&unknown, &weights(unknown.param_count(), 1))),
        "policy rejected: output law code 7 is neither direct (0) nor gains (1); update the \
         controller or export with a matching trainer"
    );
}

#[test]
fn subnormal_weights_are_refused() {
    let h = header(Role::Tether, &[4]);
    let mut w = weights(h.param_count(), 2);
    w[5] = 1.0e-40;
    assert_eq!(
        refusal(&bad(&h, &w)),
        "policy rejected: layer 0 parameter 5 is 1e-40, a subnormal float; such weights do \
         nothing but slow every step down (re-export it with `trainer export`, which writes \
         them as 0)"
    );
    w[5] = 0.0;
    assert!(decode(&bad(&h, &w)).is_ok());
}

const SECRET: [u8; SECRET_KEY_LEN] = [7; SECRET_KEY_LEN];
const OTHER_SECRET: [u8; SECRET_KEY_LEN] = [9; SECRET_KEY_LEN];

#[test]
fn a_signed_file_decodes_to_the_same_policy_and_verifies_with_its_key() {
    let f = file(Role::Tether, &[8, 4]);
    let signed = sign(&f, Role::Tether, 5, &SECRET).unwrap();
    assert_eq!(u16_at(&signed, 8), SIGNED_VERSION);
    assert_eq!(signed.len(), f.len() + SIGNATURE_BLOCK_LEN);
    let (a, b) = (decode(&f).unwrap(), decode(&signed).unwrap());
    assert_eq!(a.header(), b.header());
    assert!(a.params().eq(b.params()));
    assert!(a.envelope().is_none());
    let env = b.envelope().unwrap();
    assert_eq!((env.role(), env.counter()), (Role::Tether, 5));
    let key = public_key(&SECRET);
    assert_eq!(env.signer(), &key);
    assert_eq!(env.verify(&key), Ok(()));
    assert_eq!(check_trust(&b, &key, None), Ok(5));
    assert_eq!(check_trust(&b, &key, Some(4)), Ok(5));
    // Signing a signed file replaces its signature; the policy stays the same.
    let again = sign(&signed, Role::Tether, 6, &SECRET).unwrap();
    assert_eq!(again.len(), signed.len());
    assert_eq!(decode(&again).unwrap().envelope().unwrap().counter(), 6);
    assert_eq!(decode(&again).unwrap().header(), a.header());
}

#[test]
fn each_trust_refusal_has_its_own_reason() {
    let key = public_key(&SECRET);
    let f = file(Role::Satellite, &[8]);
    let refuse = |bytes: &[u8], last| check_trust(&decode(bytes).unwrap(), &key, last).unwrap_err();
    assert_eq!(refuse(&f, None), TrustError::Unsigned);
    let foreign = sign(&f, Role::Satellite, 1, &OTHER_SECRET).unwrap();
    let e = refuse(&foreign, None);
    assert_eq!(
        e,
        TrustError::ForeignKey {
            signer: KeyId::of(&public_key(&OTHER_SECRET)),
            trusted: KeyId::of(&key)
        }
    );
    assert!(e.to_string().contains("not by the trusted key"), "{e}");
    let wrong_role = sign(&f, Role::Tether, 1, &SECRET).unwrap();
    let e = refuse(&wrong_role, None);
    assert_eq!(
        e,
        TrustError::WrongRole {
            signed_for: Role::Tether,
            slot: Role::Satellite
        }
    );
    assert!(e.to_string().contains("signed for the tether slot"), "{e}");
    let old = sign(&f, Role::Satellite, 3, &SECRET).unwrap();
    for last in [3, 4] {
        let e = refuse(&old, Some(last));
        assert_eq!(
            e,
            TrustError::Replayed {
                role: Role::Satellite,
                counter: 3,
                last
            }
        );
        assert!(e.to_string().contains("not above"), "{e}");
    }
    let codes: Vec<&str> = [
        TrustError::Unsigned,
        refuse(&foreign, None),
        refuse(&wrong_role, None),
        refuse(&old, Some(3)),
    ]
    .iter()
    .map(TrustError::code)
    .collect();
    assert_eq!(codes, ["unsigned", "foreign-key", "wrong-role", "replayed"]);
}

#[test]
fn an_edit_after_signing_breaks_the_signature_even_with_a_good_crc() {
    let key = public_key(&SECRET);
    let signed = sign(&file(Role::Tether, &[8]), Role::Tether, 2, &SECRET).unwrap();
    // Every byte the signature covers: the preamble, the body (a weight), the role, the counter.
    let n = signed.len();
    let block = n - CRC_LEN - SIGNATURE_BLOCK_LEN;
    for at in [
        10,
        PREAMBLE_LEN + 40,
        n - CRC_LEN - 20,
        block + 1,
        block + 8,
    ] {
        let mut b = signed.clone();
        b[at] ^= 0x01;
        let b = recrc(b);
        match decode(&b) {
            // A broken preamble or weight may be refused by the format already.
            Err(_) => continue,
            Ok(v) => assert_eq!(
                check_trust(&v, &key, None),
                Err(TrustError::BadSignature {
                    signer: KeyId::of(&key)
                }),
                "byte {at}"
            ),
        }
    }
    // Rewriting the signer's key to the trusted one does not help a foreign signature.
    let mut forged = sign(&file(Role::Tether, &[8]), Role::Tether, 2, &OTHER_SECRET).unwrap();
    forged[block + 9..block + 9 + PUBLIC_KEY_LEN].copy_from_slice(&key);
    let forged = recrc(forged);
    let e = check_trust(&decode(&forged).unwrap(), &key, None).unwrap_err();
    assert_eq!(e.code(), "bad-signature");
}

#[test]
fn a_signed_file_too_short_for_its_block_or_with_an_unknown_role_is_refused() {
    let f = file(Role::Tether, &[4]);
    let mut b = MAGIC.to_vec();
    b.extend_from_slice(&SIGNED_VERSION.to_le_bytes());
    b.extend_from_slice(&60u32.to_le_bytes());
    b.resize(60, 0);
    assert!(refusal(&recrc(b)).contains("60 bytes cannot hold its 105-byte signature block"));
    let mut s = sign(&f, Role::Tether, 1, &SECRET).unwrap();
    let at = s.len() - CRC_LEN - SIGNATURE_BLOCK_LEN;
    s[at] = 9;
    assert!(refusal(&recrc(s)).contains("role code 9"));
}

/// A satellite header for the network taking `observation`, with one bound pair per input.
fn observing(observation: Observation, hidden: &[usize]) -> PolicyHeader {
    let mut h = header(Role::Satellite, hidden).with_observation(observation);
    let n = observation.dim(Role::Satellite);
    h.obs_min = heapless::Vec::from_slice(&alloc::vec![-1.0; n]).unwrap();
    h.obs_max = heapless::Vec::from_slice(&alloc::vec![2.0; n]).unwrap();
    h
}

#[test]
fn the_standard_observation_writes_version_2_and_the_disturbance_version_4() {
    // The paper's observation: version 2, byte for byte as before the observation was named.
    let f = file(Role::Satellite, &[8]);
    assert_eq!(u16_at(&f, 8), FORMAT_VERSION);
    let v = decode(&f).unwrap();
    assert_eq!(v.observation(), Observation::Standard);
    assert_eq!(v.header().layers[0].inputs, 36);

    let h = observing(Observation::WithDisturbance, &[8]);
    assert_eq!(h.layers[0].inputs, 42);
    let w = weights(h.param_count(), 3);
    let f4 = encode(&h, &w).unwrap();
    assert_eq!(u16_at(&f4, 8), OBSERVATION_VERSION);
    // One byte more than the same header's version 2 body: the observation's code.
    let as_standard = PolicyHeader {
        observation: 0,
        ..h.clone()
    };
    assert_eq!(f4.len(), encoded_len(&as_standard, &w) + 1);
    let v = decode(&f4).unwrap();
    assert_eq!(v.observation(), Observation::WithDisturbance);
    assert_eq!(v.header(), &h);
    assert!(v.params().eq(w.iter().copied()));

    // Signed, it is version 5 and the same policy.
    let signed = sign(&f4, Role::Satellite, 1, &SECRET).unwrap();
    assert_eq!(u16_at(&signed, 8), SIGNED_OBSERVATION_VERSION);
    let s = decode(&signed).unwrap();
    assert_eq!(s.header(), &h);
    assert_eq!(s.envelope().unwrap().verify(&public_key(&SECRET)), Ok(()));
    // A standard file signed stays version 3.
    assert_eq!(
        u16_at(&sign(&f, Role::Satellite, 1, &SECRET).unwrap(), 8),
        SIGNED_VERSION
    );
}

#[test]
fn an_observation_must_fit_its_role_its_inputs_and_its_bounds() {
    // The disturbance is the satellite level's.
    let mut h = header(Role::Tether, &[4]);
    h.observation = Observation::WithDisturbance.code();
    assert_eq!(
        refusal(&bad(&h, &weights(h.param_count(), 1))),
        "policy rejected: a tether policy cannot take the with_disturbance observation (the \
         filter's disturbance estimate is the satellite level's); export it with the standard \
         observation"
    );
    // An unknown code.
    let mut h = observing(Observation::WithDisturbance, &[4]);
    h.observation = 7;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1))).contains("observation code 7"));
    // 42 inputs named standard, and 36 named with the disturbance.
    let mut h = observing(Observation::WithDisturbance, &[4]);
    h.observation = 0;
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .contains("layer 0 takes 42 inputs, the satellite observation has 36"));
    let mut h = header(Role::Satellite, &[4]);
    h.observation = Observation::WithDisturbance.code();
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .contains("layer 0 takes 36 inputs, the satellite observation has 42"));
    // 42 inputs, 36 bounds.
    let mut h = observing(Observation::WithDisturbance, &[4]);
    h.obs_min.truncate(36);
    assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
        .contains("obs_min has 36 values, the network needs 42"));
    assert_eq!(
        Observation::of_inputs(Role::Satellite, 42),
        Some(Observation::WithDisturbance)
    );
    assert_eq!(Observation::of_inputs(Role::Tether, 24), None);
}
