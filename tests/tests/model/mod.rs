//! `pano-model` against PyTorch: the golden fixtures of `tests/golden/` (modules, C2E, whole
//! networks), weight-import errors, and the reference checkpoint of `../shared/fixtures`.
//!
//! Helpers here read safetensors fixtures, build the whole-network weights from the formula of
//! `tests/golden/README.md`, and compare tensors.

mod golden;
mod import;
mod reference;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;

/// The repository root (the `tests` crate sits in it).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repo root")
        .to_path_buf()
}

/// `tests/golden/<case>/<file>`.
pub fn golden_path(case: &str, file: &str) -> PathBuf {
    repo_root().join("tests/golden").join(case).join(file)
}

/// The float32 tensors of a safetensors file, by name.
pub struct Fixture {
    path: PathBuf,
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
}

impl Fixture {
    /// Read `tests/golden/<case>/fixture.safetensors`.
    pub fn golden(case: &str) -> Self {
        Self::read(&golden_path(case, "fixture.safetensors"))
    }

    /// Read a safetensors file of float32 tensors.
    pub fn read(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let st = safetensors::SafeTensors::deserialize(&bytes)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let tensors = st
            .tensors()
            .into_iter()
            .map(|(name, view)| {
                assert_eq!(view.dtype(), safetensors::Dtype::F32, "{name}");
                let data = view
                    .data()
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                    .collect();
                (name, (view.shape().to_vec(), data))
            })
            .collect();
        Self {
            path: path.to_path_buf(),
            tensors,
        }
    }

    /// The tensor `name` on `device`.
    pub fn tensor<const D: usize>(&self, name: &str, device: &Device) -> Tensor<D> {
        let (shape, data) = self
            .tensors
            .get(name)
            .unwrap_or_else(|| panic!("{} has no tensor `{name}`", self.path.display()));
        Tensor::from_data(TensorData::new(data.clone(), shape.clone()), device)
    }

    /// The raw values and shape of `name`.
    pub fn values(&self, name: &str) -> &(Vec<usize>, Vec<f32>) {
        &self.tensors[name]
    }
}

/// One tensor to write: key, shape, row-major values.
pub type Entry = (String, Vec<usize>, Vec<f32>);

/// Write float32 tensors as a plain PyTorch state dict, the zip file `torch.save(state_dict)`
/// writes (PyTorch ≥ 1.6): `archive/data.pkl` holds a protocol-2 pickle of an `OrderedDict` of
/// `torch._utils._rebuild_tensor_v2(storage, offset, shape, stride, False, OrderedDict())`, each
/// storage a persistent id `('storage', torch.FloatStorage, key, 'cpu', numel)` whose bytes are
/// `archive/data/<key>` (the layout of `tests/golden/legacy_pth/zip.pth`, written by PyTorch).
/// No setting besides the tensors: what Depth Anywhere ships.
pub fn write_plain_pth(path: &Path, entries: &[Entry]) {
    use std::io::Write;
    fn text(pkl: &mut Vec<u8>, s: &str) {
        pkl.push(b'X');
        pkl.extend_from_slice(&(s.len() as u32).to_le_bytes());
        pkl.extend_from_slice(s.as_bytes());
    }
    fn int(pkl: &mut Vec<u8>, v: usize) {
        pkl.push(b'J');
        pkl.extend_from_slice(&(v as i32).to_le_bytes());
    }
    fn global(pkl: &mut Vec<u8>, module: &str, name: &str) {
        pkl.extend_from_slice(format!("c{module}\n{name}\n").as_bytes());
    }
    fn tuple(pkl: &mut Vec<u8>, values: &[usize]) {
        pkl.push(b'(');
        values.iter().for_each(|&v| int(pkl, v));
        pkl.push(b't');
    }
    let mut pkl = vec![0x80, 2];
    global(&mut pkl, "collections", "OrderedDict");
    pkl.extend_from_slice(b")R(");
    for (k, (key, shape, _)) in entries.iter().enumerate() {
        text(&mut pkl, key);
        global(&mut pkl, "torch._utils", "_rebuild_tensor_v2");
        pkl.extend_from_slice(b"((");
        text(&mut pkl, "storage");
        global(&mut pkl, "torch", "FloatStorage");
        text(&mut pkl, &k.to_string());
        text(&mut pkl, "cpu");
        int(&mut pkl, shape.iter().product());
        pkl.extend_from_slice(b"tQ");
        int(&mut pkl, 0);
        tuple(&mut pkl, shape);
        let strides: Vec<usize> = (0..shape.len())
            .map(|d| shape[d + 1..].iter().product())
            .collect();
        tuple(&mut pkl, &strides);
        pkl.push(0x89); // NEWFALSE: requires_grad
        global(&mut pkl, "collections", "OrderedDict");
        pkl.extend_from_slice(b")Rt");
        pkl.push(b'R');
    }
    pkl.extend_from_slice(b"u.");
    let file = std::fs::File::create(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut zip = zip::ZipWriter::new(file);
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut put = |name: &str, bytes: &[u8]| {
        zip.start_file(format!("archive/{name}"), stored).unwrap();
        zip.write_all(bytes).unwrap();
    };
    put("data.pkl", &pkl);
    put("byteorder", b"little");
    for (k, (_, _, values)) in entries.iter().enumerate() {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        put(&format!("data/{k}"), &bytes);
    }
    put("version", b"3\n");
    zip.finish().unwrap();
}

/// Write float32 tensors as a safetensors file.
pub fn write_safetensors(path: &Path, entries: &[Entry]) {
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = entries
        .iter()
        .map(|(k, s, v)| {
            (
                k.clone(),
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                s.clone(),
            )
        })
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView)> = bytes
        .iter()
        .map(|(k, b, s)| {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b)
                .expect("consistent tensor");
            (k.clone(), view)
        })
        .collect();
    let data = safetensors::serialize(views, None).expect("serialisable tensors");
    std::fs::write(path, data).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// The deterministic value of state-dict tensor `key` (tests/golden/README.md, "Weight
/// formula"): `base(j) = sin(0.37·j + Σ bytes(key))` in f64, scaled by the kind of tensor.
pub fn formula_value(key: &str, shape: &[usize]) -> Vec<f32> {
    let hash: u64 = key.bytes().map(u64::from).sum();
    let n: usize = shape.iter().product();
    (0..n)
        .map(|j| {
            let base = (0.37 * j as f64 + hash as f64).sin();
            let v = if shape.len() >= 2 {
                let fan_in = n as f64 / shape[0] as f64;
                base * 2.0 / fan_in.sqrt()
            } else if key.ends_with("running_var") {
                1.0 + 0.5 * base.abs()
            } else if key.ends_with(".weight") {
                1.0 + 0.1 * base
            } else {
                0.1 * base
            };
            v as f32
        })
        .collect()
}

/// The whole-network state dict of a golden case, from its `keys.json` and the formula.
pub fn formula_state_dict(case: &str) -> Vec<Entry> {
    let path = golden_path(case, "keys.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let keys: Vec<(String, Vec<usize>)> = serde_json::from_str(&text).expect("[[key, shape], ...]");
    keys.into_iter()
        .map(|(k, s)| {
            let v = formula_value(&k, &s);
            (k, s, v)
        })
        .collect()
}

/// The largest absolute difference between two tensors of the same shape.
pub fn max_abs_diff<const D: usize>(got: Tensor<D>, want: Tensor<D>) -> f32 {
    assert_eq!(got.dims(), want.dims(), "shapes differ");
    (got - want).abs().max().into_scalar::<f32>()
}

/// Read a little-endian float32 C-order `.npy` file: (shape, values).
pub fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &bytes[..6],
        b"\x93NUMPY",
        "{} is not an .npy file",
        path.display()
    );
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => (
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            12,
        ),
    };
    let header = std::str::from_utf8(&bytes[start..start + len]).expect("ASCII header");
    assert!(header.contains("'descr': '<f4'"), "not float32: {header}");
    assert!(
        header.contains("'fortran_order': False"),
        "not C order: {header}"
    );
    let dims = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .expect("a shape");
    let shape = dims
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().expect("an integer dimension"))
        .collect();
    let data = bytes[start + len..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    (shape, data)
}
