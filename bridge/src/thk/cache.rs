//! Disk cache of THK kernel coefficients, keyed by lattice, potential, time step and truncation.
//!
//! File name: `thk-<FNV-1a 64 of the canonical key bytes, 16 hex digits>.bin` in the cache directory. File
//! layout (little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `ATPTHKC\0` |
//! | 4 | format version ([`CACHE_VERSION`]) |
//! | 8 | key length n_k |
//! | n_k | canonical key bytes ([`KernelKey::canonical_bytes`]) |
//! | 8 | number of coefficients n_c |
//! | 8 | FNV-1a 64 checksum of the coefficient bytes |
//! | 8 n_c | coefficients (f64 bits) |
//!
//! A file is trusted only if everything matches: magic, version, exact total length, checksum, and the stored
//! key equal to the requested key byte for byte (a hash collision or a file copied from another lattice is
//! caught). Anything else is reported ([`CacheProblem`]) and the kernel recomputed and rewritten. Writes are
//! atomic: a temporary file in the same directory, flushed, then renamed over the target.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::hex::{HexLattice, Side};
use super::kernel::KernelForm;
use super::kernel2d::ThkKernel2d;
use crate::BridgeError;

/// Magic bytes at the start of a cache file.
pub const CACHE_MAGIC: [u8; 8] = *b"ATPTHKC\0";
/// Cache file format version.
pub const CACHE_VERSION: u32 = 1;

/// FNV-1a 64-bit hash (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Everything a kernel depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct KernelKey {
    /// Lattice and side, e.g. `hex-nn/top`, `chain`.
    pub lattice: String,
    /// Potential and lattice parameters by name, in their scene units (e.g. `k_radial` [energy/length²]).
    pub potential: Vec<(String, f64)>,
    /// MD time step δt [time].
    pub dt: f64,
    /// Truncation time t_c [time].
    pub t_c: f64,
    /// In-plane neighbours kept J (`None` = all).
    pub neighbours: Option<u32>,
    /// Atoms per row M (period along the interface).
    pub atoms_per_row: u32,
    /// Velocity or displacement form.
    pub form: KernelForm,
}

impl KernelKey {
    /// The key of [`ThkKernel2d::cached`].
    pub fn hex(
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
        neighbours: Option<usize>,
        form: KernelForm,
    ) -> Self {
        Self {
            lattice: match side {
                Side::Top => "hex-nn/top".into(),
                Side::Bottom => "hex-nn/bottom".into(),
            },
            potential: vec![
                ("spacing".into(), lattice.spacing),
                ("mass".into(), lattice.mass),
                ("k_radial".into(), lattice.k_radial),
                ("k_transverse".into(), lattice.k_transverse),
            ],
            dt,
            t_c,
            neighbours: neighbours.map(|j| j.min(u32::MAX as usize) as u32),
            atoms_per_row: lattice.atoms_per_row.min(u32::MAX as usize) as u32,
            form,
        }
    }

    /// Canonical byte encoding: `key1`, then length-prefixed (u32) UTF-8 lattice name, u32 parameter count,
    /// each parameter as length-prefixed name + f64 bits, dt and t_c bits, J as u64 (u64::MAX = all), M as
    /// u64, form as one byte (0 velocity, 1 displacement). Equal keys ⇔ equal bytes (f64 compared by bits).
    pub fn canonical_bytes(&self) -> Vec<u8> {
        let mut b = b"key1".to_vec();
        let s = |b: &mut Vec<u8>, x: &str| {
            b.extend_from_slice(&(x.len() as u32).to_le_bytes());
            b.extend_from_slice(x.as_bytes());
        };
        s(&mut b, &self.lattice);
        b.extend_from_slice(&(self.potential.len() as u32).to_le_bytes());
        for (name, v) in &self.potential {
            s(&mut b, name);
            b.extend_from_slice(&v.to_bits().to_le_bytes());
        }
        b.extend_from_slice(&self.dt.to_bits().to_le_bytes());
        b.extend_from_slice(&self.t_c.to_bits().to_le_bytes());
        let j = self.neighbours.map_or(u64::MAX, u64::from);
        b.extend_from_slice(&j.to_le_bytes());
        b.extend_from_slice(&u64::from(self.atoms_per_row).to_le_bytes());
        b.push(match self.form {
            KernelForm::Velocity => 0,
            KernelForm::Displacement => 1,
        });
        b
    }

    /// File name in the cache directory.
    pub fn file_name(&self) -> String {
        format!("thk-{:016x}.bin", fnv1a64(&self.canonical_bytes()))
    }
}

/// Why a cache file was not trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CacheProblem {
    /// The file exists but could not be read.
    #[error("unreadable ({0})")]
    Unreadable(String),
    /// Wrong magic bytes: not a kernel cache file.
    #[error("bad magic (not a THK cache file)")]
    BadMagic,
    /// Another format version.
    #[error("format version {found}, expected {CACHE_VERSION}")]
    UnsupportedVersion {
        /// Version found in the file.
        found: u32,
    },
    /// Total length inconsistent with the header (truncated or padded file).
    #[error("length {got} bytes, header says {expected}")]
    WrongLength {
        /// Length implied by the header [bytes].
        expected: u64,
        /// Actual length [bytes].
        got: u64,
    },
    /// Coefficients do not match their checksum (corrupt data).
    #[error("checksum mismatch (stored {stored:016x}, computed {computed:016x})")]
    ChecksumMismatch {
        /// Checksum in the header.
        stored: u64,
        /// Checksum of the data read.
        computed: u64,
    },
    /// The stored key differs from the requested one (another lattice, potential or truncation).
    #[error("written for another kernel key (another lattice, potential, δt or truncation)")]
    KeyMismatch,
    /// The coefficients do not fit the kernel shape the key implies.
    #[error("{got} coefficients, the key implies {expected}")]
    WrongShape {
        /// Coefficients implied by the key.
        expected: usize,
        /// Coefficients stored.
        got: usize,
    },
}

/// How a lookup ended.
#[derive(Debug, Clone, PartialEq)]
pub enum CacheStatus {
    /// A valid file for this key was found and used.
    Hit,
    /// No file: computed and stored.
    Missing,
    /// A file was found but not trusted (why); computed and stored anew.
    Rejected(CacheProblem),
}

/// Coefficients with the cache outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Cached {
    /// The coefficients (as produced by the compute closure).
    pub data: Vec<f64>,
    /// What happened.
    pub status: CacheStatus,
    /// Path of the cache file.
    pub path: PathBuf,
    /// Set when the result could not be written (the data are still valid); one line.
    pub store_warning: Option<String>,
}

/// The kernel cache directory.
pub struct KernelCache;

impl KernelCache {
    /// Reads the coefficients for `key` from `dir`, or computes them with `compute` and stores them
    /// atomically. `shape_ok(len)` says whether a stored coefficient count fits the key (else
    /// [`CacheProblem::WrongShape`]). Errors only from `compute`; I/O failures on writing are reported in
    /// [`Cached::store_warning`].
    pub fn load_or_compute(
        dir: &Path,
        key: &KernelKey,
        shape_ok: impl Fn(usize) -> Option<usize>,
        compute: impl FnOnce() -> Result<Vec<f64>, BridgeError>,
    ) -> Result<Cached, BridgeError> {
        let path = dir.join(key.file_name());
        let key_bytes = key.canonical_bytes();
        let status = match fs::read(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => CacheStatus::Missing,
            Err(e) => CacheStatus::Rejected(CacheProblem::Unreadable(e.to_string())),
            Ok(bytes) => match decode(&bytes, &key_bytes) {
                Ok(data) => match shape_ok(data.len()) {
                    None => {
                        return Ok(Cached {
                            data,
                            status: CacheStatus::Hit,
                            path,
                            store_warning: None,
                        })
                    }
                    Some(expected) => CacheStatus::Rejected(CacheProblem::WrongShape {
                        expected,
                        got: data.len(),
                    }),
                },
                Err(p) => CacheStatus::Rejected(p),
            },
        };
        let data = compute()?;
        let store_warning = store(dir, &path, &key_bytes, &data).err();
        Ok(Cached {
            data,
            status,
            path,
            store_warning,
        })
    }
}

/// File bytes for `key_bytes` and `data` (layout in the module docs).
pub fn encode(key_bytes: &[u8], data: &[f64]) -> Vec<u8> {
    let mut payload = Vec::with_capacity(8 * data.len());
    for x in data {
        payload.extend_from_slice(&x.to_bits().to_le_bytes());
    }
    let mut b = Vec::with_capacity(44 + key_bytes.len() + payload.len());
    b.extend_from_slice(&CACHE_MAGIC);
    b.extend_from_slice(&CACHE_VERSION.to_le_bytes());
    b.extend_from_slice(&(key_bytes.len() as u64).to_le_bytes());
    b.extend_from_slice(key_bytes);
    b.extend_from_slice(&(data.len() as u64).to_le_bytes());
    b.extend_from_slice(&fnv1a64(&payload).to_le_bytes());
    b.extend_from_slice(&payload);
    b
}

fn decode(b: &[u8], key_bytes: &[u8]) -> Result<Vec<f64>, CacheProblem> {
    let short = |expected: u64| CacheProblem::WrongLength {
        expected,
        got: b.len() as u64,
    };
    let u64_at = |at: usize| -> Option<u64> {
        b.get(at..at + 8)
            .and_then(|s| s.try_into().ok())
            .map(u64::from_le_bytes)
    };
    if b.len() < 8 || b[..8] != CACHE_MAGIC {
        return Err(CacheProblem::BadMagic);
    }
    let version = b
        .get(8..12)
        .and_then(|s| s.try_into().ok())
        .map(u32::from_le_bytes)
        .ok_or(short(20))?;
    if version != CACHE_VERSION {
        return Err(CacheProblem::UnsupportedVersion { found: version });
    }
    let nk = u64_at(12).ok_or(short(20))?;
    let key_end = 20u64.checked_add(nk).ok_or(short(u64::MAX))?;
    let header_end = key_end.checked_add(16).ok_or(short(u64::MAX))?;
    if (b.len() as u64) < header_end {
        return Err(short(header_end));
    }
    let key_end = key_end as usize;
    let nc = u64_at(key_end).ok_or(short(header_end))?;
    let stored = u64_at(key_end + 8).ok_or(short(header_end))?;
    let total = nc
        .checked_mul(8)
        .and_then(|d| d.checked_add(header_end))
        .ok_or(short(u64::MAX))?;
    if b.len() as u64 != total {
        return Err(short(total));
    }
    let payload = &b[header_end as usize..];
    let computed = fnv1a64(payload);
    if computed != stored {
        return Err(CacheProblem::ChecksumMismatch { stored, computed });
    }
    if &b[20..key_end] != key_bytes {
        return Err(CacheProblem::KeyMismatch);
    }
    Ok(payload
        .chunks_exact(8)
        .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))))
        .collect())
}

fn store(dir: &Path, path: &Path, key_bytes: &[u8], data: &[f64]) -> Result<(), String> {
    let fail =
        |what: &str, e: std::io::Error| format!("kernel cache {}: {what}: {e}", path.display());
    fs::create_dir_all(dir).map_err(|e| fail("create directory", e))?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("thk");
    let tmp = dir.join(format!(".{name}.{}.{nanos}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(&encode(key_bytes, data))?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = fs::remove_file(&tmp);
        fail("write", e)
    })
}

impl std::fmt::Display for CacheStatus {
    /// One line: `hit`, `missing: computed and stored`, or `rejected (<why>): recomputed, not trusted`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CacheStatus::Hit => write!(f, "hit"),
            CacheStatus::Missing => write!(f, "missing: computed and stored"),
            CacheStatus::Rejected(p) => write!(f, "rejected ({p}): recomputed, not trusted"),
        }
    }
}

/// A 2D kernel obtained through the cache, with what happened.
#[derive(Debug, Clone, PartialEq)]
pub struct CachedKernel2d {
    /// The kernel (validated).
    pub kernel: ThkKernel2d,
    /// Hit, missing, or rejected (why).
    pub status: CacheStatus,
    /// Path of the cache file.
    pub path: PathBuf,
    /// Set when the recomputed kernel could not be written (the kernel is still valid); one line.
    pub store_warning: Option<String>,
}

impl std::fmt::Display for CachedKernel2d {
    /// One line: `kernel cache <path>: <status>[; <store warning>]`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "kernel cache {}: {}", self.path.display(), self.status)?;
        if let Some(w) = &self.store_warning {
            write!(f, "; {w}")?;
        }
        Ok(())
    }
}

impl KernelKey {
    /// The key of [`ThkKernel2d::cached_split`]: as [`KernelKey::hex`] (velocity form) with the lattice name
    /// suffixed `/static-split`, so a plain and a split kernel never share a file.
    pub fn hex_split(
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
        neighbours: Option<usize>,
    ) -> Self {
        let mut k = Self::hex(lattice, side, dt, t_c, neighbours, KernelForm::Velocity);
        k.lattice.push_str("/static-split");
        k
    }
}

impl ThkKernel2d {
    /// [`ThkKernel2d::numeric`] truncated to `neighbours`, through the disk cache in `dir`
    /// ([`KernelCache::load_or_compute`] with [`KernelKey::hex`]). A file that is corrupt, from another
    /// lattice, potential, δt or truncation, or of the wrong shape is reported in
    /// [`CachedKernel2d::status`] and recomputed, never used.
    pub fn cached(
        dir: &Path,
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
        neighbours: Option<usize>,
        form: KernelForm,
    ) -> Result<CachedKernel2d, BridgeError> {
        let key = KernelKey::hex(lattice, side, dt, t_c, neighbours, form);
        let offsets = Self::kept_offsets(lattice, side, neighbours);
        let lags = super::kernel::truncation(dt, t_c)? + 1;
        let want = lags * offsets.len() * 4;
        let got = KernelCache::load_or_compute(
            dir,
            &key,
            |n| (n != want).then_some(want),
            || {
                Ok(Self::numeric(lattice, side, dt, t_c, form)?
                    .truncated(None, neighbours)?
                    .coeffs)
            },
        )?;
        let kernel = Self {
            static_map: None,
            form,
            dt,
            side,
            atoms_per_row: lattice.atoms_per_row,
            offsets,
            coeffs: got.data,
        };
        kernel.validate()?;
        Ok(CachedKernel2d {
            kernel,
            status: got.status,
            path: got.path,
            store_warning: got.store_warning,
        })
    }

    /// [`ThkKernel2d::numeric_split`] truncated to `neighbours` (lumped, [`ThkKernel2d::truncated`]) through
    /// the disk cache in `dir` ([`KernelKey::hex_split`]); the file holds the static map (4 per offset)
    /// followed by the coefficients. Rejections as [`ThkKernel2d::cached`].
    pub fn cached_split(
        dir: &Path,
        lattice: &HexLattice,
        side: Side,
        dt: f64,
        t_c: f64,
        neighbours: Option<usize>,
    ) -> Result<CachedKernel2d, BridgeError> {
        let key = KernelKey::hex_split(lattice, side, dt, t_c, neighbours);
        let offsets = Self::kept_offsets(lattice, side, neighbours);
        let lags = super::kernel::truncation(dt, t_c)? + 1;
        let n_static = offsets.len() * 4;
        let want = n_static + lags * n_static;
        let got = KernelCache::load_or_compute(
            dir,
            &key,
            |n| (n != want).then_some(want),
            || {
                let k = Self::numeric_split(lattice, side, dt, t_c)?.truncated(None, neighbours)?;
                let mut data = k.static_map.unwrap_or_default();
                data.extend_from_slice(&k.coeffs);
                Ok(data)
            },
        )?;
        let mut data = got.data;
        let coeffs = data.split_off(n_static.min(data.len()));
        let kernel = Self {
            static_map: Some(data),
            form: KernelForm::Velocity,
            dt,
            side,
            atoms_per_row: lattice.atoms_per_row,
            offsets,
            coeffs,
        };
        kernel.validate()?;
        Ok(CachedKernel2d {
            kernel,
            status: got.status,
            path: got.path,
            store_warning: got.store_warning,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("atp-thk-cache-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn lat() -> HexLattice {
        HexLattice::harmonic(1.0, 1.0, 1.0, 6)
    }

    #[test]
    fn miss_then_hit_gives_identical_kernel() {
        let dir = tmpdir("hit");
        let c1 = ThkKernel2d::cached(
            &dir,
            &lat(),
            Side::Top,
            0.1,
            3.0,
            Some(1),
            KernelForm::Velocity,
        )
        .expect("first");
        assert_eq!(c1.status, CacheStatus::Missing);
        assert!(c1.store_warning.is_none());
        let c2 = ThkKernel2d::cached(
            &dir,
            &lat(),
            Side::Top,
            0.1,
            3.0,
            Some(1),
            KernelForm::Velocity,
        )
        .expect("second");
        assert_eq!(c2.status, CacheStatus::Hit);
        assert_eq!(c1.kernel, c2.kernel);
        let direct = ThkKernel2d::numeric(&lat(), Side::Top, 0.1, 3.0, KernelForm::Velocity)
            .expect("direct")
            .truncated(None, Some(1))
            .expect("trunc");
        assert_eq!(c1.kernel, direct);
        // No temporary files left behind.
        let names: Vec<String> = fs::read_dir(&dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn keys_differ_in_every_field() {
        let base = KernelKey::hex(&lat(), Side::Top, 0.1, 3.0, Some(1), KernelForm::Velocity);
        let variants = [
            KernelKey::hex(
                &lat(),
                Side::Bottom,
                0.1,
                3.0,
                Some(1),
                KernelForm::Velocity,
            ),
            KernelKey::hex(
                &HexLattice::harmonic(1.0, 1.0, 1.1, 6),
                Side::Top,
                0.1,
                3.0,
                Some(1),
                KernelForm::Velocity,
            ),
            KernelKey::hex(
                &HexLattice::harmonic(1.0, 1.0, 1.0, 7),
                Side::Top,
                0.1,
                3.0,
                Some(1),
                KernelForm::Velocity,
            ),
            KernelKey::hex(&lat(), Side::Top, 0.05, 3.0, Some(1), KernelForm::Velocity),
            KernelKey::hex(&lat(), Side::Top, 0.1, 4.0, Some(1), KernelForm::Velocity),
            KernelKey::hex(&lat(), Side::Top, 0.1, 3.0, None, KernelForm::Velocity),
            KernelKey::hex(
                &lat(),
                Side::Top,
                0.1,
                3.0,
                Some(1),
                KernelForm::Displacement,
            ),
        ];
        for v in &variants {
            assert_ne!(v.canonical_bytes(), base.canonical_bytes());
            assert_ne!(v.file_name(), base.file_name());
        }
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    /// Writes a damaged file for the key, then checks it is rejected for `want` and recomputed.
    fn damaged(tag: &str, damage: impl Fn(&mut Vec<u8>), want: fn(&CacheProblem) -> bool) {
        let dir = tmpdir(tag);
        let key = KernelKey::hex(&lat(), Side::Top, 0.1, 2.0, Some(0), KernelForm::Velocity);
        let data: Vec<f64> = (0..84).map(|i| i as f64 * 0.25).collect();
        fs::create_dir_all(&dir).expect("dir");
        let mut bytes = encode(&key.canonical_bytes(), &data);
        damage(&mut bytes);
        fs::write(dir.join(key.file_name()), &bytes).expect("write");
        let mut computed = false;
        let got = KernelCache::load_or_compute(
            &dir,
            &key,
            |_| None,
            || {
                computed = true;
                Ok(data.clone())
            },
        )
        .expect("load");
        match &got.status {
            CacheStatus::Rejected(p) if want(p) => println!("{tag}: rejected — {p}"),
            other => panic!("{tag}: wrong status {other:?}"),
        }
        assert!(computed);
        assert_eq!(got.data, data);
        // Rewritten: the next lookup is a hit.
        let again =
            KernelCache::load_or_compute(&dir, &key, |_| None, || panic!("must not recompute"))
                .expect("again");
        assert_eq!(again.status, CacheStatus::Hit);
        assert_eq!(again.data, data);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn corrupt_files_are_rejected_and_recomputed() {
        damaged("magic", |b| b[0] = b'X', |p| *p == CacheProblem::BadMagic);
        damaged(
            "version",
            |b| b[8] = 9,
            |p| matches!(p, CacheProblem::UnsupportedVersion { found: 9 }),
        );
        damaged(
            "truncated",
            |b| b.truncate(b.len() - 3),
            |p| matches!(p, CacheProblem::WrongLength { .. }),
        );
        damaged(
            "padded",
            |b| b.push(0),
            |p| matches!(p, CacheProblem::WrongLength { .. }),
        );
        damaged("empty", |b| b.clear(), |p| *p == CacheProblem::BadMagic);
        damaged(
            "bitflip",
            |b| {
                let n = b.len();
                b[n - 5] ^= 0x10;
            },
            |p| matches!(p, CacheProblem::ChecksumMismatch { .. }),
        );
        // Another lattice's file under this key's name (e.g. copied, or a hash collision).
        damaged(
            "other-lattice",
            |b| {
                let other = KernelKey::hex(
                    &HexLattice::harmonic(1.0, 2.0, 1.0, 6),
                    Side::Top,
                    0.1,
                    2.0,
                    Some(0),
                    KernelForm::Velocity,
                );
                let data: Vec<f64> = (0..84).map(|i| i as f64 * 0.25).collect();
                *b = encode(&other.canonical_bytes(), &data);
            },
            |p| *p == CacheProblem::KeyMismatch,
        );
    }

    #[test]
    fn wrong_shape_is_rejected() {
        let dir = tmpdir("shape");
        let key = KernelKey::hex(&lat(), Side::Top, 0.1, 2.0, Some(0), KernelForm::Velocity);
        fs::create_dir_all(&dir).expect("dir");
        fs::write(
            dir.join(key.file_name()),
            encode(&key.canonical_bytes(), &[1.0, 2.0]),
        )
        .expect("w");
        let c = ThkKernel2d::cached(
            &dir,
            &lat(),
            Side::Top,
            0.1,
            2.0,
            Some(0),
            KernelForm::Velocity,
        )
        .expect("cached");
        assert!(
            matches!(
                c.status,
                CacheStatus::Rejected(CacheProblem::WrongShape { got: 2, .. })
            ),
            "{:?}",
            c.status
        );
        assert_eq!(c.kernel.coeffs.len(), 21 * 2 * 4);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn corrupt_or_foreign_files_through_the_kernel_api_are_reported_in_one_line_and_recomputed() {
        // Both the plain and the static-split kernel: first lookup stores, a bit flip is caught by the
        // checksum, another lattice's file under this name by the key; each time the kernel is recomputed
        // (equal to a fresh computation), rewritten (next lookup hits) and reported in one line.
        let dir = tmpdir("api");
        let lattice = lat();
        let (dt, t_c, jn) = (0.1, 2.0, Some(1));
        let plain = |l: &HexLattice| {
            ThkKernel2d::cached(&dir, l, Side::Bottom, dt, t_c, jn, KernelForm::Velocity)
        };
        let split = |l: &HexLattice| ThkKernel2d::cached_split(&dir, l, Side::Bottom, dt, t_c, jn);
        let fresh_plain =
            ThkKernel2d::numeric(&lattice, Side::Bottom, dt, t_c, KernelForm::Velocity)
                .expect("fresh")
                .truncated(None, jn)
                .expect("trunc");
        let fresh_split = ThkKernel2d::numeric_split(&lattice, Side::Bottom, dt, t_c)
            .expect("fresh")
            .truncated(None, jn)
            .expect("trunc");
        let other = HexLattice::harmonic(1.0, 1.0, 1.3, 6);
        type Get<'a> = &'a dyn Fn(&HexLattice) -> Result<CachedKernel2d, BridgeError>;
        let cases: [(Get, &ThkKernel2d); 2] = [(&plain, &fresh_plain), (&split, &fresh_split)];
        for (get, fresh) in cases {
            let first = get(&lattice).expect("first");
            assert_eq!(first.status, CacheStatus::Missing);
            assert_eq!(&first.kernel, fresh);
            assert_eq!(get(&lattice).expect("hit").status, CacheStatus::Hit);
            // Corrupt: flip one bit of the last coefficient.
            let mut bytes = fs::read(&first.path).expect("read");
            let n = bytes.len();
            bytes[n - 2] ^= 0x01;
            fs::write(&first.path, &bytes).expect("write");
            let got = get(&lattice).expect("corrupt");
            let line = got.to_string();
            println!("{line}");
            assert!(matches!(
                got.status,
                CacheStatus::Rejected(CacheProblem::ChecksumMismatch { .. })
            ));
            assert!(
                !line.contains('\n') && line.contains("recomputed"),
                "{line}"
            );
            assert_eq!(&got.kernel, fresh);
            assert_eq!(get(&lattice).expect("rewritten").status, CacheStatus::Hit);
            // Another lattice's file copied over this key's file.
            let foreign = get(&other).expect("other lattice");
            assert_ne!(foreign.path, first.path);
            fs::copy(&foreign.path, &first.path).expect("copy");
            let got = get(&lattice).expect("foreign");
            let line = got.to_string();
            println!("{line}");
            assert_eq!(got.status, CacheStatus::Rejected(CacheProblem::KeyMismatch));
            assert!(
                !line.contains('\n') && line.contains("another lattice"),
                "{line}"
            );
            assert_eq!(&got.kernel, fresh);
            assert_eq!(get(&lattice).expect("rewritten").status, CacheStatus::Hit);
        }
        // Plain and split kernels of the same lattice never share a file.
        assert_ne!(
            plain(&lattice).expect("p").path,
            split(&lattice).expect("s").path
        );
        let _ = fs::remove_dir_all(&dir);
    }
}
