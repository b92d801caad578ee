//! The keys of one run's link between hosts (`supervisor keys`): a certificate authority made for
//! the run, a certificate per host signed by it, and the learner host's Ed25519 key that signs
//! the weights it sends ([`crate::seal`]). Each host gets one directory holding only what it
//! needs, and its `host.json` says who it is: the learner host's lists every actor host and its
//! actor ids (what Zenoh's access control and the bridge enforce), an actor host's names its own.
//!
//! Certificates are made with rcgen (pure Rust, on ring, the crypto library rustls already brings
//! here; no OpenSSL to install). The learner host's certificate is for servers and names the
//! addresses actor hosts reach it at; an actor host's is for clients only, with the host's name
//! as common name, so it can neither stand in for the learner host nor for another actor host.
//! The CA's private key is not kept: a run's set is made once, and a new run gets a new set.

use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use ring::signature::KeyPair as _;
use serde::{Deserialize, Serialize};

/// The run's CA certificate (every host).
pub const CA_FILE: &str = "ca.pem";
/// The host's certificate.
pub const CERT_FILE: &str = "cert.pem";
/// The host's private key (PKCS#8, PEM).
pub const KEY_FILE: &str = "key.pem";
/// Who the host is.
pub const HOST_FILE: &str = "host.json";
/// The learner host's weights signing key (Ed25519, PKCS#8 DER).
pub const SIGNING_KEY_FILE: &str = "weights-signing.pk8";
/// The key actor hosts verify the weights with (Ed25519 public key, 32 bytes).
pub const VERIFYING_KEY_FILE: &str = "weights-verifying.pub";
/// The learner host's directory and certificate name.
pub const LEARNER: &str = "learner";

/// Why keys could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum KeysError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// `host.json` is not what `supervisor keys` writes.
    #[error("{}: not a host file of `supervisor keys`: {source}", path.display())]
    HostFile {
        /// The file.
        path: PathBuf,
        /// What did not parse.
        source: serde_json::Error,
    },
    /// A certificate could not be made.
    #[error("making the certificate of {who}: {source}")]
    Certificate {
        /// Whose.
        who: String,
        /// rcgen's error.
        source: rcgen::Error,
    },
    /// The signing key could not be made or read.
    #[error("{what}: the Ed25519 key is not valid ({reason})")]
    SigningKey {
        /// Which key.
        what: String,
        /// ring's reason.
        reason: String,
    },
    /// The OS's random source failed.
    #[error("the OS's random source failed")]
    Random,
    /// The output directory already holds files.
    #[error("{} already exists: keys are never overwritten (remove it, or choose another --out)", .0.display())]
    Exists(PathBuf),
    /// The request cannot give a usable set.
    #[error("{0}")]
    Invalid(String),
}

/// One host of actors: its name (its certificate's common name) and its actor ids.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActorHost {
    /// The certificate's common name and the host's directory: `actors-<k>`.
    pub name: String,
    /// The id of its first actor.
    pub first_actor: u32,
    /// How many actors it runs.
    pub actors: u32,
}

impl ActorHost {
    /// Its actor ids.
    pub fn ids(&self) -> Range<u32> {
        self.first_actor..self.first_actor + self.actors
    }
}

/// `host.json`: which host a key directory is for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "role", rename_all = "snake_case")]
pub enum HostFile {
    /// The learner host, and every actor host it accepts.
    Learner {
        /// The run the keys are for.
        run_id: String,
        /// The actor hosts, in id order.
        actor_hosts: Vec<ActorHost>,
    },
    /// An actor host.
    Actors {
        /// The run the keys are for.
        run_id: String,
        /// This host.
        host: ActorHost,
        /// The run's actors on every host (the exploration ladder spans them all).
        all_actors: u32,
    },
}

impl HostFile {
    /// The run the keys are for.
    pub fn run_id(&self) -> &str {
        match self {
            HostFile::Learner { run_id, .. } | HostFile::Actors { run_id, .. } => run_id,
        }
    }
}

/// What `supervisor keys` makes.
#[derive(Debug, Clone)]
pub struct KeysPlan {
    /// The run.
    pub run_id: String,
    /// Actors on the learner's host: the actor hosts' ids start here.
    pub learner_actors: u32,
    /// Hosts of actors.
    pub actor_hosts: u32,
    /// Actors on each.
    pub actors_per_host: u32,
    /// The DNS names and IP addresses actor hosts reach the learner host at (what they check its
    /// certificate against).
    pub learner_names: Vec<String>,
}

impl KeysPlan {
    /// The actor hosts: `actors-0`, `actors-1`, … with consecutive ids after the learner host's.
    pub fn hosts(&self) -> Vec<ActorHost> {
        (0..self.actor_hosts)
            .map(|k| ActorHost {
                name: format!("actors-{k}"),
                first_actor: self.learner_actors + k * self.actors_per_host,
                actors: self.actors_per_host,
            })
            .collect()
    }
}

/// Makes the run's keys under `out` (which must not exist yet): `out/learner/` and
/// `out/actors-<k>/`, each with the CA certificate, the host's certificate, key and host file,
/// plus the weights signing key (learner) or its public half (actor hosts). Returns the
/// directories made.
pub fn make(plan: &KeysPlan, out: &Path) -> Result<Vec<PathBuf>, KeysError> {
    if plan.actor_hosts == 0 || plan.actors_per_host == 0 {
        return Err(KeysError::Invalid(
            "--actor-hosts and --actors-per-host must be at least 1".into(),
        ));
    }
    if plan.learner_names.is_empty() {
        return Err(KeysError::Invalid(
            "--learner-names must name at least one address of the learner host".into(),
        ));
    }
    if out.exists() {
        return Err(KeysError::Exists(out.to_path_buf()));
    }
    let certificate = |who: &str| {
        let who = who.to_string();
        move |source| KeysError::Certificate { who, source }
    };
    let mut ca_params = CertificateParams::default();
    ca_params.distinguished_name = rcgen::DistinguishedName::new();
    ca_params
        .distinguished_name
        .push(DnType::CommonName, format!("throng run {} CA", plan.run_id));
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca_params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_key = KeyPair::generate().map_err(certificate("the CA"))?;
    let ca_pem = ca_params
        .self_signed(&ca_key)
        .map_err(certificate("the CA"))?
        .pem();
    let issuer = Issuer::new(ca_params, ca_key);

    let signing_key =
        ring::signature::Ed25519KeyPair::generate_pkcs8(&ring::rand::SystemRandom::new())
            .map_err(|_| KeysError::Random)?;
    let verifying_key = ring::signature::Ed25519KeyPair::from_pkcs8(signing_key.as_ref())
        .map_err(|e| KeysError::SigningKey {
            what: "the new weights signing key".into(),
            reason: e.to_string(),
        })?
        .public_key()
        .as_ref()
        .to_vec();

    // The learner host: a server certificate for the names actor hosts connect to.
    let mut made = Vec::new();
    let hosts = plan.hosts();
    let mut learner =
        CertificateParams::new(plan.learner_names.clone()).map_err(certificate(LEARNER))?;
    learner.distinguished_name = rcgen::DistinguishedName::new();
    learner.distinguished_name.push(DnType::CommonName, LEARNER);
    learner.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
    let dir = out.join(LEARNER);
    write_host_dir(
        &dir,
        &ca_pem,
        &learner,
        &issuer,
        &HostFile::Learner {
            run_id: plan.run_id.clone(),
            actor_hosts: hosts.clone(),
        },
    )?;
    write_secret(&dir.join(SIGNING_KEY_FILE), signing_key.as_ref())?;
    made.push(dir);

    // Each actor host: a client certificate whose common name is the host's name.
    for host in hosts {
        let mut params = CertificateParams::default();
        params.distinguished_name = rcgen::DistinguishedName::new();
        params
            .distinguished_name
            .push(DnType::CommonName, host.name.clone());
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ClientAuth];
        let dir = out.join(&host.name);
        write_host_dir(
            &dir,
            &ca_pem,
            &params,
            &issuer,
            &HostFile::Actors {
                run_id: plan.run_id.clone(),
                host,
                all_actors: plan.learner_actors + plan.actor_hosts * plan.actors_per_host,
            },
        )?;
        write_file(&dir.join(VERIFYING_KEY_FILE), &verifying_key, 0o644)?;
        made.push(dir);
    }
    Ok(made)
}

/// Writes one host's directory: the CA certificate, a new key and its certificate signed by
/// `issuer`, and the host file.
fn write_host_dir(
    dir: &Path,
    ca_pem: &str,
    params: &CertificateParams,
    issuer: &Issuer<'_, KeyPair>,
    host: &HostFile,
) -> Result<(), KeysError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| KeysError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let who = dir.display().to_string();
    let key = KeyPair::generate().map_err(|source| KeysError::Certificate {
        who: who.clone(),
        source,
    })?;
    let cert = params
        .signed_by(&key, issuer)
        .map_err(|source| KeysError::Certificate { who, source })?;
    write_file(&dir.join(CA_FILE), ca_pem.as_bytes(), 0o644)?;
    write_file(&dir.join(CERT_FILE), cert.pem().as_bytes(), 0o644)?;
    write_secret(&dir.join(KEY_FILE), key.serialize_pem().as_bytes())?;
    let path = dir.join(HOST_FILE);
    let text = serde_json::to_vec_pretty(host).map_err(|source| KeysError::HostFile {
        path: path.clone(),
        source,
    })?;
    write_file(&path, &text, 0o644)
}

/// A file only its owner may read.
fn write_secret(path: &Path, bytes: &[u8]) -> Result<(), KeysError> {
    write_file(path, bytes, 0o600)
}

fn write_file(path: &Path, bytes: &[u8], mode: u32) -> Result<(), KeysError> {
    use std::os::unix::fs::OpenOptionsExt;
    let io = |source| KeysError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(io)?;
    file.write_all(bytes).map_err(io)
}

/// One host's key directory, read and checked.
#[derive(Debug, Clone)]
pub struct HostKeys {
    /// The directory.
    pub dir: PathBuf,
    /// Who the host is.
    pub host: HostFile,
}

impl HostKeys {
    /// Reads `dir`'s host file and checks that the files the host needs are there.
    pub fn load(dir: &Path) -> Result<HostKeys, KeysError> {
        let path = dir.join(HOST_FILE);
        let text = std::fs::read(&path).map_err(|source| KeysError::Io {
            path: path.clone(),
            source,
        })?;
        let host: HostFile =
            serde_json::from_slice(&text).map_err(|source| KeysError::HostFile { path, source })?;
        let keys = HostKeys {
            dir: dir.to_path_buf(),
            host,
        };
        let own = match keys.host {
            HostFile::Learner { .. } => SIGNING_KEY_FILE,
            HostFile::Actors { .. } => VERIFYING_KEY_FILE,
        };
        for file in [CA_FILE, CERT_FILE, KEY_FILE, own] {
            let path = keys.file(file);
            std::fs::metadata(&path).map_err(|source| KeysError::Io { path, source })?;
        }
        Ok(keys)
    }

    /// Refuses keys that are not this host's part of run `run_id`: the learner host's (when
    /// `learner`) for the remote actors `ids`, or an actor host's for its actors `ids`.
    pub fn check(&self, run_id: &str, learner: bool, ids: Range<u32>) -> Result<(), KeysError> {
        let dir = self.dir.display();
        let invalid = |what: String| Err(KeysError::Invalid(format!("{dir}: {what}")));
        if self.host.run_id() != run_id {
            return invalid(format!(
                "the keys are run {}'s, not run {run_id}'s",
                self.host.run_id()
            ));
        }
        let covered = match (&self.host, learner) {
            (HostFile::Learner { actor_hosts, .. }, true) => {
                let start = actor_hosts.first().map_or(0, |h| h.first_actor);
                start..actor_hosts.last().map_or(start, |h| h.ids().end)
            }
            (HostFile::Actors { host, .. }, false) => host.ids(),
            (_, true) => return invalid("an actor host's keys, not the learner host's".into()),
            (_, false) => return invalid("the learner host's keys, not an actor host's".into()),
        };
        if covered != ids {
            return invalid(format!(
                "the keys are for actors {covered:?}, but this host has {ids:?} (`supervisor \
                 keys --learner-actors` is the learner host's --actors)"
            ));
        }
        Ok(())
    }

    /// A file of the directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The bytes of a file of the directory.
    pub fn read(&self, name: &str) -> Result<Vec<u8>, KeysError> {
        let path = self.file(name);
        std::fs::read(&path).map_err(|source| KeysError::Io { path, source })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> KeysPlan {
        KeysPlan {
            run_id: "r".into(),
            learner_actors: 2,
            actor_hosts: 2,
            actors_per_host: 3,
            learner_names: vec!["localhost".into(), "127.0.0.1".into()],
        }
    }

    #[test]
    fn actor_hosts_get_consecutive_ids_after_the_learner_hosts() {
        let hosts = plan().hosts();
        assert_eq!(hosts[0].ids(), 2..5);
        assert_eq!(hosts[1].ids(), 5..8);
        assert_eq!(hosts[1].name, "actors-1");
    }

    #[test]
    fn each_host_gets_what_it_needs_and_the_set_is_never_overwritten() -> anyhow::Result<()> {
        let out = std::env::temp_dir().join(format!("throng-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let made = make(&plan(), &out)?;
        assert_eq!(made.len(), 3);
        let learner = HostKeys::load(&out.join(LEARNER))?;
        let HostFile::Learner { actor_hosts, .. } = &learner.host else {
            anyhow::bail!("the learner's host file is {:?}", learner.host);
        };
        assert_eq!(actor_hosts, &plan().hosts());
        let actors = HostKeys::load(&out.join("actors-1"))?;
        assert_eq!(
            actors.host,
            HostFile::Actors {
                run_id: "r".into(),
                host: plan().hosts()[1].clone(),
                all_actors: 8,
            }
        );
        // The signing key stays on the learner host; the actor hosts get its public half.
        assert!(!actors.file(SIGNING_KEY_FILE).exists());
        assert_eq!(actors.read(VERIFYING_KEY_FILE)?.len(), 32);
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(learner.file(KEY_FILE))?
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "the private key is readable by others");
        assert!(matches!(make(&plan(), &out), Err(KeysError::Exists(_))));
        std::fs::remove_dir_all(&out)?;
        Ok(())
    }
}
