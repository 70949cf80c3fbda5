use super::*;

fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
    move |k| {
        vars.iter()
            .find(|(n, _)| *n == k)
            .map(|(_, v)| v.to_string())
    }
}

#[test]
fn the_shard_comes_from_the_flag_then_slurm_then_an_indexed_job() {
    let none = env(&[]);
    assert_eq!(Shard::resolve(None, None, &none).unwrap(), Shard::WHOLE);
    assert_eq!(
        Shard::resolve(Some("2/4"), None, &none).unwrap(),
        Shard { index: 2, count: 4 }
    );
    let slurm = env(&[
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
    ]);
    assert_eq!(
        Shard::resolve(None, None, &slurm).unwrap(),
        Shard { index: 2, count: 4 }
    );
    assert_eq!(
        Shard::resolve(Some("0/2"), None, &slurm).unwrap(),
        Shard { index: 0, count: 2 },
        "the flag wins"
    );
    let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
    assert_eq!(
        Shard::resolve(None, Some(3), &k8s).unwrap(),
        Shard { index: 1, count: 3 }
    );
    assert!(Shard::resolve(None, None, &k8s)
        .unwrap_err()
        .to_string()
        .contains("--shard-count"));
    for bad in ["4/4", "1", "a/b", "0/0"] {
        assert!(Shard::resolve(Some(bad), None, &none).is_err(), "{bad}");
    }
}

#[test]
fn shards_cover_every_sample_once() {
    for n in [1u64, 3, 4, 7] {
        let mut all = Vec::new();
        for i in 0..n {
            all.extend(Shard { index: i, count: n }.range(10));
        }
        assert_eq!(all, (0..10).collect::<Vec<_>>());
    }
}

#[test]
fn scatter_axes_name_their_units_and_log_ticks_read_plainly() {
    use super::chart::param_unit;
    use ::plots::axis::log_tick;
    assert_eq!(param_unit("plant.m"), "kg");
    assert_eq!(param_unit("initial.position_offset[2]"), "m");
    assert_eq!(param_unit("disturbances.delta_sign"), "-");
    assert_eq!(log_tick(1.0), "1");
    assert_eq!(log_tick(0.1), "0.1");
    assert_eq!(log_tick(250.0), "250");
    assert_eq!(log_tick(2e-5), "2e-5");
    assert_eq!(log_tick(0.0), "0");
}
