//! Fuzzing the shared decoders: policy files (mutated behind their checksum, then re-sealed),
//! weights messages, and configuration text. Every case must end in `Ok` or a typed error; a
//! panic fails the test. `THRONG_FUZZ_CASES` sets the number of cases (default 2,000 per
//! target; RELIABILITY.md documents a 100,000-case run).

use throng_networks::network::{NetworkSpec, QNetwork, initialize};
use throng_networks::weights::{self, PolicyFile, Publication};
use throng_shared::checksum::checksum;
use throng_shared::config::Config;
use throng_shared::seed::Rng;
use throng_shared::wire::WeightsHeader;

fn cases() -> usize {
    std::env::var("THRONG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

fn small_config() -> Config {
    Config::from_toml(
        "[laser]\nfov_deg = 16.0\nresolution_deg = 2.0\n[network]\nconv_channels = [2]\nconv_kernels = [3]\nconv_strides = [2]\nhidden = [4]\n",
        "fuzz",
    )
    .unwrap()
}

/// Flips, overwrites, cuts or extends `bytes` once.
fn mutate(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    if b.is_empty() {
        return vec![rng.below(256) as u8];
    }
    match rng.below(4) {
        0 => {
            for _ in 0..1 + rng.below(6) {
                let i = rng.below(b.len() as u64) as usize;
                b[i] ^= 1 << rng.below(8);
            }
        }
        1 => {
            let at = rng.below(b.len() as u64) as usize;
            let n = (1 + rng.below(12) as usize).min(b.len() - at);
            for x in &mut b[at..at + n] {
                *x = rng.below(256) as u8;
            }
        }
        2 => b.truncate(rng.below(b.len() as u64) as usize),
        _ => b.extend((0..1 + rng.below(32)).map(|_| rng.below(256) as u8)),
    }
    b
}

#[test]
fn mutated_and_resealed_policy_files_are_refused_or_read_never_a_panic() {
    let config = small_config();
    let spec = NetworkSpec::q_network(&config);
    let q = initialize(
        QNetwork::new(&spec, &burn::prelude::Device::flex()),
        &mut Rng::new(1),
    );
    let values = weights::flatten(&q);
    let file = PolicyFile {
        header: weights::header(&values, weights::layout_id(&q), Publication::default()),
        config: config.clone(),
        values,
    };
    let dir = std::env::temp_dir().join(format!("throng-fuzz-policy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("policy.weights");
    file.write(&path).unwrap();
    let original = std::fs::read(&path).unwrap();
    let body = &original[..original.len() - 8];
    let mut rng = Rng::new(3);
    let (mut read, mut refused) = (0, 0);
    for i in 0..cases() {
        let mut bytes = mutate(body, &mut rng);
        if i % 4 != 0 {
            // Re-sealed: the checksum passes, the decoder sees the damage.
            let sum = checksum(&bytes);
            bytes.extend_from_slice(&sum.to_le_bytes());
        }
        std::fs::write(&path, &bytes).unwrap();
        match PolicyFile::read(&path) {
            Ok(p) => {
                // What reads must still be checked against a network before use.
                let _ = weights::verify(&p.header, &p.values, weights::layout_id(&q));
                read += 1;
            }
            Err(e) => {
                assert!(e.to_string().contains("policy.weights"), "{e}");
                refused += 1;
            }
        }
    }
    eprintln!("policy files: {read} read, {refused} refused");
    assert!(refused > 0);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn random_weights_messages_are_refused_or_loaded_never_a_panic() {
    let config = small_config();
    let spec = NetworkSpec::q_network(&config);
    let q = QNetwork::new(&spec, &burn::prelude::Device::flex());
    let layout = weights::layout_id(&q);
    let n = weights::flatten(&q).len();
    let mut rng = Rng::new(5);
    for _ in 0..cases() {
        let len = match rng.below(3) {
            0 => n,
            1 => rng.below(2 * n as u64) as usize,
            _ => n + 1,
        };
        let values: Vec<f32> = (0..len)
            .map(|_| f32::from_bits(rng.next_u64() as u32))
            .collect();
        let mut header = WeightsHeader {
            version: rng.next_u64(),
            learner_step: rng.next_u64(),
            checksum: weights::header(&values, layout, Publication::default()).checksum,
            layout_id: if rng.chance(0.8) {
                layout
            } else {
                rng.next_u64()
            },
            round: rng.next_u64(),
            len: if rng.chance(0.8) {
                len as u64
            } else {
                rng.next_u64()
            },
            pedestrians: rng.next_u64() as u32,
            stage: rng.next_u64() as u32,
        };
        if rng.chance(0.2) {
            header.checksum ^= 1;
        }
        // What the actor does: verify, then load; a wrong length must fail there, not panic.
        if weights::verify(&header, &values, layout).is_ok() {
            let loaded = weights::unflatten(q.clone(), &values);
            assert_eq!(
                loaded.is_ok(),
                values.len() == n,
                "{} of {n} values",
                values.len()
            );
        }
    }
}

#[test]
fn mutated_configuration_text_is_refused_or_parsed_never_a_panic() {
    let text = include_str!("../../deploy/configs/default.toml");
    let mut rng = Rng::new(11);
    let (mut parsed, mut refused) = (0, 0);
    for _ in 0..cases() {
        let bytes = mutate(text.as_bytes(), &mut rng);
        let Ok(mutated) = String::from_utf8(bytes) else {
            continue;
        };
        match Config::from_toml(&mutated, "fuzz.toml") {
            Ok(_) => parsed += 1,
            Err(e) => {
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
        }
    }
    eprintln!("configs: {parsed} parsed, {refused} refused");
    assert!(refused > 0);
}
