//! Weight packing: a network's parameters as one flat `[f32]` and back, with the layout id and
//! checksum that travel in the `weights` header.
//!
//! Parameters are visited in field-declaration order (burn's `ModuleVisitor` / `ModuleMapper`),
//! so the learner's and the actors' copies of the same network agree on where each value goes.
//! The layout id hashes every parameter's shape in that order: weights for a differently shaped
//! network are refused instead of silently loaded into the wrong places.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

use throng_shared::checksum::checksum_f32;
use throng_shared::seed::mix64;
use throng_shared::wire::WeightsHeader;

/// Why a weights message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    /// The header names another parameter layout.
    #[error("weights layout {got:#018x} does not match this network's {expected:#018x}")]
    Layout {
        /// This network's layout id.
        expected: u64,
        /// The message's.
        got: u64,
    },
    /// The payload has the wrong number of values.
    #[error("weights carry {got} values, this network has {expected}")]
    Length {
        /// This network's parameter count.
        expected: usize,
        /// The message's.
        got: usize,
    },
    /// The payload does not match its checksum.
    #[error("weights checksum mismatch (header {expected:#018x}, payload {got:#018x})")]
    Checksum {
        /// The header's checksum.
        expected: u64,
        /// The payload's.
        got: u64,
    },
}

struct Shapes {
    hash: u64,
    count: usize,
}

impl ModuleVisitor for Shapes {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let shape = param.lazy_shape();
        self.hash = mix64(self.hash ^ D as u64);
        for d in shape.dims::<D>() {
            self.hash = mix64(self.hash ^ d as u64);
        }
        self.count += shape.num_elements();
    }
}

/// The identity of `module`'s parameter layout (shapes in visit order).
pub fn layout_id<M: Module>(module: &M) -> u64 {
    let mut shapes = Shapes {
        hash: 0x7468_726f_6e67,
        count: 0,
    };
    module.visit(&mut shapes);
    shapes.hash
}

/// Number of float parameters of `module`.
pub fn parameter_count<M: Module>(module: &M) -> usize {
    let mut shapes = Shapes { hash: 0, count: 0 };
    module.visit(&mut shapes);
    shapes.count
}

struct Flatten<'a> {
    out: &'a mut Vec<f32>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let data = param.val().into_data();
        match data.as_slice::<f32>() {
            Ok(values) => self.out.extend_from_slice(values),
            // Networks here are f32 throughout; another dtype would be converted.
            Err(_) => self.out.extend(data.iter::<f32>()),
        }
    }
}

/// Appends `module`'s parameters to `out`, in visit order.
pub fn flatten_into<M: Module>(module: &M, out: &mut Vec<f32>) {
    module.visit(&mut Flatten { out });
}

/// `module`'s parameters as one vector.
pub fn flatten<M: Module>(module: &M) -> Vec<f32> {
    let mut out = Vec::with_capacity(parameter_count(module));
    flatten_into(module, &mut out);
    out
}

struct Unflatten<'a> {
    values: &'a [f32],
    offset: usize,
}

impl ModuleMapper for Unflatten<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let shape = tensor.shape();
        let n = shape.num_elements();
        let values = self.values[self.offset..self.offset + n].to_vec();
        self.offset += n;
        let require_grad = tensor.is_require_grad();
        let mut fresh = Tensor::<D>::from_data(TensorData::new(values, shape), &tensor.device());
        if require_grad {
            fresh = fresh.require_grad();
        }
        Param::from_mapped_value(id, fresh, mapper)
    }
}

/// `module` with its parameters replaced by `values` (in visit order).
pub fn unflatten<M: Module>(module: M, values: &[f32]) -> Result<M, WeightsError> {
    let expected = parameter_count(&module);
    if values.len() != expected {
        return Err(WeightsError::Length {
            expected,
            got: values.len(),
        });
    }
    Ok(module.map(&mut Unflatten { values, offset: 0 }))
}

/// What a weights header says besides the payload's identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Publication {
    /// Counts publications from 1.
    pub version: u64,
    /// The learner's update count.
    pub learner_step: u64,
    /// The lockstep round these weights close (0 in asynchronous mode).
    pub round: u64,
    /// The curriculum's crowd size.
    pub pedestrians: u32,
    /// The curriculum stage.
    pub stage: u32,
}

/// The header for publishing `values` of a network with layout `layout_id`.
pub fn header(values: &[f32], layout_id: u64, publication: Publication) -> WeightsHeader {
    WeightsHeader {
        version: publication.version,
        learner_step: publication.learner_step,
        checksum: checksum_f32(values),
        layout_id,
        round: publication.round,
        len: values.len() as u64,
        pedestrians: publication.pedestrians,
        stage: publication.stage,
    }
}

/// Checks a received weights message against the network it is meant for.
pub fn verify(header: &WeightsHeader, values: &[f32], layout_id: u64) -> Result<(), WeightsError> {
    if header.layout_id != layout_id {
        return Err(WeightsError::Layout {
            expected: layout_id,
            got: header.layout_id,
        });
    }
    if header.len != values.len() as u64 {
        return Err(WeightsError::Length {
            expected: header.len as usize,
            got: values.len(),
        });
    }
    let got = checksum_f32(values);
    if got != header.checksum {
        return Err(WeightsError::Checksum {
            expected: header.checksum,
            got,
        });
    }
    Ok(())
}

/// Why a policy file was refused.
#[derive(Debug, thiserror::Error)]
pub enum PolicyFileError {
    /// It could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// It is not a throng policy file, or it is cut short.
    #[error("{}: not a complete throng policy file ({reason})", path.display())]
    Malformed {
        /// The file.
        path: std::path::PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// Its checksum does not match: it was damaged.
    #[error("{}: corrupt (checksum mismatch)", path.display())]
    Corrupt {
        /// The file.
        path: std::path::PathBuf,
    },
    /// Its embedded configuration does not parse.
    #[error("{}: {source}", path.display())]
    Config {
        /// The file.
        path: std::path::PathBuf,
        /// The configuration error.
        source: throng_shared::config::ConfigError,
    },
}

/// The policy file's magic, which is also its format: `THRNGPL2` has XXH3 checksums; the first
/// format's `THRNGPOL` is refused by name.
const POLICY_MAGIC: &[u8; 8] = b"THRNGPL2";
const POLICY_MAGIC_V1: &[u8; 8] = b"THRNGPOL";

/// A trained acting network on disk: the configuration it was trained with (which fixes its
/// shape and action space), its weights header and its flat parameters.
///
/// Layout: magic, u64 length of the configuration TOML, the TOML, the header's fields as u64/u32
/// little-endian, the parameters as f32 little-endian, and the checksum of all that.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyFile {
    /// The training configuration.
    pub config: throng_shared::config::Config,
    /// Version, layout id and checksum of `values`.
    pub header: WeightsHeader,
    /// The parameters in visit order.
    pub values: Vec<f32>,
}

impl PolicyFile {
    /// Writes the file (crash-safe).
    pub fn write(&self, path: &std::path::Path) -> Result<(), PolicyFileError> {
        let config = self.config.to_toml();
        let h = &self.header;
        let mut bytes = Vec::with_capacity(64 + config.len() + self.values.len() * 4);
        bytes.extend_from_slice(POLICY_MAGIC);
        bytes.extend_from_slice(&(config.len() as u64).to_le_bytes());
        bytes.extend_from_slice(config.as_bytes());
        for word in [
            h.version,
            h.learner_step,
            h.checksum,
            h.layout_id,
            h.round,
            h.len,
        ] {
            bytes.extend_from_slice(&word.to_le_bytes());
        }
        bytes.extend_from_slice(&h.pedestrians.to_le_bytes());
        bytes.extend_from_slice(&h.stage.to_le_bytes());
        for v in &self.values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let sum = throng_shared::checksum::checksum(&bytes);
        bytes.extend_from_slice(&sum.to_le_bytes());
        throng_shared::run::write_atomic(path, &bytes).map_err(|source| PolicyFileError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads and checks a file written by [`PolicyFile::write`].
    pub fn read(path: &std::path::Path) -> Result<PolicyFile, PolicyFileError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let malformed = |reason: &str| PolicyFileError::Malformed {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        if bytes.len() >= 8 && &bytes[..8] == POLICY_MAGIC_V1 {
            return Err(malformed(
                "a policy file of format 1 (an older throng); this build reads format 2",
            ));
        }
        if bytes.len() < 16 + 8 || &bytes[..8] != POLICY_MAGIC {
            return Err(malformed("no policy header"));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let mut sum = [0u8; 8];
        sum.copy_from_slice(tail);
        if throng_shared::checksum::checksum(body) != u64::from_le_bytes(sum) {
            return Err(PolicyFileError::Corrupt {
                path: path.to_path_buf(),
            });
        }
        let mut at: usize = 8;
        let mut take = |n: usize| -> Result<&[u8], PolicyFileError> {
            let end = at
                .checked_add(n)
                .ok_or_else(|| malformed("a length overflows"))?;
            let piece = body.get(at..end).ok_or_else(|| malformed("cut short"))?;
            at += n;
            Ok(piece)
        };
        let word = |b: &[u8]| {
            let mut w = [0u8; 8];
            w.copy_from_slice(b);
            u64::from_le_bytes(w)
        };
        let config_len = word(take(8)?) as usize;
        let config_text = std::str::from_utf8(take(config_len)?)
            .map_err(|_| malformed("configuration is not UTF-8"))?;
        let config = throng_shared::config::Config::from_saved_toml(
            config_text,
            &path.display().to_string(),
        )
        .map_err(|source| PolicyFileError::Config {
            path: path.to_path_buf(),
            source,
        })?;
        let mut fields = [0u64; 6];
        for f in &mut fields {
            *f = word(take(8)?);
        }
        let small = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let pedestrians = small(take(4)?);
        let stage = small(take(4)?);
        let header = WeightsHeader {
            version: fields[0],
            learner_step: fields[1],
            checksum: fields[2],
            layout_id: fields[3],
            round: fields[4],
            len: fields[5],
            pedestrians,
            stage,
        };
        let bytes_of_values = usize::try_from(header.len)
            .ok()
            .and_then(|n| n.checked_mul(4))
            .ok_or_else(|| malformed("the value count overflows"))?;
        let rest = take(bytes_of_values)?;
        let values: Vec<f32> = rest
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok(PolicyFile {
            config,
            header,
            values,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{NetworkSpec, ObservationBatch, QNetwork, initialize};
    use throng_shared::config::Config;
    use throng_shared::seed::Rng;
    use throng_shared::wire::{FRAMES, MAX_BEAMS, Observation, STATE_DIM};

    fn observation(seed: u64) -> Observation {
        let mut rng = Rng::new(seed);
        let mut obs = Observation {
            scans: [[0; MAX_BEAMS]; FRAMES],
            scan_ids: [0; FRAMES],
            state: [0.0; STATE_DIM],
        };
        for frame in &mut obs.scans {
            for r in frame.iter_mut() {
                *r = rng.below(10_000) as u16;
            }
        }
        for s in &mut obs.state {
            *s = rng.range(-1.0, 1.0) as f32;
        }
        obs
    }

    #[test]
    fn pack_then_unpack_gives_an_identical_forward() {
        let config = Config::default();
        let device = Device::flex();
        let spec = NetworkSpec::q_network(&config);
        let trained = initialize(QNetwork::new(&spec, &device), &mut Rng::new(11));
        let values = flatten(&trained);
        let message = header(
            &values,
            layout_id(&trained),
            Publication {
                version: 3,
                learner_step: 60,
                ..Publication::default()
            },
        );

        // The receiving side: another freshly initialised network of the same shape.
        let receiver = initialize(QNetwork::new(&spec, &device), &mut Rng::new(99));
        verify(&message, &values, layout_id(&receiver)).unwrap();
        let loaded = unflatten(receiver, &values).unwrap();

        let mut batch = ObservationBatch::for_config(&config);
        batch.push(&observation(1));
        batch.push(&observation(2));
        let (scans, state) = batch.to_tensors(&device);
        let a = trained.forward(scans.clone(), state.clone()).into_data();
        let b = loaded.forward(scans, state).into_data();
        assert_eq!(
            a.try_to_vec::<f32>().unwrap(),
            b.try_to_vec::<f32>().unwrap()
        );
    }

    #[test]
    fn policy_files_round_trip_and_refuse_damage() {
        let config = Config::default();
        let q = QNetwork::new(&NetworkSpec::q_network(&config), &Device::flex());
        let values = flatten(&q);
        let file = PolicyFile {
            config: config.clone(),
            header: header(
                &values,
                layout_id(&q),
                Publication {
                    version: 4,
                    ..Publication::default()
                },
            ),
            values,
        };
        let path =
            std::env::temp_dir().join(format!("throng-policy-{}.weights", std::process::id()));
        file.write(&path).unwrap();
        assert_eq!(PolicyFile::read(&path).unwrap(), file);
        let mut bytes = std::fs::read(&path).unwrap();
        let middle = bytes.len() / 2;
        bytes[middle] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(
            PolicyFile::read(&path),
            Err(PolicyFileError::Corrupt { .. })
        ));
        std::fs::write(&path, &bytes[..100]).unwrap();
        assert!(PolicyFile::read(&path).is_err());
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn wrong_layout_length_or_checksum_is_refused() {
        let config = Config::default();
        let device = Device::flex();
        let q = QNetwork::new(&NetworkSpec::q_network(&config), &device);
        let values = flatten(&q);
        let id = layout_id(&q);
        let good = header(
            &values,
            id,
            Publication {
                version: 1,
                ..Publication::default()
            },
        );

        let other = Config::from_toml("[network]\nhidden = [64]\n", "t").unwrap();
        let other_q = QNetwork::new(&NetworkSpec::q_network(&other), &device);
        assert!(matches!(
            verify(&good, &values, layout_id(&other_q)),
            Err(WeightsError::Layout { .. })
        ));
        let mut corrupt = values.clone();
        corrupt[17] += 1.0;
        assert!(matches!(
            verify(&good, &corrupt, id),
            Err(WeightsError::Checksum { .. })
        ));
        assert!(matches!(
            verify(&good, &values[1..], id),
            Err(WeightsError::Length { .. })
        ));
        assert!(matches!(
            unflatten(q, &values[1..]),
            Err(WeightsError::Length { .. })
        ));
    }
}
