//! All HDF5 code of the crate, as thin helpers over `hdf5-pure` (pure Rust, pinned in
//! `Cargo.toml`): a small in-memory tree of groups, datasets and attributes that is written in
//! one go, and a reader that hands back datasets with their shapes and attributes as plain
//! values. Keeping every `hdf5_pure` call here means a change in that young crate touches one
//! file; CI reads our files back with h5py so a regression cannot pass unseen.
//!
//! Strings are written as variable-length UTF-8 (h5py reads them as `str`, not `bytes`).
//! Datasets are contiguous and uncompressed: populations do not compress, and plain layouts
//! are what every reader handles.

use std::collections::HashMap;
use std::path::Path;

use hdf5_pure::{AttrValue, File, FileBuilder};

/// An HDF5 failure: what, and where in the file.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct H5Error(pub String);

fn h5err(what: &str, e: impl std::fmt::Display) -> H5Error {
    H5Error(format!("{what}: {e}"))
}

/// An attribute value.
#[derive(Clone, Debug, PartialEq)]
pub enum Attr {
    /// A variable-length UTF-8 string.
    Str(String),
    /// A 64-bit float.
    F64(f64),
    /// An unsigned 64-bit integer.
    U64(u64),
    /// A signed 64-bit integer.
    I64(i64),
    /// A 1-D array of floats.
    F64s(Vec<f64>),
    /// A 1-D array of unsigned integers.
    U64s(Vec<u64>),
    /// A 1-D array of variable-length strings.
    Strs(Vec<String>),
}

impl Attr {
    fn into_h5(self) -> AttrValue {
        match self {
            Attr::Str(s) => AttrValue::VarLenString(s),
            Attr::F64(v) => AttrValue::F64(v),
            Attr::U64(v) => AttrValue::U64(v),
            Attr::I64(v) => AttrValue::I64(v),
            Attr::F64s(v) => AttrValue::F64Array(v),
            Attr::U64s(v) => AttrValue::U64Array(v),
            Attr::Strs(v) => AttrValue::VarLenStringArray(v),
        }
    }

    fn from_h5(v: &AttrValue) -> Option<Attr> {
        if let Some(s) = v.as_str() {
            return Some(Attr::Str(s.to_string()));
        }
        match v {
            AttrValue::F64(x) => Some(Attr::F64(*x)),
            AttrValue::U64(x) => Some(Attr::U64(*x)),
            AttrValue::I64(x) => Some(Attr::I64(*x)),
            AttrValue::F64Array(x) => Some(Attr::F64s(x.clone())),
            AttrValue::U64Array(x) => Some(Attr::U64s(x.clone())),
            _ => {
                if let Some(s) = v.as_strings() {
                    Some(Attr::Strs(s.to_vec()))
                } else if let Some(x) = v.as_u64() {
                    Some(Attr::U64(x))
                } else if let Some(x) = v.as_i64() {
                    Some(Attr::I64(x))
                } else {
                    v.as_f64().map(Attr::F64)
                }
            }
        }
    }

    /// The string, if this is one.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Attr::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The value as an unsigned integer, if it is a non-negative integer.
    pub fn as_u64(&self) -> Option<u64> {
        match self {
            Attr::U64(v) => Some(*v),
            Attr::I64(v) => u64::try_from(*v).ok(),
            _ => None,
        }
    }

    /// The value as a float, if it is a float.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Attr::F64(v) => Some(*v),
            _ => None,
        }
    }
}

/// The element values of a dataset.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// 64-bit floats.
    F64(Vec<f64>),
    /// Unsigned 64-bit integers.
    U64(Vec<u64>),
    /// Signed 32-bit integers (mesh connectivity for XDMF readers).
    I32(Vec<i32>),
    /// Signed 8-bit integers (labels).
    I8(Vec<i8>),
}

impl Values {
    fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::U64(v) => v.len(),
            Values::I32(v) => v.len(),
            Values::I8(v) => v.len(),
        }
    }
}

/// A dataset to be written: a name, a shape (C order, last index fastest), values and
/// attributes.
#[derive(Clone, Debug)]
pub struct Dataset {
    name: String,
    shape: Vec<u64>,
    values: Values,
    attrs: Vec<(String, Attr)>,
}

impl Dataset {
    /// Adds an attribute to the dataset.
    pub fn attr(&mut self, name: &str, value: Attr) -> &mut Self {
        self.attrs.push((name.to_string(), value));
        self
    }
}

/// A group to be written (the root group is one too).
#[derive(Clone, Debug, Default)]
pub struct Group {
    attrs: Vec<(String, Attr)>,
    datasets: Vec<Dataset>,
    groups: Vec<(String, Group)>,
}

impl Group {
    /// An empty group.
    pub fn new() -> Group {
        Group::default()
    }

    /// Adds an attribute.
    pub fn attr(&mut self, name: &str, value: Attr) -> &mut Self {
        self.attrs.push((name.to_string(), value));
        self
    }

    /// Adds a dataset of any rank. An empty shape is a scalar-free 1-D dataset of the values.
    ///
    /// # Panics
    /// If the number of values does not match the shape (a programming error).
    pub fn data(&mut self, name: &str, shape: &[usize], values: Values) -> &mut Dataset {
        let shape: Vec<u64> = if shape.is_empty() {
            vec![values.len() as u64]
        } else {
            shape.iter().map(|&n| n as u64).collect()
        };
        assert_eq!(
            shape.iter().product::<u64>() as usize,
            values.len(),
            "dataset {name}: shape {shape:?} does not match {} values",
            values.len()
        );
        self.datasets.push(Dataset {
            name: name.to_string(),
            shape,
            values,
            attrs: Vec::new(),
        });
        self.datasets.last_mut().expect("just pushed")
    }

    /// Adds a float dataset.
    pub fn f64s(&mut self, name: &str, shape: &[usize], values: Vec<f64>) -> &mut Dataset {
        self.data(name, shape, Values::F64(values))
    }

    /// Adds an unsigned-integer dataset.
    pub fn u64s(&mut self, name: &str, shape: &[usize], values: Vec<u64>) -> &mut Dataset {
        self.data(name, shape, Values::U64(values))
    }

    /// The child group `name`, created if absent.
    pub fn group(&mut self, name: &str) -> &mut Group {
        if let Some(i) = self.groups.iter().position(|(n, _)| n == name) {
            return &mut self.groups[i].1;
        }
        self.groups.push((name.to_string(), Group::new()));
        &mut self.groups.last_mut().expect("just pushed").1
    }
}

/// The attribute holding a dataset's CRC-32 (IEEE, of its values' little-endian bytes in
/// C order); every dataset written here carries one and every read verifies it.
pub const CHECKSUM: &str = "crc32";

/// Element types whose little-endian bytes are checksummed.
pub trait LeBytes: Copy {
    /// Bytes per value.
    const SIZE: usize;
    /// Appends the value's little-endian bytes.
    fn put(self, out: &mut Vec<u8>);
}

macro_rules! le_bytes {
    ($($t:ty),*) => {$(
        impl LeBytes for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    )*};
}
le_bytes!(f64, u64, i32, i8);

/// CRC-32 of values, in blocks through a small buffer.
pub fn crc32<T: LeBytes>(values: &[T]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut buf = Vec::with_capacity(8192);
    for block in values.chunks(8192 / T::SIZE) {
        buf.clear();
        block.iter().for_each(|v| v.put(&mut buf));
        h.update(&buf);
    }
    h.finalize()
}

impl Values {
    fn crc32(&self) -> u32 {
        match self {
            Values::F64(v) => crc32(v),
            Values::U64(v) => crc32(v),
            Values::I32(v) => crc32(v),
            Values::I8(v) => crc32(v),
        }
    }
}

fn put_dataset(b: &mut hdf5_pure::DatasetBuilder, d: Dataset) {
    b.set_attr(CHECKSUM, AttrValue::U64(u64::from(d.values.crc32())));
    match &d.values {
        Values::F64(v) => b.with_f64_data(v),
        Values::U64(v) => b.with_u64_data(v),
        Values::I32(v) => b.with_i32_data(v),
        Values::I8(v) => b.with_i8_data(v),
    };
    b.with_shape(&d.shape);
    for (n, a) in d.attrs {
        b.set_attr(&n, a.into_h5());
    }
}

fn build_group(gb: &mut hdf5_pure::GroupBuilder, g: Group) {
    for (n, a) in g.attrs {
        gb.set_attr(&n, a.into_h5());
    }
    for d in g.datasets {
        let name = d.name.clone();
        put_dataset(gb.create_dataset(&name), d);
    }
    for (n, sub) in g.groups {
        let mut sb = gb.create_group(&n);
        build_group(&mut sb, sub);
        gb.add_group(sb.finish());
    }
}

/// Serialises a tree (consumed, so its data is freed as it is copied) into HDF5 bytes.
pub fn to_bytes(root: Group) -> Result<Vec<u8>, H5Error> {
    let mut fb = FileBuilder::new();
    for (n, a) in root.attrs {
        fb.set_attr(&n, a.into_h5());
    }
    for d in root.datasets {
        let name = d.name.clone();
        put_dataset(fb.create_dataset(&name), d);
    }
    for (n, sub) in root.groups {
        let mut gb = fb.create_group(&n);
        build_group(&mut gb, sub);
        fb.add_group(gb.finish());
    }
    fb.finish().map_err(|e| h5err("cannot encode HDF5", e))
}

/// A dataset read back: its shape and values.
#[derive(Clone, Debug, PartialEq)]
pub struct Read<T> {
    /// The shape, C order.
    pub shape: Vec<u64>,
    /// The values, last index fastest.
    pub values: Vec<T>,
}

/// An HDF5 file opened for reading (held in memory).
pub struct Reader {
    file: File,
    /// The file's length: no dataset of a contiguous, uncompressed file holds more bytes.
    len: u64,
    /// Datasets read that carried no checksum (files written before checksums).
    unchecked: std::cell::RefCell<Vec<String>>,
}

/// Runs a closure of the HDF5 reader, turning a panic inside the library (on a damaged file)
/// into an error instead of a crash.
fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, H5Error>) -> Result<T, H5Error> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => Err(H5Error(format!("{what}: the HDF5 structure is damaged"))),
    }
}

/// Runs `f` with the panic message printer silenced, so a library panic on a damaged file
/// that [`guarded`] catches prints nothing.
fn quietly<T>(f: impl FnOnce() -> T) -> T {
    // One swap at a time, so two readers in two threads restore the right hook.
    static SWAP: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = SWAP.lock().unwrap_or_else(|p| p.into_inner());
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let r = f();
    std::panic::set_hook(hook);
    r
}

impl Reader {
    /// Opens and parses a file.
    pub fn open(path: &Path) -> Result<Reader, H5Error> {
        let bytes = std::fs::read(path).map_err(|e| H5Error(e.to_string()))?;
        Reader::from_bytes(bytes)
    }

    /// Parses HDF5 bytes.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Reader, H5Error> {
        if bytes.len() < 8 || &bytes[..8] != b"\x89HDF\r\n\x1a\n" {
            return Err(H5Error("not an HDF5 file (no HDF5 signature)".into()));
        }
        quietly(|| {
            guarded("not a readable HDF5 file", || {
                let len = bytes.len() as u64;
                File::from_bytes(bytes)
                    .map(|file| Reader {
                        file,
                        len,
                        unchecked: Default::default(),
                    })
                    .map_err(|e| h5err("not a readable HDF5 file", e))
            })
        })
    }

    /// Attributes of the group at `path` (`"/"` or `""` for the root).
    pub fn attrs(&self, path: &str) -> Result<HashMap<String, Attr>, H5Error> {
        quietly(|| {
            guarded(path, || {
                let raw = if path.is_empty() || path == "/" {
                    self.file.root().attrs()
                } else {
                    self.file.group(path).and_then(|g| g.attrs())
                }
                .map_err(|e| h5err(&format!("group {path}"), e))?;
                Ok(raw
                    .iter()
                    .filter_map(|(k, v)| Attr::from_h5(v).map(|a| (k.clone(), a)))
                    .collect())
            })
        })
    }

    /// One attribute of the group at `path`.
    pub fn attr(&self, path: &str, name: &str) -> Result<Attr, H5Error> {
        self.attrs(path)?
            .remove(name)
            .ok_or_else(|| H5Error(format!("missing attribute `{name}` on {}", show(path))))
    }

    /// A string attribute of the group at `path`.
    pub fn attr_str(&self, path: &str, name: &str) -> Result<String, H5Error> {
        match self.attr(path, name)? {
            Attr::Str(s) => Ok(s),
            other => Err(H5Error(format!(
                "attribute `{name}` on {} is {other:?}, expected a string",
                show(path)
            ))),
        }
    }

    /// An unsigned-integer attribute of the group at `path`.
    pub fn attr_u64(&self, path: &str, name: &str) -> Result<u64, H5Error> {
        let a = self.attr(path, name)?;
        a.as_u64().ok_or_else(|| {
            H5Error(format!(
                "attribute `{name}` on {} is {a:?}, expected an unsigned integer",
                show(path)
            ))
        })
    }

    /// A float attribute of the group at `path`.
    pub fn attr_f64(&self, path: &str, name: &str) -> Result<f64, H5Error> {
        let a = self.attr(path, name)?;
        a.as_f64().ok_or_else(|| {
            H5Error(format!(
                "attribute `{name}` on {} is {a:?}, expected a float",
                show(path)
            ))
        })
    }

    /// True when a dataset exists at `path`.
    pub fn has_dataset(&self, path: &str) -> bool {
        quietly(|| guarded(path, || Ok(self.file.dataset(path).is_ok())).unwrap_or(false))
    }

    /// True when a group exists at `path`.
    pub fn has_group(&self, path: &str) -> bool {
        quietly(|| guarded(path, || Ok(self.file.group(path).is_ok())).unwrap_or(false))
    }

    /// The file's length in bytes.
    pub fn file_len(&self) -> u64 {
        self.len
    }

    /// Datasets read so far that carried no checksum.
    pub fn unchecked(&self) -> Vec<String> {
        self.unchecked.borrow().clone()
    }

    fn read_with<T: LeBytes>(
        &self,
        path: &str,
        f: impl FnOnce(&hdf5_pure::Dataset) -> Result<Vec<T>, hdf5_pure::Error>,
    ) -> Result<Read<T>, H5Error> {
        quietly(|| {
            guarded(path, || {
                let what = format!("dataset {path}");
                let ds = self.file.dataset(path).map_err(|e| h5err(&what, e))?;
                let shape = ds.shape().map_err(|e| h5err(&what, e))?;
                // The shape is checked against the file before anything is allocated for it.
                let n = shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d));
                let need = n.and_then(|n| n.checked_mul(T::SIZE as u64));
                if need.is_none_or(|b| b > self.len) {
                    return Err(H5Error(format!(
                        "{what}: its shape {shape:?} needs more bytes than the whole file ({}): the file is damaged",
                        self.len
                    )));
                }
                let n = n.unwrap_or(0);
                let values = f(&ds).map_err(|e| h5err(&what, e))?;
                if values.len() as u64 != n {
                    return Err(H5Error(format!(
                        "{what}: {} values for shape {shape:?} (truncated?)",
                        values.len()
                    )));
                }
                let stored = ds
                    .attrs()
                    .ok()
                    .and_then(|a| a.get(CHECKSUM).and_then(Attr::from_h5))
                    .and_then(|a| a.as_u64());
                match stored {
                    Some(c) => {
                        let got = crc32(&values);
                        if u64::from(got) != c {
                            return Err(H5Error(format!(
                                "{what}: checksum mismatch (stored crc32 {c:08x}, computed {got:08x}): the file is damaged"
                            )));
                        }
                    }
                    None => self.unchecked.borrow_mut().push(path.to_string()),
                }
                Ok(Read { shape, values })
            })
        })
    }

    /// A float dataset with its shape.
    pub fn f64s(&self, path: &str) -> Result<Read<f64>, H5Error> {
        self.read_with(path, |d| d.read_f64())
    }

    /// An unsigned-integer dataset with its shape.
    pub fn u64s(&self, path: &str) -> Result<Read<u64>, H5Error> {
        self.read_with(path, |d| d.read_u64())
    }

    /// A 32-bit integer dataset with its shape.
    pub fn i32s(&self, path: &str) -> Result<Read<i32>, H5Error> {
        self.read_with(path, |d| d.read_i32())
    }

    /// An 8-bit integer dataset with its shape.
    pub fn i8s(&self, path: &str) -> Result<Read<i8>, H5Error> {
        self.read_with(path, |d| d.read_i8())
    }
}

fn show(path: &str) -> &str {
    if path.is_empty() {
        "/"
    } else {
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Everything the helpers write comes back: nested groups, datasets of rank 1–4 with their
    /// shapes, every attribute kind, and non-finite floats bit for bit.
    #[test]
    fn round_trip() {
        let mut root = Group::new();
        root.attr("title", Attr::Str("ρ and τ".into()))
            .attr("n", Attr::U64(u64::MAX))
            .attr("x", Attr::F64(0.1))
            .attr("v", Attr::F64s(vec![1.0, 2.5]))
            .attr("names", Attr::Strs(vec!["a".into(), "bc".into()]));
        root.f64s("scalars", &[], vec![f64::NAN, f64::INFINITY, -0.0]);
        let g = root.group("a");
        g.u64s("steps", &[3], vec![0, 1, u64::MAX])
            .attr("unit", Attr::Str("steps".into()));
        g.group("b")
            .f64s("cube", &[2, 1, 2, 3], (0..12).map(f64::from).collect());
        g.group("b").data("lab", &[2], Values::I8(vec![-1, 1]));
        let r = Reader::from_bytes(to_bytes(root).unwrap()).unwrap();
        assert_eq!(r.attr_str("/", "title").unwrap(), "ρ and τ");
        assert_eq!(r.attr_u64("", "n").unwrap(), u64::MAX);
        assert_eq!(r.attr_f64("/", "x").unwrap(), 0.1);
        assert_eq!(r.attr("/", "v").unwrap(), Attr::F64s(vec![1.0, 2.5]));
        assert_eq!(
            r.attr("/", "names").unwrap(),
            Attr::Strs(vec!["a".into(), "bc".into()])
        );
        let s = r.f64s("scalars").unwrap();
        assert!(s.values[0].is_nan() && s.values[1] == f64::INFINITY);
        assert_eq!(s.values[2].to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.u64s("a/steps").unwrap().values, vec![0, 1, u64::MAX]);
        let c = r.f64s("a/b/cube").unwrap();
        assert_eq!(c.shape, vec![2, 1, 2, 3]);
        assert_eq!(c.values[11], 11.0);
        assert_eq!(r.i8s("a/b/lab").unwrap().values, vec![-1, 1]);
        assert!(r.has_group("a/b") && !r.has_dataset("a/nope"));
        assert!(r.attr("/", "missing").is_err());
    }

    /// Garbage and truncated bytes are errors, never panics.
    #[test]
    fn damaged() {
        assert!(Reader::from_bytes(b"hello world, not hdf5".to_vec()).is_err());
        let mut root = Group::new();
        root.f64s("d", &[1000], vec![1.5; 1000]);
        let bytes = to_bytes(root).unwrap();
        for cut in [8, 100, bytes.len() / 2, bytes.len() - 1] {
            let r = Reader::from_bytes(bytes[..cut].to_vec());
            if let Ok(r) = r {
                assert!(r.f64s("d").is_err(), "cut at {cut} read back");
            }
        }
    }
}
