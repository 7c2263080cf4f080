//! The on-disk data set: one safetensors file per split, readable from numpy
//! and PyTorch, written atomically and validated on load.
//!
//! Tensors: `images` u8 [U, N, T, C, H, W], `states` f32 [U, N, T, S],
//! `controls` f32 [U, m], `time` f32 [T]; the header's metadata names the
//! system, seed, dt, generator, the MJCF's hash and the anti-aliasing factor. The header is written here
//! (not by the safetensors crate) because the crate orders metadata keys by
//! hash-map iteration, which would make files differ run to run.
use crate::error::{Error, Result};
use crate::files::write_temp;
use crate::system::{SystemKind, SystemSpec};
use safetensors::{Dtype, SafeTensors};
use std::collections::BTreeMap;
use std::path::Path;

/// Value of the `format` metadata key of every lagvae data set.
pub const FORMAT: &str = "lagvae-dataset";
/// Version of the layout described above.
pub const FORMAT_VERSION: &str = "2";

/// Provenance of a data set split.
#[derive(Debug, Clone, PartialEq)]
pub struct DataMeta {
    /// Seed of the initial conditions.
    pub seed: u64,
    /// Frame length in seconds.
    pub dt: f64,
    /// Program and version that wrote it.
    pub generator: String,
    /// SHA-256 of the MJCF the frames were simulated and drawn from.
    pub mjcf_sha256: String,
    /// `train` or `test`.
    pub split: String,
}

/// One split of a data set, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct DataSet {
    /// Which system.
    pub system: SystemKind,
    /// Provenance.
    pub meta: DataMeta,
    /// Number of constant controls U.
    pub n_controls: usize,
    /// Trajectories per control N.
    pub n_traj: usize,
    /// Frames per trajectory T.
    pub n_frames: usize,
    /// u8 [U, N, T, C, H, W].
    pub images: Vec<u8>,
    /// f32 [U, N, T, S].
    pub states: Vec<f32>,
    /// f32 [U, m].
    pub controls: Vec<f32>,
    /// f32 [T], seconds.
    pub time: Vec<f32>,
}

impl DataSet {
    /// The system's description.
    pub fn spec(&self) -> &'static SystemSpec {
        self.system.spec()
    }

    /// Shape of `images`.
    pub fn images_shape(&self) -> [usize; 6] {
        let img = self.spec().image;
        [
            self.n_controls,
            self.n_traj,
            self.n_frames,
            img.channels,
            img.height,
            img.width,
        ]
    }

    /// Shape of `states`.
    pub fn states_shape(&self) -> [usize; 4] {
        [
            self.n_controls,
            self.n_traj,
            self.n_frames,
            self.spec().state_dim(),
        ]
    }

    /// Frame t of trajectory n under control u (C x H x W).
    pub fn image(&self, u: usize, n: usize, t: usize) -> &[u8] {
        let len = self.spec().image.len();
        let i = (u * self.n_traj + n) * self.n_frames + t;
        &self.images[i * len..(i + 1) * len]
    }

    /// State at frame t of trajectory n under control u.
    pub fn state(&self, u: usize, n: usize, t: usize) -> &[f32] {
        let s = self.spec().state_dim();
        let i = (u * self.n_traj + n) * self.n_frames + t;
        &self.states[i * s..(i + 1) * s]
    }

    /// Control vector u.
    pub fn control(&self, u: usize) -> &[f32] {
        let m = self.spec().control_dim();
        &self.controls[u * m..(u + 1) * m]
    }

    fn check_lengths(&self) -> Result<()> {
        let prod = |s: &[usize]| s.iter().product::<usize>();
        let want = [
            ("images", prod(&self.images_shape()), self.images.len()),
            ("states", prod(&self.states_shape()), self.states.len()),
            (
                "controls",
                self.n_controls * self.spec().control_dim(),
                self.controls.len(),
            ),
            ("time", self.n_frames, self.time.len()),
        ];
        for (name, expect, got) in want {
            if expect != got {
                return Err(Error::invalid(
                    "data set",
                    format!("{name} holds {got} values, its shape needs {expect}"),
                ));
            }
        }
        Ok(())
    }
}

fn f32_bytes(xs: &[f32]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The safetensors header of a split and its f32 tensors' bytes, in file order.
fn header_and_parts(ds: &DataSet) -> Result<(Vec<u8>, Vec<Vec<u8>>)> {
    ds.check_lengths()?;
    let spec = ds.spec();
    let mut meta = BTreeMap::new();
    meta.insert("format", FORMAT.to_string());
    meta.insert("format_version", FORMAT_VERSION.to_string());
    meta.insert("system", spec.name.to_string());
    meta.insert("seed", ds.meta.seed.to_string());
    meta.insert("dt", format!("{}", ds.meta.dt));
    meta.insert("generator", ds.meta.generator.clone());
    meta.insert("mjcf_sha256", ds.meta.mjcf_sha256.clone());
    meta.insert("split", ds.meta.split.clone());
    meta.insert("state_layout", spec.state_names().join(","));
    meta.insert("control_layout", spec.control_names.join(","));
    meta.insert("supersample", spec.image.supersample.to_string());

    // f32 tensors first so each starts 4-byte aligned; the u8 images last.
    let parts: Vec<(&str, &str, Vec<usize>, Vec<u8>)> = vec![
        (
            "controls",
            "F32",
            vec![ds.n_controls, spec.control_dim()],
            f32_bytes(&ds.controls),
        ),
        (
            "states",
            "F32",
            ds.states_shape().to_vec(),
            f32_bytes(&ds.states),
        ),
        ("time", "F32", vec![ds.n_frames], f32_bytes(&ds.time)),
    ];
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(&meta).unwrap());
    let mut offset = 0usize;
    let mut data = Vec::new();
    for (name, dtype, shape, bytes) in parts {
        header.insert(
            name.into(),
            serde_json::json!({"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + bytes.len()]}),
        );
        offset += bytes.len();
        data.push(bytes);
    }
    header.insert(
        "images".into(),
        serde_json::json!({"dtype": "U8", "shape": ds.images_shape(), "data_offsets": [offset, offset + ds.images.len()]}),
    );
    let mut text = serde_json::to_vec(&serde_json::Value::Object(header)).unwrap();
    // The data must start 8-byte aligned; safetensors pads the header with spaces.
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    Ok((text, data))
}

/// Writes several files so that either all appear or none does: every temp
/// file is written and synced before the first rename.
pub fn save_datasets(files: &[(&Path, &DataSet)]) -> Result<()> {
    let mut temps = Vec::with_capacity(files.len());
    for (path, ds) in files {
        let (header, parts) = header_and_parts(ds)?;
        temps.push(write_temp(path, |w| {
            w.write_all(&(header.len() as u64).to_le_bytes())?;
            w.write_all(&header)?;
            for p in &parts {
                w.write_all(p)?;
            }
            w.write_all(&ds.images)
        })?);
    }
    for ((path, _), tmp) in files.iter().zip(temps) {
        tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    }
    Ok(())
}

/// Writes one split to `path` atomically.
pub fn save_dataset(path: &Path, ds: &DataSet) -> Result<()> {
    save_datasets(&[(path, ds)])
}

fn bad(path: &Path, why: impl Into<String>) -> Error {
    Error::BadDataSet {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// Reads and validates one split: format, system, MJCF hash, dtypes and shapes.
pub fn load_dataset(path: &Path) -> Result<DataSet> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(path, format!("not a safetensors file ({e})")))?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| bad(path, format!("unreadable header ({e})")))?;
    let meta = header.metadata().clone().ok_or_else(|| {
        bad(
            path,
            "no __metadata__ in the header (written by another program?)",
        )
    })?;
    let get = |k: &str| {
        meta.get(k)
            .cloned()
            .ok_or_else(|| bad(path, format!("metadata key '{k}' missing")))
    };
    if get("format")? != FORMAT {
        return Err(bad(path, format!("metadata 'format' is not '{FORMAT}'")));
    }
    if get("format_version")? != FORMAT_VERSION {
        return Err(bad(
            path,
            format!(
                "format version {} (this lagvae reads {FORMAT_VERSION})",
                get("format_version")?
            ),
        ));
    }
    let system: SystemKind = get("system")?
        .parse()
        .map_err(|e: Error| bad(path, e.to_string()))?;
    let spec = system.spec();
    let hash = get("mjcf_sha256")?;
    if hash != spec.mjcf_sha256() {
        return Err(bad(
            path,
            format!(
                "made from a different {} model (MJCF sha256 {hash}, this build has {}); regenerate it with `lagvae generate`",
                spec.name,
                spec.mjcf_sha256()
            ),
        ));
    }
    let drawn = get("supersample")?;
    if drawn != spec.image.supersample.to_string() {
        return Err(bad(
            path,
            format!(
                "frames anti-aliased with supersample {drawn}, this build draws {} frames with {}; regenerate it with `lagvae generate`",
                spec.name, spec.image.supersample
            ),
        ));
    }
    let parse_num = |k: &str| -> Result<f64> {
        get(k)?
            .parse::<f64>()
            .map_err(|_| bad(path, format!("metadata '{k}' is not a number")))
    };
    let meta = DataMeta {
        seed: get("seed")?
            .parse()
            .map_err(|_| bad(path, "metadata 'seed' is not an integer"))?,
        dt: parse_num("dt")?,
        generator: get("generator")?,
        mjcf_sha256: hash,
        split: get("split")?,
    };

    let tensor = |name: &str, dtype: Dtype, rank: usize| {
        let t = st
            .tensor(name)
            .map_err(|_| bad(path, format!("tensor '{name}' missing")))?;
        if t.dtype() != dtype || t.shape().len() != rank {
            return Err(bad(
                path,
                format!(
                    "tensor '{name}' is {:?} {:?}, expected {dtype:?} of rank {rank}",
                    t.dtype(),
                    t.shape()
                ),
            ));
        }
        Ok(t)
    };
    let images = tensor("images", Dtype::U8, 6)?;
    let states = tensor("states", Dtype::F32, 4)?;
    let controls = tensor("controls", Dtype::F32, 2)?;
    let time = tensor("time", Dtype::F32, 1)?;
    let is = images.shape();
    let (u, n, t) = (is[0], is[1], is[2]);
    let img = spec.image;
    let checks = [
        (
            "images",
            is.to_vec(),
            vec![u, n, t, img.channels, img.height, img.width],
        ),
        (
            "states",
            states.shape().to_vec(),
            vec![u, n, t, spec.state_dim()],
        ),
        (
            "controls",
            controls.shape().to_vec(),
            vec![u, spec.control_dim()],
        ),
        ("time", time.shape().to_vec(), vec![t]),
    ];
    for (name, got, want) in checks {
        if got != want {
            return Err(bad(
                path,
                format!(
                    "tensor '{name}' has shape {got:?}, a {} data set needs {want:?}",
                    spec.name
                ),
            ));
        }
    }
    let floats = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let ds = DataSet {
        system,
        meta,
        n_controls: u,
        n_traj: n,
        n_frames: t,
        images: images.data().to_vec(),
        states: floats(states.data()),
        controls: floats(controls.data()),
        time: floats(time.data()),
    };
    if ds
        .states
        .iter()
        .chain(&ds.controls)
        .chain(&ds.time)
        .any(|x| !x.is_finite())
    {
        return Err(bad(path, "non-finite values in states, controls or time"));
    }
    Ok(ds)
}
