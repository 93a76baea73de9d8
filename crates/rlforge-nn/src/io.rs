//! Parameter checkpoints as safetensors files: one `F32` tensor per weight and bias, named as
//! in [`Parameters::tensors`] (e.g. `"layers.0.weight"`, shape `[out, in]`), written
//! atomically (temporary file in the same directory, `fsync`, rename, `fsync` of the
//! directory).
//!
//! Loading is strict, like PyTorch's `load_state_dict(strict=True)`: a missing tensor, an
//! extra tensor, another dtype or another shape is an error naming the tensor and the
//! expected and found shapes, and the network is left unchanged.
//!
//! **Checksums.** Every file rlforge writes is sealed ([`seal`]): its header is rewritten in
//! a canonical form (keys sorted, so equal contents give equal bytes whatever the order of a
//! `HashMap`) and its metadata carries [`CHECKSUM_KEY`], the CRC-32 of the whole file taken
//! with the checksum's own eight digits as `00000000`. [`verify`] refuses a file whose CRC
//! differs (any flipped bit, any truncation: CRC-32 catches every error burst of up to 32
//! bits), naming the file. Files of earlier versions have no checksum: they load when their
//! metadata keys are exactly those such a file had, so a corruption of the checksum's own
//! key is refused too.

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::{NnError, Result};
use crate::module::Parameters;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> NnError + '_ {
    move |source| NnError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn format_err(path: &Path, e: impl std::fmt::Display) -> NnError {
    NnError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, `fsync`, rename over
/// `path`, then `fsync` of the directory (best effort where directories cannot be opened).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    rlforge_core::fs::write_atomic(path, bytes).map_err(io_err(path))
}

/// The metadata key of a sealed file's CRC-32 (eight lowercase hex digits).
pub const CHECKSUM_KEY: &str = "rlforge_crc32";

/// The placeholder digits the CRC is computed over.
const CRC_PLACEHOLDER: &[u8; 8] = b"00000000";

/// The header length and JSON header of safetensors `bytes`, bounds-checked.
fn header_of<'b>(bytes: &'b [u8], path: &Path) -> Result<(usize, &'b [u8])> {
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
        .ok_or_else(|| format_err(path, "truncated: shorter than the 8-byte header length"))?;
    let end = usize::try_from(n)
        .ok()
        .and_then(|n| n.checked_add(8))
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            format_err(
                path,
                format!(
                    "truncated or corrupted: a header of {n} bytes in a file of {}",
                    bytes.len()
                ),
            )
        })?;
    Ok((end - 8, &bytes[8..end]))
}

/// Where the checksum's digits sit in sealed `bytes` (whose header is `header`).
fn checksum_at(bytes: &[u8], header_len: usize) -> Option<usize> {
    let needle = format!("\"{CHECKSUM_KEY}\":\"");
    let header = &bytes[8..8 + header_len];
    header
        .windows(needle.len())
        .position(|w| w == needle.as_bytes())
        .map(|i| 8 + i + needle.len())
        .filter(|&at| at + 8 <= 8 + header_len)
}

/// Rewrites safetensors `bytes` with a canonical header carrying their CRC-32 (see the
/// module docs).
pub fn seal(bytes: &[u8]) -> Result<Vec<u8>> {
    let path = Path::new("<memory>");
    let (n, header) = header_of(bytes, path)?;
    let mut top: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| format_err(path, e))?;
    let mut meta: BTreeMap<String, String> = match top.remove("__metadata__") {
        Some(m) => serde_json::from_value(m).map_err(|e| format_err(path, e))?,
        None => BTreeMap::new(),
    };
    meta.insert(
        CHECKSUM_KEY.to_owned(),
        String::from_utf8_lossy(CRC_PLACEHOLDER).into(),
    );
    let meta = serde_json::to_value(meta).map_err(|e| format_err(path, e))?;
    top.insert("__metadata__".to_owned(), meta);
    let mut json = serde_json::to_vec(&top).map_err(|e| format_err(path, e))?;
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + json.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&bytes[8 + n..]);
    let at = checksum_at(&out, json.len()).ok_or_else(|| format_err(path, "checksum key lost"))?;
    let crc = crc32fast::hash(&out);
    out[at..at + 8].copy_from_slice(format!("{crc:08x}").as_bytes());
    Ok(out)
}

/// Checks sealed `bytes` (named `path` in errors) against their checksum. A file without
/// one (written before checksums) passes only if its metadata keys are exactly one of the
/// `legacy` sets (the keys such files had).
pub fn verify(bytes: &[u8], path: &Path, legacy: &[&[&str]]) -> Result<()> {
    let (n, header) = header_of(bytes, path)?;
    let top: BTreeMap<String, serde_json::Value> = serde_json::from_slice(header)
        .map_err(|e| format_err(path, format!("corrupted header ({e})")))?;
    let meta: BTreeMap<String, String> = match top.get("__metadata__") {
        Some(m) => serde_json::from_value(m.clone())
            .map_err(|e| format_err(path, format!("corrupted metadata ({e})")))?,
        None => BTreeMap::new(),
    };
    let Some(recorded) = meta.get(CHECKSUM_KEY) else {
        let keys: Vec<&str> = meta.keys().map(String::as_str).collect();
        let known = legacy.iter().any(|set| {
            let mut want = set.to_vec();
            want.sort_unstable();
            keys == want
        });
        if !known {
            return Err(format_err(
                path,
                format!(
                    "no {CHECKSUM_KEY:?} checksum and metadata keys {keys:?} (a file without a \
                     checksum has exactly one of {legacy:?}): corrupted, or not an rlforge file"
                ),
            ));
        }
        return Ok(());
    };
    let at = checksum_at(bytes, n)
        .filter(|&at| bytes[at..at + 8] == *recorded.as_bytes())
        .ok_or_else(|| format_err(path, format!("corrupted checksum entry {recorded:?}")))?;
    let mut copy = bytes.to_vec();
    copy[at..at + 8].copy_from_slice(CRC_PLACEHOLDER);
    let crc = format!("{:08x}", crc32fast::hash(&copy));
    if crc != *recorded {
        return Err(format_err(
            path,
            format!(
                "checksum mismatch: the file records CRC-32 {recorded}, its bytes give {crc} \
                 (the file is corrupted or truncated)"
            ),
        ));
    }
    Ok(())
}

/// Serialises the parameters of `net` to safetensors bytes (tensors by name, f32
/// little-endian), with `metadata` stored in the header's `__metadata__`.
pub fn to_safetensors_bytes(
    net: &impl Parameters,
    metadata: Option<HashMap<String, String>>,
) -> Result<Vec<u8>> {
    let params = net.params();
    let specs = net.tensors();
    let data: Vec<Vec<u8>> = specs
        .iter()
        .map(|t| {
            params[t.range()]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect()
        })
        .collect();
    let views = specs
        .iter()
        .zip(&data)
        .map(|(t, d)| {
            TensorView::new(Dtype::F32, t.shape.clone(), d)
                .map(|v| (t.name.clone(), v))
                .map_err(|e| format_err(Path::new("<memory>"), e))
        })
        .collect::<Result<Vec<_>>>()?;
    let bytes = safetensors::serialize(views, metadata)
        .map_err(|e| format_err(Path::new("<memory>"), e))?;
    seal(&bytes)
}

/// Saves the parameters of `net` to `path` (atomically).
pub fn save_safetensors(net: &impl Parameters, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), "rlforge-nn".to_string());
    let bytes = to_safetensors_bytes(net, Some(meta)).map_err(|e| match e {
        NnError::Format { message, .. } => NnError::Format {
            path: path.to_path_buf(),
            message,
        },
        other => other,
    })?;
    write_atomic(path, &bytes)
}

/// Loads parameters from safetensors `bytes` (named `path` in errors) into `net`; strict, and
/// `net` is unchanged on error.
pub fn load_safetensors_bytes(net: &mut impl Parameters, bytes: &[u8], path: &Path) -> Result<()> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| format_err(path, e))?;
    let specs = net.tensors();
    let mut staged = net.params().to_vec();
    for t in &specs {
        let view = st.tensor(&t.name).map_err(|_| NnError::MissingTensor {
            path: path.to_path_buf(),
            name: t.name.clone(),
            expected: t.shape.clone(),
        })?;
        if view.dtype() != Dtype::F32 {
            return Err(NnError::DtypeMismatch {
                path: path.to_path_buf(),
                name: t.name.clone(),
                found: format!("{:?}", view.dtype()),
            });
        }
        if view.shape() != t.shape.as_slice() {
            return Err(NnError::ShapeMismatch {
                path: path.to_path_buf(),
                name: t.name.clone(),
                expected: t.shape.clone(),
                found: view.shape().to_vec(),
            });
        }
        for (dst, chunk) in staged[t.range()]
            .iter_mut()
            .zip(view.data().chunks_exact(4))
        {
            *dst = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
    }
    let mut names: Vec<&str> = st.names();
    names.sort_unstable();
    if let Some(extra) = names.iter().find(|n| !specs.iter().any(|t| t.name == **n)) {
        return Err(NnError::UnexpectedTensor {
            path: path.to_path_buf(),
            name: extra.to_string(),
        });
    }
    net.params_mut().copy_from_slice(&staged);
    Ok(())
}

/// Loads parameters saved by [`save_safetensors`] from `path` into `net` (strict).
pub fn load_safetensors(net: &mut impl Parameters, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    let bytes = fs::read(path).map_err(io_err(path))?;
    verify(&bytes, path, &[&["format"]])?;
    load_safetensors_bytes(net, &bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::activation::Activation;
    use crate::mlp::{Mlp, MlpSpec};
    use crate::{ActorCritic, ActorCriticSpec, Architecture};
    use rlforge_core::Rng;

    fn tmpdir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("rlforge-nn-io-{tag}-{}", std::process::id()));
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let dir = tmpdir("rt");
        let mut rng = Rng::seed_from_u64(1);
        let spec = ActorCriticSpec {
            architecture: Architecture::Shared,
            log_std_dim: 2,
            log_std_init: -0.25,
            ..Default::default()
        };
        let a = ActorCritic::new(spec.clone(), &mut rng).unwrap();
        let path = dir.join("ac.safetensors");
        save_safetensors(&a, &path).unwrap();
        let mut b = ActorCritic::new(spec, &mut Rng::seed_from_u64(2)).unwrap();
        assert_ne!(a.params(), b.params());
        load_safetensors(&mut b, &path).unwrap();
        assert_eq!(a.params(), b.params());
        // The file is plain safetensors with per-layer names and shapes.
        let bytes = fs::read(&path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        assert_eq!(
            st.tensor("trunk.layers.1.weight").unwrap().shape(),
            &[64, 64]
        );
        assert_eq!(st.tensor("log_std").unwrap().shape(), &[2]);
        // No temporary file is left behind.
        let left: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left.len(), 1, "{left:?}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mismatched_architecture_names_tensor_and_shapes() {
        let dir = tmpdir("mm");
        let path = dir.join("mlp.safetensors");
        let small = Mlp::new(MlpSpec::new(
            &[4, 32, 2],
            Activation::Tanh,
            Activation::Identity,
        ))
        .unwrap();
        save_safetensors(&small, &path).unwrap();
        let mut big = Mlp::new(MlpSpec::new(
            &[4, 64, 2],
            Activation::Tanh,
            Activation::Identity,
        ))
        .unwrap();
        let before = big.params().to_vec();
        let err = load_safetensors(&mut big, &path).unwrap_err();
        match &err {
            NnError::ShapeMismatch {
                name,
                expected,
                found,
                ..
            } => {
                assert_eq!(name, "layers.0.weight");
                assert_eq!(expected, &vec![64, 4]);
                assert_eq!(found, &vec![32, 4]);
            }
            other => panic!("unexpected {other}"),
        }
        assert!(err.to_string().contains("layers.0.weight") && err.to_string().contains("[64, 4]"));
        assert_eq!(big.params(), &before[..]);
        // Deeper net: missing tensor; shallower: unexpected tensor.
        let mut deep = Mlp::new(MlpSpec::new(
            &[4, 32, 2, 2],
            Activation::Tanh,
            Activation::Identity,
        ))
        .unwrap();
        assert!(
            matches!(load_safetensors(&mut deep, &path), Err(NnError::MissingTensor { ref name, .. }) if name == "layers.2.weight")
        );
        let deep_path = dir.join("deep.safetensors");
        save_safetensors(&deep, &deep_path).unwrap();
        let mut small2 = small.clone();
        let e = load_safetensors(&mut small2, &deep_path).unwrap_err();
        assert!(
            matches!(
                e,
                NnError::ShapeMismatch { .. } | NnError::UnexpectedTensor { .. }
            ),
            "{e}"
        );
        // Not a safetensors file / missing file.
        fs::write(dir.join("junk"), b"not a checkpoint").unwrap();
        assert!(matches!(
            load_safetensors(&mut small2, dir.join("junk")),
            Err(NnError::Format { .. })
        ));
        assert!(matches!(
            load_safetensors(&mut small2, dir.join("absent")),
            Err(NnError::Io { .. })
        ));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unexpected_tensor_and_dtype_errors() {
        let net = Mlp::new(MlpSpec::new(
            &[2, 2],
            Activation::Tanh,
            Activation::Identity,
        ))
        .unwrap();
        let mut bytes_views: Vec<(String, TensorView<'_>)> = Vec::new();
        let w = [0u8; 16];
        let b = [0u8; 8];
        let x = [0u8; 4];
        bytes_views.push((
            "layers.0.weight".into(),
            TensorView::new(Dtype::F32, vec![2, 2], &w).unwrap(),
        ));
        bytes_views.push((
            "layers.0.bias".into(),
            TensorView::new(Dtype::F32, vec![2], &b).unwrap(),
        ));
        bytes_views.push((
            "extra".into(),
            TensorView::new(Dtype::F32, vec![1], &x).unwrap(),
        ));
        let bytes = safetensors::serialize(bytes_views, None).unwrap();
        let mut n = net.clone();
        let e = load_safetensors_bytes(&mut n, &bytes, Path::new("x")).unwrap_err();
        assert!(
            matches!(e, NnError::UnexpectedTensor { ref name, .. } if name == "extra"),
            "{e}"
        );
        let views = vec![
            (
                "layers.0.weight".to_string(),
                TensorView::new(Dtype::F64, vec![2, 1], &w).unwrap(),
            ),
            (
                "layers.0.bias".to_string(),
                TensorView::new(Dtype::F32, vec![2], &b).unwrap(),
            ),
        ];
        let bytes = safetensors::serialize(views, None).unwrap();
        let e = load_safetensors_bytes(&mut n, &bytes, Path::new("x")).unwrap_err();
        assert!(matches!(e, NnError::DtypeMismatch { .. }), "{e}");
    }

    /// Sealed bytes do not depend on the order of the metadata map, verify accepts them,
    /// and rejects every single-bit flip of a small file; files without a checksum load only
    /// with exactly a legacy key set.
    #[test]
    fn seal_is_canonical_and_verify_catches_every_bit_flip() {
        let x = 1.5f32.to_le_bytes();
        let view = || {
            vec![(
                "t".to_string(),
                TensorView::new(Dtype::F32, vec![1], &x).unwrap(),
            )]
        };
        let mut outs = Vec::new();
        for _ in 0..8 {
            let meta: HashMap<String, String> = (0..6)
                .map(|i| (format!("key{i}"), format!("value {i}")))
                .collect();
            outs.push(seal(&safetensors::serialize(view(), Some(meta)).unwrap()).unwrap());
        }
        assert!(
            outs.windows(2).all(|w| w[0] == w[1]),
            "sealed bytes are canonical"
        );
        let sealed = &outs[0];
        let p = Path::new("f.safetensors");
        verify(sealed, p, &[]).unwrap();
        // Still a safetensors file other readers take.
        SafeTensors::deserialize(sealed).unwrap();
        for bit in 0..8 * sealed.len() {
            let mut b = sealed.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            let e = verify(&b, p, &[&["key0", "key1", "key2", "key3", "key4", "key5"]]);
            assert!(e.is_err(), "bit {bit} flipped and accepted");
        }
        for len in 0..sealed.len() {
            assert!(
                verify(&sealed[..len], p, &[]).is_err(),
                "truncated to {len}"
            );
        }
        let legacy = safetensors::serialize(
            view(),
            Some(HashMap::from([(
                "format".to_string(),
                "rlforge-nn".to_string(),
            )])),
        )
        .unwrap();
        verify(&legacy, p, &[&["format"]]).unwrap();
        let e = verify(&legacy, p, &[&["other"]]).unwrap_err().to_string();
        assert!(
            e.contains("f.safetensors") && e.contains("no \"rlforge_crc32\""),
            "{e}"
        );
    }
}
