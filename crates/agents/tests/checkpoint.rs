//! Checkpoint bytes from outside: truncated, foreign, corrupted or mismatched files are typed
//! errors, never panics; a good file round-trips every tensor, counter and RNG position.

use agents::checkpoint::{Checkpoint, FORMAT};
use agents::kernels::Backend;
use agents::{AgentsError, MlpActorCritic, MlpShape, Optimizer, RmsProp, RmsPropConfig};
use proptest::prelude::*;
use rand_pcg::rand_core::Rng;
use rl_core::seed;

fn small() -> MlpActorCritic {
    let shape = MlpShape { d_in: 5, n_actions: 3, trunk: vec![7] };
    MlpActorCritic::new(&shape, &mut seed::rng(1, &[seed::streams::INIT]), Backend::Auto).unwrap()
}

fn good_bytes() -> Vec<u8> {
    let net = small();
    let opt = RmsProp::new(RmsPropConfig::default(), net.net().params().as_slice().len()).unwrap();
    let mut ck = Checkpoint::new();
    ck.manifest.config = serde_json::json!({"agent": "test", "lr": 7e-4});
    ck.manifest.commit = Some("abc123".into());
    ck.manifest.counters.insert("env_steps".into(), 12_345);
    let mut r = seed::rng(3, &[]);
    r.next_u64();
    ck.put_rng("env/0", &r);
    ck.put_params("params", net.net().params());
    ck.put_optimizer("optim", &opt, net.net().params());
    ck.to_bytes().unwrap()
}

#[test]
fn round_trip_keeps_everything() {
    let bytes = good_bytes();
    let ck = Checkpoint::from_bytes(&bytes).unwrap();
    assert_eq!(ck.manifest.commit.as_deref(), Some("abc123"));
    assert_eq!(ck.manifest.counters["env_steps"], 12_345);
    let mut r = seed::rng(3, &[]);
    r.next_u64();
    let mut restored = ck.rng("env/0").unwrap();
    assert_eq!(restored.next_u64(), r.next_u64(), "the stream continues where it was saved");
    let net = small();
    let mut other = MlpActorCritic::new(
        &MlpShape { d_in: 5, n_actions: 3, trunk: vec![7] },
        &mut seed::rng(2, &[seed::streams::INIT]),
        Backend::Auto,
    )
    .unwrap();
    assert_ne!(other.net().params(), net.net().params());
    ck.load_params("params", other.net_mut().params_mut()).unwrap();
    assert_eq!(other.net().params(), net.net().params());
    // Names and shapes are PyTorch's.
    let names: Vec<&str> = ck.tensor_names().collect();
    assert!(
        names.contains(&"params/trunk.0.weight") && names.contains(&"optim/square_avg/actor.0.bias"),
        "{names:?}"
    );
    assert_eq!(ck.tensor("params/trunk.0.weight").unwrap().0, vec![7, 5]);
    // Serialising again gives the same bytes (tensor order is sorted, never a hash order).
    assert_eq!(ck.to_bytes().unwrap(), bytes);
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = good_bytes();
    for len in 0..bytes.len() {
        match Checkpoint::from_bytes(&bytes[..len]) {
            Err(AgentsError::NotACheckpoint { .. }) => {}
            other => panic!("truncated to {len} of {} bytes: {other:?}", bytes.len()),
        }
    }
}

#[test]
fn a_damaged_weight_is_refused_naming_its_tensor() {
    let good = good_bytes();
    // The last bytes of the file are tensor data (the header comes first).
    for back in [1, 5, 17] {
        let mut bytes = good.clone();
        let i = bytes.len() - back;
        bytes[i] ^= 0x40;
        match Checkpoint::from_bytes(&bytes) {
            Err(e @ AgentsError::DamagedTensor { .. }) => {
                let msg = e.to_string();
                assert!(msg.starts_with("tensor ") && msg.contains(" is damaged"), "{msg}");
            }
            other => panic!("byte {i} flipped: {other:?}"),
        }
    }
}

#[test]
fn foreign_and_mismatched_files_are_named_errors() {
    // A valid safetensors file that is not ours (no format tag).
    let data = [0u8; 8];
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &data).unwrap();
    let foreign = safetensors::serialize([("w", view)], None).unwrap();
    match Checkpoint::from_bytes(&foreign) {
        Err(AgentsError::ForeignCheckpoint { found: None, expected }) => assert_eq!(expected, FORMAT),
        other => panic!("{other:?}"),
    }
    // A later version of ours.
    let header = serde_json::json!({"format": "finger-pomdp/agents-checkpoint/2", "manifest": {}});
    let meta = std::collections::HashMap::from([("agents".to_string(), header.to_string())]);
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2], &data).unwrap();
    let newer = safetensors::serialize([("w", view)], Some(meta)).unwrap();
    match Checkpoint::from_bytes(&newer) {
        Err(AgentsError::ForeignCheckpoint { found: Some(f), .. }) => assert!(f.ends_with("/2")),
        other => panic!("{other:?}"),
    }
    // Ours, loaded into a network of another shape.
    let ck = Checkpoint::from_bytes(&good_bytes()).unwrap();
    let mut wide = MlpActorCritic::new(
        &MlpShape { d_in: 5, n_actions: 3, trunk: vec![8] },
        &mut seed::rng(1, &[seed::streams::INIT]),
        Backend::Auto,
    )
    .unwrap();
    let before = wide.net().params().clone();
    match ck.load_params("params", wide.net_mut().params_mut()) {
        Err(AgentsError::TensorMismatch { name, .. }) => assert_eq!(name, "params/trunk.0.weight"),
        other => panic!("{other:?}"),
    }
    // Under a prefix that is not there.
    match ck.load_params("target", wide.net_mut().params_mut()) {
        Err(AgentsError::MissingTensor { name }) => assert!(name.starts_with("target/"), "{name}"),
        other => panic!("{other:?}"),
    }
    let _ = before;
    // An optimiser of another kind.
    let mut adam =
        agents::Adam::new(agents::AdamConfig::default(), small().net().params().as_slice().len()).unwrap();
    assert!(matches!(
        ck.load_optimizer("optim", &mut adam, small().net().params()),
        Err(AgentsError::TensorMismatch { .. })
    ));
    assert_eq!(adam.steps(), 0);
    // A non-F32 tensor under our tag.
    let ints = [1u8, 0, 0, 0];
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::I32, vec![1], &ints).unwrap();
    let header = serde_json::json!({"format": FORMAT, "manifest": agents::Manifest::default()});
    let meta = std::collections::HashMap::from([("agents".to_string(), header.to_string())]);
    let odd = safetensors::serialize([("x", view)], Some(meta)).unwrap();
    assert!(matches!(Checkpoint::from_bytes(&odd), Err(AgentsError::TensorMismatch { .. })));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn corrupted_bytes_never_panic(pos in 0usize..4096, byte: u8, junk in proptest::collection::vec(any::<u8>(), 0..64)) {
        let mut bytes = good_bytes();
        let i = pos % bytes.len();
        bytes[i] = byte;
        // Either an error or a checkpoint (a changed digit in the JSON header can still be a
        // valid file; a changed weight byte is refused, as the test above shows).
        let _ = Checkpoint::from_bytes(&bytes);
        let _ = Checkpoint::from_bytes(&junk);
        let mut tail = good_bytes();
        tail.extend_from_slice(&junk);
        let _ = Checkpoint::from_bytes(&tail);
    }
}
