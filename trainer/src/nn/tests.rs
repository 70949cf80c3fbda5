use super::*;

/// The same network written with candle's own ops (matmul, broadcast add, ReLU) on the
/// layers of the flat parameters, so candle's backward gives the reference gradients.
fn reference(arch: &Arch, p: &Tensor, x: &Tensor) -> Tensor {
    let mut h = x.clone();
    for l in 0..arch.layers() {
        let (inp, o) = (arch.sizes[l], arch.sizes[l + 1]);
        let w = p
            .narrow(0, arch.w(l).start, o * inp)
            .unwrap()
            .reshape((o, inp))
            .unwrap();
        let b = p.narrow(0, arch.b(l).start, o).unwrap();
        h = h
            .matmul(&w.t().unwrap())
            .unwrap()
            .broadcast_add(&b)
            .unwrap();
        if l + 1 < arch.layers() {
            h = h.relu().unwrap();
        }
    }
    h
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

fn close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (a, b)) in a.iter().zip(b).enumerate() {
        assert!(
            (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
            "{what}[{i}]: {a} vs {b}"
        );
    }
}

/// A loss that weighs every output differently, so every gradient entry matters.
fn weights(rows: usize, cols: usize, dev: &Device) -> Tensor {
    let n = rows * cols;
    Tensor::from_vec(
        (0..n).map(|i| i as f32 / n as f32 * 2.0 - 1.0).collect(),
        (rows, cols),
        dev,
    )
    .unwrap()
}

/// The fused network op gives candle's values, and its input and parameter gradients, in
/// each of the ways the update uses it (trained weights, detached weights with a trained
/// input, both), on one thread and on two.
#[test]
fn the_fused_network_op_matches_candles_values_and_gradients() {
    let dev = Device::Cpu;
    let two = crate::par::Threads::new(2).unwrap();
    for (sizes, rows) in [
        (&[5usize, 8, 8, 3][..], 11usize),
        (&[21, 40, 33, 1][..], 70),
    ] {
        let mut rng = Rng::seeded(7);
        let net = Mlp::new(sizes, &mut rng, &dev).unwrap();
        // Inputs that put some pre-activations below zero.
        let x: Vec<f32> = (0..rows * sizes[0])
            .map(|_| rng.range(-2.0, 2.0) as f32)
            .collect();
        let xv = Var::from_vec(x, (rows, sizes[0]), &dev).unwrap();
        let wts = weights(rows, net.arch.outputs(), &dev);
        let want = reference(&net.arch, net.params.as_tensor(), xv.as_tensor());
        let g_ref = (&want * &wts)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let (want_dp, want_dx) = (
            flat(g_ref.get(&net.params).unwrap()),
            flat(g_ref.get(&xv).unwrap()),
        );
        for threads in [crate::par::Threads::default(), two.clone()] {
            for (input_trained, detached) in [(false, false), (true, true), (true, false)] {
                let (ours, grads) = threads.install(|| {
                    let x = if input_trained {
                        xv.as_tensor().clone()
                    } else {
                        xv.as_detached_tensor()
                    };
                    let y = net.forward(&x, detached).unwrap();
                    let g = (&y * &wts).unwrap().sum_all().unwrap().backward().unwrap();
                    (flat(&y), g)
                });
                let what = format!(
                    "{sizes:?} on {} threads, input {input_trained}, detached {detached}",
                    threads.count()
                );
                close(&ours, &flat(&want), &format!("outputs, {what}"));
                match grads.get(&net.params) {
                    Some(g) => {
                        assert!(!detached, "{what}: a detached network got a gradient");
                        close(&flat(g), &want_dp, &format!("parameter gradient, {what}"));
                    }
                    None => assert!(detached, "{what}: no parameter gradient"),
                }
                match grads.get(&xv) {
                    Some(g) => {
                        assert!(input_trained, "{what}: data got a gradient");
                        close(&flat(g), &want_dx, &format!("input gradient, {what}"));
                    }
                    None => assert!(!input_trained, "{what}: no input gradient"),
                }
            }
        }
        // The ReLUs cut some paths (the comparison exercises both branches) but not all.
        let zeros = want_dp.iter().filter(|g| **g == 0.0).count();
        assert!(zeros > 0 && zeros < want_dp.len(), "{zeros}");
    }
}

/// The twin op gives each network's values and gradients as two separate reference
/// networks do, and the sum of both input gradients, on one thread and on two.
#[test]
fn the_twin_op_matches_two_separate_networks() {
    let dev = Device::Cpu;
    let mut rng = Rng::seeded(9);
    let sizes = [9usize, 24, 16, 1];
    let (a, b) = (
        Mlp::new(&sizes, &mut rng, &dev).unwrap(),
        Mlp::new(&sizes, &mut rng, &dev).unwrap(),
    );
    let rows = 37;
    let x: Vec<f32> = (0..rows * 9).map(|_| rng.range(-2.0, 2.0) as f32).collect();
    let xv = Var::from_vec(x, (rows, 9), &dev).unwrap();
    let (wa, wb) = (
        weights(rows, 1, &dev),
        weights(rows, 1, &dev).affine(-0.5, 0.3).unwrap(),
    );
    let ra = reference(&a.arch, a.params.as_tensor(), xv.as_tensor());
    let rb = reference(&b.arch, b.params.as_tensor(), xv.as_tensor());
    let g_ref = ((&ra * &wa).unwrap().sum_all().unwrap() + (&rb * &wb).unwrap().sum_all().unwrap())
        .unwrap()
        .backward()
        .unwrap();
    for threads in [
        crate::par::Threads::default(),
        crate::par::Threads::new(2).unwrap(),
    ] {
        for detached in [false, true] {
            let (ya, yb, grads) = threads.install(|| {
                let (ya, yb) = twin_forward(&a, &b, xv.as_tensor(), detached).unwrap();
                let loss = ((&ya * &wa).unwrap().sum_all().unwrap()
                    + (&yb * &wb).unwrap().sum_all().unwrap())
                .unwrap();
                (flat(&ya), flat(&yb), loss.backward().unwrap())
            });
            let what = format!("{} threads, detached {detached}", threads.count());
            close(&ya, &flat(&ra), &format!("first outputs, {what}"));
            close(&yb, &flat(&rb), &format!("second outputs, {what}"));
            close(
                &flat(grads.get(&xv).unwrap()),
                &flat(g_ref.get(&xv).unwrap()),
                &format!("input gradient, {what}"),
            );
            for (net, name) in [(&a, "first"), (&b, "second")] {
                match grads.get(&net.params) {
                    Some(g) => close(
                        &flat(g),
                        &flat(g_ref.get(&net.params).unwrap()),
                        &format!("{name} parameter gradient, {what}"),
                    ),
                    None => assert!(detached, "{what}: no {name} parameter gradient"),
                }
            }
        }
    }
}

/// The flat parameters are the layers in order, drawn as the per-layer networks were:
/// what the checkpoints and the flight export read.
#[test]
fn the_flat_parameters_are_the_layers_in_order() {
    let dev = Device::Cpu;
    let sizes = [3usize, 4, 2];
    let net = Mlp::new(&sizes, &mut Rng::seeded(1), &dev).unwrap();
    let mut rng = Rng::seeded(1);
    let mut want = Vec::new();
    for w in sizes.windows(2) {
        let k = 1.0 / (w[0] as f64).sqrt();
        let layer: Vec<f32> = (0..w[0] * w[1]).map(|_| rng.range(-k, k) as f32).collect();
        let bias: Vec<f32> = (0..w[1]).map(|_| rng.range(-k, k) as f32).collect();
        want.push((layer, bias));
    }
    assert_eq!(net.export().unwrap(), want);
    assert_eq!(net.arch.parts(), vec![12, 4, 8, 2]);
    let mut m = HashMap::new();
    net.save_into("n", &mut m).unwrap();
    assert_eq!(m["n.l1.weight"].dims(), &[2, 4]);
    let other = Mlp::new(&sizes, &mut Rng::seeded(2), &dev).unwrap();
    other.load_from("n", &m).unwrap();
    assert_eq!(other.export().unwrap(), want);
}
