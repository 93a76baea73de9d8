//! Parameter checkpoints as safetensors files: one `F32` tensor per weight and bias, named as
//! in [`Parameters::tensors`] (e.g. `"layers.0.weight"`, shape `[out, in]`), written
//! atomically (temporary file in the same directory, `fsync`, rename, `fsync` of the
//! directory).
//!
//! Loading is strict, like PyTorch's `load_state_dict(strict=True)`: a missing tensor, an
//! extra tensor, another dtype or another shape is an error naming the tensor and the
//! expected and found shapes, and the network is left unchanged.

use std::collections::HashMap;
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
    safetensors::serialize(views, metadata).map_err(|e| format_err(Path::new("<memory>"), e))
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
}
