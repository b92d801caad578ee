//! The seal on the weights that cross hosts: the learner host's bridge signs each weights
//! message it sends with the run's Ed25519 key, and an actor host's bridge publishes only what
//! verifies with the public half and is newer than what it last took. A message signed for
//! another run, altered on the way, or sent again later (a replay) is refused.
//!
//! The signature covers the SHA-256 digest of the run id, the weights header, the parameters and
//! the time the message was sealed (nanoseconds since the Unix epoch on the learner host),
//! which is carried with the signature after the parameters: [`TRAILER`] bytes in all. The time
//! orders the learner host's messages, resends and restarts of its bridge included; actor hosts
//! compare it only with earlier times from the same learner host, so the clocks of the hosts
//! need not agree.

use ring::digest;
use ring::signature::{ED25519, Ed25519KeyPair, UnparsedPublicKey};

/// Bytes after the parameters: the seal time (u64, little-endian), then the signature.
pub const TRAILER: usize = 8 + SIGNATURE;
const SIGNATURE: usize = 64;
/// What the digest starts with, so that a signature made here means nothing elsewhere.
const CONTEXT: &[u8] = b"throng weights v1\0";

/// The digest the signature covers; `message` is the header's and parameters' bytes, in parts.
fn digest<'a>(
    run_id: &str,
    message: impl Iterator<Item = &'a [u8]>,
    sealed_at: u64,
) -> digest::Digest {
    let mut context = digest::Context::new(&digest::SHA256);
    context.update(CONTEXT);
    context.update(run_id.as_bytes());
    context.update(&[0]);
    for part in message {
        context.update(part);
    }
    context.update(&sealed_at.to_le_bytes());
    context.finish()
}

/// Signs the weights the learner host sends.
pub struct Sealer {
    key: Ed25519KeyPair,
    run_id: String,
    /// The last seal time given, so that two seals in one nanosecond still differ.
    last: u64,
}

impl Sealer {
    /// The sealer of run `run_id` with the PKCS#8 key `pkcs8`.
    pub fn new(pkcs8: &[u8], run_id: &str) -> Result<Sealer, ring::error::KeyRejected> {
        Ok(Sealer {
            key: Ed25519KeyPair::from_pkcs8(pkcs8)?,
            run_id: run_id.to_string(),
            last: 0,
        })
    }

    /// The trailer to append to `message` (the header's and parameters' bytes, in parts).
    pub fn seal<'a>(&mut self, message: impl Iterator<Item = &'a [u8]>) -> [u8; TRAILER] {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        self.last = now.max(self.last + 1);
        let signature = self
            .key
            .sign(digest(&self.run_id, message, self.last).as_ref());
        let mut trailer = [0u8; TRAILER];
        trailer[..8].copy_from_slice(&self.last.to_le_bytes());
        trailer[8..].copy_from_slice(signature.as_ref());
        trailer
    }
}

/// Why sealed weights were refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No trailer, or a signature that does not verify: altered, from another run, or not
    /// signed by the run's learner host.
    #[error(
        "the weights' signature does not verify (altered, another run's, or not the learner host's)"
    )]
    Forged,
    /// Signed, but not newer than weights already taken: a replay.
    #[error("the weights were sealed before weights already taken (a replay)")]
    Stale,
}

/// Checks the weights an actor host receives.
pub struct Verifier {
    key: UnparsedPublicKey<Vec<u8>>,
    run_id: String,
    /// The seal time of the newest weights taken.
    newest: Option<u64>,
}

impl Verifier {
    /// The verifier of run `run_id` with the Ed25519 public key `public_key`.
    pub fn new(public_key: &[u8], run_id: &str) -> Verifier {
        Verifier {
            key: UnparsedPublicKey::new(&ED25519, public_key.to_vec()),
            run_id: run_id.to_string(),
            newest: None,
        }
    }

    /// Checks `message` (the header's and parameters' bytes, in parts) against its `trailer`,
    /// and takes it as the newest when it is.
    pub fn verify<'a>(
        &mut self,
        message: impl Iterator<Item = &'a [u8]>,
        trailer: &[u8; TRAILER],
    ) -> Result<(), Refusal> {
        let mut time = [0u8; 8];
        time.copy_from_slice(&trailer[..8]);
        let sealed_at = u64::from_le_bytes(time);
        let digest = digest(&self.run_id, message, sealed_at);
        self.key
            .verify(digest.as_ref(), &trailer[8..])
            .map_err(|_| Refusal::Forged)?;
        if self.newest.is_some_and(|newest| sealed_at <= newest) {
            return Err(Refusal::Stale);
        }
        self.newest = Some(sealed_at);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys() -> (Vec<u8>, Vec<u8>) {
        use ring::signature::KeyPair;
        let pkcs8 = Ed25519KeyPair::generate_pkcs8(&ring::rand::SystemRandom::new())
            .expect("a key")
            .as_ref()
            .to_vec();
        let public = Ed25519KeyPair::from_pkcs8(&pkcs8)
            .expect("its own key")
            .public_key()
            .as_ref()
            .to_vec();
        (pkcs8, public)
    }

    #[test]
    fn weights_verify_once_and_only_as_sealed() {
        let (pkcs8, public) = keys();
        let mut sealer = Sealer::new(&pkcs8, "run").expect("a valid key");
        let mut verifier = Verifier::new(&public, "run");
        let message = [1u8, 2, 3, 4, 5, 6, 7, 8];
        let first = sealer.seal(std::iter::once(&message[..]));
        let second = sealer.seal(std::iter::once(&message[..]));
        // Split differently than it was sealed: the digest reads the parts in order.
        assert_eq!(
            verifier.verify([&message[..3], &message[3..]].into_iter(), &first),
            Ok(())
        );
        assert_eq!(
            verifier.verify(std::iter::once(&message[..]), &second),
            Ok(())
        );
        // Sent again later: refused.
        assert_eq!(
            verifier.verify(std::iter::once(&message[..]), &first),
            Err(Refusal::Stale)
        );
        // One bit changed in the parameters, in the time, or in the signature.
        let third = sealer.seal(std::iter::once(&message[..]));
        let mut altered = message;
        altered[7] ^= 1;
        assert_eq!(
            verifier.verify(std::iter::once(&altered[..]), &third),
            Err(Refusal::Forged)
        );
        for byte in [0, 8, TRAILER - 1] {
            let mut trailer = third;
            trailer[byte] ^= 1;
            assert_eq!(
                verifier.verify(std::iter::once(&message[..]), &trailer),
                Err(Refusal::Forged),
                "trailer byte {byte}"
            );
        }
        assert_eq!(
            verifier.verify(std::iter::once(&message[..]), &third),
            Ok(())
        );
    }

    #[test]
    fn weights_of_another_run_or_another_key_are_refused() {
        let (pkcs8, public) = keys();
        let (other_pkcs8, _) = keys();
        let message = [9u8; 16];
        let mut verifier = Verifier::new(&public, "run");
        let other_run = Sealer::new(&pkcs8, "another-run")
            .expect("a key")
            .seal(std::iter::once(&message[..]));
        assert_eq!(
            verifier.verify(std::iter::once(&message[..]), &other_run),
            Err(Refusal::Forged)
        );
        let other_key = Sealer::new(&other_pkcs8, "run")
            .expect("a key")
            .seal(std::iter::once(&message[..]));
        assert_eq!(
            verifier.verify(std::iter::once(&message[..]), &other_key),
            Err(Refusal::Forged)
        );
    }
}
